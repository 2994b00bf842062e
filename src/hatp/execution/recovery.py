"""Recovery: running a task's steps with their recovery behaviours, and what follows a failure.

For each primitive step: check its precondition; execute it; on a failed precondition or a failed
execution try the recoveries in order (between the steps of a composite the composite's, then
the primitive's own), re-check and re-execute. A recovery whose steps cannot run in order from
the current state is skipped (trying it would only break the state); one that achieves the step
itself (a rescan that detects the ply) counts as the step. When none works the task fails, and
:class:`Retries` decides how it is planned again.
"""

from __future__ import annotations

from collections import Counter
from typing import Any, Protocol

from hatp.errors import ModelError
from hatp.execution.dispatch import Active, Outcome, task_action
from hatp.execution.events import Event, EventKind
from hatp.execution.executor import ExecutionStatus
from hatp.model.actions import Recovery
from hatp.model.cell import Cell, GroundAction, GroundPrimitive, residual
from hatp.model.state import WorldState
from hatp.planning.problem import Mode
from hatp.planning.snapshot import Failure

Recoveries = list[tuple[Recovery, dict[str, str]]]
"""Recovery behaviours to try in order, each with the parameter binding it runs under."""


class Interrupted(Exception):
    """A running execution was cancelled by an operator command."""


class StepHost(Protocol):
    """What running a task needs from the central node."""

    @property
    def state(self) -> WorldState:
        """The current world state."""
        ...

    def emit(self, kind: EventKind, task: str | None = None, **data: Any) -> Event:
        """Journal and show an event."""
        ...

    async def execute(
        self, act: Active, prim: GroundPrimitive, mode: Mode, index: int | None
    ) -> ExecutionStatus:
        """Run one primitive through the executor (its effects applied on success)."""
        ...


def recoveries(cell: Cell, action: GroundAction, k: int) -> Recoveries:
    """The recoveries of step ``k`` of ``action``: the composite's that apply after step
    ``k - 1``, then the primitive's own."""
    comp = cell.library.composites.get(action.action) if action.composite else None
    out: Recoveries = []
    if comp is not None and k > 0:
        binding = {p.name: a for p, a in zip(comp.parameters, action.args, strict=True)}
        prev = action.steps[k - 1].action
        out += [(r, binding) for r in comp.recovery if r.after in (None, prev)]
    prim = action.steps[k]
    spec = cell.library.primitives[prim.action]
    own = {p.name: a for p, a in zip(spec.parameters, prim.args, strict=True)}
    out += [(r, own) for r in spec.recovery]
    return out


def applicable(
    cell: Cell, state: WorldState, rec: Recovery, binding: dict[str, str]
) -> list[GroundPrimitive] | None:
    """The recovery's ground steps when they can run in order from ``state``."""
    steps = []
    for st in rec.steps:
        try:
            rp = cell.ground_primitive(st.ref.bind(binding))
        except ModelError:
            return None
        if not state.holds(rp.pre):
            return None
        state = state.apply(rp.add, rp.delete)
        steps.append(rp)
    return steps


def restart_point(cell: Cell, state: WorldState, name: str, failed_step: int) -> int:
    """The latest step at or before the failed one from which the task can run again in
    ``state`` (a failed regrasp forgot the detection: start from the detection)."""
    task = cell.tasks[name]
    for k in range(min(failed_step, len(task.action.steps) - 1), -1, -1):
        if state.holds(residual(task, k, cell).pre):
            return k
    return failed_step


async def run_task(cell: Cell, host: StepHost, act: Active) -> tuple[Outcome, int, bool]:
    """Run ``act``'s steps from ``act.steps_done``: how it ended, the steps done, and whether a
    recovery asked to postpone it."""
    action = task_action(cell, act.name)
    k = act.steps_done
    try:
        while k < len(action.steps):
            ok, postpone = await run_step(
                cell, host, act, action.steps[k], k, recoveries(cell, action, k)
            )
            if not ok:
                return Outcome.FAILED, k, postpone
            k += 1
            act.steps_done = k
        return Outcome.DONE, k, False
    except Interrupted:
        return Outcome.INTERRUPTED, k, False


