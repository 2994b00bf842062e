"""One line per event, the same for ``hatp run`` (off a terminal, or with ``--log``) and
``hatp journal show``: time, kind, task, agent and the data that matters."""

from __future__ import annotations

from typing import Any

from hatp.execution.events import Event, EventKind
from hatp.execution.journal import read_journal

__all__ = ["format_event", "read_journal"]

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
