"""The event journal: every event appended to an SQLite file (WAL mode), so a central node
restarted after a crash resumes where it was."""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path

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
)
"""


class Journal:
    """An append-only event log in SQLite.

    Args:
        path: The database file (created when missing); ``":memory:"`` for none.
    """

    def __init__(self, path: Path | str) -> None:
        self.path = str(path)
        self._db = sqlite3.connect(self.path)
        if self.path != ":memory:":
            self._db.execute("PRAGMA journal_mode=WAL")
            # A committed event survives the process being killed (kill -9) in WAL mode with
            # synchronous=NORMAL; only a power cut could lose the last ones.
            self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.execute(_SCHEMA)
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


def resume_point(events: list[Event]) -> ResumePoint:
    """Replay journal events into a :class:`ResumePoint`."""
    point = ResumePoint()
    for e in events:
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
    return point
