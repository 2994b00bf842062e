"""List scheduling by priority rules: a valid plan in microseconds to milliseconds.

Serial schedule generation: at each step every (ready task, allowed mode) pair is scored by a
rule and the best pair is appended to the order. Several rules run and the plan with the best
objective key is kept. The schedule is always valid, with no optimality claim; the other solvers
use it as their first incumbent.
"""

from __future__ import annotations

import time
from typing import ClassVar

from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan, ProofStatus
from hatp.planning.problem import INITIAL, SchedulingProblem
from hatp.planning.solvers._core import (
    Compiled,
    better,
    compile_problem,
    make_plan,
    objective_key,
    uses_effort,
)
from hatp.planning.solvers.base import SolveOptions, Solver

_FINISH, _START, _TAIL, _EFFORT, _EFFORT_TAIL, _WEIGHTED = range(6)

_RULES = {
    # earliest finish: packs both lanes tightly, the longer remaining path breaks ties
    "finish": _FINISH,
    # non-delay with longest remaining path first: the classic makespan rule
    "start": _START,
    # critical path first, each task in its fastest mode given the lanes
    "tail": _TAIL,
    # cheapest increment of Eq. (1) (mode effort + transition), then as early as possible
    "effort": _EFFORT,
    "effort-tail": _EFFORT_TAIL,
    # the weighted objective's increment: effort plus the makespan it adds
    "weighted": _WEIGHTED,
}


def _rules(objective: Objective) -> list[str]:
    """The rules to try, the most promising for ``objective`` first."""
    if objective.kind is ObjectiveKind.MAKESPAN:
        return ["finish", "start", "tail", "effort"]
    if objective.kind is ObjectiveKind.WEIGHTED:
        return ["weighted", "finish", "effort", "start", "tail", "effort-tail"]
    return ["effort", "effort-tail", "finish", "start", "tail"]


def _generate(
    c: Compiled, rule: int, objective: Objective
) -> tuple[list[int], list[int], float, float]:
    """One serial schedule generation pass: ``(order, modes, signed effort, makespan)``.

    Two lanes inline (the hot loop of large instances); a larger crew by :func:`_generate_lanes`.
    """
    if not c.two_lane:
        return _generate_lanes(c, rule, objective)
    q = c.tail
    we, wm = objective.effort_weight, objective.makespan_weight
    indeg = [len(p) for p in c.preds]
    # a ready task's earliest start from its predecessors is fixed once it is ready
    base = {k: c.release[k] for k in range(c.n) if indeg[k] == 0}
    fh, fr, lh, lr = c.ready_h, c.ready_r, INITIAL, INITIAL
    mk = c.problem.start
    effort = 0.0
    order: list[int] = []
    modes: list[int] = []
    trans_h, trans_r = c.trans_h, c.trans_r
    # transitions only move the effort, which the makespan objective ignores
    efforts = uses_effort(objective)
    use_h, use_r = efforts and c.has_trans_h, efforts and c.has_trans_r
    options = c.options
    end = [0.0] * c.n
    for _ in range(c.n):
        best: tuple[float, ...] | None = None
        pick = (0, 0, 0.0, 0.0, False, False)
        for k, b in base.items():
            qk = q[k]
            for m, dur, e, uh, ur in options[k]:
                s = b
                if uh:
                    if fh > s:
                        s = fh
                    if use_h:
                        e += trans_h[lh + 1].get(k, 0.0)
                if ur:
                    if fr > s:
                        s = fr
                    if use_r:
                        e += trans_r[lr + 1].get(k, 0.0)
                f = s + dur
                if rule == _FINISH:
                    key: tuple[float, ...] = (f, -qk, e)
                elif rule == _START:
                    key = (s, -qk, f, e)
                elif rule == _TAIL:
                    key = (-qk, f, e)
                elif rule == _EFFORT:
                    key = (e, s, -qk, f)
                elif rule == _EFFORT_TAIL:
                    key = (e, -qk, f)
                else:
                    key = (we * e + wm * (f - mk if f > mk else 0.0), s, -qk)
                if best is None or key < best:
                    best, pick = key, (k, m, f, e, uh, ur)
        k, m, fin, e, uh, ur = pick
        order.append(k)
        modes.append(m)
        end[k] = fin
        effort += e
        if fin > mk:
            mk = fin
        if uh:
            fh, lh = fin, k
        if ur:
            fr, lr = fin, k
        del base[k]
        for j in c.succs[k]:
            indeg[j] -= 1
            if indeg[j] == 0:
                base[j] = max(c.release[j], *(end[p] for p in c.preds[j]))
    return order, modes, effort, mk


