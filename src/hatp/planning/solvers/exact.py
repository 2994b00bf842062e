"""Proven-optimal planning: dynamic programming over order ideals with bounds and dominance.

Every plan is the decoding of an (order, modes) pair (:func:`~hatp.planning.plan.decode`), and
the orders are the topological ones, so a partial plan is an *order ideal* ``S`` of the DAG (a
set closed under predecessors, kept as a bitmask) with the state the decoder carries after it.
The search appends one ready task in one mode to a state, layer by layer (``|S| = 0, 1, ...,
n``) for the effort objective and the beam dives, best-first (smallest bound first) for the
exhaustive timed search, and keeps only what can still matter:

* **State.** What the rest of the decoding depends on: ``S``; per agent the transition class of
  its last task (tasks whose transition efforts towards what can still follow them agree are
  interchangeable); the agents' free times; and the end times of the *frontier* (tasks of ``S``
  with a successor outside it). The effort objective does not depend on times at all, so for it
  the state is just ``S`` and the two classes. The makespan objective does not depend on
  transitions, so its state has no last tasks. Frontier ends that are no later than the earliest
  moment any agent can start again can no longer delay anything and are clipped to it, which
  merges states.
* **Dominance.** Among states with the same ``S`` and classes, one whose effort so far, makespan
  so far, free times and frontier ends are all no greater than another's leads to a plan at least
  as good from every continuation, so the other is dropped (efforts that differ by rounding only
  count as equal, as the objective's comparison has it).
* **Bounds.** A state is dropped when its lower bound cannot beat the incumbent. Effort: the
  effort so far plus, for every remaining task, its cheapest option with the cheapest transition
  into it from what may directly precede it in the lane: not a descendant, not an ancestor of
  one of its ancestors that is forced into the lane, the agent's start only without such an
  ancestor (a task always done after the operator's draping pays the walk back). Makespan: the
  largest of the makespan so far, a frontier end plus the longest remaining path behind it, an
  agent's free time plus the longest path of a task only it can do, the lanes' shared remaining
  work (for weights ``lam`` of the human lane, ``C >= lam (fh + H) + (1 - lam) (fr + R)`` with
  each task's cheapest ``lam h + (1 - lam) r``: the LP bound of the mode choice), and the static
  release + path bound; with integral times bounds round up. For the makespan objective with
  integral times, the lanes' best integral split of the work (:mod:`._split`) is a bound of the
  whole search: it ends the search when a plan meets it and bounds what is returned, but does
  not rank the states (nearly all of them would tie at it).
* **Split dive.** When that split is the root bound, the search first runs on the split's modes
  alone (:func:`_dive`): it only orders tasks, and a plan that keeps the busy lane working
  throughout meets the bound and is optimal. When it finds none, other splits of the same
  bound, drawn at random, are tried, for up to :data:`_DIVE_SHARE` of the time left in all.
* **Options.** An option whose best-case plan (every other task at its cheapest) cannot beat the
  incumbent is removed before the search, which often fixes the modes (e.g. for the
  lexicographic objective once the effort optimum is known).
* **Fixed transitions.** A transition that every possible lane predecessor of a task pays alike
  is a constant of the task: it joins the effort of its options and leaves the transition table,
  which merges last-task classes (often all of them, which turns the active-order rule on).
* **Active orders.** Without transition efforts, a child that leaves room for another ready task
  (in a lane subset of its own, in a least-effort option) to finish before it starts is skipped:
  doing that task first delays nothing.
* **Incumbent.** The priority rules of :mod:`.greedy` (stopping early when one meets the root
  bound), then narrow beam dives of the same search before the exhaustive one (a dive that
  never had to drop a state was the exhaustive search). The best-first search needs no good
  incumbent (it expands only states whose bound beats the optimum), so up to
  :data:`_BEAM_MIN_TASKS` tasks it runs first, for a bounded number of states: a cell-sized
  plan is proven before a dive would have ended.
* **Gap.** On request (:func:`solve_compiled`, used by the ``auto`` solver on large instances)
  the search stops as soon as the incumbent is proven within a relative gap of the bound.
* **Lexicographic.** The effort optimum is found first with the time-free search; the timed
  search then only keeps states that can still reach it.

Every solution the search can reach is some (order, modes) decoding and every decoding is
reachable, so the result equals :mod:`.enumerate`'s on any instance both finish. When the time
limit runs out, the incumbent is returned with status FEASIBLE and the smallest bound of the
states still open.
"""

from __future__ import annotations

import heapq
import math
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from operator import le
from typing import Any, ClassVar

from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan, ProofStatus
from hatp.planning.problem import INITIAL, SchedulingProblem
from hatp.planning.solvers._core import (
    Compiled,
    Option,
    better,
    check_weights,
    compile_problem,
    evaluate,
    make_plan,
    objective_key,
    tol,
    transition_classes,
    uses_effort,
    with_options,
)
from hatp.planning.solvers._split import Split, best_split
from hatp.planning.solvers.base import Progress, ProgressCallback, SolveOptions, Solver
from hatp.planning.solvers.greedy import greedy_schedule

_CHECK_EVERY = 16
"""States expanded between two looks at the clock (an expansion can take a millisecond)."""

_INF = math.inf

_MAX_LAMBDAS = 8
"""Most weights tried by the lane-work bound (each costs a multiply-add per state)."""

_BEAMS = (8, 64)
"""Widths of the heuristic beam dives that look for a good incumbent before the proof."""

_BEAM_MIN_TASKS = 30
"""Up to this many tasks the best-first search runs first, for up to :data:`_FIRST_EXPANSIONS`
states: on a cell it proves before a dive would have ended, with no good incumbent."""

_DIVE_SHARE = 0.6
"""Share of the time left that :func:`_dive` may take."""

_DIVE_FIRST = 0.5
"""Share of the dive's time its first try (the least work's split) may take when that split
leaves one lane more than :data:`_SPARE` of the bound to spare (else :data:`_DIVE_TRY`)."""

_SPARE = 0.01
"""Idle share of a lane above which a split counts as leaving it time to spare."""

_DIVE_REPEATS = 3
"""Draws in a row that give a split already tried, after which :func:`_dive` stops (there may
be no other)."""

_DIVE_TRY = 0.05
"""Share of the dive's time one further try may take. On the 10 hrc_alb-like n=100 task sets
whose robot has time to spare (RF 0.2, makespan, 10 s, ``auto``) the first split reached the
bound on every one, in up to 2.1 s; on those whose lanes are both full (RF 0.4) it did on 3 of
10, and splits drawn at random on 6 more, within 3 to 13 tries of 0.3 s (with a first try of
3 s and further ones of 1.2 s: 1 more)."""

_DIVE_UNBOUNDED = 2.0
"""Seconds :func:`_dive` may take when the solve has no deadline."""

_FIRST_EXPANSIONS = 1000
"""States the first best-first search may expand before the beam dives take over."""

Key = tuple[float, float]


@dataclass
class _Best:
    """The incumbent: objective key, order and mode codes."""

    key: Key
    order: list[int]
    modes: list[int]


class _OutOfTime(Exception):
    """The deadline passed; carries the best bound of the states still open and, when the
    search improved on the caller's incumbent, the better plan."""

    def __init__(self, bound: float, best: _Best | None = None) -> None:
        super().__init__("out of time")
        self.bound = bound
        self.best = best


class _CloseEnough(_OutOfTime):
    """The incumbent is within the requested gap of the bound: the search stops there."""


