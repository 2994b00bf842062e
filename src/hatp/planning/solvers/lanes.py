"""Proven-optimal planning for crews of any size: dynamic programming over order ideals.

The exact search of :mod:`.exact` is written for two lanes (its bounds and state layout are the
human's and the robot's). This is its general form for a crew of any number of agents, with
the same foundations and fewer refinements:

* **State.** After the tasks of an order ideal ``S`` (a bitmask) are decoded as
  :func:`~hatp.planning.plan.decode` does, what the rest depends on is each lane's free time
  and last task (for transitions), the end times of the frontier (tasks of ``S`` with a
  successor outside it), the effort so far and the makespan so far.
* **Dominance.** Among states with the same ``S`` and last tasks, one no greater in effort,
  makespan, every free time and every frontier end leads to a plan at least as good from every
  continuation (start times are maxima of those; efforts do not depend on times), so the other
  is dropped. Without transitions the last tasks are left out of the key; under the makespan
  objective, efforts and last tasks are.
* **Twins.** Interchangeable tasks (the same options, release, predecessors and successors,
  no transition) are appended in index order only: swapping two changes no time or effort.
* **Bounds.** Against the incumbent (the priority rules of :mod:`.greedy`), a state is dropped
  when its effort so far plus each remaining task's cheapest signed effort (transitions are
  never negative) cannot beat it, or, where the makespan counts, when its makespan bound (the
  makespan so far; a frontier end or a ready task's earliest start plus the longest remaining
  path of shortest durations behind it) cannot.

The layers are searched breadth first (``|S| = 0, 1, ..., n``); every (order, modes) decoding is
reachable, so the result equals :mod:`.enumerate`'s. Past the deadline the incumbent is
returned with status FEASIBLE and the smallest bound of the states still open.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan, ProofStatus
from hatp.planning.problem import INITIAL
from hatp.planning.solvers._core import (
    Compiled,
    better,
    close,
    evaluate,
    make_plan,
    objective_key,
    uses_effort,
    within_effort,
)
from hatp.planning.solvers.greedy import greedy_schedule

_CHECK_EVERY = 256
"""States expanded between two looks at the clock."""


@dataclass
class _State:
    """A partial decoding: see the module docstring."""

    free: tuple[float, ...]
    last: tuple[int, ...]
    ends: tuple[float, ...]
    """End of each task (only those of the frontier are read)."""
    effort: float
    makespan: float
    order: tuple[int, ...]
    modes: tuple[int, ...]

    def dominates(self, other: _State, frontier: list[int], efforts: bool, timed: bool) -> bool:
        """No worse than ``other`` in everything the rest of the decoding depends on.

        A frontier end counts from the earliest free lane on: nothing starts before that, so
        an earlier end can delay nothing either."""
        if efforts and self.effort > other.effort and not close(self.effort, other.effort):
            return False
        if not timed:
            return True
        if self.makespan > other.makespan:
            return False
        if any(a > b for a, b in zip(self.free, other.free, strict=True)):
            return False
        mine, theirs = min(self.free), min(other.free)
        return all(max(self.ends[k], mine) <= max(other.ends[k], theirs) for k in frontier)


_Best = tuple[tuple[float, float], tuple[int, ...], tuple[int, ...]]
"""``(objective key, order, mode codes)`` of the incumbent."""


class _OutOfTime(Exception):
    """The deadline passed; carries the smallest bound of the states still open."""

    def __init__(self, bound: float) -> None:
        super().__init__("out of time")
        self.bound = bound


def solve_lanes(
    c: Compiled,
    objective: Objective,
    deadline: float,
    start: tuple[Sequence[int], Sequence[int]] | None = None,
    effort_optimum: float | None = None,
) -> Plan:
    """The exact search for any crew (see the module docstring); ``start``: an (order, mode
    codes) pair to begin from when it beats the priority rules (another solver's plan);
    ``effort_optimum``: for the lexicographic objective, the effort optimum when it is already
    proven (its first phase is then skipped).

    The lexicographic objective is searched in two phases, as :mod:`.exact` does: the effort
    optimum first, with the time-free search, then the makespan among plans of that effort,
    whose effort bound then prunes every state that cannot reach it.
    """
    key, order, modes, rule = greedy_schedule(c, objective, deadline)
    best: _Best = (key, tuple(order), tuple(modes))
    if start is not None:
        given = objective_key(objective, *evaluate(c, start[0], start[1]))
        if better(given, key):
            best, rule = (given, tuple(start[0]), tuple(start[1])), "given"
    stats = [0, 0]
    try:
        if objective.kind is ObjectiveKind.LEXICOGRAPHIC:
            if effort_optimum is None:
                effort = Objective(ObjectiveKind.EFFORT)
                incumbent: _Best = ((best[0][0], 0.0), best[1], best[2])
                _, eo, em = _search(c, effort, deadline, incumbent, stats)
                e_star, mk = evaluate(c, eo, em)
                first: _Best = ((e_star, mk), eo, em)
                if better(first[0], best[0]):
                    best = first
            else:
                e_star = effort_optimum
            c = within_effort(c, e_star)
        best = _search(c, objective, deadline, best, stats)
    except _OutOfTime as out:
        return _plan(c, objective, best, ProofStatus.FEASIBLE, out.bound, stats, rule)
    return _plan(c, objective, best, ProofStatus.OPTIMAL, None, stats, rule)


def _search(
    c: Compiled, objective: Objective, deadline: float, best: _Best, stats: list[int]
) -> _Best:
    """Breadth first over the layers of order ideals; the best complete decoding.

    Raises:
        _OutOfTime: past ``deadline``.
    """
    efforts = uses_effort(objective)
    # lexicographic and weighted: the makespan counts, so times matter too
    timed = objective.kind is not ObjectiveKind.EFFORT and not (
        objective.kind is ObjectiveKind.WEIGHTED and objective.makespan_weight == 0.0
    )
    # only the lanes whose last task changes a transition effort need it in the state
    tlanes = [i for i, lane in enumerate(c.trans) if efforts and any(lane)]
    cheapest = [min(o[2] for o in opts) for opts in c.options]
    lanes = len(c.ready)
    root = _State(tuple(c.ready), (INITIAL,) * lanes, (0.0,) * c.n, 0.0, c.problem.start, (), ())
    layer: dict[tuple[int, tuple[int, ...]], list[_State]] = {(0, ()): [root]}
    full = (1 << c.n) - 1
    twins = _twins(c)

    # per task: the shortest time it keeps lanes busy (duration x agents), the lanes every
    # option of it uses, and its shortest duration
    work = [min(o[1] * len(c.lanes_of[o[0]]) for o in opts) for opts in c.options]
    forced = [set.intersection(*(set(c.lanes_of[o[0]]) for o in opts)) for opts in c.options]

    def bound(done: int, s: _State) -> tuple[float, float]:
        rest = [k for k in range(c.n) if not done >> k & 1]
        effort = s.effort + sum(cheapest[k] for k in rest)
        mk = s.makespan
        if timed:
            # the lanes' work: what must go on each lane, and all of it shared out
            load = list(s.free)
            for k in rest:
                for lane in forced[k]:
                    load[lane] += c.min_dur[k]
            mk = max(mk, *load, (sum(s.free) + sum(work[k] for k in rest)) / lanes)
            for k in rest:
                if c.pred_mask[k] & ~done:
                    continue  # not ready: the path behind a ready ancestor covers it
                base = max([c.release[k], *(s.ends[p] for p in c.preds[k])])
                first = min(
                    max(base, *(s.free[lane] for lane in c.lanes_of[o[0]])) for o in c.options[k]
                )
                mk = max(mk, first + c.tail[k])
        return effort, mk

    for _ in range(c.n):
        nxt: dict[tuple[int, tuple[int, ...]], list[_State]] = {}
        for (done, _), states in layer.items():
            for s in states:
                stats[0] += 1
                if stats[0] % _CHECK_EVERY == 0 and time.perf_counter() > deadline:
                    raise _OutOfTime(
                        min(
                            (
                                objective_key(objective, *bound(d, x))[0]
                                for (d, _), xs in layer.items()
                                for x in xs
                            ),
                            default=math.inf,
                        )
                    )
                for k in range(c.n):
                    if done >> k & 1 or (c.pred_mask[k] | twins[k]) & ~done:
                        continue
                    base = max([c.release[k], *(s.ends[p] for p in c.preds[k])])
                    d2 = done | 1 << k
                    frontier = [j for j in range(c.n) if d2 >> j & 1 and c.succ_mask[j] & ~d2]
                    for m, dur, eff, _, _ in c.options[k]:
                        used = c.lanes_of[m]
                        start = base
                        for lane in used:
                            start = max(start, s.free[lane])
                            if lane in tlanes:
                                eff += c.trans[lane][s.last[lane] + 1].get(k, 0.0)
                        fin = start + dur
                        last = tuple(k if i in used else x for i, x in enumerate(s.last))
                        child = _State(
                            tuple(fin if i in used else f for i, f in enumerate(s.free)),
                            last,
                            (*s.ends[:k], fin, *s.ends[k + 1 :]),
                            s.effort + eff,
                            max(s.makespan, fin),
                            (*s.order, k),
                            (*s.modes, m),
                        )
                        stats[1] += 1
                        if d2 == full:
                            ck = objective_key(objective, child.effort, child.makespan)
                            if better(ck, best[0]):
                                best = (ck, child.order, child.modes)
                            continue
                        # a state that cannot beat the incumbent goes (a tie is no better)
                        if not better(objective_key(objective, *bound(d2, child)), best[0]):
                            continue
                        group = nxt.setdefault((d2, tuple(last[i] for i in tlanes)), [])
                        if any(o.dominates(child, frontier, efforts, timed) for o in group):
                            continue
                        group[:] = [
                            o for o in group if not child.dominates(o, frontier, efforts, timed)
                        ]
                        group.append(child)
        layer = nxt
        if not layer:
            break
    return best


def _twins(c: Compiled) -> list[int]:
    """Per task, the bitmask of the interchangeable tasks before it: the same options,
    release, predecessors and successors, and no transition to or from any of them. Swapping
    two such tasks in a decoding changes no time and no effort, so they are appended in index
    order only (the screws of a plate: 6! orders become one)."""
    touched = {k for lane in c.trans for i, row in enumerate(lane) for j in row for k in (i - 1, j)}
    seen: dict[tuple[Any, ...], int] = {}
    out = [0] * c.n
    for k in range(c.n):
        if k in touched:
            continue
        sig = (c.options[k], c.release[k], c.pred_mask[k], c.succ_mask[k])
        out[k] = seen.get(sig, 0)
        seen[sig] = out[k] | 1 << k
    return out


def _plan(
    c: Compiled,
    objective: Objective,
    best: _Best,
    status: ProofStatus,
    bound: float | None,
    stats: list[int],
    rule: str,
) -> Plan:
    info: dict[str, Any] = {"expanded": stats[0], "generated": stats[1], "greedy_rule": rule}
    if status is not ProofStatus.OPTIMAL:
        info["stop"] = "time"
    return make_plan(c, list(best[1]), list(best[2]), objective, status, bound, info)
