"""The default solver: the exact search when it can prove quickly, CP-SAT otherwise.

The problem is compiled once and every phase works on it:

1. Up to :data:`SMALL_TASKS` tasks the exact search runs first, on its own, with
   :data:`EXACT_SHARE` of the budget (it seeds itself with the priority rules of :mod:`.greedy`
   and often proves at the root bound), so a cell-sized plan or replan costs one search.
2. Otherwise the exact search (priority rules, root bound, beam dives, exhaustive search) gets
   :data:`EXACT_SHARE` of the budget when the DAG has few order ideals (counted up to
   :data:`IDEAL_LIMIT`, on up to :data:`COUNT_MAX_TASKS` tasks), else
   :data:`EXACT_PROBE_SHARE`: its root bound often proves the greedy plan optimal in
   milliseconds even on hundreds of tasks.
3. CP-SAT gets what is left, warm-started from the best plan so far and bounded below by the
   exact search's bound, with ``options.threads`` workers (``--threads``; when not given,
   :data:`CPSAT_WORKERS` within the machine's cores). Measured on the hrc_alb n=20 task sets
   (makespan, 1 s, 2 cores): one CP-SAT worker runs only its LP-based tree search, which
   proves well but finds good plans slowly; the second worker adds CP-SAT's LNS
   neighbourhoods, whose plans close the gap. With one worker and an exact share of 0.5, 88 of
   100 were proven; with two workers and 0.3, all 100. More than two workers on two cores, or
   one thread interleaving several (``interleave_search``, which also once reported a
   non-optimal plan OPTIMAL within a short limit), did worse.

A proof ends the solve. **Anytime rule** on large instances (more than
:data:`COUNT_MAX_TASKS` tasks, where a proof is out of reach): the solve also ends as soon as
the plan is proven within :data:`GAP_TARGET` of the optimum, i.e. right after the priority rules
when their plan is that close to the root bound (for the lexicographic objective: the effort
proven optimal and the makespan that close to its bound). The plan then comes back FEASIBLE
with its bound and gap, in tens of milliseconds on 500 tasks instead of at the end of the
budget (on the 100-ply draping cell, makespan, 5 s of CP-SAT only took the gap from 0.49% to
0.47%). A larger gap lets the phases go on as above. Below that size the budget is spent on a
proof.

The best plan is returned with the best bound either search proved (both are valid lower bounds;
when the bound meets the cost the plan is OPTIMAL, except for the lexicographic objective, whose
bounds only cover the effort). ``time_limit`` stays the hard cap: the answer comes within it,
less the few milliseconds of model building, which are kept back from CP-SAT's share.
"""

from __future__ import annotations

import os
import time
from dataclasses import replace
from typing import ClassVar

from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan, ProofStatus, plans_equal_cost
from hatp.planning.problem import SchedulingProblem
from hatp.planning.solvers._core import (
    Compiled,
    better,
    check_weights,
    close,
    compile_problem,
    make_plan,
)
from hatp.planning.solvers.base import SolveOptions, Solver
from hatp.planning.solvers.cpsat import CpSatSolver
from hatp.planning.solvers.exact import solve_compiled
from hatp.planning.solvers.greedy import greedy_schedule
from hatp.planning.solvers.lanes import solve_lanes

IDEAL_LIMIT = 20_000
"""Up to this many order ideals the exact search gets :data:`EXACT_SHARE` of the budget."""

COUNT_MAX_TASKS = 100
"""Above this many tasks the ideals are not counted (there are almost always too many), and the
anytime rule applies."""

EXACT_SHARE = 0.3
"""Share of the budget the exact search gets before CP-SAT takes over, on few ideals (0.5 left
CP-SAT too little of a 1 s budget on the hard hrc_alb n=20 sets; cell-sized plans are proven by
the exact search within milliseconds, far below either share)."""

EXACT_PROBE_SHARE = 0.15
"""Share it gets on many ideals: enough for a proof at the root (common for the effort
objective, whose bound is often tight) and for a lower bound to hand over."""

_RESERVE = 0.05
"""Share of the budget kept back for building the CP-SAT model and decoding."""

SMALL_TASKS = 30
"""Up to this many tasks the exact search runs first, on its own, so a cell-sized replan costs
one search and no ideal counting."""

GAP_TARGET = 0.01
"""Relative gap at which the anytime rule ends a solve of more than :data:`COUNT_MAX_TASKS`
tasks."""


CPSAT_WORKERS = 2
"""CP-SAT workers of the last phase when ``options.threads`` is not given, within the machine's
cores."""


