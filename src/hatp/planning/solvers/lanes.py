"""Proven-optimal planning for crews of any size: best-first search over order ideals.

The exact search of :mod:`.exact` is written for two lanes (its bounds and state layout are the
human's and the robot's). This is its general form for a crew of any number of agents, with
the same foundations and fewer refinements:

* **State.** After the tasks of an order ideal ``S`` (a bitmask) are decoded as
  :func:`~hatp.planning.plan.decode` does, what the rest depends on is each lane's free time,
  the class of its last task (last tasks whose transition rows agree are one class), for each
  task outside ``S`` with a predecessor in it the latest end of those predecessors (it starts
  after all of them; from when its lanes can first take it on, as nothing earlier can delay
  it), the effort so far and the makespan so far. A lane's free time is raised to the earliest
  start of any task it may still do (no start changes), so an idle robot's waiting merges.
* **Dominance.** Among states with the same ``S`` and last-task classes, one no greater in
  effort, makespan, every free time and every such end leads to a plan at least as good from
  every continuation (start times are maxima of those; efforts do not depend on times), so the
  other is dropped: six screws one robot drives in any order leave one state. Without
  transitions the classes are left out of the key; under the makespan objective, efforts and
  classes are.
* **Twins.** Interchangeable tasks (the same options, release, predecessors and successors,
  no transition) are appended in index order only: swapping two changes no time or effort.
* **Bounds.** A state is dropped when its bound cannot beat the incumbent (the priority rules
  of :mod:`.greedy`, or a plan given). Effort: the effort so far plus each remaining task's
  cheapest signed effort (transitions are never negative). Makespan, where it counts: the
  largest of the makespan so far, each lane's forced work, all the work shared out over the
  lanes, each remaining task's head (its earliest start by precedence and lanes) plus its
  longest path of shortest durations to the end, and per lane with more than one forced task
  the one-lane bound of those tasks with their heads and tails (:func:`one_lane_bound`). The
  parts are computed cheapest first and stop as soon as one cuts the state.
* **Lexicographic.** The effort optimum first, with the time-free search; then the makespan
  among plans of that effort, where every option that cannot be part of one is gone
  (:func:`~._core.within_effort`) and the bound's effort is the optimum itself: without
  transitions in it, it would stay below the incumbent's, and no state would ever be cut on
  its makespan.

States are expanded best first (least bound first, the first found among equals), until no
open state can beat the incumbent. Every (order, modes) decoding is reachable, so the result equals
:mod:`.enumerate`'s. Past the deadline the incumbent is returned with status FEASIBLE and the
least bound still open.
"""

from __future__ import annotations

import heapq
import itertools
import math
import threading
import time
from collections.abc import Iterator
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
    interchangeable,
    make_plan,
    objective_key,
    relabelled,
    transition_classes,
    uses_effort,
    within_effort,
)
from hatp.planning.solvers.greedy import greedy_schedule

_CHECK_EVERY = 32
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
    order: tuple[int, ...] = ()
    modes: tuple[int, ...] = ()
    rank: Key = (0.0, 0.0)
    """The objective key of its bound."""
    dropped: bool = False
    """Dominated by a state found after it was queued."""
    waits: tuple[float, ...] = ()
    """For each task not done that has a predecessor done, the latest end of those
    predecessors, from when the task's lanes are first free on (see :meth:`_Space.admit`)."""

    def dominates(self, other: _State, efforts: bool, timed: bool) -> bool:
        """No worse than ``other`` (of the same ideal) in everything the rest of the decoding
        depends on."""
        if efforts and self.effort > other.effort and not close(self.effort, other.effort):
            return False
        if not timed:
            return True
        if self.makespan > other.makespan:
            return False
        if any(a > b for a, b in zip(self.free, other.free, strict=True)):
            return False
        return all(a <= b for a, b in zip(self.waits, other.waits, strict=True))


Key = tuple[float, float]

