"""The event journal: every event appended to an SQLite file (WAL mode), so a central node
restarted after a crash resumes where it was.

A journal records the cell it is of and its format (table ``meta``). Before a run appends to
one, :func:`check_journal` reads it whole: a file that is not a journal of this format, a row
that does not read back, another cell's run, an existing run without ``resume``, or a finished
run (:class:`JournalFinished`) is refused with nothing written.
"""

from __future__ import annotations

import json
import math
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hatp.errors import Issue, ModelError
from hatp.execution.events import Event, EventKind
from hatp.model.conditions import Atom
from hatp.planning.problem import Mode

_SCHEMA = """
CREATE TABLE IF NOT EXISTS events (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    time REAL NOT NULL,
    kind TEXT NOT NULL,
    task TEXT,
    data TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
"""

JOURNAL_FORMAT = 1
"""The format a journal is written in (``meta.format``); a journal of another one is refused."""


class Journal:
    """An append-only event log in SQLite.

    Args:
        path: The database file (created when missing); ``":memory:"`` for none.
        cell: The cell's name, recorded with the format when the file is new (``None``: an
            existing journal opened to read).
    """

    def __init__(self, path: Path | str, cell: str | None = None) -> None:
        self.path = str(path)
        self._db = sqlite3.connect(self.path)
        if self.path != ":memory:":
            self._db.execute("PRAGMA journal_mode=WAL")
            # A committed event survives the process being killed (kill -9) in WAL mode with
            # synchronous=NORMAL; only a power cut could lose the last ones.
            self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.executescript(_SCHEMA)
        if cell is not None:
            self._db.executemany(
                "INSERT OR IGNORE INTO meta (key, value) VALUES (?, ?)",
                [("format", str(JOURNAL_FORMAT)), ("cell", cell)],
            )
        self._db.commit()

    def append(self, event: Event) -> Event:
        """Write ``event`` and return it with its sequence number."""
        cur = self._db.execute(
            "INSERT INTO events (time, kind, task, data) VALUES (?, ?, ?, ?)",
            (event.time, event.kind.value, event.task, json.dumps(event.data)),
        )
        self._db.commit()
        return Event(event.time, event.kind, event.task, event.data, int(cur.lastrowid or 0))

    def events(self) -> list[Event]:
        """Every event, in order."""
        rows = self._db.execute("SELECT seq, time, kind, task, data FROM events ORDER BY seq")
        return [Event(t, EventKind(k), task, json.loads(d), seq) for seq, t, k, task, d in rows]

    def close(self) -> None:
        """Close the database."""
        self._db.close()


@dataclass
class ResumePoint:
    """Where an interrupted run stands, read back from its journal.

    Attributes:
        time: Time of the last event.
        done: Finished tasks (process and inserted).
        partial: Tasks that were running -> primitive steps they had finished.
        modes: Mode of each task that was running.
        atoms: The world state after the last applied step (None: the initial state).
        finished: The run already ended (goal or safe stop).
    """

    time: float = 0.0
    done: list[str] = field(default_factory=list)
    partial: dict[str, int] = field(default_factory=dict)
    modes: dict[str, Mode] = field(default_factory=dict)
    atoms: frozenset[Atom] | None = None
    finished: bool = False


def resume_point(events: list[Event], source: Path | str | None = None) -> ResumePoint:
    """Replay journal events into a :class:`ResumePoint`.

    Raises:
        ModelError: an event lacks what it must carry (naming ``source`` and the row).
    """
    point = ResumePoint()
    for e in events:
        try:
            _replay(point, e)
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ModelError(
                Issue(
                    f"row {e.seq}: a {e.kind.value} event that does not read back ({exc})", source
                )
            ) from None
    return point


def _replay(point: ResumePoint, e: Event) -> None:
    point.time = max(point.time, e.time)
    if e.kind is EventKind.DISPATCH and e.task:
        point.partial.setdefault(e.task, 0)
        point.modes[e.task] = Mode(e.data["mode"])
    elif e.kind is EventKind.STEP and e.task:
        point.atoms = frozenset(tuple(a) for a in e.data["state"])
        if e.task in point.partial:
            point.partial[e.task] = int(e.data["index"]) + 1
    elif e.kind is EventKind.TASK_DONE and e.task:
        point.done.append(e.task)
        point.partial.pop(e.task, None)
    elif e.kind in (EventKind.TASK_FAILED, EventKind.INTERRUPTED) and e.task:
        # Its finished steps stay applied; the plan that follows takes up the rest.
        point.partial[e.task] = int(e.data.get("steps_done", 0))
    elif e.kind is EventKind.SENSOR:
        point.atoms = frozenset(tuple(a) for a in e.data["state"])
    elif e.kind in (EventKind.GOAL, EventKind.SAFE_STOP):
        point.finished = True


