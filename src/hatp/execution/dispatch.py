"""Dispatch: which tasks of the plan may start now, and what they wait for.

A task starts when it is the next task of each of its agents' lanes, its agents are free, its
predecessors (in the precedence of the plan's problem, plus any running task that produces what
it needs) are done, and, when the robot takes part, the robot lane is not paused.
"""

from __future__ import annotations

import asyncio
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from enum import StrEnum

from hatp.model.cell import Cell, GroundAction
from hatp.model.conditions import required_atoms
from hatp.model.refs import parse_ref
from hatp.model.state import WorldState
from hatp.planning.plan import Plan, PlannedTask
from hatp.planning.problem import Agent, Mode, SchedulingProblem
from hatp.planning.snapshot import Running


class Outcome(StrEnum):
    """How a task's execution ended."""

    DONE = "done"
    """Every step succeeded."""
    FAILED = "failed"
    """A step failed and its recoveries did not restore a valid state."""
    INTERRUPTED = "interrupted"
    """Stopped by an operator command; the steps done so far are kept."""


@dataclass
class Active:
    """A dispatched task, while it runs.

    Attributes:
        name: The task.
        mode: Who does it.
        start: Cell time it was dispatched.
        expected_end: When the plan expects it to end.
        steps_done: Primitive steps done (from where it started, during its run).
        runner: The coroutine executing it: how it ended, the steps done, whether to postpone
            it.
        handle: The executor's handle of the primitive running now, if any.
    """

    name: str
    mode: Mode
    start: float
    expected_end: float
    steps_done: int
    runner: asyncio.Task[tuple[Outcome, int, bool]] | None = None
    handle: int | None = None

    def running(self, now: float) -> Running:
        """As planning sees it: ending no earlier than now."""
        return Running(self.mode, max(now, self.expected_end))


def task_action(cell: Cell, name: str) -> GroundAction:
    """The ground action of a process task or an inserted action instance."""
    if name in cell.tasks:
        return cell.tasks[name].action
    ref = parse_ref(name)
    assert ref is not None, f"{name!r} is neither a task nor an action instance"
    return cell.ground(ref)


def precedence(
    cell: Cell, problem: SchedulingProblem, state: WorldState, running: Collection[str]
) -> dict[str, set[str]]:
    """Task -> the tasks it waits for: its predecessors in ``problem`` and, since running tasks
    are not in the problem, any running task that produces what it needs."""
    preds = {
        t.name: {problem.tasks[p].name for p in problem.predecessors[k]}
        for k, t in enumerate(problem.tasks)
    }
    for name, deps in preds.items():
        needs = required_atoms(task_action(cell, name).pre) - state.atoms
        for r in running:
            if needs & task_action(cell, r).add:
                deps.add(r)
    return preds


def dispatchable(
    plan: Plan | None,
    preds: Mapping[str, set[str]],
    running: Mapping[str, Active],
    done: Collection[str],
    paused: Collection[Agent],
) -> list[PlannedTask]:
    """The tasks of ``plan`` that may start now, at most one per agent; none of a ``paused``
    agent (the robots while the robot lanes stand stopped)."""
    if plan is None:
        return []
    busy = {a for act in running.values() for a in act.mode.agents}
    done = set(done)
    # The next task of each agent's lane, once per call (not once per candidate task).
    lane_next = {
        agent: next(
            (e.task for e in plan.lane(agent) if e.task not in done and e.task not in running),
            None,
        )
        for agent in plan.agents
    }
    out = []
    for e in plan.tasks:
        if e.task in done or e.task in running:
            continue
        if busy & set(e.agents):
            continue
        if paused and any(a in paused for a in e.agents):
            continue
        if any(lane_next[a] != e.task for a in e.agents):
            continue
        if not preds.get(e.task, set()) <= done:
            continue
        out.append(e)
        busy |= set(e.agents)
    return out
