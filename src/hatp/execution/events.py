"""Events of an execution: what the central node journals and shows."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any


class EventKind(StrEnum):
    """What happened."""

    PLAN = "plan"
    """A plan was made (first plan or replan); data: tasks, cost, status, planning_ms, planner
    (who made it: ``local``, ``planner node`` or ``given``)."""
    PLANNER_FALLBACK = "planner-fallback"
    """The plan service (the planner node) did not answer in time, or not with a plan reply
    (silent, slow, unreachable); the central node plans with its local planner instead; data:
    service, reason."""
    DISPATCH = "dispatch"
    """A task was dispatched to its agent(s)."""
    STEP = "step"
    """A primitive step finished and its effects were applied; data: state atoms."""
    TASK_DONE = "task-done"
    """A task finished."""
    PRECONDITION = "precondition"
    """A primitive's precondition failed before dispatch; data: unmet facts."""
    FAILURE = "failure"
    """A primitive's execution failed (executor result or timeout)."""
    RECOVERY = "recovery"
    """A recovery behaviour ran; data: name, outcome."""
    TASK_FAILED = "task-failed"
    """A task failed after its recoveries; a replan follows."""
    INTERRUPTED = "interrupted"
    """A running task was stopped (operator command); its done steps are kept."""
    COMMAND = "command"
    """An operator command arrived; data: gesture, kind, action."""
    COMMAND_LIMITED = "command-limited"
    """Operator commands were held back so a storm cannot flood the cell; data: gesture,
    source, limit (``rate``: dropped by the source's rate limit, journaled once per run of drops
    of that source; ``coalesced``: the same request was still pending, merged into it;
    ``interrupt``: planned without stopping the robot, interrupted too recently), count (of
    that limit so far in the run), reason."""
    PROGRESS = "progress"
    """A robot primitive's executor reported progress (a ROS 2 action's feedback, at most one
    event per goal per 5 s of cell time); data: step, value, server."""
    SENSOR = "sensor"
    """A sensor event changed the world state; data: name, add, delete."""
    STOP = "stop"
    """The robot lane was paused."""
    RESUME = "resume"
    """The robot lane was resumed."""
    NODE_SILENT = "node-silent"
    """A watched node sent no heartbeat within its deadline; the robot lane stops."""
    NODE_ALIVE = "node-alive"
    """A silent node is heard from again."""
    GOAL = "goal"
    """Every task is done and the goal holds."""
    SAFE_STOP = "safe-stop"
    """The run ended safely without reaching the goal; data: reason."""


@dataclass(frozen=True)
class Event:
    """One journal entry.

    Attributes:
        time: Cell time (seconds; simulated or wall-clock from the start).
        kind: What happened.
        task: The task concerned, if any.
        data: Details (JSON-serialisable).
        seq: Position in the journal (0 until journaled).
    """

    time: float
    kind: EventKind
    task: str | None = None
    data: dict[str, Any] = field(default_factory=dict)
    seq: int = 0

    def describe(self) -> str:
        """One line for the live view."""
        bits = [f"{self.time:8.1f}s", self.kind.value]
        if self.task:
            bits.append(self.task)
        keys = ("mode", "step", "reason", "name", "gesture", "planning_ms", "outcome", "unmet")
        for key in (*keys, "value"):
            if key in self.data:
                val = self.data[key]
                bits.append(f"{key}={val:.2f}" if isinstance(val, float) else f"{key}={val}")
        return " ".join(bits)
