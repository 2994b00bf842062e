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
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace

from hatp.errors import PlanningError
from hatp.model.cell import Cell, GroundAction
from hatp.model.cell import residual as residual_of
from hatp.model.refs import ActionRef, parse_ref, task_name
from hatp.model.state import WorldState
from hatp.planning.dag import PlanDAG
from hatp.planning.plan import Plan
from hatp.planning.problem import Agent, Mode, SchedulingProblem
from hatp.planning.solvers.base import SolveOptions, Solver
from hatp.planning.validate import Violation, validate_plan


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


class InvalidPlanError(PlanningError):
    """A solver returned a plan that does not validate (never shown to the executor)."""

    def __init__(self, violations: list[Violation]) -> None:
        self.violations = violations
        super().__init__("invalid plan: " + "; ".join(str(v) for v in violations[:5]))


class Planner:
    """Plans a cell from scratch or from the current state.

    Args:
        cell: A loaded cell.
        solver: The solver to use.
        options: Objective, time limit, ...
    """

    def __init__(self, cell: Cell, solver: Solver, options: SolveOptions | None = None) -> None:
        self.cell = cell
        self.dag = PlanDAG(cell)
        self.solver = solver
        self.options = options or SolveOptions()
        self.last_problem: SchedulingProblem | None = None
        """The problem of the last plan (its precedence is what the executor must respect)."""

    def plan(self) -> Plan:
        """The first plan, from the initial state."""
        return self._solve(self.dag.problem(), self.cell.init, list(self.cell.tasks))

    def replan(
        self,
        state: WorldState,
        done: Iterable[str],
        running: Mapping[str, Running] | None = None,
        *,
        now: float = 0.0,
        failed: Failure | None = None,
        requested: Request | Sequence[Request] | None = None,
        last_task: Mapping[Agent, str] | None = None,
        partial: Mapping[str, int] | None = None,
        inserted: Iterable[ActionRef] = (),
    ) -> Plan:
        """A new plan for the work left.

        Args:
            state: The current world state (the plan is validated from it, with running tasks'
                effects applied).
            done: Finished process tasks.
            running: Tasks being executed.
            now: The current time.
            failed: A task whose recovery failed.
            requested: An action the operator asked for; it comes first. Several: in the order
                given (requests not yet started stay first until they are).
            last_task: Each agent's last task (for transition efforts).
            partial: Tasks interrupted part-way -> primitive steps already done; only the rest
                is planned.
            inserted: Actions inserted by earlier requests and not done yet; they stay in.

        Raises:
            PlanningError: nothing feasible is left (e.g. no mode left for the failed task), or
                the solver's plan does not validate.
        """
        running = dict(running or {})
        done_set = set(done)
        modes: dict[str, list[Mode]] = {}
        postpone: list[str] = []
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
        for ref in inserted:
            name = str(ref)
            if name not in done_set and name not in running and name not in self.cell.tasks:
                extra[name] = self.cell.ground(ref)
        requests = [requested] if isinstance(requested, Request) else list(requested or ())
        firsts: list[str] = []
        for req in requests:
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
        residual = {
            name: residual_of(self.cell.tasks[name], k, self.cell)
            for name, k in (partial or {}).items()
            if k > 0
        }
        try:
            problem = self.dag.problem(
                residual=residual,
                done=done_set - set(extra),
                running={k: (r.mode, r.end) for k, r in running.items()},
                now=now,
                last_task=last_task,
                extra=extra,
                first=firsts,
                modes=modes,
                last=postpone,
            )
        except ValueError as exc:
            raise PlanningError(str(exc)) from None
        start_state = state
        for name in running:
            action = self._action(name, extra)
            start_state = start_state.apply(action.add, action.delete)
        return self._solve(problem, start_state, [t.name for t in problem.tasks], residual)

    def _action(self, name: str, extra: Mapping[str, GroundAction]) -> GroundAction:
        if name in self.cell.tasks:
            return self.cell.tasks[name].action
        if name in extra:
            return extra[name]
        ref = parse_ref(name)
        if ref is None:
            raise PlanningError(f"unknown running task {name!r}")
        return self.cell.ground(ref)

    def _solve(
        self,
        problem: SchedulingProblem,
        state: WorldState,
        tasks: list[str],
        residual: Mapping[str, GroundAction] | None = None,
    ) -> Plan:
        self.last_problem = problem
        t0 = time.perf_counter()
        plan = self.solver.solve(problem, self.options)
        elapsed = time.perf_counter() - t0
        plan = replace(plan, solver=plan.solver or self.solver.name, solve_time=elapsed)
        violations = validate_plan(
            self.cell, plan, tasks=tasks, initial=state, check_durations=True, residual=residual
        )
        if violations:
            raise InvalidPlanError(violations)
        return plan
