"""The default solver: the exact search when it can prove quickly, CP-SAT otherwise.

The problem is compiled once and every phase works on it:

1. Up to :data:`SMALL_TASKS` tasks the exact search runs first, on its own, with
   :data:`EXACT_SHARE` of the budget (it seeds itself with the priority rules of :mod:`.greedy`
   and often proves at the root bound), so a cell-sized plan or replan costs one search; CP-SAT
   then gets what is left, warm-started from the best plan so far and bounded below by the
   exact search's bound.
2. Up to :data:`PORTFOLIO_MAX_TASKS` tasks, a **portfolio**: the exact search in the caller's
   thread and CP-SAT in a thread of its own (OR-Tools releases the GIL while it solves), both
   for the whole budget; the first proof stops the other. CP-SAT starts after
   :data:`PORTFOLIO_DELAY` of the budget, so what the exact search proves at once costs no
   CP-SAT model. CP-SAT has ``options.threads`` workers (:data:`CPSAT_WORKERS` when not
   given) and the exact search runs beside them: three threads on two cores, measured better
   than two. On 20 hrc_alb-like n=100 task sets (makespan, 10 s, this 2-core machine) the
   exact search alone proved 8, CP-SAT alone 2 (1 worker) and 5 (2 workers), and the split
   this replaces (the exact search for :data:`EXACT_PROBE_SHARE` of the budget, then CP-SAT) 6;
   the portfolio proved 9 with 2 CP-SAT workers and 9 with 1. On the 10 hrc_alb n=50 task sets
   it proved 9 with 2 workers but 6 with 1: CP-SAT's second worker (its LNS) is what proves
   there. Warm-starting CP-SAT from the exact search's plan at its start did not help (8 of 20
   at n=100). Those figures predate the exact search's split bound and dive (:mod:`.exact`):
   with them the exact search alone and the portfolio both prove 13 of the 20 n=100 sets (all
   10 with RF 0.2, 3 of the 10 with RF 0.4) and the portfolio 10 of the 10 n=50 sets.
3. Above that, where a proof is out of reach, the exact search (priority rules, root bound,
   beam dives) gets :data:`EXACT_PROBE_SHARE` of the budget, then CP-SAT the rest as in 1, with
   :data:`CPSAT_WORKERS` workers within the machine's cores when ``options.threads`` is not
   given. Measured on the hrc_alb n=20 task sets (makespan, 1 s, 2 cores): one CP-SAT worker
   runs only its LP-based tree search, which proves well but finds good plans slowly; the
   second worker adds CP-SAT's LNS neighbourhoods, whose plans close the gap. With one worker
   and an exact share of 0.5, 88 of 100 were proven; with two workers and 0.3, all 100. More
   than two workers on two cores, or one thread interleaving several (``interleave_search``,
   which also once reported a non-optimal plan OPTIMAL within a short limit), did worse.
   **Anytime rule** here: the solve also ends as soon as the plan is proven within
   :data:`GAP_TARGET` of the optimum, i.e. right after the priority rules when their plan is
   that close to the root bound (for the lexicographic objective: the effort proven optimal and
   the makespan that close to its bound). The plan then comes back FEASIBLE with its bound and
   gap, in tens of milliseconds on 500 tasks instead of at the end of the budget (on the
   100-ply draping cell, makespan, 5 s of CP-SAT only took the gap from 0.49% to 0.47%).

A crew of more than two agents always gets the portfolio, with the general exact search of
:mod:`.lanes` (see :meth:`AutoSolver._lanes`).

The best plan is returned with the best bound either search proved (both are valid lower bounds;
when the bound meets the cost the plan is OPTIMAL, except for the lexicographic objective, whose
bounds only cover the effort). ``time_limit`` stays the hard cap: the answer comes within it,
less the few milliseconds of model building, which are kept back from CP-SAT's share.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable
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
)
from hatp.planning.solvers.base import Progress, ProgressCallback, SolveOptions, Solver
from hatp.planning.solvers.cpsat import CpSatSolver
from hatp.planning.solvers.exact import solve_compiled
from hatp.planning.solvers.lanes import solve_lanes

PORTFOLIO_MAX_TASKS = 100
"""Up to this many tasks (and above :data:`SMALL_TASKS`) the exact search and CP-SAT run at
once; above it the anytime rule applies."""

PORTFOLIO_DELAY = 0.05
"""Share of the budget the exact search runs alone in the portfolio before CP-SAT starts."""

EXACT_SHARE = 0.3
"""Share of the budget the exact search gets before CP-SAT takes over, up to
:data:`SMALL_TASKS` tasks (0.5 left CP-SAT too little of a 1 s budget on the hard hrc_alb n=20
sets; cell-sized plans are proven by the exact search within milliseconds, far below either
share)."""

EXACT_PROBE_SHARE = 0.15
"""Share it gets above :data:`PORTFOLIO_MAX_TASKS` tasks: enough for a proof at the root (common
for the effort objective, whose bound is often tight) or the anytime rule, and for a lower bound
to hand over."""

_RESERVE = 0.05
"""Share of the budget kept back for building the CP-SAT model and decoding."""

SMALL_TASKS = 30
"""Up to this many tasks the exact search runs first, on its own, so a cell-sized replan costs
one search and no second thread."""

GAP_TARGET = 0.01
"""Relative gap at which the anytime rule ends a solve of more than :data:`PORTFOLIO_MAX_TASKS`
tasks."""


CPSAT_WORKERS = 2
"""CP-SAT workers of the last phase when ``options.threads`` is not given, within the machine's
cores."""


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
            return self._lanes(c, problem, options, t0)
        if c.n <= SMALL_TASKS:
            plan = solve_compiled(
                c, objective, t0 + EXACT_SHARE * budget, progress=options.progress
            )
        elif c.n <= PORTFOLIO_MAX_TASKS:
            return self._portfolio(c, problem, options, t0)
        else:
            plan = solve_compiled(
                c,
                objective,
                time.perf_counter() + EXACT_PROBE_SHARE * left(),
                GAP_TARGET,
                options.progress,
            )
        info = {**plan.info, "auto": ["exact"]}
        if plan.status is ProofStatus.OPTIMAL or plan.info.get("stop") == "gap":
            return replace(plan, info=info)
        best, chosen = plan, ["exact"]
        bounds = [plan.bound] if plan.bound is not None else []
        remaining = left() - _RESERVE * budget
        if remaining > 0.01:
            lower = max(bounds, default=None)
            workers = _cpsat_workers(options)
            plan = CpSatSolver(hint=best, lower_bound=lower).solve(
                problem, replace(options, time_limit=remaining, threads=workers)
            )
            if plan.status is ProofStatus.OPTIMAL:
                return replace(plan, info={**plan.info, "auto": [*chosen, "cpsat"]})
            best, chosen = _pick(best, plan, chosen, "cpsat")
            if plan.bound is not None and plan.status is ProofStatus.FEASIBLE:
                bounds.append(plan.bound)
        return _combined(best, chosen, bounds, objective)

    @staticmethod
    def _portfolio(
        c: Compiled,
        problem: SchedulingProblem,
        options: SolveOptions,
        t0: float,
        exact: Callable[[float, threading.Event], Plan] | None = None,
    ) -> Plan:
        """The exact search in this thread and CP-SAT in one of its own, at once, for the whole
        budget; the first proof stops the other (see the module's notes). ``exact``: the exact
        search, called with its deadline and the event that stops it (default: the two-lane
        search of :mod:`.exact`)."""
        objective = options.objective
        end = t0 + (1 - _RESERVE) * options.time_limit
        # CP-SAT's workers as asked, the exact search beside them (see the module's notes)
        workers = _cpsat_workers(options)
        cancel = threading.Event()
        if options.progress is not None:
            # one display for both methods: the best plan and the best bound of either
            options = replace(options, progress=_Merged(options.progress, t0))
        cp = CpSatSolver()
        answer: list[Plan] = []
        failure: list[BaseException] = []

        def run_cpsat() -> None:
            if cancel.wait(PORTFOLIO_DELAY * options.time_limit):
                return  # the exact search finished first: no CP-SAT model at all
            try:
                left = max(0.01, end - time.perf_counter())
                plan = cp.solve(problem, replace(options, time_limit=left, threads=workers))
            except BaseException as exc:  # re-raised in the caller's thread
                failure.append(exc)
                cancel.set()
                return
            answer.append(plan)
            if plan.status is ProofStatus.OPTIMAL:
                cancel.set()

        thread = threading.Thread(target=run_cpsat, name="hatp-auto-cpsat", daemon=True)
        thread.start()
        try:
            if exact is None:
                plan = solve_compiled(c, objective, end, 0.0, options.progress, cancel)
            else:
                plan = exact(end, cancel)
        finally:
            cancel.set()
            # a stop that lands before CP-SAT's solve has begun is lost: repeat it until done
            while thread.is_alive():
                cp.stop()
                thread.join(0.02)
        if failure:
            raise failure[0]
        # what CP-SAT said, whichever plan is returned
        said = {
            "cpsat": answer[0].status.value if answer else "not started",
            "cpsat_workers": workers,
        }
        if plan.status is ProofStatus.OPTIMAL or not answer:
            return replace(plan, info={**plan.info, "auto": ["exact"], **said})
        other = answer[0]
        if other.status is ProofStatus.OPTIMAL:
            return replace(other, info={**other.info, "auto": ["exact", "cpsat"], **said})
        best, chosen = _pick(plan, other, ["exact"], "cpsat")
        bounds = [] if plan.bound is None else [plan.bound]
        if other.bound is not None and other.status is ProofStatus.FEASIBLE:
            bounds.append(other.bound)  # a HEURISTIC plan (inexact model) proves nothing
        combined = _combined(best, chosen, bounds, objective)
        return replace(combined, info={**combined.info, **said})

    @staticmethod
    def _lanes(c: Compiled, problem: SchedulingProblem, options: SolveOptions, t0: float) -> Plan:
        """A crew of more than two agents: the portfolio, with the exact search of
        :mod:`.lanes`. On the example cells that search proves every objective's plan before
        CP-SAT would start (``hatp bench planning --only crews``); where their times are off
        CP-SAT's 1 ms grid (a varied or mid-run cell), it is the only method that can prove.
        CP-SAT proves first on crews of interchangeable robots with many tasks any of them may
        do (tens of milliseconds, where the search needs seconds)."""
        objective = options.objective

        def exact(end: float, cancel: threading.Event) -> Plan:
            return solve_lanes(c, objective, end, cancel=cancel)

        return AutoSolver._portfolio(c, problem, options, t0, exact)


class _Merged:
    """Progress of two searches running at once, told on as one: per phase, the least best
    value and the greatest bound either has reported, when one of them improves."""

    def __init__(self, report: ProgressCallback, t0: float) -> None:
        self.report = report
        self.t0 = t0
        self.lock = threading.Lock()
        self.seen: dict[str, tuple[float, float]] = {}

    def __call__(self, p: Progress) -> None:
        with self.lock:
            best, bound = self.seen.get(p.phase, (math.inf, -math.inf))
            if not (p.best < best or p.bound > bound):
                return
            best, bound = min(best, p.best), max(bound, p.bound)
            self.seen[p.phase] = (best, bound)
            self.report(Progress(p.phase, best, bound, time.perf_counter() - self.t0))


def _cpsat_workers(options: SolveOptions) -> int:
    """CP-SAT's workers: ``options.threads``, else :data:`CPSAT_WORKERS` within the cores."""
    return options.threads or min(CPSAT_WORKERS, os.cpu_count() or 1)


def _combined(best: Plan, chosen: list[str], bounds: list[float], objective: Objective) -> Plan:
    """The best plan with the best of the methods' lower bounds: a plan meeting another
    method's bound is proven, except under the lexicographic objective, whose bounds are on the
    effort alone."""
    info = {**best.info, "auto": chosen}
    if not bounds:
        return replace(best, info=info)
    bound = max(bounds)
    cost = best.cost
    assert cost is not None
    met = close(bound, cost) or bound > cost
    lex = objective.kind is ObjectiveKind.LEXICOGRAPHIC
    status = ProofStatus.OPTIMAL if met and not lex else ProofStatus.FEASIBLE
    return replace(best, status=status, bound=min(bound, cost), info=info)


def _pick(best: Plan, plan: Plan, chosen: list[str], name: str) -> tuple[Plan, list[str]]:
    """The better of two plans by objective key, and the list of solvers that improved."""
    assert best.terms is not None and plan.terms is not None
    key_new, key_old = plan.objective.key(plan.terms), best.objective.key(best.terms)
    if better(key_new, key_old) or plans_equal_cost(plan, best):
        return plan, [*chosen, name]
    return best, chosen
