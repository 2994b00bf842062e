"""The execution snapshot: the one value the central node hands to planning.

It says where a run stands (world state, finished, running and part-done tasks, each agent's last
task, operator requests not started yet, inserted actions, the failed task, the clock), so a
planner in this process or one behind the bus (:mod:`hatp.nodes.planner`) replans from exactly the
same facts. Its JSON form (:meth:`ExecutionSnapshot.to_dict`) is what a
:class:`~hatp.transport.messages.PlanRequest` carries::

    {"atoms": [["at", "ply1", "table"], ...], "done": ["transport(ply1)"],
     "running": {"draping(ply1)": {"mode": "human", "end": 120.0}},
     "partial": {"draping(ply2)": 1}, "last_task": {"robot": "transport(ply1)"},
     "requested": [{"action": "take-picture(ply1)", "mode": null}],
     "inserted": ["take-picture(ply1)"],
     "failed": {"task": "transport(ply3)", "mode": "robot", "postpone": false}, "now": 80.5}
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from hatp.model.refs import ActionRef, parse_ref, task_name
from hatp.model.state import WorldState
from hatp.planning.problem import Agent, Mode


@dataclass(frozen=True)
class Running:
    """A task being executed: who does it and when it is expected to end."""

    mode: Mode
    end: float


@dataclass(frozen=True)
class Failure:
    """A task whose recovery behaviours did not restore a valid state.

    Attributes:
        task: The task.
        mode: The mode it failed in (excluded from the new plan).
        postpone: Postpone it as far as precedence allows instead.
    """

    task: str
    mode: Mode | None = None
    postpone: bool = False


@dataclass(frozen=True)
class Request:
    """An operator's request: do this action first.

    Attributes:
        action: The action instance (``take-picture(ply2)``).
        mode: Who should do it (None: the planner chooses).
    """

    action: ActionRef
    mode: Mode | None = None

    @property
    def task(self) -> str:
        """The task name of the requested instance."""
        return task_name(self.action.action, self.action.args)


@dataclass(frozen=True)
class ExecutionSnapshot:
    """Where a run stands, as planning needs it.

    Attributes:
        state: The current world state (running tasks' effects not applied yet).
        done: Finished process tasks.
        running: Tasks being executed -> who does them and when they are expected to end.
        partial: Tasks interrupted part-way -> primitive steps already done (only the rest is
            planned).
        last_task: Each agent's last finished task (for transition efforts).
        requested: Operator requests not started yet, in the order they must come first.
        inserted: Actions inserted by earlier requests and not done yet (they stay in the plan).
        failed: A task whose recovery failed, if that is why a plan is asked for.
        now: The clock: cell time the new plan starts at (seconds).
    """

    state: WorldState
    done: tuple[str, ...] = ()
    running: Mapping[str, Running] = field(default_factory=dict)
    partial: Mapping[str, int] = field(default_factory=dict)
    last_task: Mapping[Agent, str] = field(default_factory=dict)
    requested: tuple[Request, ...] = ()
    inserted: tuple[ActionRef, ...] = ()
    failed: Failure | None = None
    now: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready dictionary of the documented format."""
        return {
            "atoms": [list(a) for a in sorted(self.state.atoms)],
            "done": list(self.done),
            "running": {n: {"mode": r.mode.value, "end": r.end} for n, r in self.running.items()},
            "partial": dict(self.partial),
            "last_task": {a.value: t for a, t in self.last_task.items()},
            "requested": [
                {"action": str(r.action), "mode": None if r.mode is None else r.mode.value}
                for r in self.requested
            ],
            "inserted": [str(r) for r in self.inserted],
            "failed": None
            if self.failed is None
            else {
                "task": self.failed.task,
                "mode": None if self.failed.mode is None else self.failed.mode.value,
                "postpone": self.failed.postpone,
            },
            "now": self.now,
        }

    @classmethod
    def from_dict(cls, data: object) -> ExecutionSnapshot:
        """Parse the documented format, checking every field.

        Raises:
            ValueError: a missing, unknown or mistyped field (named by its path).
        """
        body = _object(data, "snapshot")
        unknown = set(body) - _FIELDS
        if unknown:
            raise ValueError(f"snapshot: unknown field(s) {', '.join(sorted(unknown))}")
        atoms = _list(body.get("atoms", []), "snapshot.atoms")
        running = _object(body.get("running", {}), "snapshot.running")
        partial = _object(body.get("partial", {}), "snapshot.partial")
        last = _object(body.get("last_task", {}), "snapshot.last_task")
        failed = body.get("failed")
        now = body.get("now", 0.0)
        if not _is_number(now):
            raise ValueError(f"snapshot.now: {now!r} is not a finite number")
        return cls(
            state=WorldState(
                frozenset(_atom(a, f"snapshot.atoms[{k}]") for k, a in enumerate(atoms))
            ),
            done=tuple(
                _str(t, f"snapshot.done[{k}]")
                for k, t in enumerate(_list(body.get("done", []), "snapshot.done"))
            ),
            running={name: _running(r, f"snapshot.running.{name}") for name, r in running.items()},
            partial={name: _count(k, f"snapshot.partial.{name}") for name, k in partial.items()},
            last_task={
                _agent(a, f"snapshot.last_task.{a}"): _str(t, f"snapshot.last_task.{a}")
                for a, t in last.items()
            },
            requested=tuple(
                _request(r, f"snapshot.requested[{k}]")
                for k, r in enumerate(_list(body.get("requested", []), "snapshot.requested"))
            ),
            inserted=tuple(
                _ref(r, f"snapshot.inserted[{k}]")
                for k, r in enumerate(_list(body.get("inserted", []), "snapshot.inserted"))
            ),
            failed=None if failed is None else _failure(failed, "snapshot.failed"),
            now=float(now),
        )


_FIELDS = frozenset(
    ("atoms", "done", "running", "partial", "last_task", "requested", "inserted", "failed", "now")
)


def _is_number(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _object(value: object, where: str) -> dict[str, Any]:
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        raise ValueError(f"{where}: {value!r} is not an object")
    return value


def _list(value: object, where: str) -> list[Any]:
    if not isinstance(value, list):
        raise ValueError(f"{where}: {value!r} is not a list")
    return value


def _str(value: object, where: str) -> str:
    if not isinstance(value, str) or not value:
        raise ValueError(f"{where}: {value!r} is not a name")
    return value


def _count(value: object, where: str) -> int:
    if type(value) is not int or value < 0:
        raise ValueError(f"{where}: {value!r} is not a step count")
    return value


def _atom(value: object, where: str) -> tuple[str, ...]:
    items = _list(value, where)
    if not items:
        raise ValueError(f"{where}: an atom needs a predicate")
    return tuple(_str(v, f"{where}[{k}]") for k, v in enumerate(items))


def _agent(value: object, where: str) -> Agent:
    # the crew is the cell's: the planner checks the names against it
    try:
        if not isinstance(value, str):
            raise ValueError
        return Agent(value)
    except ValueError:
        raise ValueError(f"{where}: {value!r:.80} is not an agent name") from None


def _some_mode(value: object, where: str) -> Mode:
    try:
        if not isinstance(value, str):
            raise ValueError
        return Mode(value)
    except ValueError:
        raise ValueError(
            f"{where}: {value!r:.80} is not a mode (human, robot, both, or agents joined by '+')"
        ) from None


def _ref(value: object, where: str) -> ActionRef:
    ref = parse_ref(value)
    if ref is None:
        raise ValueError(f"{where}: {value!r} is not an action instance")
    return ref


def _mode(value: object, where: str) -> Mode | None:
    return None if value is None else _some_mode(value, where)


def _running(value: object, where: str) -> Running:
    body = _object(value, where)
    end = body.get("end")
    if not _is_number(end) or set(body) != {"mode", "end"}:
        raise ValueError(f"{where}: expected {{mode, end}} with a finite end")
    assert isinstance(end, int | float)
    return Running(_some_mode(body["mode"], f"{where}.mode"), float(end))


def _request(value: object, where: str) -> Request:
    body = _object(value, where)
    if not set(body) <= {"action", "mode"}:
        raise ValueError(f"{where}: expected {{action, mode}}")
    return Request(_ref(body.get("action"), f"{where}.action"), _mode(body.get("mode"), where))


def _failure(value: object, where: str) -> Failure:
    body = _object(value, where)
    if not set(body) <= {"task", "mode", "postpone"}:
        raise ValueError(f"{where}: expected {{task, mode, postpone}}")
    postpone = body.get("postpone", False)
    if not isinstance(postpone, bool):
        raise ValueError(f"{where}.postpone: {postpone!r} is not a boolean")
    return Failure(
        _str(body.get("task"), f"{where}.task"), _mode(body.get("mode"), f"{where}.mode"), postpone
    )
