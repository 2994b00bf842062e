"""OR-Tools CP-SAT model of the problem.

Variables: a start and an end per task; per allowed mode a presence literal (exactly one per
task) and an optional fixed-size interval. Constraints: ``NoOverlap`` per agent over the intervals
of the modes it takes part in (a joint task's interval is in both lanes), precedence
``end <= start``, release and agent-ready times as lower bounds on the starts. Zero-duration
intervals are invisible to ``NoOverlap``, so each zero-duration option also gets an explicit
"before or after" disjunction with every other option of its lanes: the decoder keeps them in the
lane order too.

Transitions: when the objective involves effort and an agent has non-zero transition efforts, its
lane gets an ``AddCircuit`` over a depot node and one node per task (a task outside the lane, i.e.
in a mode without the agent, loops on itself); an arc ``i -> j`` means ``j`` directly follows
``i`` and forces ``start_j >= end_i``; its literal carries the transition effort. Arcs into an
ancestor are not created. Above :data:`CIRCUIT_MAX_TASKS` tasks the circuits are left out (the
model would need ``n^2`` literals): the plan's reported cost still includes the transitions, but
it is then only HEURISTIC.

Scaling: CP-SAT works on integers. Times (durations, releases, ready times) are multiplied by the
smallest power of ten up to ``10^3`` that makes them all integral, efforts likewise by their own;
values that are not integral even at ``10^3`` are rounded, and the model is then an approximation:
a plan it proves optimal is reported as HEURISTIC. The weighted objective uses the floating-point
weights on the scaled terms; the lexicographic one solves for effort, then fixes it and minimises
the makespan (two solves sharing the time limit).

Whatever the model's solution, the returned plan is its (start, end, lane position) order with its
modes re-decoded by :func:`~hatp.planning.plan.decode`, so times and costs are exact and consistent
and never worse than the model's.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, cast

from ortools.sat.python import cp_model

from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan, ProofStatus, decode
from hatp.planning.problem import Agent, SchedulingProblem
from hatp.planning.solvers._core import (
    Compiled,
    apart_first,
    compile_problem,
    interchangeable,
    make_plan,
)
from hatp.planning.solvers.base import Progress, ProgressCallback, SolveOptions, Solver
from hatp.planning.solvers.greedy import greedy_schedule

CIRCUIT_MAX_TASKS = 150
"""Largest instance whose transition efforts are modelled with circuits."""

_MAX_DECIMALS = 3

_HINT_SHARE = 0.1
"""Share of the budget after which no further priority rule runs for the default hint."""


def _scale(values: Sequence[float]) -> tuple[int, bool]:
    """Smallest ``10^d`` (``d <= 3``) making every value integral, and whether one exists."""
    for d in range(_MAX_DECIMALS + 1):
        f = 10**d
        if all(abs(v * f - round(v * f)) <= 1e-9 * max(1.0, abs(v * f)) for v in values):
            return f, True
    return 10**_MAX_DECIMALS, False


@dataclass
class _Model:
    """The CP-SAT model and the handles needed to read a solution."""

    model: cp_model.CpModel
    start: list[cp_model.IntVar]
    end: list[cp_model.IntVar]
    lits: list[dict[int, cp_model.IntVar]]
    arcs: dict[Agent, dict[tuple[int, int], cp_model.IntVar]]
    effort: cp_model.LinearExpr
    makespan: cp_model.IntVar
    time_scale: int
    effort_scale: int
    exact: bool
    compiled: Compiled
    interchangeable: tuple[tuple[int, ...], ...]
    """The classes of interchangeable lanes whose symmetry the model breaks."""


def _build(c: Compiled, objective: Objective) -> _Model:
    """The model without an objective."""
    p = c.problem
    n = c.n
    times = [o[1] for opts in c.options for o in opts]
    times += [*c.release, *c.ready, p.start]
    ts, t_exact = _scale(times)
    efforts = [o[2] for opts in c.options for o in opts]
    efforts += [w for lane in c.trans for row in lane for w in row.values()]
    es, e_exact = _scale(efforts)

    def t(x: float) -> int:
        return round(x * ts)

    horizon = t(max((*c.release, *c.ready, p.start))) + sum(
        t(max(o[1] for o in opts)) for opts in c.options
    )
    m = cp_model.CpModel()
    start = [m.new_int_var(t(c.release[k]), horizon, f"s{k}") for k in range(n)]
    end = [m.new_int_var(t(c.release[k]), horizon, f"e{k}") for k in range(n)]
    lits: list[dict[int, cp_model.IntVar]] = []
    lane: dict[Agent, list[tuple[int, int, cp_model.IntVar, Any]]] = {a: [] for a in c.agents}
    effort_terms: list[Any] = []
    for k in range(n):
        mine: dict[int, cp_model.IntVar] = {}
        for code, dur, eff, _, _ in c.options[k]:
            lit = m.new_bool_var(f"x{k}_{c.modes[code].value}")
            mine[code] = lit
            d = t(dur)
            iv = m.new_optional_fixed_size_interval_var(start[k], d, lit, f"i{k}_{code}")
            m.add(end[k] == start[k] + d).only_enforce_if(lit)
            for i in c.lanes_of[code]:
                lane[c.agents[i]].append((k, d, lit, iv))
                m.add(start[k] >= t(c.ready[i])).only_enforce_if(lit)
            effort_terms.append(round(eff * es) * lit)
        m.add_exactly_one(mine.values())
        lits.append(mine)
    for i, j in p.precedence:
        m.add(end[i] <= start[j])
    for entries in lane.values():
        m.add_no_overlap([iv for *_, iv in entries])
        for a, (k, d, lit, _) in enumerate(entries):
            if d:
                continue
            for b, (k2, _, lit2, _) in enumerate(entries):
                if b == a or k2 == k:
                    continue
                before = m.new_bool_var(f"z{k}_{k2}_{a}_{b}")
                m.add(end[k] <= start[k2]).only_enforce_if(before, lit, lit2)
                m.add(end[k2] <= start[k]).only_enforce_if(~before, lit, lit2)
    makespan = m.new_int_var(t(p.start), horizon, "makespan")
    m.add_max_equality(makespan, [*end, t(p.start)])
    # symmetry: of two interchangeable agents a and b, the first task (by index) that one of
    # them does without the other is a's (any plan swapped is as good; apart_first)
    twins = interchangeable(c)
    for a, b in (pair for members in twins for pair in itertools.pairwise(members)):
        seen: Any = 0  # whether an earlier task used a without b
        for k in range(n):
            only_a = [lit for code, lit in lits[k].items() if _apart(c, code, a, b)]
            only_b = [lit for code, lit in lits[k].items() if _apart(c, code, b, a)]
            if only_b:
                m.add(sum(only_b) <= seen)
            if only_a:
                now = m.new_bool_var(f"apart{a}_{b}_{k}")
                m.add(now >= seen)
                m.add(now <= seen + sum(only_a))
                for lit in only_a:
                    m.add_implication(lit, now)
                seen = now
    # redundant: each lane's work fits between its ready time and the makespan; this gives the
    # LP relaxation the lanes' load bound (an agent that may stay idle counts from the start)
    for agent, ready in zip(c.agents, c.ready, strict=True):
        forced = any(all(agent in c.modes[o[0]].agents for o in opts) for opts in c.options)
        work = [d * lit for _, d, lit, _ in lane[agent] if d]
        if work:
            m.add(sum(work) <= makespan - t(ready if forced else p.start))
    uses_effort = objective.kind is not ObjectiveKind.MAKESPAN
    arcs: dict[Agent, dict[tuple[int, int], cp_model.IntVar]] = {}
    exact = t_exact and (e_exact or not uses_effort)
    # zero-duration tasks at one instant may sit in any order in time, so the decoding order is
    # modelled too: one rank per task, increasing along precedence and along each lane
    rank: list[cp_model.IntVar] | None = None
    if any(o[1] == 0 for opts in c.options for o in opts):
        rank = [m.new_int_var(0, n - 1, f"rank{k}") for k in range(n)]
        for i, j in p.precedence:
            m.add(rank[j] >= rank[i] + 1)
    for agent, trans in zip(c.agents, c.trans, strict=True):
        if not uses_effort or not any(trans):
            continue
        if n > CIRCUIT_MAX_TASKS:
            exact = False
            continue
        arcs[agent] = _circuit(m, c, agent, lits, start, end, rank)
        for (i, j), lit in arcs[agent].items():
            w = trans[i + 1].get(j, 0.0)
            if w:
                effort_terms.append(round(w * es) * lit)
    effort = cp_model.LinearExpr.sum(effort_terms)
    return _Model(m, start, end, lits, arcs, effort, makespan, ts, es, exact, c, twins)


def _apart(c: Compiled, code: int, a: int, b: int) -> bool:
    """Whether mode ``code`` uses lane ``a`` and not lane ``b``."""
    return a in c.lanes_of[code] and b not in c.lanes_of[code]


def _circuit(
    m: cp_model.CpModel,
    c: Compiled,
    agent: Agent,
    lits: list[dict[int, cp_model.IntVar]],
    start: list[cp_model.IntVar],
    end: list[cp_model.IntVar],
    rank: list[cp_model.IntVar] | None,
) -> dict[tuple[int, int], cp_model.IntVar]:
    """The lane of ``agent`` as a circuit; returns the arc literals keyed ``(i, j)`` with
    ``i = -1`` for the depot (the agent's initial position)."""
    n = c.n
    ancestors = [0] * n
    for k in c.topo:
        for p in c.preds[k]:
            ancestors[k] |= ancestors[p] | 1 << p
    present: list[cp_model.IntVar | None] = []
    for k in range(n):
        inside = [lit for code, lit in lits[k].items() if agent in c.modes[code].agents]
        if not inside:
            present.append(None)
            continue
        pres = m.new_bool_var(f"in_{agent.value}_{k}")
        m.add(sum(inside) == pres)
        present.append(pres)
    arcs: dict[tuple[int, int], cp_model.IntVar] = {}
    triples: list[tuple[int, int, Any]] = []
    empty = m.new_bool_var(f"empty_{agent.value}")
    triples.append((0, 0, empty))
    for k, inside_k in enumerate(present):
        if inside_k is None:
            continue
        m.add_implication(inside_k, ~empty)
        triples.append((k + 1, k + 1, ~inside_k))
        for i in (-1, *range(n)):
            if i == k or (i >= 0 and (present[i] is None or ancestors[i] >> k & 1)):
                continue
            lit = m.new_bool_var(f"a_{agent.value}_{i}_{k}")
            arcs[(i, k)] = lit
            triples.append((i + 1, k + 1, lit))
            if i >= 0:
                m.add(start[k] >= end[i]).only_enforce_if(lit)
                if rank is not None:
                    m.add(rank[k] >= rank[i] + 1).only_enforce_if(lit)
        last = m.new_bool_var(f"last_{agent.value}_{k}")
        triples.append((k + 1, 0, last))
    m.add_circuit(triples)
    return arcs


def _order(c: Compiled, mdl: _Model, solver: cp_model.CpSolver) -> tuple[list[int], list[int]]:
    """The solution's tasks by (start, end) and their mode codes.

    Tasks with the same start and end (zero-duration ones at one instant) are put in an order
    that respects precedence and each lane's circuit order, so that decoding keeps the model's
    lanes.
    """
    times = {k: (solver.value(mdl.start[k]), solver.value(mdl.end[k])) for k in range(c.n)}
    after: dict[int, set[int]] = {k: set() for k in range(c.n)}
    for i, j in c.problem.precedence:
        after[i].add(j)
    for arcs in mdl.arcs.values():
        for (i, j), lit in arcs.items():
            if i >= 0 and solver.boolean_value(lit):
                after[i].add(j)
    groups: dict[tuple[int, int], list[int]] = {}
    for k in range(c.n):
        groups.setdefault(times[k], []).append(k)
    order: list[int] = []
    for key in sorted(groups):
        group = set(groups[key])
        indeg = {k: 0 for k in group}
        for k in group:
            for j in after[k] & group:
                indeg[j] += 1
        ready = sorted(k for k in group if indeg[k] == 0)
        while ready:
            k = ready.pop(0)
            order.append(k)
            for j in sorted(after[k] & group):
                indeg[j] -= 1
                if indeg[j] == 0:
                    ready.append(j)
            ready.sort()
        # a cycle (two joint tasks in opposite lane orders) cannot be decoded as modelled;
        # its tasks go in precedence order
        order += [k for k in c.topo if k in group and indeg[k] > 0]
    modes = [
        next(code for code, lit in mdl.lits[k].items() if solver.boolean_value(lit)) for k in order
    ]
    return order, modes


def decode_order(
    mdl: _Model, order: list[int], modes: list[int]
) -> list[tuple[int, int, int, int]]:
    """``(task, mode code, scaled start, scaled end)`` of decoding ``order`` with ``modes``."""
    c = mdl.compiled
    entries = decode(c.problem, order, [c.modes[m] for m in modes])
    ts = mdl.time_scale
    return [
        (k, m, round(e.start * ts), round(e.end * ts))
        for k, m, e in zip(order, modes, entries, strict=True)
    ]


class _Reporter(cp_model.CpSolverSolutionCallback):
    """Reports each plan CP-SAT finds (its value and the bound then) as a :class:`Progress`."""

    def __init__(self, report: ProgressCallback, phase: str, unit: float) -> None:
        super().__init__()
        self._report = report
        self._phase = phase
        self._unit = unit
        self._t0 = time.perf_counter()

    def on_solution_callback(self) -> None:
        self._report(
            Progress(
                self._phase,
                self.objective_value * self._unit,
                self.best_objective_bound * self._unit,
                time.perf_counter() - self._t0,
            )
        )


class CpSatSolver(Solver):
    """CP-SAT: OPTIMAL when proven, else FEASIBLE with CP-SAT's bound.

    Args:
        hint: A plan of the same problem to warm-start from (its modes and starts).
        lower_bound: A proven lower bound on the objective value (for the lexicographic
            objective: on the effort), e.g. from the exact search. It is added as a constraint,
            so a solution that reaches it is proven optimal at once. Ignored for the weighted
            objective.
    """

    name: ClassVar[str] = "cpsat"

    def __init__(self, hint: Plan | None = None, lower_bound: float | None = None) -> None:
        self.hint = hint
        self.lower_bound = lower_bound
        self._stopped = threading.Event()
        self._lock = threading.Lock()
        self._running: cp_model.CpSolver | None = None

    def stop(self) -> None:
        """End a solve running in another thread now: it returns its best plan so far (the
        portfolio of :mod:`.auto`, once the exact search has proven the optimum). The solver
        stays stopped: a later solve, or phase, returns at once with its hint."""
        with self._lock:
            self._stopped.set()
            if self._running is not None:
                self._running.stop_search()

    def solve(self, problem: SchedulingProblem, options: SolveOptions) -> Plan:
        """Build the model, solve it within ``options.time_limit`` and decode the answer.

        Without a usable hint, the priority rules of :mod:`.greedy` provide one (those that
        start within a tenth of the budget). When
        CP-SAT finds no solution in time, the hint is returned (status HEURISTIC,
        ``info["cp_status"]`` says why).
        """
        deadline = time.perf_counter() + options.time_limit
        c = compile_problem(problem)
        objective = options.objective
        if c.n == 0:
            return make_plan(c, [], [], objective, ProofStatus.OPTIMAL, None, {})
        start = self._hint_order(c)
        if start is None:
            rules_until = time.perf_counter() + _HINT_SHARE * options.time_limit
            _, order, modes, _ = greedy_schedule(c, objective, rules_until)
            start = order, modes
        mdl = _build(c, objective)
        if mdl.interchangeable:
            # the hint as the plan of its swapped twins that the model keeps
            order, modes = start
            by_task = dict(zip(order, modes, strict=True))
            canon = apart_first(c, mdl.interchangeable, [by_task[k] for k in range(c.n)])
            start = order, [canon[k] for k in order]
        self._add_hint(mdl, *start)
        self._add_bound(mdl, objective)
        ts, es = mdl.time_scale, mdl.effort_scale
        kind = objective.kind
        info: dict[str, Any] = {
            "time_scale": ts,
            "effort_scale": es,
            "exact_model": mdl.exact,
            "circuits": sorted(a.value for a in mdl.arcs),
            "workers": max(1, options.threads or 1),
        }
        if kind is ObjectiveKind.LEXICOGRAPHIC:
            solver, status = self._run(mdl, mdl.effort, options, deadline, "effort", 1.0 / es)
            if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
                return self._fallback(c, start, objective, info, solver, status)
            bound = solver.best_objective_bound / es
            if status == cp_model.OPTIMAL:
                # fix the effort optimum, start from the plan found, minimise the makespan
                best = round(solver.objective_value)
                bound = best / es
                self._hint_from(mdl, solver)
                mdl.model.add(mdl.effort <= best)
                second, status = self._run(
                    mdl, mdl.makespan, options, deadline, "makespan", 1.0 / ts
                )
                if status in (cp_model.OPTIMAL, cp_model.FEASIBLE):
                    solver = second
                else:
                    status = cp_model.FEASIBLE
        else:
            if kind is ObjectiveKind.MAKESPAN:
                expr: Any = mdl.makespan
                unit = 1.0 / ts
            elif kind is ObjectiveKind.EFFORT:
                expr, unit = mdl.effort, 1.0 / es
            else:
                expr = (objective.effort_weight / es) * mdl.effort + (
                    objective.makespan_weight / ts
                ) * mdl.makespan
                unit = 1.0
            solver, status = self._run(mdl, expr, options, deadline, kind.value, unit)
            if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
                return self._fallback(c, start, objective, info, solver, status)
            bound = solver.best_objective_bound * unit
        order, modes = _order(c, mdl, solver)
        info["cp_status"] = solver.status_name(status)
        info["wall_time"] = solver.wall_time
        if not mdl.exact:
            return make_plan(c, order, modes, objective, ProofStatus.HEURISTIC, None, info)
        st = ProofStatus.OPTIMAL if status == cp_model.OPTIMAL else ProofStatus.FEASIBLE
        # integer model: its bound rounds up to the scaled grid, minus rounding of the weights
        return make_plan(c, order, modes, objective, st, bound - 1e-9 * max(1.0, abs(bound)), info)

    def _run(
        self,
        mdl: _Model,
        expr: Any,
        options: SolveOptions,
        deadline: float,
        phase: str,
        unit: float,
    ) -> tuple[cp_model.CpSolver, Any]:
        """Minimise ``expr`` until ``deadline``; each new plan is reported to
        ``options.progress`` (values times ``unit``: the objective's units), labelled ``phase``."""
        mdl.model.minimize(expr)
        solver = cp_model.CpSolver()
        params = solver.parameters
        params.max_time_in_seconds = max(0.01, deadline - time.perf_counter())
        params.num_workers = max(1, options.threads or 1)
        params.random_seed = options.seed
        with self._lock:
            if self._stopped.is_set():
                # stopped between phases: this one returns at once with its hint
                params.max_time_in_seconds = 0.0
            self._running = solver
        try:
            if options.progress is None:
                return solver, solver.solve(mdl.model)
            reporter = _Reporter(options.progress, phase, unit)
            return solver, solver.solve(mdl.model, reporter)
        finally:
            with self._lock:
                self._running = None

    def _hint_order(self, c: Compiled) -> tuple[list[int], list[int]] | None:
        """Order and mode codes of ``self.hint``; None when it is not a plan of this problem."""
        if self.hint is None:
            return None
        code = {mode: i for i, mode in enumerate(c.modes)}
        order, modes = [], []
        for t in self.hint.tasks:
            k = c.problem.index.get(t.task)
            m = code.get(t.mode)
            if k is None or m is None or all(o[0] != m for o in c.options[k]):
                return None
            order.append(k)
            modes.append(m)
        if sorted(order) != list(range(c.n)):
            return None
        position = {k: i for i, k in enumerate(order)}
        if any(position[i] > position[j] for i, j in c.problem.precedence):
            return None
        return order, modes

    @staticmethod
    def _add_hint(mdl: _Model, order: list[int], modes: list[int]) -> None:
        """Warm start from the decoding of ``order`` with ``modes``."""
        entries = decode_order(mdl, order, modes)
        for k, m, start, end in entries:
            for code, lit in mdl.lits[k].items():
                mdl.model.add_hint(lit, code == m)
            mdl.model.add_hint(mdl.start[k], start)
            mdl.model.add_hint(mdl.end[k], end)

    @staticmethod
    def _fallback(
        c: Compiled,
        start: tuple[list[int], list[int]],
        objective: Objective,
        info: dict[str, Any],
        solver: cp_model.CpSolver,
        status: Any,
    ) -> Plan:
        """The hint as the answer when CP-SAT found nothing in time."""
        info = {**info, "cp_status": solver.status_name(status), "fallback": "hint"}
        return make_plan(c, *start, objective, ProofStatus.HEURISTIC, None, info)

    def _add_bound(self, mdl: _Model, objective: Objective) -> None:
        """Constrain the objective to ``self.lower_bound`` or more, on the scaled grid."""
        lb = self.lower_bound
        if lb is None or not math.isfinite(lb) or objective.kind is ObjectiveKind.WEIGHTED:
            return
        if objective.kind is ObjectiveKind.MAKESPAN:
            mdl.model.add(mdl.makespan >= math.ceil(lb * mdl.time_scale - 1e-6))
        else:
            mdl.model.add(mdl.effort >= math.ceil(lb * mdl.effort_scale - 1e-6))

    @staticmethod
    def _hint_from(mdl: _Model, solver: cp_model.CpSolver) -> None:
        """Replace the hint by ``solver``'s solution."""
        cast(Any, mdl.model).clear_hints()  # untyped in ortools' stubs
        for var in (*mdl.start, *mdl.end):
            mdl.model.add_hint(var, solver.value(var))
        for lits in mdl.lits:
            for lit in lits.values():
                mdl.model.add_hint(lit, solver.boolean_value(lit))
