"""Journals: the cell and format they record, and every journal a run must not append to
refused as one line (exit 2) with the file left as it was."""

from __future__ import annotations

import hashlib
import json
import sqlite3
from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hatp.cli import app
from hatp.errors import ModelError
from hatp.execution.events import Event, EventKind
from hatp.execution.journal import (
    JOURNAL_FORMAT,
    Journal,
    JournalFinished,
    check_journal,
    read_journal,
)
from hatp.execution.runner import RunConfig, run_cell
from hatp.model.cell import load_cell
from hatp.planning.solvers.registry import get_solver
from tests.conftest import EXAMPLES

KITTING = EXAMPLES / "kitting"
runner = CliRunner()


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A journal of a kitting run that reached its goal (copied by the tests that change it)."""
    path = tmp_path_factory.mktemp("journal") / "kitting.sqlite"
    result = run_cell(load_cell(KITTING), RunConfig(get_solver("greedy"), journal=path))
    assert result.reached_goal
    return path


def _copy(src: Path, dst: Path) -> Path:
    dst.write_bytes(src.read_bytes())
    return dst


def _digest(path: Path) -> str:
    """The journal's bytes and those of its WAL, if any: what "left as it was" means."""
    parts = [p.read_bytes() for p in (path, Path(f"{path}-wal")) if p.is_file()]
    return hashlib.sha256(b"".join(parts)).hexdigest()


def _sql(path: Path, *statements: str) -> Path:
    db = sqlite3.connect(path)
    for statement in statements:
        db.execute(statement)
    db.commit()
    db.close()
    return path


def _unfinished(finished: Path, dst: Path) -> Path:
    return _sql(_copy(finished, dst), "DELETE FROM events WHERE kind IN ('goal', 'safe-stop')")


def _one_line(args: list[str], *words: str) -> str:
    result = runner.invoke(app, args)
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert result.exit_code == 2 and len(lines) == 1, result.output
    assert "Traceback" not in result.output
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def _run(journal: Path, *extra: str) -> list[str]:
    gantt = str(journal.with_suffix(".png"))
    return ["run", str(KITTING), "--journal", str(journal), "--no-live", "--gantt", gantt, *extra]


def test_a_journal_records_its_cell_and_format(finished: Path) -> None:
    db = sqlite3.connect(finished)
    meta = dict(db.execute("SELECT key, value FROM meta").fetchall())
    db.close()
    assert meta == {"format": str(JOURNAL_FORMAT), "cell": "kitting"}
    events = read_journal(finished, "kitting")
    assert events[0].kind is EventKind.PLAN and events[-1].kind is EventKind.GOAL


def test_a_finished_journal_is_already_finished_exit_0_and_nothing_appended(
    finished: Path, tmp_path: Path
) -> None:
    journal = _copy(finished, tmp_path / "done.sqlite")
    before = _digest(journal)
    result = runner.invoke(app, _run(journal, "--resume"))
    assert result.exit_code == 0, result.output
    assert "already finished: goal at" in result.output and "nothing to resume" in result.output
    assert _digest(journal) == before
    with pytest.raises(JournalFinished, match="already finished"):
        run_cell(load_cell(KITTING), RunConfig(get_solver("greedy"), journal=journal, resume=True))
    assert [e.kind for e in read_journal(journal)][-1] is EventKind.GOAL


def test_an_unfinished_journal_resumes_to_the_goal(finished: Path, tmp_path: Path) -> None:
    journal = _unfinished(finished, tmp_path / "half.sqlite")
    # Cut in the middle of the run: everything after the first task done goes.
    rows = read_journal(journal)
    first_done = next(e.seq for e in rows if e.kind is EventKind.TASK_DONE)
    _sql(journal, f"DELETE FROM events WHERE seq > {first_done}")
    result = runner.invoke(app, _run(journal, "--resume"))
    assert result.exit_code == 0, result.output
    kinds = [e.kind for e in read_journal(journal, "kitting")]
    assert kinds[-1] is EventKind.GOAL and kinds.count(EventKind.GOAL) == 1


def _reused(finished: Path, tmp: Path) -> tuple[Path, list[str]]:
    return _copy(finished, tmp / "k.sqlite"), []


def _text(_: Path, tmp: Path) -> tuple[Path, list[str]]:
    path = tmp / "notes.sqlite"
    path.write_text("not a journal\n" * 100)
    return path, ["--resume"]


def _random(_: Path, tmp: Path) -> tuple[Path, list[str]]:
    path = tmp / "noise.sqlite"
    path.write_bytes(bytes(range(256)) * 32)
    return path, ["--resume"]