@dataclass(slots=True)
class _Ideal:
    """What the bounds and moves need about one order ideal ``S`` (cached per ``S``)."""

    frontier: tuple[int, ...]
    ready: tuple[int, ...]
    rem_effort: float
    rem_area: float
    tail_h: float
    tail_r: float
    tail_any: float
    can_h: bool
    can_r: bool
    nrem: int
    frontier_tail: tuple[float, ...]
    lanes: tuple[float, ...]


def _path(entry: tuple[Any, ...]) -> tuple[list[int], list[int]]:
    """Order and modes of a state, from its chain of parents (``entry[-3:]``: parent, k, m)."""
    order: list[int] = []
    modes: list[int] = []
    while entry[-3] is not None:
        order.append(entry[-2])
        modes.append(entry[-1])
        entry = entry[-3]
    order.reverse()
    modes.reverse()
    return order, modes


class _Search:
    """One solve: the static tables, the per-ideal cache and the two searches."""

    def __init__(
        self,
        c: Compiled,
        objective: Objective,
        deadline: float,
        gap: float = 0.0,
        progress: ProgressCallback | None = None,
        cancel: threading.Event | None = None,
        split: bool = True,
    ) -> None:
        self.c = c
        self.objective = objective
        self.deadline = deadline
        self.cancel = cancel
        """Set by another thread to end the search as if its deadline had passed."""
        self.gap = gap
        self.progress = progress
        """Told of each better plan (best, bound, gap): the anytime display."""
        self._t0 = time.perf_counter()
        self._reported: float | None = None
        """Relative gap at which the search stops with the incumbent (0: prove optimality)."""
        self.greedy_options: tuple[tuple[Option, ...], ...] | None = None
        """The options the priority rules last ran on (they need not run twice on them)."""
        self.reduced: tuple[Key, tuple[tuple[Option, ...], ...]] | None = None
        """The incumbent key and options :meth:`reduce` last found nothing to drop for."""
        self.expanded = 0
        self.generated = 0
        self.dropped = False
        """Whether the last :meth:`timed_search` dropped states to fit its beam or stopped at
        its expansion limit: then it proved nothing."""
        n = c.n
        anc = [0] * n
        desc = [0] * n
        for k in c.topo:
            for p in c.preds[k]:
                anc[k] |= anc[p] | 1 << p
        for k in reversed(c.topo):
            for s in c.succs[k]:
                desc[k] |= desc[s] | 1 << s
        self.anc, self.desc = anc, desc
        kind = objective.kind
        self.timed = kind in (ObjectiveKind.MAKESPAN, ObjectiveKind.LEXICOGRAPHIC) or (
            kind is ObjectiveKind.WEIGHTED and objective.makespan_weight != 0.0
        )
        # transition efforts only matter to an objective with an effort term
        self.efforts = uses_effort(objective)
        # integral times give integral makespans: bounds round up
        self.integral = self.timed and all(
            float(x).is_integer()
            for x in (
                c.problem.start,
                *c.release,
                c.ready_h,
                c.ready_r,
                *(o[1] for opts in c.options for o in opts),
            )
        )
        self.split: Split | None = None
        """The best split of the lanes' work (makespan objective, integral times)."""
        self.split_options: tuple[tuple[Option, ...], ...] = ()
        """The split's option of each task, for :func:`_dive`."""
        self.dive = ""
        """What :func:`_dive` found: ``optimal``, ``better``, ``no better`` (empty: no dive)."""
        self.dive_tries = 0
        """The splits :func:`_dive` searched."""
        self.restrict(c.options)
        if split and self.integral and objective.kind is ObjectiveKind.MAKESPAN and c.n:
            self.split = best_split(c.options, (c.ready_h, c.ready_r), c.problem.start)
            if self.split is not None:
                self.split_options = self.split.fixed(c.options)

    @property
    def floor(self) -> float:
        """The split's bound (-inf without one): it holds for every restriction of the options.
        It ends the search and bounds the result, but the states are not ranked by it (it is
        the same for nearly all of them, and the beams would lose their guide)."""
        return -_INF if self.split is None else self.split.bound

    def restrict(self, options: tuple[tuple[Option, ...], ...]) -> None:
        """Search over ``options`` only (a subset of each task's options): recompute the
        option-dependent tables and forget the cached ideals."""
        if options is not self.c.options:
            self.c = with_options(self.c, options)
        c = self.c
        n = c.n
        forced_h: list[float | None] = []
        forced_r: list[float | None] = []
        area: list[float] = []
        can_h: list[bool] = []
        can_r: list[bool] = []
        for opts in c.options:
            fastest = min([o[1] for o in opts])
            all_h, all_r = all([o[3] for o in opts]), all([o[4] for o in opts])
            forced_h.append(fastest if all_h else None)
            forced_r.append(fastest if all_r else None)
            area.append(min([o[1] * (o[3] + o[4]) for o in opts]))
            can_h.append(all_h or any([o[3] for o in opts]))
            can_r.append(all_r or any([o[4] for o in opts]))
        self.forced_h, self.forced_r, self.area = forced_h, forced_r, area
        self.can_h, self.can_r = can_h, can_r
        # per task, the largest tail of a task among itself and its descendants that is forced
        # into each lane, and whether one of them can use each lane
        self.tail_h = [-_INF] * n
        self.tail_r = [-_INF] * n
        self.reach_h = can_h[:]
        self.reach_r = can_r[:]
        for k in reversed(c.topo):
            th = c.tail[k] if forced_h[k] is not None else -_INF
            tr = c.tail[k] if forced_r[k] is not None else -_INF
            for j in c.succs[k]:
                th = max(th, self.tail_h[j])
                tr = max(tr, self.tail_r[j])
                self.reach_h[k] = self.reach_h[k] or self.reach_h[j]
                self.reach_r[k] = self.reach_r[k] or self.reach_r[j]
            self.tail_h[k], self.tail_r[k] = th, tr
        # transitions only count where they can still happen
        self.min_in_h, self.fixed_h = (
            self._incoming(c.trans_h, can_h, forced_h) if self.efforts else (None, frozenset())
        )
        self.min_in_r, self.fixed_r = (
            self._incoming(c.trans_r, can_r, forced_r) if self.efforts else (None, frozenset())
        )
        self.lanes: tuple[Any, ...] | None = None
        self.options = c.options
        """The options the searches step through: a transition that :meth:`_incoming` found
        fixed is part of the effort of the options that use its lane."""
        if self.fixed_h or self.fixed_r:
            self.options = _fold(
                c.options, self.fixed_h, self.min_in_h, self.fixed_r, self.min_in_r
            )
        self.ceff = [min(self.option_effort(k, o) for o in c.options[k]) for k in range(n)]
        # the makespan bounds, only for objectives with a makespan term
        self.lambdas: tuple[float, ...] = ()
        self.lane_work: list[tuple[float, ...]] = [() for _ in range(n)]
        self.head = list(c.release)
        self.static_lb = c.problem.start
        if self.timed:
            lambdas = self.lambdas = _lambdas(c)
            self.lane_work = []
            for opts in c.options:
                lanes = [(o[1] * o[3], o[1] * o[4]) for o in opts]
                self.lane_work.append(
                    tuple([min([lam * h + (1.0 - lam) * r for h, r in lanes]) for lam in lambdas])
                )
            # earliest start of each task before its own mode is chosen, and earliest finish
            self.head = [0.0] * n
            finish = [0.0] * n
            for k in c.topo:
                self.head[k] = max((finish[p] for p in c.preds[k]), default=c.release[k])
                self.head[k] = max(self.head[k], c.release[k])
                finish[k] = min(self.option_start(k, o) + o[1] for o in c.options[k])
            self.static_lb = max(
                (finish[k] + c.tail[k] - c.min_dur[k] for k in range(n)), default=c.problem.start
            )
            if n:
                # the lane-work bound of the root state (see :meth:`timed_search`)
                lo = min(c.ready_h, c.ready_r)
                fhe = c.ready_h if any(f is not None for f in self.forced_h) else lo
                fre = c.ready_r if any(f is not None for f in self.forced_r) else lo
                works = [sum(col) for col in zip(*self.lane_work, strict=True)]
                for lam, work in zip(lambdas, works, strict=True):
                    self.static_lb = max(self.static_lb, lam * fhe + (1.0 - lam) * fre + work)
            if self.integral:
                self.static_lb = math.ceil(self.static_lb - tol(self.static_lb, self.static_lb))
        self.ideals: dict[int, _Ideal] = {}
        self.moves: dict[int, list[tuple[Any, ...]]] = {}
        self.finals: list[tuple[list[int], list[int]]] = []

    def close_enough(self, value: float, bound: float) -> bool:
        """Whether ``value`` is within the requested gap of ``bound`` (as :attr:`Plan.gap`)."""
        return self.gap > 0.0 and value - bound <= self.gap * max(abs(value), 1e-9)

    def root_key(self) -> Key:
        """Lower bound on the objective key of every plan (of the current options)."""
        if self.objective.kind is ObjectiveKind.LEXICOGRAPHIC:
            return (sum(self.ceff), -_INF)  # a makespan bound holds only at the optimal effort
        return (self.root_value(), 0.0)

    def report(self, best: _Best) -> None:
        """Tell :attr:`progress` of ``best`` when it is better than the last told (the bound:
        :meth:`root_value`, the effort's for the lexicographic objective)."""
        if self.progress is None:
            return
        value = best.key[0]
        if self._reported is not None and not value < self._reported - tol(value, self._reported):
            return
        self._reported = value
        bound = min(self.root_value(), value)
        elapsed = time.perf_counter() - self._t0
        self.progress(Progress(self.objective.kind.value, value, bound, elapsed))

    def root_value(self) -> float:
        """Lower bound on the objective value of every plan (of the current options)."""
        obj = self.objective
        effort = sum(self.ceff)
        if obj.kind is ObjectiveKind.MAKESPAN:
            return max(self.static_lb, self.floor)
        if obj.kind is ObjectiveKind.WEIGHTED:
            return obj.effort_weight * effort + obj.makespan_weight * self.static_lb
        return effort

    def option_effort(self, k: int, o: Option) -> float:
        """Lower bound on what task ``k`` in option ``o`` adds to Eq. (1), transitions included."""
        e = o[2]
        if o[3] and self.min_in_h is not None:
            e += self.min_in_h[k]
        if o[4] and self.min_in_r is not None:
            e += self.min_in_r[k]
        return e

    def option_start(self, k: int, o: Option) -> float:
        """Lower bound on the start of task ``k`` in option ``o``."""
        c = self.c
        return max(self.head[k], c.ready_h if o[3] else -_INF, c.ready_r if o[4] else -_INF)

    def pruned_options(self, best: Key) -> list[tuple[Option, ...]] | None:
        """The options that can still be part of a plan better than the key ``best``.

        An option survives when the bound of the best plan using it (every other task at its
        cheapest; its start, duration and the longest path behind it) beats ``best``. None when
        some task keeps no option, i.e. ``best`` is optimal.
        """
        c, obj = self.c, self.objective
        kind = obj.kind
        rem0 = sum(self.ceff)
        out: list[tuple[Option, ...]] = []
        for k in range(c.n):
            kept = []
            after = c.tail[k] - c.min_dur[k]
            for o in c.options[k]:
                eff = rem0 - self.ceff[k] + self.option_effort(k, o)
                mk = max(self.static_lb, self.floor, self.option_start(k, o) + o[1] + after)
                if kind is ObjectiveKind.EFFORT:
                    key = (eff, 0.0)
                elif kind is ObjectiveKind.MAKESPAN:
                    key = (mk, 0.0)
                elif kind is ObjectiveKind.WEIGHTED:
                    key = (obj.effort_weight * eff + obj.makespan_weight * mk, 0.0)
                else:
                    key = (eff, mk)
                if better(key, best):
                    kept.append(o)
            if not kept:
                return None
            out.append(tuple(kept))
        return out

    def reduce(self, best: Key) -> bool:
        """Drop the options that cannot beat ``best`` until none can be dropped.

        Returns:
            True when ``best`` is proven optimal on the way.
        """
        if self.reduced == (best, self.c.options):
            return False  # nothing left to drop for this incumbent
        while True:
            options = self.pruned_options(best)
            if options is None:
                return True
            if tuple(options) == self.c.options:
                self.reduced = (best, self.c.options)
                return False
            self.restrict(tuple(options))

    def _incoming(
        self,
        trans: tuple[dict[int, float], ...],
        able: list[bool],
        forced: list[float | None],
    ) -> tuple[list[float] | None, frozenset[int]]:
        """The cheapest transition into each task from anything that may directly precede it
        in the agent's lane, and the tasks into which every such transition costs the same.

        What may precede ``k`` is a task the agent is ``able`` to do, neither ``k`` nor a
        descendant of it and, since every ancestor of ``k`` forced into the lane comes before
        ``k`` in it, no ancestor of such a task; the agent's initial position only when ``k``
        has no forced ancestor. A mould task that always follows the operator's draping thus
        pays the walk back to the kit table. Such a *fixed* transition is a constant of the
        task: the searches leave it out of their table (which merges states) and add it to the
        effort of the options that use the lane.

        Args:
            trans: The agent's transitions (``trans[i + 1][j]``), live or not: the candidates
                above are what can still happen.
            able: Which tasks the agent can take part in.
            forced: Per task, not None when every option uses the agent.

        Returns:
            The cheapest transition per task (None when the agent has none) and the fixed
            tasks.
        """
        if not any(trans):
            return None, frozenset()
        c, anc, desc = self.c, self.anc, self.desc
        n = c.n
        able_mask = forced_mask = 0
        for i in range(n):
            if able[i]:
                able_mask |= 1 << i
            if forced[i] is not None:
                forced_mask |= 1 << i
        # ancestors of forced ancestors, built along the topological order
        excl = [0] * n
        for k in c.topo:
            e = 0
            for p in c.preds[k]:
                e |= excl[p] | (anc[p] if forced[p] is not None else 0)
            excl[k] = e
        cand = [able_mask & ~desc[k] & ~excl[k] & ~(1 << k) for k in range(n)]
        low = [_INF] * n
        high = [-_INF] * n
        entries = [0] * n  # candidates with a transition entry
        for i in range(INITIAL, n):
            row = trans[i + 1]
            if not row or (i >= 0 and not able[i]):
                continue
            bit = 1 << i if i >= 0 else 0
            for j, w in row.items():
                if (cand[j] & bit) if bit else not anc[j] & forced_mask:
                    entries[j] += 1
                    if w < low[j]:
                        low[j] = w
                    if w > high[j]:
                        high[j] = w
        fixed: set[int] = set()
        for k in range(n):
            if not entries[k]:
                low[k] = 0.0
                continue
            if entries[k] < cand[k].bit_count() + (not anc[k] & forced_mask):
                # a candidate without a transition entry costs 0
                low[k] = min(low[k], 0.0)
                high[k] = max(high[k], 0.0)
            if low[k] == high[k] and low[k]:
                fixed.add(k)
        return low, frozenset(fixed)

    def _lanes(self) -> tuple[Any, ...]:
        """What the searches need about the transitions, built on first use after
        :meth:`restrict` (a proof at the root never needs it): per agent the live table
        without the fixed transitions, whether it has any, and the last-task classes."""
        if self.lanes is None:
            n = self.c.n
            out: list[Any] = []
            for trans, able, fixed in (
                (self.c.trans_h, self.can_h, self.fixed_h),
                (self.c.trans_r, self.can_r, self.fixed_r),
            ):
                live = _live(trans, able, self.anc) if self.efforts else ()
                if fixed:
                    live = tuple({j: w for j, w in row.items() if j not in fixed} for row in live)
                use = any(live)
                out += [live, use, transition_classes(live) if use else [INITIAL] * (n + 1)]
            self.lanes = tuple(out)
        return self.lanes

    def ideal(self, s: int) -> _Ideal:
        """The cached summary of ideal ``s`` (the root, or a child :meth:`_moves` made)."""
        got = self.ideals.get(s)
        if got is not None:
            return got
        c = self.c
        rem = [k for k in range(c.n) if not s >> k & 1]
        frontier = tuple(p for p in range(c.n) if s >> p & 1 and c.succ_mask[p] & ~s)
        ready = tuple(k for k in rem if not c.pred_mask[k] & ~s)
        tail = c.tail
        got = _Ideal(
            frontier=frontier,
            ready=ready,
            rem_effort=sum(self.ceff[k] for k in rem),
            rem_area=sum(self.area[k] for k in rem),
            tail_h=max((self.tail_h[k] for k in ready), default=-_INF),
            tail_r=max((self.tail_r[k] for k in ready), default=-_INF),
            tail_any=max((tail[k] for k in ready), default=-_INF),
            can_h=any(self.reach_h[k] for k in ready),
            can_r=any(self.reach_r[k] for k in ready),
            nrem=len(rem),
            frontier_tail=tuple(
                max(tail[j] for j in c.succs[p] if not s >> j & 1) for p in frontier
            ),
            lanes=tuple(sum(col) for col in zip(*(self.lane_work[k] for k in rem), strict=True))
            if rem
            else (),
        )
        self.ideals[s] = got
        return got

    def _child(self, up: _Ideal, s: int, k: int) -> _Ideal:
        """The summary of ``s | 1 << k`` from that of ``s``, ``up``, in time linear in the
        ready tasks and the frontier rather than in the tasks left (the sums are updated, so
        they may differ from a fresh sum in the last bits; the bounds' tolerance covers it).

        What is left of a DAG is closed under successors, so each task left has a ready
        ancestor or is ready: the maxima over the tasks left are maxima over the ready ones of
        per-task maxima over their descendants (:attr:`tail_h` and the like)."""
        s2 = s | 1 << k
        got = self.ideals.get(s2)
        if got is not None:
            return got
        c = self.c
        pred_mask, succ_mask, tail, succs = c.pred_mask, c.succ_mask, c.tail, c.succs
        ready = [j for j in up.ready if j != k]
        opened = [j for j in succs[k] if not pred_mask[j] & ~s2]
        if opened:
            ready += opened
            ready.sort()
        preds = pred_mask[k]
        frontier: list[int] = []
        frontier_tail: list[float] = []
        for p, t in zip(up.frontier, up.frontier_tail, strict=True):
            if preds >> p & 1:
                left = succ_mask[p] & ~s2
                if not left:
                    continue
                t = max([tail[j] for j in succs[p] if left >> j & 1])
            frontier.append(p)
            frontier_tail.append(t)
        if succ_mask[k]:
            at = 0
            while at < len(frontier) and frontier[at] < k:
                at += 1
            frontier.insert(at, k)
            frontier_tail.insert(at, max([tail[j] for j in succs[k]]))
        th = tr = ta = -_INF
        ch = cr = False
        tail_h, tail_r, reach_h, reach_r = self.tail_h, self.tail_r, self.reach_h, self.reach_r
        for j in ready:
            if tail_h[j] > th:
                th = tail_h[j]
            if tail_r[j] > tr:
                tr = tail_r[j]
            if tail[j] > ta:
                ta = tail[j]
            ch = ch or reach_h[j]
            cr = cr or reach_r[j]
        nrem = up.nrem - 1
        got = _Ideal(
            tuple(frontier),
            tuple(ready),
            up.rem_effort - self.ceff[k],
            up.rem_area - self.area[k],
            th,
            tr,
            ta,
            ch,
            cr,
            nrem,
            tuple(frontier_tail),
            tuple([a - b for a, b in zip(up.lanes, self.lane_work[k], strict=True)])
            if nrem
            else (),
        )
        self.ideals[s2] = got
        return got

    def _moves(self, s: int) -> list[tuple[Any, ...]]:
        """For each ready task of ``s``: ``(k, s', positions of k's predecessors in the state
        vector, where each frontier end of s' comes from (-1: k itself), ideal of s')``."""
        got = self.moves.get(s)
        if got is not None:
            return got
        c = self.c
        up = self.ideal(s)
        at = {p: 3 + i for i, p in enumerate(up.frontier)}
        got = []
        for k in up.ready:
            nxt = self._child(up, s, k)
            src = tuple([-1 if p == k else at[p] for p in nxt.frontier])
            got.append((k, s | 1 << k, tuple([at[p] for p in c.preds[k]]), src, nxt))
        self.moves[s] = got
        return got

    def _tick(self, layer_bound: float) -> None:
        self.expanded += 1
        if self.expanded % _CHECK_EVERY == 0 and self.out_of_time():
            raise _OutOfTime(layer_bound)

    def out_of_time(self) -> bool:
        """The deadline passed or the search was cancelled."""
        return time.perf_counter() > self.deadline or (
            self.cancel is not None and self.cancel.is_set()
        )

    def effort_search(self, ub: float) -> tuple[list[int], list[int]] | None:
        """Minimise the signed effort, times ignored.

        Args:
            ub: The incumbent's effort.

        Returns:
            Order and modes of a plan with less effort than ``ub``, or None when none has.

        Raises:
            _OutOfTime: with the effort bound of the open states.
        """
        c = self.c
        th, use_h, rep_h, tr, use_r, rep_r = self._lanes()
        cut = ub - tol(ub, ub)
        root = (0.0, None, -1, -1)
        layer: dict[tuple[int, int, int], tuple[Any, ...]] = {(0, rep_h[0], rep_r[0]): root}
        # Times play no part here: ideals need only their ready tasks and remaining effort,
        # kept incrementally (the full summaries of `ideal` cost several times more).
        ceff, options = self.ceff, self.options
        ready_of: dict[int, tuple[int, ...]] = {
            0: tuple(k for k in range(c.n) if not c.pred_mask[k])
        }
        rem_of: dict[int, float] = {0: sum(ceff[k] for k in range(c.n))}
        moves_of: dict[int, list[tuple[int, int, float]]] = {}

        def moves(s: int) -> list[tuple[int, int, float]]:
            got = moves_of.get(s)
            if got is None:
                ready = ready_of[s]
                got = []
                for k in ready:
                    s2 = s | 1 << k
                    if s2 not in ready_of:
                        opened = tuple(j for j in c.succs[k] if not c.pred_mask[j] & ~s2)
                        ready_of[s2] = tuple(j for j in ready if j != k) + opened
                        rem_of[s2] = rem_of[s] - ceff[k]
                    got.append((k, s2, rem_of[s2]))
                moves_of[s] = got
            return got

        for _ in range(c.n):
            nxt: dict[tuple[int, int, int], tuple[Any, ...]] = {}
            bound = min(e[0] + rem_of[key[0]] for key, e in layer.items())
            for (s, lh, lr), entry in layer.items():
                self._tick(min(bound, ub))
                g = entry[0]
                for k, s2, rem2 in moves(s):
                    for m, _, e, uh, ur in options[k]:
                        lh2, lr2 = lh, lr
                        if uh and use_h:
                            e += th[lh + 1].get(k, 0.0)
                            lh2 = rep_h[k + 1]
                        if ur and use_r:
                            e += tr[lr + 1].get(k, 0.0)
                            lr2 = rep_r[k + 1]
                        g2 = g + e
                        if g2 + rem2 >= cut:
                            continue
                        key = (s2, lh2, lr2)
                        old = nxt.get(key)
                        if old is None or g2 < old[0]:
                            nxt[key] = (g2, entry, k, m)
            self.generated += len(nxt)
            layer = nxt
            if not layer:
                return None
        return _path(min(layer.values(), key=lambda e: e[0]))

    def timed_search(
        self,
        best: _Best,
        beam: int | None = None,
        front: list[tuple[float, float]] | None = None,
        limit: int | None = None,
    ) -> _Best:
        """Minimise an objective that involves the makespan; ``best`` is the incumbent.

        For the lexicographic objective the incumbent should already have the optimal effort,
        so that only states that can still reach it survive. Without ``beam`` and ``front``
        the search is best-first (smallest bound first, then the deepest state): it only
        expands states whose bound beats the optimum, as if it had known it from the start,
        and tightens its cut as soon as it completes a better plan. With either, it goes layer
        by layer.

        Args:
            best: The incumbent.
            beam: Keep only this many states per layer, those of smallest bound: a quick
                heuristic dive for a better incumbent, no proof (:attr:`dropped` says whether
                a state had to go).
            front: Bi-objective mode (for the lexicographic objective): ``(effort, makespan)``
                points already found; a state survives when some plan through it could be
                outside their weakly dominated region, and every complete state is kept in
                :attr:`finals`.
            limit: Give the best-first search up after this many expansions (then
                :attr:`dropped` is set: no proof).

        Raises:
            _OutOfTime: with the bound (in objective units) of the open states.
        """
        c = self.c
        obj = self.objective
        kind = obj.kind
        lex = kind is ObjectiveKind.LEXICOGRAPHIC
        weighted = kind is ObjectiveKind.WEIGHTED
        we, wm = (obj.effort_weight, obj.makespan_weight) if weighted else (1.0, 1.0)
        use_eff = lex or (weighted and we != 0.0)
        th, use_h, rep_h, tr, use_r, rep_r = self._lanes()
        use_h, use_r = use_eff and use_h, use_eff and use_r
        rel, options = c.release, self.options
        static_lb = self.static_lb
        lambdas = self.lambdas
        # without transition efforts, moving a task into an earlier idle gap (in a mode of no
        # more effort) never makes a plan worse: no start gets later, so only "active" orders
        # are needed
        active = not (use_h or use_r)
        cheapest = [min(o[2] for o in opts) for opts in options] if use_eff else None
        # with integral times a makespan below the incumbent's is at least 1 below it
        step = 1.0 if self.integral else 0.0
        cut0 = hi0 = cut1 = 0.0

        def set_cuts(key: Key) -> None:
            """A state survives when its bound key beats ``key`` as :func:`better` compares."""
            nonlocal cut0, hi0, cut1
            ub0, ub1 = key
            cut0, hi0 = ub0 - tol(ub0, ub0), ub0 + tol(ub0, ub0)
            cut1 = ub1 - step + tol(ub1, ub1) if step else ub1 - tol(ub1, ub1)
            if kind is ObjectiveKind.MAKESPAN and step:
                cut0 = ub0 - step + tol(ub0, ub0)

        set_cuts(best.key)
        self.dropped = False
        # a state: (makespan, free times, frontier ends), objective bound, makespan bound, sum
        # of the times, effort so far, then parent, task and mode for :func:`_path`
        root_vec = (c.problem.start, c.ready_h, c.ready_r)
        rem0 = self.ideal(0).rem_effort
        root_f = rem0 if lex else (we * rem0 if use_eff else 0.0) + wm * static_lb
        root = (root_vec, root_f, static_lb, sum(root_vec), 0.0, None, -1, -1)
        root_key = (0, rep_h[0] if use_h else -1, rep_r[0] if use_r else -1)
        # efforts that differ by rounding only (sums in another order) count as equal, as
        # :func:`better` has it, or states of equal worth would not merge
        etol = tol(best.key[0], rem0) if use_eff else 0.0

        def children(
            entry: tuple[Any, ...], s: int, lh: int, lr: int
        ) -> Iterator[tuple[tuple[int, int, int], tuple[Any, ...]]]:
            """The children of a state that can still beat the incumbent, with their keys."""
            vec = entry[0]
            mk, fh, fr = vec[0], vec[1], vec[2]
            eff = entry[4]
            cands = []
            for k, s2, predpos, src, nx in self._moves(s):
                base = rel[k]
                for i in predpos:
                    if vec[i] > base:
                        base = vec[i]
                for m, dur, e, uh, ur in options[k]:
                    start = base
                    lh2, lr2 = lh, lr
                    if uh:
                        if fh > start:
                            start = fh
                        if use_h:
                            e += th[lh + 1].get(k, 0.0)
                            lh2 = rep_h[k + 1]
                    if ur:
                        if fr > start:
                            start = fr
                        if use_r:
                            e += tr[lr + 1].get(k, 0.0)
                            lr2 = rep_r[k + 1]
                    cands.append((start, start + dur, k, m, e, uh, ur, lh2, lr2, s2, src, nx))
            if active:
                early = _earliest_finishes(cands, cheapest)
            for start, fin, k, m, e, uh, ur, lh2, lr2, s2, src, nx in cands:
                if active and _fits_before(early, k, uh, ur, start):
                    # another ready task fits in this lane before k would start: doing it
                    # first delays nothing, so this order is never needed
                    continue
                fh2 = fin if uh else fh
                fr2 = fin if ur else fr
                mk2 = fin if fin > mk else mk
                eff2 = eff + e if use_eff else 0.0
                # the largest makespan bound under which the state can still win
                if front is not None:
                    f0 = eff2 + nx.rem_effort
                    lb_cut = min(
                        (m_ for e_, m_ in front if e_ <= f0 + tol(e_, f0)),
                        default=_INF,
                    )
                    lb_cut += tol(lb_cut, lb_cut) - step
                elif lex:
                    f0 = eff2 + nx.rem_effort
                    if f0 > hi0:
                        continue
                    lb_cut = cut1 if f0 >= cut0 else _INF
                elif weighted:
                    f0 = we * (eff2 + nx.rem_effort) if use_eff else 0.0
                    lb_cut = (cut0 - f0) / wm
                else:
                    lb_cut = cut0
                lb = mk2 if mk2 > static_lb else static_lb
                if lb >= lb_cut:
                    continue
                if nx.nrem:
                    lo = min(fh2 if nx.can_h else _INF, fr2 if nx.can_r else _INF)
                    lo2 = fh2 if fh2 < fr2 else fr2
                    v = fh2 + nx.tail_h
                    if v > lb:
                        lb = v
                    v = fr2 + nx.tail_r
                    if v > lb:
                        lb = v
                    v = lo + nx.tail_any
                    if v > lb:
                        lb = v
                    v = min(lo2 + nx.rem_area, (fh2 + fr2 + nx.rem_area) * 0.5)
                    if v > lb:
                        lb = v
                    # the lanes' shared work: for each weight lam of the human lane,
                    # C >= lam (fh + H) + (1 - lam) (fr + R) (LP duality); a lane that may
                    # get no work only counts from the earliest free time
                    fhe = fh2 if nx.tail_h > -_INF else lo2
                    fre = fr2 if nx.tail_r > -_INF else lo2
                    for lam, work in zip(lambdas, nx.lanes, strict=True):
                        v = lam * fhe + (1.0 - lam) * fre + work
                        if v > lb:
                            lb = v
                    if lb >= lb_cut:
                        continue
                    ends = tuple([fin if j < 0 else (vec[j] if vec[j] > lo else lo) for j in src])
                    for x, t in zip(ends, nx.frontier_tail, strict=True):
                        if x + t > lb:
                            lb = x + t
                    if lb >= lb_cut:
                        continue
                    # a lane no remaining task can use no longer matters
                    if not nx.can_h:
                        fh2 = 0.0
                    if not nx.can_r:
                        fr2 = 0.0
                else:
                    ends = ()
                if weighted:
                    f0 += wm * lb
                elif not lex:
                    f0 = lb
                vec2 = (mk2, fh2, fr2, *ends)
                yield (s2, lh2, lr2), (vec2, f0, lb, sum(vec2), eff2, entry, k, m)

        def insert(
            table: dict[tuple[int, int, int], list[tuple[Any, ...]]],
            key: tuple[int, int, int],
            new: tuple[Any, ...],
        ) -> list[tuple[Any, ...]] | None:
            """Keep ``new`` among the states of its key unless one dominates it; returns the
            states it dominates (removed), or None when it is dropped."""
            lst = table.get(key)
            if lst is None:
                table[key] = [new]
                return []
            vec2, total, eff2 = new[0], new[3], new[4]
            # a vector can only dominate one of no smaller sum
            keep = []
            removed = []
            for old in lst:
                if old[3] <= total:
                    if old[4] <= eff2 + etol and all(map(le, old[0], vec2)):
                        return None
                    keep.append(old)
                elif eff2 <= old[4] + etol and all(map(le, vec2, old[0])):
                    removed.append(old)
                else:
                    keep.append(old)
            keep.append(new)
            table[key] = keep
            return removed

        if beam is None and front is None:
            return self._best_first(best, root, root_key, children, insert, set_cuts, lex, limit)
        layer: dict[tuple[int, int, int], list[tuple[Any, ...]]] = {root_key: [root]}
        for _ in range(c.n):
            nxt: dict[tuple[int, int, int], list[tuple[Any, ...]]] = {}
            bound = min(e[1] for lst in layer.values() for e in lst)
            for (s, lh, lr), entries in layer.items():
                for entry in entries:
                    self.expanded += 1
                    if not self.expanded % _CHECK_EVERY and self.out_of_time():
                        raise _OutOfTime(min(bound, best.key[0]))
                    for key, new in children(entry, s, lh, lr):
                        insert(nxt, key, new)
            count = sum(len(v) for v in nxt.values())
            self.generated += count
            if beam is not None and count > beam:
                self.dropped = True
                # the lexicographic states all reach the optimal effort, up to the rounding of
                # their sums: rank them by the makespan bound, not by that noise
                kept = sorted(
                    (
                        (e[2], e[1], i, key, e) if lex else (e[1], e[2], i, key, e)
                        for key, lst in nxt.items()
                        for i, e in enumerate(lst)
                    ),
                    key=lambda t: t[:3],
                )[:beam]
                nxt = {}
                for *_, key, e in kept:
                    nxt.setdefault(key, []).append(e)
            layer = nxt
            if not layer:
                return best
        if front is not None:
            self.finals = [_path(e) for lst in layer.values() for e in lst]
        for lst in layer.values():
            for entry in lst:
                best = self._complete(entry, best)
        return best

    def _complete(self, entry: tuple[Any, ...], best: _Best) -> _Best:
        """``best`` or the plan of a complete state, whichever is better (evaluated anew)."""
        order, modes = _path(entry)
        eff, mk = evaluate(self.c, order, modes)
        found = objective_key(self.objective, eff, mk)
        if not better(found, best.key):
            return best
        self.report(_Best(found, order, modes))
        return _Best(found, order, modes)

    def _best_first(
        self,
        best: _Best,
        root: tuple[Any, ...],
        root_key: tuple[int, int, int],
        children: Callable[..., Iterator[tuple[tuple[int, int, int], tuple[Any, ...]]]],
        insert: Callable[..., list[tuple[Any, ...]] | None],
        set_cuts: Callable[[Key], None],
        lex: bool,
        limit: int | None,
    ) -> _Best:
        """The exhaustive :meth:`timed_search`: states by smallest bound (the makespan bound
        for the lexicographic objective, whose states all reach the optimal effort, else the
        objective bound), deepest first among equals.

        A state popped is expanded unless a state found later dominated it (it has left its
        key's list) or its bound no longer beats the incumbent; a complete state popped updates the
        incumbent and the cut. Once the smallest bound left cannot beat the incumbent the
        search is over (for the lexicographic objective the states left are only popped).
        """
        full = (1 << self.c.n) - 1
        table: dict[tuple[int, int, int], list[tuple[Any, ...]]] = {root_key: [root]}
        rank = 2 if lex else 1
        heap: list[tuple[float, int, int, tuple[int, int, int], tuple[Any, ...]]] = [
            (root[rank], self.c.n, 0, root_key, root)
        ]
        pushed = 0
        stop = _INF if limit is None else self.expanded + limit
        while heap:
            prio, _, _, key, entry = heapq.heappop(heap)
            if not any(e is entry for e in table[key]):
                continue  # a state found later dominates it
            if not _beats(entry, best.key, self.objective, self.integral):
                if lex:
                    # ranked by the makespan bound: a state after it may still win on effort
                    continue
                break  # the smallest bound left cannot beat the incumbent
            if self.expanded >= stop:
                self.dropped = True
                break
            self.expanded += 1
            if not self.expanded % _CHECK_EVERY and self.out_of_time():
                # the plans completed so far go with the bound
                raise _OutOfTime(min(prio, best.key[0]) if not lex else best.key[0], best)
            s = key[0]
            if s == full:
                before = best
                best = self._complete(entry, best)
                if best is not before:
                    if best.key[0] <= self.floor:
                        break  # it meets the split's bound: optimal
                    set_cuts(best.key)
                continue
            nrem = self.c.n - s.bit_count() - 1
            for key2, new in children(entry, s, key[1], key[2]):
                if insert(table, key2, new) is None:
                    continue
                pushed += 1
                heapq.heappush(heap, (new[rank], nrem, pushed, key2, new))
        self.generated += pushed
        return best


