"""Plan validation: prove a plan correct before a robot moves.

Checks, each violation naming the task, the time and the fact:

- every task of the process appears exactly once (and no unknown task);
- each task's mode is allowed, and (optionally) its duration is the model's;
- precedence holds in time;
- each agent does one thing at a time (a joint task occupies both);
- every primitive's preconditions hold in the symbolic state at its start (effects are applied at
  its end; a composite's steps split its interval in proportion to their durations);
- overlapping primitives do not interfere (one deletes what the other needs or adds);
- the goal holds at the end.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import StrEnum

from hatp.model.cell import Cell, GroundAction, GroundPrimitive
from hatp.model.conditions import Atom, atom_str, literals, unmet
from hatp.model.refs import parse_ref
from hatp.model.state import WorldState
from hatp.planning.plan import Plan, PlannedTask

EPS = 1e-6
"""Tolerance on times (seconds)."""


class ViolationKind(StrEnum):
    """What is wrong with a plan."""

    MISSING_TASK = "missing-task"
    """A task of the process is not in the plan."""
    DUPLICATE_TASK = "duplicate-task"
    """A task appears more than once."""
    UNKNOWN_TASK = "unknown-task"
    """A plan entry names no task of the process (nor a known action)."""
    MODE = "mode"
    """The task's mode is not allowed."""
    DURATION = "duration"
    """The task's duration differs from the model's for its mode."""
    PRECEDENCE = "precedence"
    """A task starts before a predecessor ends."""
    AGENT_OVERLAP = "agent-overlap"
    """An agent does two things at once."""
    PRECONDITION = "precondition"
    """A primitive starts while its precondition fails."""
    INTERFERENCE = "interference"
    """Two overlapping primitives break each other."""
    GOAL = "goal"
    """The goal does not hold at the end."""


@dataclass(frozen=True)
class Violation:
    """One thing wrong with a plan."""

    kind: ViolationKind
    message: str
    task: str | None = None
    time: float | None = None
    fact: str | None = None

    def __str__(self) -> str:
        at = f" at t={self.time:g}s" if self.time is not None else ""
        return f"[{self.kind.value}]{at} {self.message}"


@dataclass(frozen=True)
class _Step:
    task: str
    prim: GroundPrimitive
    start: float
    end: float


def _steps(entry: PlannedTask, action: GroundAction, cell: Cell) -> list[_Step]:
    """Split a task's interval over its primitive steps, in proportion to their durations."""
    durs = [
        cell.library.primitives[s.action].costs[entry.mode].duration
        if entry.mode in cell.library.primitives[s.action].costs
        else 0.0
        for s in action.steps
    ]
    total = sum(durs)
    out: list[_Step] = []
    t = entry.start
    n = len(action.steps)
    for k, (s, d) in enumerate(zip(action.steps, durs, strict=True)):
        share = d / total if total > 0 else 1.0 / n
        end = entry.end if k == n - 1 else t + share * entry.duration
        out.append(_Step(entry.task, s, t, end))
        t = end
    return out