_Best = tuple[Key, tuple[int, ...], tuple[int, ...]]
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
    cancel: threading.Event | None = None,
) -> Plan:
    """The exact search for any crew (see the module docstring); ``cancel``: set by another
    thread to stop the search as at its deadline.

    The lexicographic objective is searched in two phases, as :mod:`.exact` does: the effort
    optimum first, with the time-free search, then the makespan among plans of that effort,
    whose effort bound then prunes every state that cannot reach it.
    """
    key, order, modes, rule = greedy_schedule(c, objective, deadline)
    best: _Best = (key, tuple(order), tuple(modes))
    stats = [0, 0]
    try:
        if objective.kind is ObjectiveKind.LEXICOGRAPHIC:
            effort = Objective(ObjectiveKind.EFFORT)
            incumbent: _Best = ((best[0][0], 0.0), best[1], best[2])
            _, eo, em = _search(_Space(c, effort, -math.inf), deadline, incumbent, stats, cancel)
            e_star, mk = evaluate(c, eo, em)
            first: _Best = ((e_star, mk), eo, em)
            if better(first[0], best[0]):
                best = first
            # no plan is below the proven optimum: the bound's effort (without transitions)
            # would stay below the incumbent's, and the makespans would never be compared
            c = within_effort(c, e_star)
            best = _search(_Space(c, objective, e_star), deadline, best, stats, cancel)
        else:
            best = _search(_Space(c, objective, -math.inf), deadline, best, stats, cancel)
    except _OutOfTime as out:
        return _plan(c, objective, best, ProofStatus.FEASIBLE, out.bound, stats, rule)
    return _plan(c, objective, best, ProofStatus.OPTIMAL, None, stats, rule)


_Ideal = tuple[list[tuple[int, tuple[int, ...]]], list[int], list[int]]
"""Of an ideal: each task not done with a predecessor done, with those predecessors; the ready
tasks; the lanes some task not yet ready may use."""


