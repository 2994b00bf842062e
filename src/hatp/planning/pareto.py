"""The Pareto front of effort (Eq. 1) against makespan.

A bi-objective version of the exact search (:mod:`hatp.planning.solvers.exact`): the same
layered search over order ideals keeps, among states with the same ideal and last tasks, every
state not dominated in (effort so far, makespan so far, free times, frontier ends), which loses no
Pareto-optimal (effort, makespan) outcome. A state is dropped when its (effort bound, makespan
bound) point is weakly dominated by a point already known: the two lexicographic optima
(effort first, and the makespan optimum) seed the front. The complete states that remain are
filtered to the non-dominated ones.

Exact, and exponential: meant for small instances (tens of tasks with a narrow DAG).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan, ProofStatus
from hatp.planning.problem import SchedulingProblem
from hatp.planning.solvers._core import (
    Compiled,
    close,
    compile_problem,
    evaluate,
    make_plan,
    objective_key,
    tol,
)
from hatp.planning.solvers.base import SolveOptions, Solver
from hatp.planning.solvers.exact import ExactSolver, _Best, _OutOfTime, _Search


def pareto_front(problem: SchedulingProblem, options: SolveOptions | None = None) -> list[Plan]:
    """Every Pareto-optimal (effort, makespan) trade-off, one plan per point, by effort.

    Args:
        problem: What to plan.
        options: The time limit (for the whole front) and the objective the plans are labelled
            with; the front itself does not depend on it.

    Returns:
        The plans, effort increasing and makespan decreasing. Their ``info["pareto"]`` is
        ``"proven"`` when the search finished, ``"partial"`` when the time ran out (the points
        are then valid plans that may be dominated by points not found). The status refers to
        the options' objective: OPTIMAL for a plan that is optimal under it when proven, else
        HEURISTIC.
    """
    options = options or SolveOptions()
    t0 = time.perf_counter()
    deadline = t0 + options.time_limit
    c = compile_problem(problem)
    lex = Objective(ObjectiveKind.LEXICOGRAPHIC)
    seeds = []
    for objective in (lex, Objective(ObjectiveKind.MAKESPAN)):
        left = max(0.0, deadline - time.perf_counter())
        # the exact search is two-lane; a larger crew's ends come from CP-SAT, and its front
        # between them is not searched (reported partial)
        if c.two_lane:
            engine: Solver = ExactSolver()
        else:
            from hatp.planning.solvers.cpsat import CpSatSolver  # deferred: loads OR-Tools

            engine = CpSatSolver()
        plan = engine.solve(problem, replace(options, objective=objective, time_limit=left / 2))
        seeds.append((plan, plan.status is ProofStatus.OPTIMAL))
    candidates: list[tuple[list[int], list[int]]] = [_order_of(c, p) for p, _ in seeds]
    proven = c.two_lane and all(ok for _, ok in seeds)
    points = [evaluate(c, *cand) for cand in candidates]
    if proven and c.n:
        search = _Search(c, lex, deadline)
        first = candidates[0]
        try:
            search.timed_search(_Best(points[0], *first), front=points)
            candidates += search.finals
        except _OutOfTime:
            proven = False
    front = _non_dominated([(evaluate(c, *cand), cand) for cand in candidates])
    keys = [objective_key(options.objective, eff, mk) for (eff, mk), _ in front]
    best = min(keys, default=(math.inf, math.inf))
    plans = []
    for i, (key, (_, (order, modes))) in enumerate(zip(keys, front, strict=True)):
        optimal = proven and all(close(a, b) for a, b in zip(key, best, strict=True))
        info = {"pareto": "proven" if proven else "partial", "index": i, "front_size": len(front)}
        status = ProofStatus.OPTIMAL if optimal else ProofStatus.HEURISTIC
        plan = make_plan(c, order, modes, options.objective, status, None, info)
        plans.append(plan.with_timing("pareto", time.perf_counter() - t0))
    return plans


def _order_of(c: Compiled, plan: Plan) -> tuple[list[int], list[int]]:
    """A plan's decoding order and mode codes (plan order is start order)."""
    code = {m: i for i, m in enumerate(c.modes)}
    return [c.problem.index[t.task] for t in plan.tasks], [code[t.mode] for t in plan.tasks]


def _non_dominated(
    points: list[tuple[tuple[float, float], tuple[list[int], list[int]]]],
) -> list[tuple[tuple[float, float], tuple[list[int], list[int]]]]:
    """The points no other point weakly dominates (one per distinct point), by effort."""
    out: list[tuple[tuple[float, float], tuple[list[int], list[int]]]] = []
    for (eff, mk), cand in sorted(points, key=lambda p: p[0]):
        if out:
            (e0, m0), _ = out[-1]
            if mk >= m0 - tol(mk, m0):
                continue  # no shorter than a plan of no more effort
            if close(eff, e0):
                out.pop()  # same effort, shorter: replaces it
        out.append(((eff, mk), cand))
    return out
