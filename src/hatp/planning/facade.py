"""One call to plan: ``solve(problem, solver="auto", objective="lexicographic", time_limit=10)``."""

from __future__ import annotations

import time
from typing import Any

from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan
from hatp.planning.problem import SchedulingProblem
from hatp.planning.solvers.base import SolveOptions
from hatp.planning.solvers.registry import get_solver


def solve(
    problem: SchedulingProblem,
    solver: str = "auto",
    objective: Objective | ObjectiveKind | str = ObjectiveKind.LEXICOGRAPHIC,
    time_limit: float = 10.0,
    **kw: Any,
) -> Plan:
    """Plan ``problem`` with the named solver.

    Args:
        problem: What to plan.
        solver: A registry name (:data:`hatp.planning.solvers.registry.SOLVERS`).
        objective: An :class:`Objective`, or a kind (``"makespan"``) with default weights;
            lexicographic (effort, then makespan) by default, as everywhere in hatp.
        time_limit: Wall-clock budget, seconds.
        **kw: The other :class:`SolveOptions` fields (``seed``, ``max_tasks``, ``threads``).

    Returns:
        The plan, stamped with the solver's name and its wall-clock time.

    Raises:
        hatp.errors.PlanningError: unknown solver, refused or unsolvable instance.
        ValueError: unknown objective kind.
    """
    if not isinstance(objective, Objective):
        objective = Objective(ObjectiveKind(objective))
    engine = get_solver(solver)
    options = SolveOptions(objective=objective, time_limit=time_limit, **kw)
    t0 = time.perf_counter()
    plan = engine.solve(problem, options)
    return plan.with_timing(engine.name, time.perf_counter() - t0)