class _Space:
    """What the search of one solve works with, computed once: bounds and children of states."""

    def __init__(self, c: Compiled, objective: Objective, effort_optimum: float) -> None:
        self.c = c
        self.objective = objective
        self.efforts = uses_effort(objective)
        # lexicographic and weighted: the makespan counts, so times matter too
        self.timed = objective.kind is not ObjectiveKind.EFFORT and not (
            objective.kind is ObjectiveKind.WEIGHTED and objective.makespan_weight == 0.0
        )
        # only the lanes whose last task changes a transition effort need it in the state
        self.tlanes = [i for i, lane in enumerate(c.trans) if self.efforts and any(lane)]
        # per lane, each last task's class: what a state keeps of it (index ``k + 1``)
        self.classes = [transition_classes(lane) for lane in c.trans]
        self.cheapest = [min(o[2] for o in opts) for opts in c.options]
        self.effort_optimum = effort_optimum
        self.lanes = len(c.ready)
        self.full = (1 << c.n) - 1
        self.twins = _twins(c)
        # the classes of interchangeable agents (lanes)
        self.alike = interchangeable(c)
        # per task: the shortest time it keeps lanes busy (duration x agents), the lanes
        # every option of it uses, and its options' mode codes
        self.work = [min(o[1] * len(c.lanes_of[o[0]]) for o in opts) for opts in c.options]
        self.forced = [
            set.intersection(*(set(c.lanes_of[o[0]]) for o in opts)) for opts in c.options
        ]
        self.modes = [[o[0] for o in opts] for opts in c.options]
        # the lanes with more than one forced task, where the one-lane bound says more than
        # the lane's load
        self.busy = [lane for lane in range(self.lanes) if sum(lane in f for f in self.forced) > 1]
        self.usable = [
            sorted({lane for o in opts for lane in c.lanes_of[o[0]]}) for opts in c.options
        ]
        self.ideals: dict[int, _Ideal] = {}

    def root(self) -> _State:
        c = self.c
        s = _State(tuple(c.ready), (INITIAL,) * self.lanes, (0.0,) * c.n, 0.0, c.problem.start)
        s.rank = self.bound(0, s)
        return s

    def bound(self, done: int, s: _State, beat: Key | None = None) -> Key:
        """The objective key of a lower bound on every completion of ``s`` (see the module
        docstring); with ``beat``, as soon as a part of it shows ``s`` cannot beat that key,
        the bound so far (still a bound, and no better than ``beat``)."""
        c = self.c
        rest = [k for k in range(c.n) if not done >> k & 1]
        effort = s.effort + sum(self.cheapest[k] for k in rest)
        if math.isfinite(self.effort_optimum) and (
            effort < self.effort_optimum or close(effort, self.effort_optimum)
        ):
            # exactly the optimum, not a rounding above it: the queue then orders the states
            # that can reach it by their makespan bound alone
            effort = self.effort_optimum
        key = objective_key(self.objective, effort, s.makespan)
        if not self.timed or (beat is not None and not better(key, beat)):
            return key
        # the lanes' work: what must go on each lane, and all of it shared out
        load = list(s.free)
        for k in rest:
            for lane in self.forced[k]:
                load[lane] += c.min_dur[k]
        shared = (sum(s.free) + sum(self.work[k] for k in rest)) / self.lanes
        mk = max(s.makespan, *load, shared)
        # heads: each remaining task's earliest start, in topological order; a head plus the
        # task's path to the end bounds the makespan (plain comparisons: this is the inner loop)
        free = [max(s.free[lane] for lane in used) for used in c.lanes_of]
        head = [0.0] * c.n
        for k in c.topo:
            if done >> k & 1:
                continue
            base = c.release[k]
            for p in c.preds[k]:
                at = s.ends[p] if done >> p & 1 else head[p] + c.min_dur[p]
                if at > base:
                    base = at
            at = min([free[m] for m in self.modes[k]])
            head[k] = at if at > base else base
            if head[k] + c.tail[k] > mk:
                mk = head[k] + c.tail[k]
        key = objective_key(self.objective, effort, mk)
        if beat is not None and not better(key, beat):
            return key
        for lane in self.busy:
            jobs = [
                (max(head[k], s.free[lane]), c.min_dur[k], c.tail[k] - c.min_dur[k])
                for k in rest
                if lane in self.forced[k]
            ]
            if len(jobs) > 1:
                mk = max(mk, one_lane_bound(jobs))
        return objective_key(self.objective, effort, mk)

    def children(self, done: int, s: _State) -> Iterator[tuple[int, _State]]:
        """``s`` with one more ready task in one of its options, and the ideal it reaches."""
        c = self.c
        for k in range(c.n):
            if done >> k & 1 or (c.pred_mask[k] | self.twins[k]) & ~done:
                continue
            base = max([c.release[k], *(s.ends[p] for p in c.preds[k])])
            for m, dur, eff, _, _ in c.options[k]:
                used = c.lanes_of[m]
                start = base
                for lane in used:
                    start = max(start, s.free[lane])
                    if lane in self.tlanes:
                        eff += c.trans[lane][s.last[lane] + 1].get(k, 0.0)
                fin = start + dur
                child = _State(
                    tuple(fin if i in used else f for i, f in enumerate(s.free)),
                    tuple(self.classes[i][k + 1] if i in used else x for i, x in enumerate(s.last)),
                    (*s.ends[:k], fin, *s.ends[k + 1 :]),
                    s.effort + eff,
                    max(s.makespan, fin),
                    (*s.order, k),
                    (*s.modes, m),
                )
                yield done | 1 << k, self.canonical(child) if self.alike else child

    def canonical(self, s: _State) -> _State:
        """``s`` with the agents of each class of interchangeable ones (two identical robots)
        in order of their free times and last tasks, and its decoding relabelled to match:
        swapped, a state leads to the same costs, so the two merge into one."""
        relabel: dict[int, int] = {}
        for members in self.alike:
            ranked = sorted(members, key=lambda lane: (s.free[lane], s.last[lane]))
            relabel.update(
                (old, new) for old, new in zip(ranked, members, strict=True) if old != new
            )
        if not relabel:
            return s
        back = {new: old for old, new in relabel.items()}
        s.free = tuple(s.free[back.get(i, i)] for i in range(self.lanes))
        s.last = tuple(s.last[back.get(i, i)] for i in range(self.lanes))
        s.modes = tuple(relabelled(self.c, relabel, s.modes))
        return s

    def _ideal(self, done: int) -> _Ideal:
        """The :data:`_Ideal` of ``done``."""
        c = self.c
        rest = [k for k in range(c.n) if not done >> k & 1]
        waits = [
            (k, tuple(p for p in c.preds[k] if done >> p & 1))
            for k in rest
            if c.pred_mask[k] & done
        ]
        ready = [k for k in rest if not c.pred_mask[k] & ~done]
        later = sorted({lane for k in rest if c.pred_mask[k] & ~done for lane in self.usable[k]})
        return waits, ready, later

    def admit(self, groups: dict[Any, list[_State]], done: int, s: _State) -> bool:
        """Keep ``s`` among the states of its ideal and last tasks unless one of them
        dominates it; the ones it dominates are dropped (and marked, for the queue).

        Of the ends of the tasks done, what the rest depends on is, for each task not done,
        the latest end of its predecessors done (it starts after all of them): six screws
        driven in any order by one robot leave one state. That end counts from when the task's
        lanes can first take it on (the free lanes are compared on their own): an earlier end
        can delay nothing.
        """
        c = self.c
        ideal = self.ideals.get(done)
        if ideal is None:
            ideal = self._ideal(done)
            self.ideals[done] = ideal
        waits, ready, later_lanes = ideal
        if self.timed:
            # A lane can take nothing on before the earliest start of a task it may do: a
            # ready task's at its predecessors' latest end, a later one's not before a ready
            # task's end. Its free time is raised to that (no start changes), which merges
            # states that differ only in how long an idle robot has waited.
            starts = [max([c.release[k], *(s.ends[p] for p in c.preds[k])]) for k in ready]
            soonest = [math.inf] * self.lanes
            for k, at in zip(ready, starts, strict=True):
                for lane in self.usable[k]:
                    if at < soonest[lane]:
                        soonest[lane] = at
            if later_lanes:
                after = min([at + c.min_dur[k] for k, at in zip(ready, starts, strict=True)])
                for lane in later_lanes:
                    if after < soonest[lane]:
                        soonest[lane] = after
            s.free = tuple(
                at if at < math.inf and at > f else f for f, at in zip(s.free, soonest, strict=True)
            )
            free = [max(s.free[lane] for lane in used) for used in c.lanes_of]
            s.waits = tuple(
                max(min([free[m] for m in self.modes[k]]), *(s.ends[p] for p in ps))
                for k, ps in waits
            )
        group = groups.setdefault((done, tuple(s.last[i] for i in self.tlanes)), [])
        if any(o.dominates(s, self.efforts, self.timed) for o in group):
            return False
        kept = []
        for o in group:
            if s.dominates(o, self.efforts, self.timed):
                o.dropped = True
            else:
                kept.append(o)
        group[:] = [*kept, s]
        return True