def _key(
    rule: int, s: float, f: float, e: float, qk: float, we: float, wm: float, mk: float
) -> tuple[float, ...]:
    """The priority of a candidate (smaller first), as :func:`_generate` computes it inline:
    there, on the draping cell, a call per candidate made a pass 7 % slower (46.8 against
    50.1 us, best of 5 x 2000 passes), so the two-lane hot loop keeps its own copy."""
    if rule == _FINISH:
        return (f, -qk, e)
    if rule == _START:
        return (s, -qk, f, e)
    if rule == _TAIL:
        return (-qk, f, e)
    if rule == _EFFORT:
        return (e, s, -qk, f)
    if rule == _EFFORT_TAIL:
        return (e, -qk, f)
    return (we * e + wm * (f - mk if f > mk else 0.0), s, -qk)


def _generate_lanes(
    c: Compiled, rule: int, objective: Objective
) -> tuple[list[int], list[int], float, float]:
    """:func:`_generate` for any number of lanes."""
    we, wm = objective.effort_weight, objective.makespan_weight
    indeg = [len(p) for p in c.preds]
    base = {k: c.release[k] for k in range(c.n) if indeg[k] == 0}
    free, last = list(c.ready), [INITIAL] * len(c.ready)
    efforts = uses_effort(objective)
    mk, effort = c.problem.start, 0.0
    order: list[int] = []
    modes: list[int] = []
    end = [0.0] * c.n
    for _ in range(c.n):
        best: tuple[float, ...] | None = None
        pick = (0, 0, 0.0, 0.0)
        for k, b in base.items():
            for m, dur, e, _, _ in c.options[k]:
                s = b
                for lane in c.lanes_of[m]:
                    s = max(s, free[lane])
                    if efforts:
                        e += c.trans[lane][last[lane] + 1].get(k, 0.0)
                key = _key(rule, s, s + dur, e, c.tail[k], we, wm, mk)
                if best is None or key < best:
                    best, pick = key, (k, m, s + dur, e)
        k, m, fin, e = pick
        order.append(k)
        modes.append(m)
        end[k] = fin
        effort += e
        mk = max(mk, fin)
        for lane in c.lanes_of[m]:
            free[lane], last[lane] = fin, k
        del base[k]
        for j in c.succs[k]:
            indeg[j] -= 1
            if indeg[j] == 0:
                base[j] = max(c.release[j], *(end[p] for p in c.preds[j]))
    return order, modes, effort, mk


def greedy_schedule(
    c: Compiled,
    objective: Objective,
    deadline: float | None = None,
    bound: tuple[float, float] | None = None,
    gap: float = 0.0,
) -> tuple[tuple[float, float], list[int], list[int], str]:
    """Run the rules (at least one, the rest while before ``deadline``) and keep the best.

    Args:
        c: The problem.
        objective: What the plans are compared by.
        deadline: No further rule starts after it.
        bound: A lower bound on the objective key: once a rule reaches it, the rest are skipped.
        gap: Skip the rest as well once the first part of the best key is within this relative
            gap of the bound's.

    Returns:
        ``(objective key, order, mode codes, rule name)`` of the best schedule.
    """
    best: tuple[tuple[float, float], list[int], list[int], str] | None = None
    for name in _rules(objective):
        if best is not None and (
            (deadline is not None and time.perf_counter() > deadline)
            or (bound is not None and not better(bound, best[0]))
            or (
                gap > 0.0
                and bound is not None
                and best[0][0] - bound[0] <= gap * max(abs(best[0][0]), 1e-9)
            )
        ):
            break
        order, modes, effort, mk = _generate(c, _RULES[name], objective)
        key = objective_key(objective, effort, mk)
        if best is None or better(key, best[0]):
            best = (key, order, modes, name)
    assert best is not None
    return best


class GreedySolver(Solver):
    """Priority-rule list scheduling; status HEURISTIC."""

    name: ClassVar[str] = "greedy"

    def solve(self, problem: SchedulingProblem, options: SolveOptions) -> Plan:
        """The best plan of the priority rules."""
        deadline = time.perf_counter() + options.time_limit
        c = compile_problem(problem, options.objective)
        _, order, modes, rule = greedy_schedule(c, options.objective, deadline)
        return make_plan(
            c, order, modes, options.objective, ProofStatus.HEURISTIC, None, {"rule": rule}
        )