def _beats(entry: tuple[Any, ...], key: Key, objective: Objective, integral: bool) -> bool:
    """Whether a state's bounds (``entry[1]``: objective, ``entry[2]``: makespan) can still
    beat the incumbent's ``key``: the cut of :meth:`_Search.timed_search` (a makespan below an
    integral one is at least 1 below)."""
    ub0, ub1 = key
    f0: float = entry[1]
    step = 1.0 if integral else 0.0
    if objective.kind is ObjectiveKind.LEXICOGRAPHIC:
        lb: float = entry[2]
        if f0 > ub0 + tol(ub0, ub0):
            return False
        cut1 = ub1 - step + tol(ub1, ub1) if step else ub1 - tol(ub1, ub1)
        return f0 < ub0 - tol(ub0, ub0) or lb < cut1
    cut0 = ub0 - tol(ub0, ub0)
    if objective.kind is ObjectiveKind.MAKESPAN and step:
        cut0 = ub0 - step + tol(ub0, ub0)
    return f0 < cut0


def _live(
    trans: tuple[dict[int, float], ...], able: list[bool], anc: list[int]
) -> tuple[dict[int, float], ...]:
    """The transitions that can still happen (row 0: the agent's initial position): between
    tasks the agent is ``able`` to do, never into an ancestor of the task left (done before it).
    Class representatives are looked up in these rows, so they must hold only such entries."""
    if not any(trans):
        return trans
    rows: list[dict[int, float]] = [{j: w for j, w in trans[0].items() if able[j]}]
    for i in range(len(anc)):
        row = trans[i + 1] if able[i] else {}
        a = anc[i]
        rows.append({j: w for j, w in row.items() if able[j] and not a >> j & 1})
    return tuple(rows)