def _search(
    space: _Space,
    deadline: float,
    best: _Best,
    stats: list[int],
    cancel: threading.Event | None = None,
) -> _Best:
    """Best first (the state of least bound next) until no open state can beat the incumbent;
    the best complete decoding.

    Raises:
        _OutOfTime: past ``deadline``.
    """
    root = space.root()
    queue: list[tuple[Key, int, int, _State]] = [(root.rank, 0, 0, root)]
    groups: dict[Any, list[_State]] = {}
    tick = itertools.count(1)
    while queue:
        rank, _, done, s = heapq.heappop(queue)
        # a state that cannot beat the incumbent goes (a tie is no better); with rounding,
        # one behind it in the queue still might, so the queue is emptied
        if s.dropped or not better(rank, best[0]):
            continue
        stats[0] += 1
        if stats[0] % _CHECK_EVERY == 0 and (
            time.perf_counter() > deadline or (cancel is not None and cancel.is_set())
        ):
            raise _OutOfTime(rank[0])
        for d2, child in space.children(done, s):
            stats[1] += 1
            if d2 == space.full:
                key = objective_key(space.objective, child.effort, child.makespan)
                if better(key, best[0]):
                    best = (key, child.order, child.modes)
                continue
            # dominance first: a dominated child needs no bound, and a state that cannot beat
            # the incumbent may still stand for the ones it dominates (they cannot either)
            if not space.admit(groups, d2, child):
                continue
            child.rank = space.bound(d2, child, best[0])
            if better(child.rank, best[0]):
                heapq.heappush(queue, (child.rank, next(tick), d2, child))
    return best


def one_lane_bound(jobs: list[tuple[float, float, float]]) -> float:
    """A lower bound on the end of a plan in which one lane does all of ``jobs``, each
    ``(head, duration, tail)``: not started before its head, and followed by at least its tail
    of work elsewhere. It is the optimum of the preemptive relaxation, which Jackson's rule
    reaches: at each moment the lane works on the released job of longest tail (Carlier 1982,
    "The one-machine sequencing problem")."""
    jobs = sorted(jobs)
    waiting: list[tuple[float, float]] = []  # (-tail, duration left)
    t, i, end = -math.inf, 0, -math.inf
    while i < len(jobs) or waiting:
        if not waiting:
            t = max(t, jobs[i][0])
        while i < len(jobs) and jobs[i][0] <= t:
            heapq.heappush(waiting, (-jobs[i][2], jobs[i][1]))
            i += 1
        neg_tail, left = heapq.heappop(waiting)
        arrival = jobs[i][0] if i < len(jobs) else math.inf
        if t + left <= arrival:
            t += left
            end = max(end, t - neg_tail)
        else:  # a job arrives first, maybe one of longer tail: the rest waits
            heapq.heappush(waiting, (neg_tail, left - (arrival - t)))
            t = arrival
    return end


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