class JournalFinished(Exception):
    """The journal to resume holds a run that has ended: there is nothing to resume.

    Args:
        path: The journal.
        outcome: Its last event (goal or safe stop).
    """

    def __init__(self, path: Path, outcome: Event) -> None:
        self.path = path
        self.outcome = outcome
        reason = outcome.data.get("reason") if outcome.kind is EventKind.SAFE_STOP else None
        end = f"{outcome.kind.value}{f' ({reason})' if reason else ''} at {outcome.time:.1f} s"
        super().__init__(f"{path}: the run of this journal already finished: {end}")


def read_journal(path: Path, cell: str | None = None) -> list[Event]:
    """Every event of a journal file, read only (the file is left as it is), each row checked.

    Args:
        path: The journal.
        cell: The cell it must be of (``None``: any).

    Raises:
        ModelError: no such file, not a journal of this format, a row that does not read back
            (naming it), or another cell's journal.
    """
    if not path.is_file():
        what = "a folder, not a journal file" if path.is_dir() else "no such journal file"
        raise ModelError(Issue(what, path))
    try:
        db = sqlite3.connect(f"file:{path.resolve()}?mode=ro", uri=True)
        try:
            tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master")}
            # A journal of an older hatp has no meta table: the format check names it.
            meta = dict(db.execute("SELECT key, value FROM meta")) if "meta" in tables else {}
            rows = db.execute(
                "SELECT seq, time, kind, task, data FROM events ORDER BY seq"
            ).fetchall()
        finally:
            db.close()
    except sqlite3.Error as exc:
        raise ModelError(Issue(f"not a hatp journal ({exc})", path)) from None
    if meta.get("format") != str(JOURNAL_FORMAT):
        found = f"format {meta['format']}" if "format" in meta else "no format recorded: older?"
        raise ModelError(Issue(f"not a journal of format {JOURNAL_FORMAT} ({found})", path))
    if cell is not None and meta.get("cell") != cell:
        theirs = meta.get("cell", "?")
        raise ModelError(Issue(f"a journal of cell {theirs!r}, not of {cell!r}", path))
    return [_event(path, row) for row in rows]


def _event(path: Path, row: tuple[Any, ...]) -> Event:
    seq, time, kind, task, data = row
    try:
        event_kind = EventKind(kind)
    except ValueError:
        raise ModelError(Issue(f"row {seq}: unknown event kind {kind!r}", path)) from None
    try:
        payload = json.loads(data) if isinstance(data, str) else None
    except ValueError:
        payload = None
    if not isinstance(payload, dict):
        raise ModelError(Issue(f"row {seq}: its data is not a JSON object", path))
    if not isinstance(time, int | float) or not math.isfinite(time) or time < 0:
        raise ModelError(Issue(f"row {seq}: time {time!r} is not a time", path))
    if task is not None and not isinstance(task, str):
        raise ModelError(Issue(f"row {seq}: task {task!r} is not a task name", path))
    return Event(float(time), event_kind, task, payload, int(seq))


def check_journal(path: Path, cell: str, resume: bool) -> ResumePoint | None:
    """Whether a run of ``cell`` may append to ``path`` (only the folder of a new journal is
    made): where it resumes from (``resume``; a new file resumes from the start), or ``None``
    for a new run.

    Raises:
        ModelError: no folder to resume from, or one that cannot be made; not a journal, a bad
            row, another cell's journal; a journal with events and not ``resume``.
        JournalFinished: ``resume`` and the journal's run has ended.
    """
    if not path.parent.is_dir():
        if resume:
            raise ModelError(Issue("no such folder: there is no journal to resume", path))
        # Like every file a command writes, a new journal gets its folder.
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ModelError(
                Issue(f"cannot make its folder {str(path.parent)!r} ({exc.strerror})", path)
            ) from None
    # SQLite takes an empty file for an empty database: it is a new journal.
    new = not path.exists() or (path.is_file() and path.stat().st_size == 0)
    events = [] if new else read_journal(path, cell)
    if events and not resume:
        raise ModelError(
            Issue("this journal holds a run: --resume to go on with it, or a new file", path)
        )
    if not resume:
        return None
    point = resume_point(events, path)
    if point.finished:
        ends = (EventKind.GOAL, EventKind.SAFE_STOP)
        raise JournalFinished(path, [e for e in events if e.kind in ends][-1])
    return point


def open_journal(path: Path, cell: str, resume: bool) -> tuple[Journal, ResumePoint | None]:
    """The journal a run of ``cell`` appends to, and where it resumes (see
    :func:`check_journal`, whose errors it raises before the file is touched)."""
    point = check_journal(path, cell, resume)
    return Journal(path, cell), point
