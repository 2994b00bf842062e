"""The reference paper's method: try every topological order with every mode assignment.

A depth-first search walks all topological orders of the DAG; at each step it tries every allowed
mode of the appended task. Each leaf is one (order, modes) pair, decoded as
:func:`~hatp.planning.plan.decode` does and costed; the argmin under the objective is returned.
The decoding is incremental (a prefix shared by many leaves is decoded once) but each leaf's
schedule and cost are exactly those of decoding it from scratch. The number of leaves grows like
``n! * 3^n``, hence the size limit: this solver is the ground truth the fast solvers are tested
against, not a planner for real cells.
"""

from __future__ import annotations

import time
from typing import ClassVar

from hatp.errors import PlanningError
from hatp.planning.plan import Plan, ProofStatus
from hatp.planning.problem import INITIAL, SchedulingProblem
from hatp.planning.solvers._core import better, compile_problem, make_plan, objective_key
from hatp.planning.solvers.base import SolveOptions, Solver

_CHECK_EVERY = 4096
"""Leaves between two looks at the clock."""


class EnumerateSolver(Solver):
    """Exhaustive search over topological orders x mode assignments (the paper's planner).

    Refuses instances above ``options.max_tasks`` tasks (default :attr:`DEFAULT_MAX_TASKS`).
    When the time limit runs out first it returns the best plan seen with status HEURISTIC and
    ``info["complete"] = False``.
    """

    name: ClassVar[str] = "enumerate"
    DEFAULT_MAX_TASKS: ClassVar[int] = 10
    """Largest instance tried by default: a chain of 10 tasks is instant, 10 independent
    3-mode tasks are 10! * 3^10 ~ 2e11 leaves."""

    def solve(self, problem: SchedulingProblem, options: SolveOptions) -> Plan:
        """Enumerate and return the best plan.

        Raises:
            PlanningError: more tasks than ``options.max_tasks``.
        """
        limit = options.max_tasks if options.max_tasks is not None else self.DEFAULT_MAX_TASKS
        n = len(problem)
        if n > limit:
            raise PlanningError(
                f"enumerate tries every topological order and mode assignment; {problem.name!r} "
                f"has {n} tasks, above its limit of {limit} (raise SolveOptions.max_tasks, "
                "hatp plan --max-tasks, or use 'exact')"
            )
        c = compile_problem(problem)
        objective = options.objective
        deadline = time.perf_counter() + options.time_limit
        full = (1 << n) - 1
        order: list[int] = []
        modes: list[int] = []
        end = [0.0] * n
        best_key: tuple[float, float] | None = None
        best: tuple[list[int], list[int]] = ([], [])
        leaves = 0
        complete = True

        def leaf(eff: float, mk: float) -> bool:
            """A complete decoding; False once the clock has run out."""
            nonlocal best_key, best, leaves, complete
            leaves += 1
            key = objective_key(objective, eff, mk)
            if best_key is None or better(key, best_key):
                best_key, best = key, (order.copy(), modes.copy())
            if leaves % _CHECK_EVERY == 0 and time.perf_counter() > deadline:
                complete = False
                return False
            return True

        # Two lanes with their state in arguments: the general form below, which sets and
        # restores lists of lanes, made this enumeration 25 % slower (draping_instance(2),
        # 25 920 leaves: 117-146 ms against 153-163, best of 7, alternate runs).
        def dfs2(done: int, fh: float, fr: float, lh: int, lr: int, eff: float, mk: float) -> bool:
            """Extend the prefix (two lanes); False once the clock has run out."""
            if done == full:
                return leaf(eff, mk)
            for k in range(n):
                if done >> k & 1 or c.pred_mask[k] & ~done:
                    continue
                base = c.release[k]
                for p in c.preds[k]:
                    base = max(base, end[p])
                for m, dur, e, uh, ur in c.options[k]:
                    start = base
                    if uh:
                        start = max(start, fh)
                        e += c.trans_h[lh + 1].get(k, 0.0)
                    if ur:
                        start = max(start, fr)
                        e += c.trans_r[lr + 1].get(k, 0.0)
                    fin = start + dur
                    end[k] = fin
                    order.append(k)
                    modes.append(m)
                    going = dfs2(
                        done | 1 << k,
                        fin if uh else fh,
                        fin if ur else fr,
                        k if uh else lh,
                        k if ur else lr,
                        eff + e,
                        max(mk, fin),
                    )
                    order.pop()
                    modes.pop()
                    if not going:
                        return False
            return True

        # any number of lanes: each lane's free time and last task, set for a child and put
        # back after it
        free = list(c.ready)
        last = [INITIAL] * len(free)

        def dfs(done: int, eff: float, mk: float) -> bool:
            """Extend the prefix (any crew); False once the clock has run out."""
            if done == full:
                return leaf(eff, mk)
            for k in range(n):
                if done >> k & 1 or c.pred_mask[k] & ~done:
                    continue
                base = c.release[k]
                for p in c.preds[k]:
                    base = max(base, end[p])
                for m, dur, e, _, _ in c.options[k]:
                    start = base
                    lanes = c.lanes_of[m]
                    for lane in lanes:
                        start = max(start, free[lane])
                        e += c.trans[lane][last[lane] + 1].get(k, 0.0)
                    fin = start + dur
                    end[k] = fin
                    saved = [(free[lane], last[lane]) for lane in lanes]
                    for lane in lanes:
                        free[lane], last[lane] = fin, k
                    order.append(k)
                    modes.append(m)
                    going = dfs(done | 1 << k, eff + e, max(mk, fin))
                    order.pop()
                    modes.pop()
                    for lane, (f, x) in zip(lanes, saved, strict=True):
                        free[lane], last[lane] = f, x
                    if not going:
                        return False
            return True

        if c.two_lane:
            dfs2(0, c.ready_h, c.ready_r, INITIAL, INITIAL, 0.0, problem.start)
        else:
            dfs(0, 0.0, problem.start)
        status = ProofStatus.OPTIMAL if complete else ProofStatus.HEURISTIC
        return make_plan(
            c, *best, objective, status, None, {"leaves": leaves, "complete": complete}
        )