async def run_step(
    cell: Cell,
    host: StepHost,
    act: Active,
    prim: GroundPrimitive,
    index: int,
    recs: Recoveries,
) -> tuple[bool, bool]:
    """Run one step, with recoveries: whether it succeeded, and whether to postpone the task.

    Raises:
        Interrupted: an execution was cancelled.
    """
    tried = 0
    while True:
        unmet = host.state.unmet(prim.pre)
        if unmet:
            host.emit(
                EventKind.PRECONDITION,
                act.name,
                step=prim.name,
                unmet="; ".join(str(u) for u in unmet),
            )
        else:
            status = await host.execute(act, prim, act.mode, index)
            if status is ExecutionStatus.SUCCEEDED:
                return True, False
            if status is ExecutionStatus.CANCELLED:
                raise Interrupted
        if tried >= len(recs):
            return False, False
        rec, binding = recs[tried]
        tried += 1
        if rec.postpone:
            host.emit(EventKind.RECOVERY, act.name, name=rec.name, outcome="postpone")
            return False, True
        steps = applicable(cell, host.state, rec, binding)
        if steps is None:
            host.emit(EventKind.RECOVERY, act.name, name=rec.name, outcome="not applicable")
            continue
        ok = await _run_recovery(cell, host, act, steps)
        host.emit(EventKind.RECOVERY, act.name, name=rec.name, outcome="ok" if ok else "failed")
        state = host.state
        if ok and prim.add <= state.atoms and not (prim.delete & state.atoms):
            # The recovery itself achieved the step (a rescan detected the ply).
            host.emit(
                EventKind.STEP,
                act.name,
                step=prim.name,
                index=index,
                by="recovery",
                state=sorted(list(a) for a in state.atoms),
            )
            return True, False


async def _run_recovery(
    cell: Cell, host: StepHost, act: Active, steps: list[GroundPrimitive]
) -> bool:
    for rp in steps:
        if not host.state.holds(rp.pre):
            return False
        spec = cell.library.primitives[rp.action]
        mode = act.mode if act.mode in spec.costs else next(iter(spec.costs))
        status = await host.execute(act, rp, mode, None)
        if status is ExecutionStatus.CANCELLED:
            raise Interrupted
        if status is not ExecutionStatus.SUCCEEDED:
            return False
    return True


DEFAULT_MAX_RETRIES = 4
"""Default retry budget of a task: tries after its first failure, whoever does them. Enough for
every run of ``hatp bench cell``'s fault rates up to 0.3 to reach the goal; a grasp that always
fails ends in a safe stop after 5 tries (robot, both, robot, ...) instead of alternating
forever."""


class Retries:
    """How a task that failed after its recoveries is planned again, within its retry budget.

    With another agent for it, without the mode it failed in; with none, as it was; postponed
    when a recovery asked for it. Every failure of a task counts against one budget whatever
    mode it was tried in, so a task alternating between the robot and joint work cannot be
    retried forever.

    Args:
        cell: The cell.
        max_retries: How often a task is tried again after failing (every mode together).
    """

    def __init__(self, cell: Cell, max_retries: int = DEFAULT_MAX_RETRIES) -> None:
        if max_retries < 0:
            raise ValueError(f"max_retries must be >= 0, not {max_retries}")
        self.cell = cell
        self.max_retries = max_retries
        self.failures: Counter[str] = Counter()
        """Process task -> times it failed."""
        self.tried: dict[str, list[Mode]] = {}
        """Process task -> the mode of each failed try, in order (what a safe stop reports)."""

    def failed(self, name: str, mode: Mode, postpone: bool) -> Failure | None:
        """The failure to replan with; None when the task has used up its retry budget."""
        self.failures[name] += 1
        self.tried.setdefault(name, []).append(mode)
        if self.failures[name] > self.max_retries:
            return None
        others = [m for m in self.cell.tasks[name].modes if m is not mode]
        exclude = mode if others and not postpone else None
        return Failure(name, exclude, postpone)

    def exhausted(self, name: str) -> str:
        """Why ``name`` is not tried again (the reason of the safe stop)."""
        modes = ", ".join(m.value for m in self.tried.get(name, []))
        n = self.failures[name]
        return (
            f"{name} failed {n} time{'s' if n != 1 else ''} ({modes}): "
            f"retry budget of {self.max_retries} per task used up"
        )
