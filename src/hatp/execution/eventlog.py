"""One line per event, the same for ``hatp run`` (off a terminal, or with ``--log``) and
``hatp journal show``: time, kind, task, agent and the data that matters."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path
from typing import Any

from hatp.errors import Issue, ModelError
from hatp.execution.events import Event, EventKind

_NOT_DATA = {"mode", "tasks", "state"}
"""Data keys not listed as ``key=value``: the agent has a column, a plan's tasks are counted,
and the whole world state after a step stays in the journal (the step's name says what
changed)."""


def _value(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.2f}"
    if isinstance(value, list | tuple):
        return ",".join(map(str, value)) or "-"
    return str(value)


def format_event(event: Event) -> str:
    """``event`` as one line: cell time, kind, task, agent, then its data as ``key=value``
    (a plan's tasks as their count, so that a replan stays one line)."""
    agent = str(event.data.get("mode", "-"))
    bits = [f"{event.time:9.2f}s", f"{event.kind.value:<12}", f"{event.task or '-':<30}"]
    bits.append(f"{agent:<5}")
    if event.kind is EventKind.PLAN and "tasks" in event.data:
        bits.append(f"tasks={len(event.data['tasks'])}")
    bits += [f"{k}={_value(v)}" for k, v in event.data.items() if k not in _NOT_DATA]
    return " ".join(bits).rstrip()


def read_journal(path: Path) -> list[Event]:
    """Every event of a journal file, read only (the file is left as it is).

    Raises:
        ModelError: no such file, or not a journal.
    """
    if not path.is_file():
        raise ModelError(Issue("no such journal file", path))
    try:
        db = sqlite3.connect(f"file:{path.resolve()}?mode=ro", uri=True)
        try:
            rows = db.execute(
                "SELECT seq, time, kind, task, data FROM events ORDER BY seq"
            ).fetchall()
        finally:
            db.close()
        return [Event(t, EventKind(k), task, json.loads(d), seq) for seq, t, k, task, d in rows]
    except (sqlite3.Error, ValueError) as exc:
        raise ModelError(Issue(f"not a hatp journal ({exc})", path)) from None