def _truncated(finished: Path, tmp: Path) -> tuple[Path, list[str]]:
    path = tmp / "cut.sqlite"
    data = finished.read_bytes()
    path.write_bytes(data[:100] + b"\0" * 50 + data[150 : len(data) // 2])
    return path, ["--resume"]


def _unknown_kind(finished: Path, tmp: Path) -> tuple[Path, list[str]]:
    path = _unfinished(finished, tmp / "unknown.sqlite")
    _sql(path, "INSERT INTO events (time, kind, task, data) VALUES (1, 'teleport', NULL, '{}')")
    return path, ["--resume"]


def _bad_data(finished: Path, tmp: Path) -> tuple[Path, list[str]]:
    path = _unfinished(finished, tmp / "data.sqlite")
    _sql(path, "INSERT INTO events (time, kind, task, data) VALUES (1, 'plan', NULL, '[1, 2')")
    return path, ["--resume"]


def _no_mode(finished: Path, tmp: Path) -> tuple[Path, list[str]]:
    path = _unfinished(finished, tmp / "nomode.sqlite")
    _sql(path, "INSERT INTO events (time, kind, task, data) VALUES (1, 'dispatch', 't', '{}')")
    return path, ["--resume"]


def _no_format(finished: Path, tmp: Path) -> tuple[Path, list[str]]:
    return _sql(_unfinished(finished, tmp / "old.sqlite"), "DROP TABLE meta"), ["--resume"]


def _next_format(finished: Path, tmp: Path) -> tuple[Path, list[str]]:
    path = _unfinished(finished, tmp / "v2.sqlite")
    return _sql(path, "UPDATE meta SET value = '2' WHERE key = 'format'"), ["--resume"]


def _other_cell(finished: Path, tmp: Path) -> tuple[Path, list[str]]:
    path = _unfinished(finished, tmp / "draping.sqlite")
    return _sql(path, "UPDATE meta SET value = 'draping' WHERE key = 'cell'"), ["--resume"]


BAD: dict[str, tuple[Callable[[Path, Path], tuple[Path, list[str]]], str]] = {
    "reused without --resume": (_reused, "--resume to go on with it"),
    "a text file": (_text, "not a hatp journal"),
    "random bytes": (_random, "not a hatp journal"),
    "a truncated database": (_truncated, "not a hatp journal"),
    "a row of unknown kind": (_unknown_kind, "unknown event kind 'teleport'"),
    "a row whose data is not JSON": (_bad_data, "is not a JSON object"),
    "a dispatch without its mode": (_no_mode, "a dispatch event that does not read back"),
    "no format recorded": (_no_format, "no format recorded"),
    "another format": (_next_format, "(format 2)"),
    "another cell's journal": (_other_cell, "a journal of cell 'draping', not of 'kitting'"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_journal_a_run_must_not_append_to_is_one_line_and_left_as_it_was(
    case: str, finished: Path, tmp_path: Path
) -> None:
    make, words = BAD[case]
    journal, extra = make(finished, tmp_path)
    before = _digest(journal)
    line = _one_line(_run(journal, *extra), str(journal), words)
    assert _digest(journal) == before, line
    # The same from the API: nothing runs, nothing is appended.
    with pytest.raises(ModelError):
        run_cell(
            load_cell(KITTING),
            RunConfig(get_solver("greedy"), journal=journal, resume="--resume" in extra),
        )
    assert _digest(journal) == before


@pytest.mark.parametrize("case", [c for c in BAD if c != "reused without --resume"])
def test_journal_show_of_a_bad_journal_is_one_line(
    case: str, finished: Path, tmp_path: Path
) -> None:
    make, words = BAD[case]
    journal, _ = make(finished, tmp_path)
    if case in ("another cell's journal", "a dispatch without its mode"):
        # Any cell's journal shows; its rows are each read back, not replayed.
        assert runner.invoke(app, ["journal", "show", str(journal)]).exit_code == 0
        return
    _one_line(["journal", "show", str(journal)], str(journal), words)


def test_a_journal_folder_is_made_but_not_one_to_resume_from(tmp_path: Path) -> None:
    missing = tmp_path / "no" / "such" / "run.sqlite"
    _one_line(_run(missing, "--resume"), str(missing), "no such folder")
    assert not missing.parent.exists()
    blocked = tmp_path / "a-file"
    blocked.write_text("x")
    _one_line(_run(blocked / "run.sqlite"), "cannot make its folder")
    _one_line(["journal", "show", str(tmp_path)], "a folder, not a journal file")
    assert check_journal(missing, "kitting", resume=False) is None
    assert missing.parent.is_dir() and not missing.exists()


def test_an_empty_file_is_a_new_journal(tmp_path: Path) -> None:
    journal = tmp_path / "touched.sqlite"
    journal.touch()
    assert runner.invoke(app, _run(journal)).exit_code == 0
    store = Journal(journal)
    kinds = [e.kind for e in store.events()]
    store.close()
    assert kinds[-1] is EventKind.GOAL
    store = Journal(tmp_path / "other.sqlite", "kitting")
    store.append(Event(0.0, EventKind.PLAN, None, {"tasks": []}))
    store.close()
    assert json.dumps(read_journal(tmp_path / "other.sqlite")[0].data) == '{"tasks": []}'


@pytest.mark.parametrize("speed", ["0", "-5", "nan", "inf", "-inf"])
@pytest.mark.parametrize("command", [["run", str(KITTING), "--realtime"], ["up", str(KITTING)]])
def test_speed_must_be_a_finite_number_above_0(speed: str, command: list[str]) -> None:
    line = _one_line([*command, f"--speed={speed}", "--no-live"], "--speed")
    assert "above 0" in line or "not a finite number" in line