def count_ideals(c: Compiled, limit: int) -> int:
    """Number of order ideals of the DAG (sets closed under predecessors); counting stops
    above ``limit`` (returns ``limit + 1``), after ``O(limit * width)`` work."""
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
    """Exact when small enough to prove, else CP-SAT warm-started from the exact search's best
    plan; on large instances it stops once within :data:`GAP_TARGET`; always answers."""

    name: ClassVar[str] = "auto"

    def solve(self, problem: SchedulingProblem, options: SolveOptions) -> Plan:
        """Plan within ``options.time_limit``.

        Raises:
            PlanningError: a weighted objective with a negative weight.
        """
        t0 = time.perf_counter()
        budget = options.time_limit
        objective = options.objective
        check_weights(objective)

        def left() -> float:
            return budget - (time.perf_counter() - t0)

        c = compile_problem(problem, objective)
        if not c.two_lane:
            return self._lanes(c, problem, options)
        ideals: int | None = None
        if c.n <= SMALL_TASKS:
            plan = solve_compiled(
                c, objective, t0 + EXACT_SHARE * budget, progress=options.progress
            )
        else:
            large = c.n > COUNT_MAX_TASKS
            ideals = None if large else count_ideals(c, IDEAL_LIMIT)
            few = ideals is not None and ideals <= IDEAL_LIMIT
            share = EXACT_SHARE if few else EXACT_PROBE_SHARE
            plan = solve_compiled(
                c,
                objective,
                time.perf_counter() + share * left(),
                GAP_TARGET if large else 0.0,
                options.progress,
            )
        counted = {} if ideals is None else {"ideals": ideals}
        info = {**plan.info, "auto": ["exact"], **counted}
        if plan.status is ProofStatus.OPTIMAL or plan.info.get("stop") == "gap":
            return replace(plan, info=info)
        best, chosen = plan, ["exact"]
        bounds = [plan.bound] if plan.bound is not None else []
        remaining = left() - _RESERVE * budget
        if remaining > 0.01:
            lower = max(bounds, default=None)
            workers = options.threads or min(CPSAT_WORKERS, os.cpu_count() or 1)
            plan = CpSatSolver(hint=best, lower_bound=lower).solve(
                problem, replace(options, time_limit=remaining, threads=workers)
            )
            if plan.status is ProofStatus.OPTIMAL:
                return replace(plan, info={**plan.info, "auto": [*chosen, "cpsat"]})
            best, chosen = _pick(best, plan, chosen, "cpsat")
            if plan.bound is not None and plan.status is ProofStatus.FEASIBLE:
                bounds.append(plan.bound)
        info = {**best.info, "auto": chosen, **counted}
        if not bounds:
            return replace(best, info=info)
        bound = max(bounds)
        cost = best.cost
        assert cost is not None
        # one search's plan meeting the other's bound is a proof, except for the lexicographic
        # objective, whose bound is on the effort alone
        met = close(bound, cost) or bound > cost
        lex = objective.kind is ObjectiveKind.LEXICOGRAPHIC
        status = ProofStatus.OPTIMAL if met and not lex else ProofStatus.FEASIBLE
        return replace(best, status=status, bound=min(bound, cost), info=info)

    @staticmethod
    def _lanes(c: Compiled, problem: SchedulingProblem, options: SolveOptions) -> Plan:
        """A crew of more than two agents.

        The effort objective: the time-free exact search of :mod:`.lanes` (it proves the
        example cells in milliseconds) for :data:`EXACT_SHARE` of the budget, then CP-SAT
        warm-started from its plan. The lexicographic objective: the effort optimum by that
        search, then CP-SAT minimises the makespan among plans of that effort (138 against 171
        ms on the two-robot draping cell). The makespan and weighted objectives: CP-SAT (on
        the example cells it proves them 3-30x sooner than the general exact search, which
        has fewer bounds than the two-lane one). After CP-SAT, when it has not proven its plan
        (times off its 1 ms grid make its model inexact: a replan mid-run), the exact search
        from CP-SAT's plan for the rest of the budget."""
        t0 = time.perf_counter()
        objective = options.objective
        chosen: list[str] = []
        time_free = objective.kind is ObjectiveKind.EFFORT or (
            objective.kind is ObjectiveKind.WEIGHTED and objective.makespan_weight == 0.0
        )
        lex = objective.kind is ObjectiveKind.LEXICOGRAPHIC
        effort_optimum: float | None = None
        if time_free or lex:
            # the effort (the lexicographic objective's first part) by the time-free search
            first = Objective(ObjectiveKind.EFFORT) if lex else objective
            plan = solve_lanes(c, first, t0 + EXACT_SHARE * options.time_limit)
            if plan.status is ProofStatus.OPTIMAL and not lex:
                return replace(plan, info={**plan.info, "auto": ["exact"]})
            if lex and plan.status is ProofStatus.OPTIMAL and plan.terms is not None:
                effort_optimum = plan.terms.effort
            # under the lexicographic objective this plan proves nothing yet: a hint only
            hint = replace(plan, objective=objective, status=ProofStatus.HEURISTIC, bound=None)
            hint, chosen = (hint if lex else plan), ["exact"]
        else:
            _, order, modes, rule = greedy_schedule(c, objective)
            hint = make_plan(c, order, modes, objective, ProofStatus.HEURISTIC, None)
            hint, chosen = replace(hint, info={"rule": rule}), ["greedy"]
        workers = options.threads or min(CPSAT_WORKERS, os.cpu_count() or 1)
        share = 1.0 if time_free else 1 - EXACT_SHARE
        left = share * (1 - _RESERVE) * options.time_limit - (time.perf_counter() - t0)
        lower = None if lex else hint.bound
        plan = CpSatSolver(hint=hint, lower_bound=lower, effort_optimum=effort_optimum).solve(
            problem, replace(options, time_limit=max(0.01, left), threads=workers)
        )
        best, chosen = _pick(hint, plan, chosen, "cpsat")
        if not time_free and best.status is not ProofStatus.OPTIMAL:
            code = {m: i for i, m in enumerate(c.modes)}
            order = [c.problem.index[t.task] for t in best.tasks]
            start = (order, [code[t.mode] for t in best.tasks])
            deadline = t0 + (1 - _RESERVE) * options.time_limit
            proof = solve_lanes(c, objective, deadline, start, effort_optimum)
            best, chosen = _pick(best, proof, chosen, "exact")
        return replace(best, info={**best.info, "auto": chosen})


def _pick(best: Plan, plan: Plan, chosen: list[str], name: str) -> tuple[Plan, list[str]]:
    """The better of two plans by objective key, and the list of solvers that improved."""
    assert best.terms is not None and plan.terms is not None
    key_new, key_old = plan.objective.key(plan.terms), best.objective.key(best.terms)
    if better(key_new, key_old) or plans_equal_cost(plan, best):
        return plan, [*chosen, name]
    return best, chosen