def validate_plan(
    cell: Cell,
    plan: Plan,
    *,
    check_durations: bool = True,
    tasks: Iterable[str] | None = None,
    initial: WorldState | None = None,
    allow_extra: bool = True,
    residual: Mapping[str, GroundAction] | None = None,
) -> list[Violation]:
    """Every violation of ``plan`` against ``cell`` (empty: the plan is valid).

    Args:
        cell: The cell.
        plan: The plan.
        check_durations: Require each task's duration to be the model's for its mode.
        tasks: The tasks the plan must cover (default: all process tasks). A replan passes the
            tasks left.
        initial: The state the plan starts from (default: the cell's initial state).
        allow_extra: Accept entries that are not process tasks but name a known action instance
            (an inserted TakePicture); they are checked like any other task.
    """
    required = list(tasks) if tasks is not None else list(cell.tasks)
    out: list[Violation] = []
    seen: dict[str, int] = {}
    actions: dict[str, GroundAction] = {}
    for e in plan.tasks:
        seen[e.task] = seen.get(e.task, 0) + 1
        if residual and e.task in residual:
            actions[e.task] = residual[e.task]
            allowed = residual[e.task].costs
        elif e.task in cell.tasks:
            actions[e.task] = cell.tasks[e.task].action
            allowed = cell.tasks[e.task].costs
        else:
            ref = parse_ref(e.task)
            action = None
            if allow_extra and ref is not None and cell.library.knows(ref.action):
                try:
                    action = cell.ground(ref)
                except Exception:  # a bad instance is reported as an unknown task below
                    action = None
            if action is None:
                out.append(
                    Violation(ViolationKind.UNKNOWN_TASK, f"unknown task {e.task}", e.task, e.start)
                )
                continue
            actions[e.task] = action
            allowed = action.costs
        if e.mode not in allowed:
            out.append(
                Violation(
                    ViolationKind.MODE,
                    f"{e.task}: mode {e.mode.value} not allowed "
                    f"(allowed: {', '.join(m.value for m in allowed)})",
                    e.task,
                    e.start,
                )
            )
        elif check_durations and abs(allowed[e.mode].duration - e.duration) > 1e-6 * max(
            1.0, allowed[e.mode].duration
        ):
            out.append(
                Violation(
                    ViolationKind.DURATION,
                    f"{e.task}: lasts {e.duration:g}s, the model says "
                    f"{allowed[e.mode].duration:g}s for {e.mode.value}",
                    e.task,
                    e.start,
                )
            )
    for name, count in seen.items():
        if count > 1:
            out.append(
                Violation(ViolationKind.DUPLICATE_TASK, f"{name} appears {count} times", name)
            )
    for name in required:
        if name not in seen:
            out.append(Violation(ViolationKind.MISSING_TASK, f"{name} is not in the plan", name))

    first: dict[str, PlannedTask] = {}
    for e in plan.tasks:
        first.setdefault(e.task, e)
    for a, b in cell.precedence:
        if a in first and b in first and first[b].start < first[a].end - EPS:
            out.append(
                Violation(
                    ViolationKind.PRECEDENCE,
                    f"{b} starts at {first[b].start:g}s before {a} ends at {first[a].end:g}s",
                    b,
                    first[b].start,
                )
            )

    for agent in plan.agents:
        lane = plan.lane(agent)
        for x, y in itertools.pairwise(lane):
            if y.start < x.end - EPS:
                out.append(
                    Violation(
                        ViolationKind.AGENT_OVERLAP,
                        f"{agent.value} does {x.task} ({x.start:g}-{x.end:g}s) and "
                        f"{y.task} ({y.start:g}-{y.end:g}s) at once",
                        y.task,
                        y.start,
                    )
                )

    out.extend(_symbolic(cell, plan, actions, initial or cell.init))
    return out


def _touch(p: GroundPrimitive) -> frozenset[Atom]:
    return frozenset(lit.atom for lit in literals(p.pre)) | p.add


def _symbolic(
    cell: Cell, plan: Plan, actions: Mapping[str, GroundAction], initial: WorldState
) -> list[Violation]:
    out: list[Violation] = []
    steps: list[_Step] = []
    counted: set[str] = set()
    for e in plan.tasks:
        if e.task in actions and e.task not in counted:
            counted.add(e.task)
            steps.extend(_steps(e, actions[e.task], cell))
    # Ends before starts at the same instant: a step may use what another just finished.
    events = sorted(
        [(s.end, 0, s.start, k) for k, s in enumerate(steps)]
        + [(s.start, 1, s.start, k) for k, s in enumerate(steps)]
    )
    state = initial.atoms
    active: list[int] = []
    # what each step reads or adds, only for the steps that overlap another
    touched: dict[int, frozenset[Atom]] = {}

    def touch(i: int) -> frozenset[Atom]:
        got = touched.get(i)
        if got is None:
            got = touched[i] = _touch(steps[i].prim)
        return got

    for time, kind, _, k in events:
        s = steps[k]
        if kind == 0:
            if k in active:
                active.remove(k)
            state = (state - s.prim.delete) | s.prim.add
            continue
        for u in unmet(s.prim.pre, state):
            out.append(
                Violation(
                    ViolationKind.PRECONDITION,
                    f"{s.task}: step {s.prim.name} needs {u}",
                    s.task,
                    time,
                    str(u),
                )
            )
        if s.end > s.start + EPS:
            for j in active:
                o = steps[j]
                if o.task == s.task or o.end <= time + EPS:
                    continue
                clash = (s.prim.delete & touch(j)) | (o.prim.delete & touch(k))
                for atom in sorted(clash):
                    out.append(
                        Violation(
                            ViolationKind.INTERFERENCE,
                            f"{s.task} ({s.prim.name}) and {o.task} ({o.prim.name}) overlap "
                            f"and both touch {atom_str(atom)}",
                            s.task,
                            time,
                            atom_str(atom),
                        )
                    )
            active.append(k)
    for u in WorldState(state).unmet(cell.goal):
        out.append(
            Violation(ViolationKind.GOAL, f"goal {u} does not hold at the end", None, None, str(u))
        )
    return out
