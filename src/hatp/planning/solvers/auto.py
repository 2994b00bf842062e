"""The default solver: the exact search when it can prove quickly, CP-SAT otherwise.

1. :mod:`.greedy` gives a plan at once (the answer if everything else runs out of time).
2. The exact search gets :data:`EXACT_SHARE` of the budget when the DAG has few order ideals
   (counted up to :data:`IDEAL_LIMIT`, on up to :data:`COUNT_MAX_TASKS` tasks), else
   :data:`EXACT_PROBE_SHARE`: its root bound often proves the greedy plan optimal in
   milliseconds even on hundreds of tasks. A proof ends the solve.
3. CP-SAT gets what is left, warm-started from the best plan so far and bounded below by the
   exact search's bound.

The best plan is returned with the best bound either search proved (both are valid lower bounds;
when the bound meets the cost the plan is OPTIMAL, except for the lexicographic objective, whose
bounds only cover the effort). The answer comes within ``time_limit``, less the few milliseconds
of model building, which are kept back from CP-SAT's share.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import ClassVar

from hatp.errors import PlanningError
from hatp.planning.objective import ObjectiveKind
from hatp.planning.plan import Plan, ProofStatus, plans_equal_cost
from hatp.planning.problem import SchedulingProblem
from hatp.planning.solvers._core import better, close, compile_problem
from hatp.planning.solvers.base import SolveOptions, Solver
from hatp.planning.solvers.cpsat import CpSatSolver
from hatp.planning.solvers.exact import ExactSolver
from hatp.planning.solvers.greedy import GreedySolver

IDEAL_LIMIT = 20_000
"""Up to this many order ideals the exact search gets :data:`EXACT_SHARE` of the budget."""

COUNT_MAX_TASKS = 100
"""Above this many tasks the ideals are not counted (there are almost always too many)."""

EXACT_SHARE = 0.5
"""Share of the budget the exact search gets before CP-SAT takes over, on few ideals."""

EXACT_PROBE_SHARE = 0.15
"""Share it gets on many ideals: enough for a proof at the root (common for the effort
objective, whose bound is often tight) and for a lower bound to hand over."""

_RESERVE = 0.05
"""Share of the budget kept back for building the CP-SAT model and decoding."""

SMALL_TASKS = 30
"""Up to this many tasks the exact search runs first, on its own (it seeds itself with the
priority rules), so a cell-sized replan costs one search and no ideal counting."""

GREEDY_SHARE = 0.2
"""Share of the budget after which the priority rules stop (they run at least one)."""


def count_ideals(problem: SchedulingProblem, limit: int) -> int:
    """Number of order ideals of the DAG (sets closed under predecessors); counting stops
    above ``limit`` (returns ``limit + 1``), after ``O(limit * width)`` work."""
    c = compile_problem(problem)
    layer: dict[int, tuple[int, ...]] = {0: tuple(k for k in range(c.n) if not c.pred_mask[k])}
    total = 1
    for _ in range(c.n):
        nxt: dict[int, tuple[int, ...]] = {}
        for s, ready in layer.items():
            for k in ready:
                s2 = s | 1 << k
                if s2 in nxt:
                    continue
                opened = [j for j in c.succs[k] if not c.pred_mask[j] & ~s2]
                nxt[s2] = tuple(j for j in ready if j != k) + tuple(opened)
        total += len(nxt)
        if total > limit:
            return limit + 1
        layer = nxt
    return total


class AutoSolver(Solver):
    """Exact when small enough to prove, else CP-SAT warm-started from greedy; always answers."""

    name: ClassVar[str] = "auto"

    def solve(self, problem: SchedulingProblem, options: SolveOptions) -> Plan:
        """Plan within ``options.time_limit``.

        Raises:
            PlanningError: a weighted objective with a negative weight.
        """
        t0 = time.perf_counter()
        budget = options.time_limit

        def left() -> float:
            return budget - (time.perf_counter() - t0)

        if len(problem) <= SMALL_TASKS:
            try:
                first = ExactSolver().solve(
                    problem, replace(options, time_limit=EXACT_SHARE * budget)
                )
            except PlanningError:
                first = None
            if first is not None and first.status is ProofStatus.OPTIMAL:
                return replace(first, info={**first.info, "auto": ["exact"]})
        best = GreedySolver().solve(problem, replace(options, time_limit=GREEDY_SHARE * budget))
        chosen = ["greedy"]
        bounds: list[float] = []
        ideals = count_ideals(problem, IDEAL_LIMIT) if len(problem) <= COUNT_MAX_TASKS else None
        share = EXACT_SHARE if ideals is not None and ideals <= IDEAL_LIMIT else EXACT_PROBE_SHARE
        plan = ExactSolver().solve(problem, replace(options, time_limit=share * left()))
        if plan.status is ProofStatus.OPTIMAL:
            return replace(plan, info={**plan.info, "auto": ["exact"], "ideals": ideals})
        best, chosen = _pick(best, plan, chosen, "exact")
        if plan.bound is not None:
            bounds.append(plan.bound)
        remaining = left() - _RESERVE * budget
        if remaining > 0.01:
            lower = max(bounds, default=None)
            plan = CpSatSolver(hint=best, lower_bound=lower).solve(
                problem, replace(options, time_limit=remaining)
            )
            if plan.status is ProofStatus.OPTIMAL:
                return replace(plan, info={**plan.info, "auto": [*chosen, "cpsat"]})
            best, chosen = _pick(best, plan, chosen, "cpsat")
            if plan.bound is not None and plan.status is ProofStatus.FEASIBLE:
                bounds.append(plan.bound)
        info = {**best.info, "auto": chosen, "ideals": ideals}
        if not bounds:
            return replace(best, info=info)
        bound = max(bounds)
        cost = best.cost
        assert cost is not None
        # one search's plan meeting the other's bound is a proof, except for the lexicographic
        # objective, whose bound is on the effort alone
        met = close(bound, cost) or bound > cost
        lex = options.objective.kind is ObjectiveKind.LEXICOGRAPHIC
        status = ProofStatus.OPTIMAL if met and not lex else ProofStatus.FEASIBLE
        return replace(best, status=status, bound=min(bound, cost), info=info)


def _pick(best: Plan, plan: Plan, chosen: list[str], name: str) -> tuple[Plan, list[str]]:
    """The better of two plans by objective key, and the list of solvers that improved."""
    assert best.terms is not None and plan.terms is not None
    key_new, key_old = plan.objective.key(plan.terms), best.objective.key(best.terms)
    if better(key_new, key_old) or plans_equal_cost(plan, best):
        return plan, [*chosen, name]
    return best, chosen