def _fold(
    options: tuple[tuple[Option, ...], ...],
    fixed_h: frozenset[int],
    cost_h: list[float] | None,
    fixed_r: frozenset[int],
    cost_r: list[float] | None,
) -> tuple[tuple[Option, ...], ...]:
    """``options`` with the fixed transitions into each task (``cost_h[k]`` for ``k`` in
    ``fixed_h``, the same for the robot) added to the effort of the options using the lane."""
    add_h = [cost_h[k] if cost_h is not None and k in fixed_h else 0.0 for k in range(len(options))]
    add_r = [cost_r[k] if cost_r is not None and k in fixed_r else 0.0 for k in range(len(options))]
    return tuple(
        tuple(
            (m, d, e + (add_h[k] if uh else 0.0) + (add_r[k] if ur else 0.0), uh, ur)
            for m, d, e, uh, ur in opts
        )
        for k, opts in enumerate(options)
    )


_Cand = tuple[float, float, int, int, float, bool, bool, int, int, int, Any, Any]
"""A child of a state: ``(start, finish, task, mode, effort, uses human, uses robot, last
human class, last robot class, ideal, frontier sources, ideal summary)``."""


def _earliest_finishes(
    cands: list[_Cand], cheapest: list[float] | None
) -> list[list[tuple[float, int]]]:
    """Per lane set (human only, robot only, both), the two earliest finishes of
    positive-duration candidates of different tasks, as ``(finish, task)``; with ``cheapest``
    (each task's least option effort) only candidates in a least-effort option count, as moving
    a task into an earlier gap in another mode must not add effort."""
    early: list[list[tuple[float, int]]] = [[], [], []]
    for start, fin, k, _, e, uh, ur, *_ in cands:
        if fin <= start or (cheapest is not None and e > cheapest[k]):
            continue
        slot = early[2 if uh and ur else 0 if uh else 1]
        if not slot or fin < slot[0][0]:
            if slot and slot[0][1] != k:
                slot[1:] = [slot[0]]
            slot[:1] = [(fin, k)]
        elif slot[0][1] != k and (len(slot) < 2 or fin < slot[1][0]):
            slot[1:] = [(fin, k)]
    return early


