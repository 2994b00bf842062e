"""Fuzzing the readers of user input: cell files, plan files, skeleton files, bus payloads,
journals. The only outcomes allowed are a correct result or a clear error (``ModelError``, or the
bus decoder's ``MessageError``), which the CLI prints as one line and exit code 2.

Two parts: the regression corpus (``tests/data/fuzz/``, issue 13's crafted inputs, written by
``make_corpus.py``; the big ones are generated here in ``tmp_path``), run through the CLI; and
hypothesis over each reader with small example counts.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from hatp.cli import app
from hatp.errors import ModelError
from hatp.model.cell import load_cell
from hatp.model.yamlio import MAX_FILE_BYTES, load_yaml
from hatp.planning.plan import Plan
from hatp.recognition.data import load_npz
from hatp.recognition.stream import load_recording
from tests.conftest import EXAMPLES

CORPUS = Path(__file__).parent / "data" / "fuzz"
DRAPING = EXAMPLES / "draping"
runner = CliRunner()
FUZZ = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


def one_line_exit_2(args: list[str], *expected: str) -> str:
    """Run ``hatp ARGS``; assert exit 2, one line on stderr containing ``expected``, no
    traceback; return the line."""
    result = runner.invoke(app, args)
    assert result.exit_code == 2, (result.output, result.exception)
    assert "Traceback" not in result.output
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, result.stderr
    for part in expected:
        assert part in lines[0], lines[0]
    return lines[0]


def cell_with(tmp_path: Path, **files: str | bytes) -> Path:
    """A copy of the draping cell with ``files`` (name with ``_`` for ``.``) replaced."""
    dst = tmp_path / "cell"
    shutil.copytree(DRAPING, dst, ignore=shutil.ignore_patterns("skeletons"))
    for name, content in files.items():
        path = dst / name.replace("_", ".")
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
    return dst


def corpus_cell(tmp_path: Path, case: str) -> Path:
    """The draping cell with the corpus case's files in place of the example's."""
    dst = cell_with(tmp_path)
    for f in (CORPUS / "cell" / case).iterdir():
        shutil.copy(f, dst / f.name)
    return dst


# --- the corpus, through the CLI --------------------------------------------------------------

# The latin-1 line is appended to the example's actions.yaml.
_LATIN1_LINE = len((DRAPING / "actions.yaml").read_text().splitlines()) + 1
CELL_CASES = {
    # case: (file named in the line, line number or None, what the line says)
    "binary-domain": ("domain.pddl", 1, "binary data"),
    "latin1-actions": ("actions.yaml", _LATIN1_LINE, "not UTF-8 (byte 0xe9)"),
    "binary-process": ("process.yaml", 2, "not UTF-8 (byte 0x80)"),
    "utf16-process": ("process.yaml", 1, "UTF-16 text: save the YAML file as UTF-8"),
    "zero-duration": ("actions.yaml", None, "primitives.move.duration.robot: must not be zero"),
    "huge-duration": ("actions.yaml", None, "must be at most 1e+06, got 1e+308"),
    "huge-integer-duration": ("actions.yaml", None, "an integer of more than 4300 digits"),
    "negative-effort": ("actions.yaml", None, "effort is unsigned"),
    "empty-process": ("process.yaml", None, "tasks: the process has no tasks"),
    "bad-object-name": ("process.yaml", 6, "object 'ply 5!' is not a name"),
    "take-picture-in-foreach": ("process.yaml", 15, "'take-picture()' mentions no variable"),
    "bad-date": ("process.yaml", 4, "bad value '2024-13-45'"),
    "tagged-empty-int": ("process.yaml", 4, "bad value ''"),
    "durative-actions": ("domain.pddl", 5, ":durative-actions (durative actions) is not supported"),
}


@pytest.mark.parametrize("case", sorted(CELL_CASES))
def test_corpus_cell_is_one_line_naming_file_line_and_field(tmp_path: Path, case: str) -> None:
    name, line, message = CELL_CASES[case]
    cell = corpus_cell(tmp_path, case)
    where = f"{cell / name}:{line}:" if line is not None else f"{cell / name}:"
    one_line_exit_2(["validate", str(cell)], where, message)


def test_corpus_action_without_precondition_is_valid(tmp_path: Path) -> None:
    # PDDL makes :precondition optional: the action has an empty precondition.
    cell = load_cell(corpus_cell(tmp_path, "no-precondition"))
    assert cell.domain.actions["move"].precondition.parts == ()  # type: ignore[union-attr]


def test_generated_alias_bomb_is_refused(tmp_path: Path) -> None:
    # 9 x 9 aliases: 9^9 values once expanded (minutes and gigabytes before the limit).
    bomb = "a0: &a0 [x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]\n" for i in range(1, 10)
    )
    cell = cell_with(tmp_path, process_yaml=bomb)
    one_line_exit_2(["validate", str(cell)], "process.yaml:", "aliases expand to more than")


def test_generated_many_aliases_are_refused(tmp_path: Path) -> None:
    text = "a: &a x\nb: [" + ", ".join(["*a"] * 2000) + "]\n"
    cell = cell_with(tmp_path, process_yaml=text)
    one_line_exit_2(["validate", str(cell)], "process.yaml:2:", "more than 1000 aliases")


def test_generated_deep_yaml_is_refused(tmp_path: Path) -> None:
    cell = cell_with(tmp_path, actions_yaml="x: " + "[" * 20000 + "]" * 20000 + "\n")
    one_line_exit_2(["validate", str(cell)], "actions.yaml:1:", "nested deeper than 64")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("a0: &a0 [x, x, x, x, x, x, x, x, x]\n"
         + "".join(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]\n" for i in range(1, 10)),
         "aliases expand to more than"),
        ("joints: " + "[" * 20000 + "]" * 20000 + "\n", "nested deeper than 64"),
        (b"\x80\x81joints", "UTF-8"),
        ("", "layout.yaml"),
    ],
    ids=["alias-bomb", "deep", "binary", "empty"],
)
def test_a_layout_file_within_the_model_files_limits(
    tmp_path: Path, text: str | bytes, expected: str
) -> None:
    from hatp.recognition.layouts import load_layout_yaml

    path = tmp_path / "layout.yaml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    with pytest.raises(ModelError) as info:
        load_layout_yaml(path)
    assert expected in str(info.value) and "layout.yaml" in str(info.value)


def test_generated_deep_pddl_is_refused(tmp_path: Path) -> None:
    text = "(define (domain d) " + "(" * 20000 + ")" * 20000 + ")"
    cell = cell_with(tmp_path, domain_pddl=text)
    one_line_exit_2(["validate", str(cell)], "domain.pddl:1:", "parentheses nested deeper")


def test_generated_50_mb_yaml_is_refused_before_reading(tmp_path: Path) -> None:
    cell = cell_with(tmp_path)
    with (cell / "process.yaml").open("r+b") as f:
        f.truncate(50 * 2**20)  # sparse: 50 MB on paper, nothing written
    one_line_exit_2(["validate", str(cell)], "process.yaml:", "larger than 4 MiB: refused")


def test_file_size_limit_is_the_documented_one() -> None:
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    assert f"{MAX_FILE_BYTES // 2**20} MiB" in readme


PLAN_CASES = {
    "agents-nested": "tasks[0].agents: agents must be a list of agent names (human, robot, ...)",
    "solve-time-word": "solve_time: must be a finite number of seconds, got 'fast'",
    "huge-time": "invalid number: more than 4300 digits",
    "huge-float-time": "start and end must be finite numbers",
    "binary": "binary data (a NUL byte): not a text plan file",
    "mode-contradicts-agents": "mode 'robot' contradicts agents ['human']",
    "mode-list": "unknown mode ['robot']",
}


@pytest.mark.parametrize("case", sorted(PLAN_CASES))
def test_corpus_plan_is_one_line(case: str) -> None:
    plan = CORPUS / "plan" / f"{case}.json"
    one_line_exit_2(["validate", str(DRAPING), "--plan", str(plan)], str(plan), PLAN_CASES[case])


def test_corpus_plan_contradiction_is_refused_by_run_too() -> None:
    plan = CORPUS / "plan" / "mode-contradicts-agents.json"
    one_line_exit_2(["run", str(DRAPING), "--plan", str(plan), "--no-live"], "contradicts")


def test_generated_deep_plan_is_refused(tmp_path: Path) -> None:
    plan = tmp_path / "deep.json"
    plan.write_text("[" * 20000 + "]" * 20000)
    one_line_exit_2(["validate", str(DRAPING), "--plan", str(plan)], "nested too deep")


STREAM_CASES = {
    "string-joints": "joints: joint positions of type <U1: expected floats, metres",
    "layout-mismatch": "layout: layout 'mediapipe33' has 33 joints, the file's joints have 19",
    "unknown-layout": "layout: unknown layout 'octopus8'",
    "scaled-1e30": "joints: joint positions up to 3.06e+30: expected metres",
    "integer-joints": "joints: joint positions of type int64",
    "infinite-joints": "joints: joint positions include infinity",
    "time-offset": "times: the first timestamp is 1e+06 s",
    "times-backwards": "times: timestamps go back in time at frame 1",
    "nan-times": "times: timestamps must be finite seconds",
    "no-frames": "times: no frames",
    "empty": "empty file: not a skeleton stream",
    "npy-named-npz": "a single .npy array, not an .npz archive",
    "text": "cannot read skeleton stream",
}


@pytest.mark.parametrize("case", sorted(STREAM_CASES))
def test_corpus_stream_is_one_line_for_recognise(case: str) -> None:
    path = CORPUS / "skeleton" / f"{case}.npz"
    one_line_exit_2(["recognise", str(path)], str(path), STREAM_CASES[case])


@pytest.mark.parametrize("case", ["time-offset", "layout-mismatch", "empty"])
def test_corpus_stream_is_one_line_for_run(case: str) -> None:
    path = CORPUS / "skeleton" / f"{case}.npz"
    one_line_exit_2(
        ["run", str(DRAPING), "--skeletons", str(path), "--no-live"], str(path), STREAM_CASES[case]
    )


DATASET_CASES = {
    "dataset-string-x": "X: joint positions of type <U1",
    "dataset-layout-mismatch": "layout: layout 'mediapipe33' has 33 joints, the file's X have 19",
    "dataset-scaled-1e30": "X: joint positions up to",
    "npy-named-npz": "a single .npy array",
    "empty": "empty file: not a skeleton dataset",
}


@pytest.mark.parametrize("case", sorted(DATASET_CASES))
def test_corpus_dataset_is_one_line_for_train(case: str) -> None:
    path = CORPUS / "skeleton" / f"{case}.npz"
    one_line_exit_2(["train", "--data", str(path), "--epochs", "1"], DATASET_CASES[case])


def test_generated_long_stream_is_refused_before_decompressing(tmp_path: Path) -> None:
    # 1.2 M frames of zeros: 2.6 MB on disk, 274 MB decompressed; the headers alone refuse it.
    path = tmp_path / "long.npz"
    frames = 1_200_000
    np.savez_compressed(
        path,
        times=np.arange(frames) / 30.0,
        joints=np.broadcast_to(np.zeros((1, 19, 3), np.float32), (frames, 19, 3)),
        layout=np.array("coco19"),
    )
    one_line_exit_2(["recognise", str(path)], "at most 432000 frames")


def test_corpus_valid_stream_still_loads() -> None:
    rec = load_recording(CORPUS / "skeleton" / "valid.npz")
    assert rec.joints.shape == (60, 19, 3) and rec.layout == "coco19"


# --- hypothesis over each reader ----------------------------------------------------------------

SCALARS = (
    st.none()
    | st.booleans()
    | st.integers(-(10**30), 10**30)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12)
    | st.sampled_from(["human", "robot", "both", "ply1", "transport(ply1)", "?p", "start"])
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)


def _mutate(doc: Any, path: list[int], value: Any) -> Any:
    """``doc`` with the value reached by following ``path`` (indices modulo each container's
    size) replaced by ``value``."""
    if not path or not isinstance(doc, dict | list) or not doc:
        return value
    if isinstance(doc, dict):
        key = sorted(doc)[path[0] % len(doc)]
        return {**doc, key: _mutate(doc[key], path[1:], value)}
    k = path[0] % len(doc)
    return [*doc[:k], _mutate(doc[k], path[1:], value), *doc[k + 1 :]]


TWO_ROBOTS = EXAMPLES / "draping-two-robots"
_DOCUMENTS = {
    (cell.name, name): yaml.safe_load((cell / name).read_text())
    for cell in (DRAPING, TWO_ROBOTS)
    for name in ("process.yaml", "actions.yaml", "gestures.yaml")
}


@settings(FUZZ, max_examples=30)
@given(
    which=st.sampled_from(sorted(_DOCUMENTS)),
    path=st.lists(st.integers(0, 50), max_size=6),
    value=VALUES,
)
def test_mutated_cell_loads_or_is_a_model_error(
    tmp_path_factory: pytest.TempPathFactory, which: tuple[str, str], path: list[int], value: Any
) -> None:
    # the paper's cell and one with a crew of its own (its agents: section mutated too)
    doc = _mutate(_DOCUMENTS[which], path, value)
    cell = tmp_path_factory.mktemp("c") / "cell"
    shutil.copytree(EXAMPLES / which[0], cell, ignore=shutil.ignore_patterns("skeletons"))
    (cell / which[1]).write_text(yaml.safe_dump(doc, allow_unicode=True))
    try:
        loaded = load_cell(cell)
    except ModelError as exc:
        assert all(i.message for i in exc.issues)
    else:
        # Accepted: every cost is in its documented range.
        for task in loaded.tasks.values():
            for cost in task.costs.values():
                assert 0 < cost.duration <= 1e6 and 0 <= cost.effort <= 1e6


YAML_PIECES = st.sampled_from(
    [
        "a: ",
        "- ",
        "\n",
        "  ",
        "[",
        "]",
        "{",
        "}",
        ", ",
        "&x ",
        "*x",
        "&y ",
        "*y",
        "!!binary ",
        "!!timestamp ",
        "!!int ",
        "!!float ",
        "!!python/object:os.system ",
        "!!set ",
        "? ",
        "2024-13-45",
        "9" * 5000,
        "1.0e+999",
        ".nan",
        "'q",
        '"\\u00',
        "\t",
        "#c",
        "---\n",
        "...\n",
        "\ufeff",
        "%YAML 1.1\n",
        "|\n",
        ">\n",
        "~",
    ]
)


@FUZZ
@given(
    data=st.binary(max_size=300)
    | st.lists(YAML_PIECES, max_size=30).map(lambda p: "".join(p).encode())
)
def test_arbitrary_bytes_as_yaml_load_or_are_a_model_error(
    tmp_path_factory: pytest.TempPathFactory, data: bytes
) -> None:
    path = tmp_path_factory.mktemp("y") / "f.yaml"
    path.write_bytes(data)
    with contextlib.suppress(ModelError):
        load_yaml(path)


@FUZZ
@given(data=st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_arbitrary_bytes_as_pddl_are_a_model_error(
    tmp_path_factory: pytest.TempPathFactory, data: bytes
) -> None:
    from hatp.model.domain import load_domain

    path = tmp_path_factory.mktemp("d") / "domain.pddl"
    path.write_bytes(data)
    with pytest.raises(ModelError):
        load_domain(path)


PLAN_ENTRY = st.fixed_dictionaries(
    {},
    optional={
        "task": VALUES,
        "mode": VALUES,
        "agents": VALUES,
        "start": VALUES,
        "end": VALUES,
    },
)


@FUZZ
@given(
    tasks=st.lists(PLAN_ENTRY, max_size=4) | VALUES,
    extra=st.dictionaries(
        st.sampled_from(["objective", "status", "terms", "bound", "solver", "solve_time", "info"]),
        VALUES,
    ),
)
def test_plan_reader_gives_a_plan_or_a_model_error(tasks: Any, extra: dict[str, Any]) -> None:
    try:
        plan = Plan.from_dict({"tasks": tasks, **extra}, "fuzz.json")
    except ModelError as exc:
        assert all(str(i).startswith("fuzz.json") for i in exc.issues)
    else:
        # What was accepted round-trips and has finite, ordered times.
        assert all(np.isfinite([t.start, t.end]).all() and t.start <= t.end for t in plan.tasks)
        assert Plan.from_dict(json.loads(plan.to_json())).tasks == plan.tasks


@FUZZ
@given(data=st.binary(max_size=300))
def test_arbitrary_bytes_as_plan_file_are_a_model_error(
    tmp_path_factory: pytest.TempPathFactory, data: bytes
) -> None:
    path = tmp_path_factory.mktemp("p") / "plan.json"
    path.write_bytes(data)
    with pytest.raises(ModelError):
        Plan.from_json(path)


ARRAYS = st.sampled_from(
    [
        np.zeros((4, 19, 3), np.float32),
        np.full((4, 19, 3), np.nan, np.float32),
        np.ones((4, 19, 3), np.int32),
        np.zeros((4, 33, 3), np.float64),
        np.zeros((4, 19), np.float32),
        np.arange(4, dtype=np.float64),
        np.arange(4, dtype=np.float64)[::-1].copy(),
        np.array([0.0, np.inf, 1.0, 2.0]),
        np.array("coco19"),
        np.array("mediapipe33"),
        np.array(["a", "b", "c", "d"]),
        np.array(3.5),
        np.zeros((0, 19, 3), np.float32),
        np.full((4, 19, 3), 1e20, np.float32),
    ]
)


@FUZZ
@given(
    arrays=st.dictionaries(
        st.sampled_from(
            ["times", "joints", "layout", "segment_names", "segment_start", "segment_end"]
        ),
        ARRAYS,
    )
)
def test_stream_reader_gives_a_recording_or_a_model_error(
    tmp_path_factory: pytest.TempPathFactory, arrays: dict[str, Any]
) -> None:
    path = tmp_path_factory.mktemp("s") / "s.npz"
    np.savez(path, **arrays)
    try:
        rec = load_recording(path)
    except ModelError as exc:
        assert all(i.file == path for i in exc.issues)
    else:
        assert len(rec.times) == len(rec.joints) > 0
        assert np.isfinite(rec.times).all() and (np.diff(rec.times) >= 0).all()
        assert not np.isinf(rec.joints).any() and np.nanmax(np.abs(rec.joints), initial=0) <= 100


@FUZZ
@given(
    arrays=st.dictionaries(
        st.sampled_from(["X", "labels", "class_names", "subjects", "layout", "mask", "split"]),
        ARRAYS,
    )
)
def test_dataset_reader_gives_a_dataset_or_a_model_error(
    tmp_path_factory: pytest.TempPathFactory, arrays: dict[str, Any]
) -> None:
    path = tmp_path_factory.mktemp("s") / "d.npz"
    np.savez(path, **arrays)
    with pytest.raises(ModelError):
        # None of these arrays makes a whole dataset (X needs four dimensions).
        load_npz(path)


@FUZZ
@given(payload=st.binary(max_size=200) | VALUES.map(lambda v: json.dumps(v).encode()))
def test_bus_decoder_gives_a_message_or_a_message_error(payload: bytes) -> None:
    from hatp.transport.messages import MessageError, decode

    with contextlib.suppress(MessageError):
        decode(payload)


@FUZZ
@given(
    body=st.fixed_dictionaries(
        {"type": st.sampled_from(["command", "gesture", "exec-result", "heartbeat"])},
        optional={"body": VALUES},
    )
)
def test_bus_decoder_on_typed_envelopes(body: dict[str, Any]) -> None:
    from hatp.transport.messages import MessageError, decode

    with contextlib.suppress(MessageError):
        decode(json.dumps(body))


@FUZZ
@given(
    rows=st.lists(
        st.tuples(
            st.floats(allow_nan=False) | st.text(max_size=5),
            st.sampled_from(["plan", "dispatch", "goal", "nonsense"]),
            st.none() | st.text(max_size=8),
            VALUES.map(json.dumps) | st.text(max_size=20),
        ),
        max_size=4,
    )
)
def test_journal_reader_gives_events_or_a_model_error(
    tmp_path_factory: pytest.TempPathFactory, rows: list[tuple[Any, str, Any, str]]
) -> None:
    from hatp.execution.eventlog import read_journal

    path = tmp_path_factory.mktemp("j") / "journal.db"
    db = sqlite3.connect(path)
    db.execute(
        "CREATE TABLE events (seq INTEGER PRIMARY KEY, time REAL, kind TEXT, task TEXT, data TEXT)"
    )
    db.executemany("INSERT INTO events (time, kind, task, data) VALUES (?, ?, ?, ?)", rows)
    db.commit()
    db.close()
    with contextlib.suppress(ModelError):
        read_journal(path)


@FUZZ
@given(data=st.binary(max_size=300))
def test_arbitrary_bytes_as_journal_are_a_model_error(
    tmp_path_factory: pytest.TempPathFactory, data: bytes
) -> None:
    from hatp.execution.eventlog import read_journal

    path = tmp_path_factory.mktemp("j") / "journal.db"
    path.write_bytes(data)
    with contextlib.suppress(ModelError):
        read_journal(path)


def test_control_character_in_yaml_is_one_line(tmp_path: Path) -> None:
    cell = cell_with(tmp_path, process_yaml="name: x\n\x01tasks: []\n")
    one_line_exit_2(["validate", str(cell)], "process.yaml:2:", "character U+0001 is not allowed")


def test_long_streams_report_progress() -> None:
    from hatp.recognition.model import DRAPING_MODEL, GestureModel
    from hatp.recognition.stream import StreamingRecogniser

    rec = load_recording(CORPUS / "skeleton" / "valid.npz")
    done: list[int] = []
    list(StreamingRecogniser(GestureModel.load(DRAPING_MODEL)).run(rec.frames(), done.append, 25))
    assert done == [25, 50]


def test_generated_foreach_explosion_is_refused(tmp_path: Path) -> None:
    # 60 plies over four variables: 13 million tasks before the limit.
    process = (DRAPING / "process.yaml").read_text()
    names = ", ".join(f"ply{k}" for k in range(1, 61))
    process = process.replace("ply: [ply1, ply2, ply3, ply4, ply5]", f"ply: [{names}]")
    process = process.replace(
        "  - foreach: {?p: ply}\n    tasks:",
        "  - foreach: {?p: ply, ?q: ply, ?r: ply, ?s: ply}\n    tasks:",
    )
    # Without the override, which names a task the refused foreach would have made.
    process = process.replace("  - {task: transport(ply5), agents: [both, human]}\n", "")
    cell = cell_with(tmp_path, process_yaml=process)
    one_line_exit_2(["validate", str(cell)], "process.yaml:14:", "more than 100000: refused")


PDDL_PIECES = st.sampled_from(
    [
        "(",
        ")",
        " ?p",
        " - ply",
        "(and",
        "(or",
        "(not",
        "(=",
        "(forall (?x)",
        "(exists (?x)",
        "(when",
        "(imply",
        "(increase (total-cost) 1)",
        ":effect",
        ":precondition",
        ":parameters",
        "(:action a",
        "(:derived (d ?x)",
        "(:functions (f))",
        ":durative-actions",
        ":adl",
        "(ply-at ?p table)",
        "(gripped ?q)",
        "mould",
        "; c\n",
        "\n",
    ]
)
_DOMAIN = (DRAPING / "domain.pddl").read_text()


@FUZZ
@given(
    at=st.integers(0, len(_DOMAIN)),
    cut=st.integers(0, 40),
    pieces=st.lists(PDDL_PIECES, max_size=6),
)
def test_mutated_domain_loads_or_is_a_model_error(
    tmp_path_factory: pytest.TempPathFactory, at: int, cut: int, pieces: list[str]
) -> None:
    from hatp.model.domain import load_domain

    path = tmp_path_factory.mktemp("d") / "domain.pddl"
    path.write_text(_DOMAIN[:at] + "".join(pieces) + _DOMAIN[at + cut :])
    try:
        load_domain(path)
    except ModelError as exc:
        assert all(i.file == path for i in exc.issues)
