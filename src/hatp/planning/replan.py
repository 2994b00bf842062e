"""The task planner of Alg. 1, with state: first plans and replans from the current situation.

:class:`Planner` grounds the cell and builds the plan DAG once; every replan reuses both and
nothing is re-read from files. A replan keeps finished and running tasks and plans the rest:

- after a failure whose recovery did not work, the failed task is planned again with the modes
  still possible (the human transports the ply the robot could not grasp), or postponed as far as
  precedence allows;
- a requested action (from a gesture) becomes the first task of the new plan; when the process
  lacks it (TakePicture after an Inspection, Fig. 6 of the reference paper) it is inserted.

Every plan is validated against the symbolic state before it is returned.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

from hatp.common import Agent, Crew
from hatp.errors import PlanningError
from hatp.model.cell import Cell, GroundAction
from hatp.model.cell import residual as residual_of
from hatp.model.refs import parse_ref
from hatp.model.state import WorldState
from hatp.planning.dag import PlanDAG
from hatp.planning.plan import Plan
from hatp.planning.problem import Mode, SchedulingProblem
from hatp.planning.snapshot import ExecutionSnapshot, Failure, Request, Running
from hatp.planning.solvers.base import SolveOptions, Solver
from hatp.planning.validate import Violation, validate_plan

__all__ = [
    "ExecutionSnapshot",
    "Failure",
    "InvalidPlanError",
    "Planner",
    "Request",
    "Running",
]


class InvalidPlanError(PlanningError):
    """A plan that does not validate (never shown to the executor).

    Args:
        violations: What is wrong with it.
        detail: The message instead, when the violations were found elsewhere (by the planner
            node) and only their text travelled.
    """

    def __init__(self, violations: Sequence[Violation], detail: str | None = None) -> None:
        self.violations = list(violations)
        text = detail or "; ".join(str(v) for v in self.violations[:5])
        super().__init__(text if text.startswith("invalid plan") else "invalid plan: " + text)


@dataclass(frozen=True)
class _Setup:
    """A scheduling problem with what its plan is validated against."""

    problem: SchedulingProblem
    state: WorldState
    residual: Mapping[str, GroundAction]

    @property
    def tasks(self) -> list[str]:
        return [t.name for t in self.problem.tasks]


def _stranger(snapshot: ExecutionSnapshot, crew: Crew) -> str | None:
    """What in ``snapshot`` names an agent the cell does not have (a snapshot from another
    cell, or made up), or None."""
    named: list[tuple[str, Sequence[Agent]]] = [
        (f"running.{task}.mode", r.mode.agents) for task, r in snapshot.running.items()
    ]
    named += [(f"last_task.{a}", (a,)) for a in snapshot.last_task]
    named += [
        (f"requested[{k}].mode", r.mode.agents)
        for k, r in enumerate(snapshot.requested)
        if r.mode is not None
    ]
    if snapshot.failed is not None and snapshot.failed.mode is not None:
        named.append(("failed.mode", snapshot.failed.mode.agents))
    for where, agents in named:
        for a in agents:
            if a not in crew:
                return f"snapshot.{where}: unknown agent {a.value!r} (agents: {', '.join(crew)})"
    return None


class Planner:
    """Plans a cell from scratch or from an execution snapshot.

    Args:
        cell: A loaded cell.
        solver: The solver to use.
        options: Objective, time limit, ... (default objective: lexicographic).
    """

    def __init__(self, cell: Cell, solver: Solver, options: SolveOptions | None = None) -> None:
        self.cell = cell
        self.dag = PlanDAG(cell)
        self.solver = solver
        self.options = options or SolveOptions()
        # The setup of the last snapshot asked about: the central node plans (or checks a plan)
        # and then asks for the same snapshot's precedence, which would build it again.
        self._last: tuple[ExecutionSnapshot | None, _Setup] | None = None

    def plan(self, options: SolveOptions | None = None) -> Plan:
        """The first plan, from the initial state (``options``: this call's, else the
        planner's)."""
        return self._solve(self._setup(None), options)

    def replan(self, snapshot: ExecutionSnapshot, options: SolveOptions | None = None) -> Plan:
        """A new plan for the work left from ``snapshot``.

        Finished and running tasks are kept out; a failed task is planned with the modes still
        possible, or postponed; requested actions come first in their order (an action the
        process lacks is inserted); inserted actions not done stay in.

        Raises:
            PlanningError: nothing feasible is left (e.g. no mode left for the failed task), or
                the solver's plan does not validate (:class:`InvalidPlanError`).
        """
        return self._solve(self._setup(snapshot), options)

    def problem(self, snapshot: ExecutionSnapshot | None = None) -> SchedulingProblem:
        """The scheduling problem of a first plan (``None``) or of a replan from ``snapshot``:
        its precedence is what an executor of the plan must respect.

        Raises:
            PlanningError: as :meth:`replan`.
        """
        return self._setup(snapshot).problem

    def check(self, plan: Plan, snapshot: ExecutionSnapshot | None = None) -> None:
        """Validate a plan made elsewhere (a file, the planner node) as :meth:`replan` validates
        its own: every task left, nothing else, from the snapshot's state.

        Raises:
            InvalidPlanError: it does not validate.
            PlanningError: the snapshot has nothing feasible left.
        """
        self._validate(plan, self._setup(snapshot))

    def _setup(self, snapshot: ExecutionSnapshot | None) -> _Setup:
        # By identity: a snapshot is immutable, and the same object comes back within one replan.
        if self._last is not None and self._last[0] is snapshot:
            return self._last[1]
        setup = self._build(snapshot)
        self._last = (snapshot, setup)
        return setup

    def _build(self, snapshot: ExecutionSnapshot | None) -> _Setup:
        if snapshot is None:
            return _Setup(self.dag.problem(), self.cell.init, {})
        stranger = _stranger(snapshot, self.cell.crew)
        if stranger is not None:
            raise PlanningError(stranger)
        running = dict(snapshot.running)
        done_set = set(snapshot.done)
        modes: dict[str, list[Mode]] = {}
        postpone: list[str] = []
        failed = snapshot.failed
        if failed is not None:
            if failed.task not in self.cell.tasks:
                raise PlanningError(f"unknown failed task {failed.task!r}")
            if failed.postpone:
                postpone.append(failed.task)
            elif failed.mode is not None:
                left = [m for m in self.cell.tasks[failed.task].modes if m is not failed.mode]
                if not left:
                    raise PlanningError(
                        f"{failed.task} failed in mode {failed.mode.value} and no other agent can "
                        "do it"
                    )
                modes[failed.task] = left
        extra: dict[str, GroundAction] = {}
        for ref in snapshot.inserted:
            name = str(ref)
            if name not in done_set and name not in running and name not in self.cell.tasks:
                extra[name] = self.cell.ground(ref)
        firsts: list[str] = []
        for req in snapshot.requested:
            first = req.task
            if first in running or first in firsts:
                continue  # already being done: nothing to put first
            if first in self.cell.tasks and first in done_set:
                # Asked again after it was done: a fresh instance of it is inserted.
                extra[first] = self.cell.tasks[first].action
            elif first not in self.cell.tasks:
                extra[first] = self.cell.ground(req.action)
            if req.mode is not None:
                allowed = (
                    self.cell.tasks[first].modes if first in self.cell.tasks else extra[first].modes
                )
                if req.mode not in allowed:
                    raise PlanningError(
                        f"{first} cannot be done by {req.mode.value} "
                        f"(allowed: {', '.join(m.value for m in allowed)})"
                    )
                modes[first] = [req.mode]
            firsts.append(first)
        unknown = sorted(set(snapshot.partial) - set(self.cell.tasks))
        if unknown:
            raise PlanningError(f"partial: unknown task(s) {', '.join(unknown)}")
        residual = {
            name: residual_of(self.cell.tasks[name], k, self.cell)
            for name, k in snapshot.partial.items()
            if k > 0
        }
        try:
            problem = self.dag.problem(
                residual=residual,
                done=done_set - set(extra),
                running={k: (r.mode, r.end) for k, r in running.items()},
                now=snapshot.now,
                last_task=snapshot.last_task,
                extra=extra,
                first=firsts,
                modes=modes,
                last=postpone,
            )
        except ValueError as exc:
            raise PlanningError(str(exc)) from None
        start_state = snapshot.state
        for name in running:
            action = self._action(name, extra)
            start_state = start_state.apply(action.add, action.delete)
        return _Setup(problem, start_state, residual)

    def _action(self, name: str, extra: Mapping[str, GroundAction]) -> GroundAction:
        if name in self.cell.tasks:
            return self.cell.tasks[name].action
        if name in extra:
            return extra[name]
        ref = parse_ref(name)
        if ref is None:
            raise PlanningError(f"unknown running task {name!r}")
        return self.cell.ground(ref)

    def _solve(self, setup: _Setup, options: SolveOptions | None) -> Plan:
        t0 = time.perf_counter()
        plan = self.solver.solve(setup.problem, options or self.options)
        elapsed = time.perf_counter() - t0
        plan = replace(plan, solver=plan.solver or self.solver.name, solve_time=elapsed)
        self._validate(plan, setup)
        return plan

    def _validate(self, plan: Plan, setup: _Setup) -> None:
        violations = validate_plan(
            self.cell,
            plan,
            tasks=setup.tasks,
            initial=setup.state,
            check_durations=True,
            residual=setup.residual,
        )
        if violations:
            raise InvalidPlanError(violations)