def _fits_before(
    early: list[list[tuple[float, int]]], k: int, uh: bool, ur: bool, start: float
) -> bool:
    """Whether a ready task other than ``k``, needing only lanes that ``k`` uses, finishes (with
    a positive duration) by the time ``k`` would start."""
    slots = (0, 1, 2) if uh and ur else (0,) if uh else (1,)
    for i in slots:
        for fin, j in early[i]:
            if j != k:
                if fin <= start:
                    return True
                break
    return False


def _lambdas(c: Compiled) -> tuple[float, ...]:
    """Weights of the human lane for the lane-work bound: 0, 1 and the weights at which some
    task's best option changes (where the bound's pieces break), at most :data:`_MAX_LAMBDAS`."""
    # the bound is concave and piecewise linear in the weight: its maximum is at an end or a
    # break
    cuts = {0.0, 1.0}
    for opts in c.options:
        for i, a in enumerate(opts):
            for b in opts[i + 1 :]:
                ha, ra = a[1] * a[3], a[1] * a[4]
                hb, rb = b[1] * b[3], b[1] * b[4]
                denom = (ha - ra) - (hb - rb)
                if denom:
                    lam = (rb - ra) / denom
                    if 0.0 < lam < 1.0:
                        cuts.add(round(lam, 6))
    ordered = sorted(cuts)
    if len(ordered) > _MAX_LAMBDAS:
        inner = ordered[1:-1]
        step = (len(inner) - 1) / (_MAX_LAMBDAS - 3)
        ordered = sorted({inner[round(i * step)] for i in range(_MAX_LAMBDAS - 2)} | {0.0, 1.0})
    return tuple(ordered)


