"""A model file carries the decision rule tuned for it: ``hatp evaluate --tune --out`` stores it,
and every user of the model (``hatp recognise``, ``hatp evaluate``, ``hatp run --skeletons``, the
recogniser node and ``hatp up``) runs with it unless options are given; a bad stored rule is one
line naming the file and the setting."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from hatp.cli import app
from hatp.cli.recognition import StreamOptions
from hatp.errors import ModelError
from hatp.recognition.model import DRAPING_MODEL, GestureModel
from hatp.recognition.stream import SETTINGS, config_from, configured, stored_settings
from hatp.recognition.tuning import flags

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[1]
STREAM = ROOT / "examples/draping/skeletons/synthetic_stream.npz"
EVENT = re.compile(r"^ *\d+\.\d\d s  \S+ +\d\.\d\d$")


def with_stream(tmp_path: Path, name: str, stream: Any) -> Path:
    """The shipped model saved with ``info["stream"] = stream``."""
    model = GestureModel.load(DRAPING_MODEL)
    model.info["stream"] = stream
    path = tmp_path / name
    model.save(path)
    return path


def events(result: Any) -> list[str]:
    """The event lines ``hatp recognise`` printed (``  3.43 s  Detection    0.67``)."""
    return [line for line in result.output.splitlines() if EVENT.match(line)]


def test_evaluate_tune_out_stores_the_rule_and_the_model_then_runs_with_it(
    tmp_path: Path,
) -> None:
    tuned, figures = tmp_path / "tuned.pt", tmp_path / "tuned.json"
    args = ["evaluate", str(DRAPING_MODEL), "--streams", str(STREAM), "--tune"]
    result = runner.invoke(
        app, [*args, "--threshold", "0.99", "--out", str(tuned), "--json", str(figures)]
    )
    assert result.exit_code == 0, result.output
    assert f"rule stored in {tuned}" in result.output
    # Both starts were searched: the rule in use (threshold 0.99) and the defaults.
    assert "from the rule in use: " in result.output and "from the defaults: " in result.output
    data = json.loads(figures.read_text())
    assert set(data["searches"]) == {"given", "defaults"}
    chosen = config_from(data["config"])
    assert chosen.threshold < 0.99
    model = GestureModel.load(tuned)
    assert configured(model) == chosen
    assert model.info["stream_tuning"]["streams"] == 1
    assert model.info["stream_tuning"]["f1"] == pytest.approx(data["overall"]["f1"])
    # The shipped model is untouched.
    assert "stream" not in GestureModel.load(DRAPING_MODEL).info

    # hatp evaluate with the tuned model and no option: the tuned figures, and it says whose rule.
    check = tmp_path / "check.json"
    result = runner.invoke(
        app, ["evaluate", str(tuned), "--streams", str(STREAM), "--json", str(check)]
    )
    assert result.exit_code == 0, result.output
    assert json.loads(check.read_text())["overall"] == data["overall"]
    assert "decision rule: the model's rule, tuned on 1 streams of " in result.output

    # hatp recognise: the same events as the shipped model with the printed options.
    mine = runner.invoke(app, ["recognise", str(STREAM), "--model", str(tuned)])
    shipped = runner.invoke(
        app, ["recognise", str(STREAM), "--model", str(DRAPING_MODEL), *shlex.split(flags(chosen))]
    )
    assert mine.exit_code == 0 and shipped.exit_code == 0, mine.output + shipped.output
    assert events(mine) and events(mine) == events(shipped)
    assert f"decision rule: the model's rule, tuned on 1 streams of {STREAM}" in mine.output


def test_options_given_override_the_models_rule_and_0_turns_a_re_arming_rule_off(
    tmp_path: Path,
) -> None:
    stored = {"threshold": 1.5, "rearm_drop": 0.1, "repeat_s": 1.6}
    never = with_stream(tmp_path, "never.pt", stored)
    # The stored rule (threshold 1.5) fires nothing; the default does.
    silent = runner.invoke(app, ["recognise", str(STREAM), "--model", str(never)])
    assert silent.exit_code == 0, silent.output
    assert events(silent) == [] and "--threshold 1.5" in silent.output
    # Only the threshold given: the stored re-arming rules still act (a held gesture repeats).
    loud = runner.invoke(
        app, ["recognise", str(STREAM), "--model", str(never), "--threshold", "0.6"]
    )
    assert len(events(loud)) > 4 and "(given: --threshold)" in loud.output, loud.output
    # With both turned off (0) it is the default rule: one event a gesture.
    off = ["--threshold", "0.6", "--rearm-drop", "0", "--repeat", "0"]
    plain = runner.invoke(app, ["recognise", str(STREAM), "--model", str(never), *off])
    shipped = runner.invoke(app, ["recognise", str(STREAM)])
    assert len(events(plain)) == 4 and events(plain) == events(shipped), plain.output
    model = GestureModel.load(never)
    config = StreamOptions(rearm_drop=0, threshold=0.7).config(model)
    assert config.rearm_drop is None and config.repeat_s == 1.6 and config.threshold == 0.7


def test_hatp_run_skeletons_and_the_recogniser_node_use_the_models_rule(tmp_path: Path) -> None:
    from hatp.cli.nodes import UpOptions, node_command

    cell = ROOT / "examples" / "draping"
    never = with_stream(tmp_path, "never.pt", {"threshold": 1.5})
    # hatp run --skeletons recognises nothing with it (the shipped model's 4 gestures drive the
    # same run: test_skeletons_to_cell), and says whose rule it ran with.
    args = ["run", str(cell), "--skeletons", str(STREAM), "--model", str(never)]
    wide = {"COLUMNS": "400"}
    result = runner.invoke(app, [*args, "--gantt", str(tmp_path / "gantt.png")], env=wide)
    assert result.exit_code == 0, result.output
    assert "decision rule: the model's rule: --threshold 1.5 " in result.output
    assert f"0 gestures recognised in {STREAM}" in result.output
    # hatp up passes on no setting it was not given, so the node takes the model's.
    cmd = node_command("recogniser", cell, "tcp/127.0.0.1:7447", UpOptions(model=never))
    assert "--threshold" not in cmd and cmd[cmd.index("--model") + 1] == str(never)
    # A class's own threshold given to hatp up reaches the node's command line.
    own = UpOptions(model=never, stream=StreamOptions(class_threshold=("beat both=0.8",)))
    cmd = node_command("recogniser", cell, "tcp/127.0.0.1:7447", own)
    assert cmd[cmd.index("--class-threshold") + 1] == "beat both=0.8"


@pytest.mark.parametrize(
    ("stream", "field", "says"),
    [
        ({"threshold": "high"}, "stream.threshold", "must be a number"),
        ({"smoothing": True}, "stream.smoothing", "must be an integer"),
        ({"smoothing": 2.5}, "stream.smoothing", "must be an integer"),
        ({"threshold": -1}, "stream.threshold", "must be at least 0"),
        ({"hop_s": None}, "stream.hop_s", "must be a number"),
        ({"colour": 1}, "stream.colour", "not a setting"),
        ({"unknown_label": "x"}, "stream.unknown_label", "not a setting"),
        ([0.5], "stream", "must be a mapping"),
        ({"class_thresholds": {"jump": 0.5}}, "stream.class_thresholds", "'jump': not a class"),
        ({"class_thresholds": [0.5]}, "stream.class_thresholds", "must be a mapping"),
        ({"class_thresholds": {"Detection": "x"}}, "stream.class_thresholds.Detection", "number"),
        ({"class_thresholds": {"Detection": -1}}, "stream.class_thresholds.Detection", "least 0"),
    ],
)
def test_a_bad_stored_rule_is_one_line_naming_the_file_and_setting(
    tmp_path: Path, stream: Any, field: str, says: str
) -> None:
    bad = with_stream(tmp_path, "bad.pt", stream)
    for args in (
        ["recognise", str(STREAM), "--model", str(bad)],
        ["evaluate", str(bad), "--streams", str(STREAM)],
    ):
        result = runner.invoke(app, args)
        assert result.exit_code == 2, result.output
        line = result.output.strip()
        assert "\n" not in line and "Traceback" not in line
        assert f"{bad}: {field}: " in line and says in line


@settings(max_examples=150, deadline=None)
@given(
    st.dictionaries(
        st.one_of(st.sampled_from(SETTINGS), st.text(max_size=8)),
        st.one_of(
            st.none(),
            st.booleans(),
            st.integers(-5, 50),
            st.floats(allow_nan=True, allow_infinity=True),
            st.text(max_size=4),
            st.lists(st.integers(), max_size=2),
            st.dictionaries(
                st.one_of(st.text(max_size=4), st.integers()),
                st.one_of(st.floats(), st.booleans(), st.text(max_size=2)),
                max_size=3,
            ),
        ),
        max_size=6,
    )
)
def test_a_stored_rule_is_settings_or_a_model_error(stream: dict[str, Any]) -> None:
    try:
        checked = stored_settings({"stream": stream}, "m.pt")
    except ModelError as exc:
        assert len(exc.issues) == 1 and str(exc).startswith("m.pt: stream")
    else:
        assert config_from(checked) is not None


def test_a_class_threshold_given_or_stored_acts_and_a_bad_one_is_one_line(tmp_path: Path) -> None:
    def run(*args: str) -> Any:
        return runner.invoke(app, ["recognise", str(STREAM), *args])

    shipped = events(run())
    assert [e.split()[2] for e in shipped][:1] == ["Detection"]
    # Detection alone out of reach: the other gestures still fire.
    given = run("--class-threshold", "Detection=1.5")
    assert given.exit_code == 0, given.output
    assert events(given) == [e for e in shipped if "Detection" not in e]
    # Stored in the model, the same; an option given overrides the stored one for its class.
    stored = with_stream(tmp_path, "own.pt", {"class_thresholds": {"Detection": 1.5}})
    mine = run("--model", str(stored))
    assert events(mine) == events(given)
    assert "--class-threshold Detection=1.5" in mine.output
    again = run("--model", str(stored), "--class-threshold", "Detection=0.6")
    assert events(again) == shipped and "(given: --class-threshold)" in again.output
    # hatp up passes it on to the recogniser node.
    options = StreamOptions(class_threshold=("Detection=1.5",))
    assert options.args() == ["--class-threshold", "Detection=1.5"]
    for bad, says in (
        ("Detection", "expected LABEL=P"),
        ("=0.5", "expected LABEL=P"),
        ("Detection=-1", "expected LABEL=P"),
        ("Detection=high", "expected LABEL=P"),
        ("jump=0.5", "'jump': not a class of the model"),
    ):
        result = run("--class-threshold", bad)
        assert result.exit_code == 2, result.output
        line = result.output.strip()
        assert "\n" not in line and "Traceback" not in line
        assert "--class-threshold: " in line and says in line, line