class ExactSolver(Solver):
    """Dynamic programming over order ideals with dominance and bounds: proven optimal.

    Status OPTIMAL when the search finishes within ``options.time_limit``, else FEASIBLE with the
    best plan found and the proven lower bound. ``info`` reports the states expanded.

    Its states and bounds are written for two lanes (any two agents, whatever their names and
    kinds); a larger crew is searched by the general form, :mod:`.lanes`.
    """

    name: ClassVar[str] = "exact"

    def solve(self, problem: SchedulingProblem, options: SolveOptions) -> Plan:
        """Plan optimally.

        Raises:
            PlanningError: a weighted objective with a negative weight.
        """
        check_weights(options.objective)
        deadline = time.perf_counter() + options.time_limit
        c = compile_problem(problem, options.objective)
        if not c.two_lane:
            from hatp.planning.solvers.lanes import solve_lanes  # the general form

            return solve_lanes(c, options.objective, deadline)
        return solve_compiled(c, options.objective, deadline, progress=options.progress)


def solve_compiled(
    c: Compiled,
    objective: Objective,
    deadline: float,
    gap: float = 0.0,
    progress: ProgressCallback | None = None,
    cancel: threading.Event | None = None,
) -> Plan:
    """The exact search on an already compiled problem (the weights checked).

    Args:
        c: The problem.
        objective: What to minimise.
        deadline: ``time.perf_counter()`` value at which the best plan so far is returned.
        gap: Stop as soon as the plan is proven within this relative gap of the optimum
            (``info["stop"] == "gap"``); for the lexicographic objective, once the effort is
            proven optimal and the makespan is within the gap of its bound. 0: prove.
        progress: Told of each better plan (:class:`~.base.Progress`).
        cancel: Set by another thread to stop the search early, as at its deadline (the
            portfolio of :mod:`.auto`: the other method proved the optimum).
    """
    search = _Search(c, objective, deadline, gap, progress, cancel)
    stop = search.root_key()
    lex = objective.kind is ObjectiveKind.LEXICOGRAPHIC
    if lex:
        # one rule reaching the effort bound is enough here: the makespan rules run again on
        # the options that reach it (see :func:`_timed`)
        stop = (stop[0], _INF)
    key, order, modes, rule = greedy_schedule(c, objective, deadline, stop, 0.0 if lex else gap)
    search.greedy_options = c.options
    status, bound = ProofStatus.OPTIMAL, -_INF
    best = _Best(key, order, modes)
    search.report(best)
    info: dict[str, Any] = {}
    try:
        best = _solve(search, best)
    except _OutOfTime as out:
        status, bound = ProofStatus.FEASIBLE, out.bound
        best = out.best if out.best is not None else best
        info["stop"] = "gap" if isinstance(out, _CloseEnough) else "time"
    info |= {
        "expanded": search.expanded,
        "generated": search.generated,
        "ideals": len(search.ideals),
        "greedy_rule": rule,
    }
    if search.split is not None:
        info["split_bound"] = search.split.bound
    if search.dive:
        info["dive"] = search.dive
        info["dive_tries"] = search.dive_tries
    return make_plan(c, best.order, best.modes, objective, status, bound, info)


def _solve(search: _Search, best: _Best) -> _Best:
    """Dispatch on the objective kind.

    Raises:
        _OutOfTime: with the bound in objective units and the best plan found so far.
        _CloseEnough: the same, when the incumbent is within the search's gap of the bound.
    """
    c, objective = search.c, search.objective
    kind = objective.kind
    if c.n == 0:
        return best
    scale = objective.effort_weight if kind is ObjectiveKind.WEIGHTED else 1.0
    if kind is ObjectiveKind.EFFORT or (
        kind is ObjectiveKind.WEIGHTED and objective.makespan_weight == 0.0
    ):
        if scale == 0.0 or search.reduce(best.key):  # both weights zero: every plan costs 0
            return best
        root = search.root_value()
        if search.close_enough(best.key[0], root):
            raise _CloseEnough(root, best)
        try:
            found = search.effort_search(best.key[0] / scale)
        except _OutOfTime as out:
            raise _OutOfTime(scale * out.bound) from None
        return best if found is None else _keyed(c, objective, *found)
    if kind is ObjectiveKind.LEXICOGRAPHIC:
        # the effort optimum first; the timed search then keeps only states that reach it
        if search.reduce(best.key):
            return best
        root = search.root_key()[0]
        # the effort search only runs when the incumbent's effort is not proven by the bound
        found = (
            search.effort_search(best.key[0])
            if root < best.key[0] - tol(root, best.key[0])
            else None
        )
        if found is not None:
            candidate = _keyed(c, objective, *found)
            if better(candidate.key, best.key):
                best = candidate
        try:
            return _timed(search, best)
        except _OutOfTime as out:
            # the effort part, the reported cost, is proven
            raise type(out)(best.key[0], out.best or best) from None
    return _timed(search, best)


def _timed(search: _Search, best: _Best) -> _Best:
    """Reduce the options, find a better incumbent quickly, then search exhaustively.

    Raises:
        _CloseEnough: the incumbent of the priority rules is within the search's gap.
    """
    lex = search.objective.kind is ObjectiveKind.LEXICOGRAPHIC
    if search.reduce(best.key):
        return best
    if search.c.options is not search.greedy_options:
        # the priority rules again on the reduced options, whose modes are often forced by now
        bound, gap = (None, 0.0) if lex else (search.root_key(), search.gap)
        key, order, modes, _ = greedy_schedule(search.c, search.objective, None, bound, gap)
        search.greedy_options = search.c.options
        if better(key, best.key):
            best = _Best(key, order, modes)
            search.report(best)
        if search.reduce(best.key):
            return best
    if search.close_enough(
        best.key[1] if lex else best.key[0], search.static_lb if lex else search.root_value()
    ):
        raise _CloseEnough(search.root_value(), best)
    if search.c.n <= _BEAM_MIN_TASKS:
        try:
            best = search.timed_search(best, limit=_FIRST_EXPANSIONS)
        except _OutOfTime as out:
            raise _OutOfTime(max(out.bound, search.root_value()), out.best or best) from None
        if not search.dropped:
            return best
    if search.split is not None and not search.dive and search.floor >= search.static_lb:
        # what the first best-first search did not prove: the split's modes first
        best = _dive(search, best)
        if search.reduce(best.key):
            return best
    for width in _BEAMS:
        if search.reduce(best.key):
            return best
        try:
            best = search.timed_search(best, width)
            search.report(best)
        except _OutOfTime:
            # a beam drops states, so only the root bound holds
            raise _OutOfTime(search.root_value(), best) from None
        if not search.dropped:
            return best  # the beam never had to drop a state: it was the exhaustive search
    if search.reduce(best.key):
        return best
    try:
        return search.timed_search(best)
    except _OutOfTime as out:
        raise _OutOfTime(max(out.bound, search.root_value()), out.best or best) from None


def _dive(search: _Search, best: _Best) -> _Best:
    """The timed search on the modes of the lanes' best split alone: a plan it finds that
    reaches the split's bound is optimal.

    With the modes fixed the search only orders tasks, and its lane-work bound is each lane's
    exact load: a state in which the busy lane has waited ranks behind every one in which it
    has not, so the beams find a plan that keeps that lane working throughout fast when there
    is one. A split may have none while another of the same bound has (both lanes full: the
    joint tasks and the precedence must fit exactly), so when a try fails, further splits of
    that bound are drawn at random (seeded: the same tries every run), each further try getting
    :data:`_DIVE_TRY` of the dive's time (the first :data:`_DIVE_FIRST`), until
    :data:`_DIVE_SHARE` of the time left is used.
    Returns the best plan found, ``best`` included, and records the outcome in
    :attr:`_Search.dive` and the number of tries in :attr:`_Search.dive_tries`.
    """
    split = search.split
    assert split is not None  # a dive is only made for a split
    now = time.perf_counter()
    left = search.deadline - now
    end = min(
        now + (_DIVE_SHARE * left if math.isfinite(left) else _DIVE_UNBOUNDED), search.deadline
    )
    # with a lane to spare the split is the only one of its bound, as a rule: it gets time
    spare = split.bound - min(r + w for r, w in zip(split.ready, split.work, strict=True))
    per_try = (_DIVE_FIRST if spare > _SPARE * split.bound else _DIVE_TRY) * (end - now)
    fixed = search.split_options
    search.dive = "no better"
    tried: set[tuple[tuple[Option, ...], ...]] = set()
    seed = repeats = 0
    while not search.out_of_time() and repeats < _DIVE_REPEATS:
        current = search.c.options
        if fixed in tried:
            repeats += 1  # drawn before: draw again
        elif all(o in current[k] for k, (o,) in enumerate(fixed)):
            tried.add(fixed)
            repeats = 0
            search.dive_tries += 1
            sub = _Search(
                with_options(search.c, fixed),
                search.objective,
                min(time.perf_counter() + per_try, end),
                cancel=search.cancel,
                split=False,
            )
            try:
                found = _timed(sub, best)
            except _OutOfTime as out:
                found = out.best or best
            search.expanded += sub.expanded
            search.generated += sub.generated
            if better(found.key, best.key):
                best = found
                search.report(best)
                if best.key[0] <= split.bound:
                    search.dive = "optimal"
                    break
                search.dive = "better"
            per_try = _DIVE_TRY * (end - now)
        if time.perf_counter() + per_try / 2 > end:
            break  # too little time left for another try
        c = search.c
        seed += 1
        drawn = best_split(c.options, (c.ready_h, c.ready_r), c.problem.start, seed=seed)
        if drawn is None or drawn.bound > split.bound:
            break  # no split of the bound is left among the options that can still win
        fixed = drawn.fixed(c.options)
    return best


def _keyed(c: Compiled, objective: Objective, order: list[int], modes: list[int]) -> _Best:
    """The incumbent record of a solution."""
    eff, mk = evaluate(c, order, modes)
    return _Best(objective_key(objective, eff, mk), order, modes)
