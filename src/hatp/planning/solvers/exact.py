"""Proven-optimal planning: dynamic programming over order ideals with bounds and dominance.

Every plan is the decoding of an (order, modes) pair (:func:`~hatp.planning.plan.decode`), and
the orders are the topological ones, so a partial plan is an *order ideal* ``S`` of the DAG (a
set closed under predecessors, kept as a bitmask) with the state the decoder carries after it.
The search goes layer by layer (``|S| = 0, 1, ..., n``), appends one ready task in one mode to
each state, and keeps only what can still matter:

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
  as good from every continuation, so the other is dropped.
* **Bounds.** A state is dropped when its lower bound cannot beat the incumbent. Effort: the
  effort so far plus, for every remaining task, its cheapest option with the cheapest transition
  into it that precedence allows. Makespan: the largest of the makespan so far, a frontier end
  plus the longest remaining path behind it, an agent's free time plus the longest path of a
  task only it can do, the lanes' shared remaining work (for weights ``lam`` of the human lane,
  ``C >= lam (fh + H) + (1 - lam) (fr + R)`` with each task's cheapest ``lam h + (1 - lam) r``:
  the LP bound of the mode choice), and the static release + path bound; with integral times
  bounds round up.
* **Options.** An option whose best-case plan (every other task at its cheapest) cannot beat the
  incumbent is removed before the search, which often fixes the modes (e.g. for the
  lexicographic objective once the effort optimum is known).
* **Active orders.** Without transition efforts, a child that leaves room for another ready task
  (in a lane subset of its own, in a least-effort option) to finish before it starts is skipped:
  doing that task first delays nothing.
* **Incumbent.** The priority rules of :mod:`.greedy` (stopping early when one meets the root
  bound), then narrow beam dives of the same search, before the exhaustive one.
* **Lexicographic.** The effort optimum is found first with the time-free search; the timed
  search then only keeps states that can still reach it.

Every solution the search can reach is some (order, modes) decoding and every decoding is
reachable, so the result equals :mod:`.enumerate`'s on any instance both finish. When the time
limit runs out, the incumbent is returned with status FEASIBLE and the smallest bound of the
states still open.
"""

from __future__ import annotations

import math
import time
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
    with_options,
)
from hatp.planning.solvers.base import SolveOptions, Solver
from hatp.planning.solvers.greedy import greedy_schedule

_CHECK_EVERY = 16
"""States expanded between two looks at the clock (an expansion can take a millisecond)."""

_INF = math.inf

_MAX_LAMBDAS = 8
"""Most weights tried by the lane-work bound (each costs a multiply-add per state)."""

_BEAMS = (8, 64)
"""Widths of the heuristic beam dives that look for a good incumbent before the proof."""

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


@dataclass(frozen=True)
class _Ideal:
    """What the bounds and moves need about one order ideal ``S`` (cached per ``S``)."""

    frontier: tuple[int, ...]
    ready: tuple[int, ...]
    rem_effort: float
    rem_h: float
    rem_r: float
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

    def __init__(self, c: Compiled, objective: Objective, deadline: float) -> None:
        self.c = c
        self.objective = objective
        self.deadline = deadline
        self.expanded = 0
        self.generated = 0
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
        # integral times give integral makespans: bounds round up
        self.integral = all(
            float(x).is_integer()
            for x in (
                c.problem.start,
                *c.release,
                c.ready_h,
                c.ready_r,
                *(o[1] for opts in c.options for o in opts),
            )
        )
        kind = objective.kind
        self.timed = kind in (ObjectiveKind.MAKESPAN, ObjectiveKind.LEXICOGRAPHIC) or (
            kind is ObjectiveKind.WEIGHTED and objective.makespan_weight != 0.0
        )
        self.restrict(c.options)

    def restrict(self, options: tuple[tuple[Option, ...], ...]) -> None:
        """Search over ``options`` only (a subset of each task's options): recompute the
        option-dependent tables and forget the cached ideals."""
        c = self.c = with_options(self.c, options)
        n = c.n
        # transitions only count where they can still happen
        live_h = _live(c.trans_h, [any(o[3] for o in opts) for opts in options], self.anc)
        live_r = _live(c.trans_r, [any(o[4] for o in opts) for opts in options], self.anc)
        # the searches look transitions up by class representative, so in these live rows
        self.live_h, self.live_r = live_h, live_r
        self.use_h, self.use_r = any(live_h), any(live_r)
        self.rep_h = self._classes(live_h)
        self.rep_r = self._classes(live_r)
        self.min_in_h = self._min_incoming(live_h, self.desc)
        self.min_in_r = self._min_incoming(live_r, self.desc)
        self.ceff = [min(self.option_effort(k, o) for o in c.options[k]) for k in range(n)]
        self.forced_h = [
            min(o[1] for o in opts) if all(o[3] for o in opts) else None for opts in c.options
        ]
        self.forced_r = [
            min(o[1] for o in opts) if all(o[4] for o in opts) else None for opts in c.options
        ]
        self.area = [min(o[1] * (o[3] + o[4]) for o in opts) for opts in c.options]
        self.can_h = [any(o[3] for o in opts) for opts in c.options]
        self.can_r = [any(o[4] for o in opts) for opts in c.options]
        # the makespan bounds, only for objectives with a makespan term
        self.lambdas: tuple[float, ...] = ()
        self.lane_work: list[tuple[float, ...]] = [() for _ in range(n)]
        self.head = list(c.release)
        self.static_lb = c.problem.start
        if self.timed:
            self.lambdas = _lambdas(c)
            self.lane_work = [
                tuple(
                    min(lam * o[1] * o[3] + (1.0 - lam) * o[1] * o[4] for o in opts)
                    for lam in self.lambdas
                )
                for opts in c.options
            ]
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
                for j, lam in enumerate(self.lambdas):
                    work = sum(w[j] for w in self.lane_work)
                    self.static_lb = max(self.static_lb, lam * fhe + (1.0 - lam) * fre + work)
            if self.integral:
                self.static_lb = math.ceil(self.static_lb - tol(self.static_lb, self.static_lb))
        self.ideals: dict[int, _Ideal] = {}
        self.moves: dict[int, list[tuple[Any, ...]]] = {}
        self.finals: list[tuple[list[int], list[int]]] = []

    def root_key(self) -> Key:
        """Lower bound on the objective key of every plan (of the current options)."""
        if self.objective.kind is ObjectiveKind.LEXICOGRAPHIC:
            return (sum(self.ceff), -_INF)  # a makespan bound holds only at the optimal effort
        return (self.root_value(), 0.0)

    def root_value(self) -> float:
        """Lower bound on the objective value of every plan (of the current options)."""
        obj = self.objective
        effort = sum(self.ceff)
        if obj.kind is ObjectiveKind.MAKESPAN:
            return self.static_lb
        if obj.kind is ObjectiveKind.WEIGHTED:
            return obj.effort_weight * effort + obj.makespan_weight * self.static_lb
        return effort

    def option_effort(self, k: int, o: Option) -> float:
        """Lower bound on what task ``k`` in option ``o`` adds to Eq. (1), transitions included."""
        return o[2] + (self.min_in_h[k] if o[3] else 0.0) + (self.min_in_r[k] if o[4] else 0.0)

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
                mk = max(self.static_lb, self.option_start(k, o) + o[1] + after)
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
        while True:
            options = self.pruned_options(best)
            if options is None:
                return True
            if tuple(options) == self.c.options:
                return False
            self.restrict(tuple(options))

    @staticmethod
    def _classes(trans: tuple[dict[int, float], ...]) -> list[int]:
        """Representative of each last task's class (index ``i + 1``; ``INITIAL`` included):
        two last tasks are interchangeable when their (live) transition rows agree."""
        seen: dict[tuple[tuple[int, float], ...], int] = {}
        return [
            seen.setdefault(tuple(sorted(trans[i + 1].items())), i)
            for i in range(INITIAL, len(trans) - 1)
        ]

    @staticmethod
    def _min_incoming(trans: tuple[dict[int, float], ...], desc: list[int]) -> list[float]:
        """Cheapest transition into each task from anything that may precede it in a lane."""
        n = len(desc)
        incoming: list[dict[int, float]] = [{} for _ in range(n)]
        for i in range(INITIAL, n):
            for j, w in trans[i + 1].items():
                if i == INITIAL or not desc[j] >> i & 1:
                    incoming[j][i] = w
        out = []
        for k in range(n):
            candidates = n - desc[k].bit_count()  # INITIAL and every non-descendant but k
            values = list(incoming[k].values())
            if len(values) < candidates:
                values.append(0.0)
            out.append(min(values))
        return out

    def ideal(self, s: int) -> _Ideal:
        """The cached summary of ideal ``s``."""
        got = self.ideals.get(s)
        if got is not None:
            return got
        c = self.c
        rem = [k for k in range(c.n) if not s >> k & 1]
        frontier = tuple(p for p in range(c.n) if s >> p & 1 and c.succ_mask[p] & ~s)
        fh = [self.forced_h[k] for k in rem if self.forced_h[k] is not None]
        fr = [self.forced_r[k] for k in rem if self.forced_r[k] is not None]
        tail = c.tail
        got = _Ideal(
            frontier=frontier,
            ready=tuple(k for k in rem if not c.pred_mask[k] & ~s),
            rem_effort=sum(self.ceff[k] for k in rem),
            rem_h=sum(fh) if fh else -_INF,  # type: ignore[arg-type]
            rem_r=sum(fr) if fr else -_INF,  # type: ignore[arg-type]
            rem_area=sum(self.area[k] for k in rem),
            tail_h=max((tail[k] for k in rem if self.forced_h[k] is not None), default=-_INF),
            tail_r=max((tail[k] for k in rem if self.forced_r[k] is not None), default=-_INF),
            tail_any=max((tail[k] for k in rem), default=-_INF),
            can_h=any(self.can_h[k] for k in rem),
            can_r=any(self.can_r[k] for k in rem),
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

    def _moves(self, s: int) -> list[tuple[Any, ...]]:
        """For each ready task of ``s``: ``(k, s', positions of k's predecessors in the state
        vector, where each frontier end of s' comes from (-1: k itself), ideal of s')``."""
        got = self.moves.get(s)
        if got is not None:
            return got
        c = self.c
        frontier = self.ideal(s).frontier
        at = {p: 4 + i for i, p in enumerate(frontier)}
        got = []
        for k in self.ideal(s).ready:
            s2 = s | 1 << k
            nxt = self.ideal(s2)
            src = tuple(-1 if p == k else at[p] for p in nxt.frontier)
            got.append((k, s2, tuple(at[p] for p in c.preds[k]), src, nxt))
        self.moves[s] = got
        return got

    def _tick(self, layer_bound: float) -> None:
        self.expanded += 1
        if self.expanded % _CHECK_EVERY == 0 and time.perf_counter() > self.deadline:
            raise _OutOfTime(layer_bound)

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
        th, tr = self.live_h, self.live_r
        use_h, use_r = self.use_h, self.use_r
        rep_h, rep_r = self.rep_h, self.rep_r
        cut = ub - tol(ub, ub)
        root = (0.0, None, -1, -1)
        layer: dict[tuple[int, int, int], tuple[Any, ...]] = {(0, rep_h[0], rep_r[0]): root}
        # Times play no part here: ideals need only their ready tasks and remaining effort,
        # kept incrementally (the full summaries of `ideal` cost several times more).
        ceff = self.ceff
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
                    for m, _, e, uh, ur in c.options[k]:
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
    ) -> _Best:
        """Minimise an objective that involves the makespan; ``best`` is the incumbent.

        For the lexicographic objective the incumbent should already have the optimal effort,
        so that only states that can still reach it survive.

        Args:
            best: The incumbent.
            beam: Keep only this many states per layer, those of smallest bound: a quick
                heuristic dive for a better incumbent, no proof.
            front: Bi-objective mode (for the lexicographic objective): ``(effort, makespan)``
                points already found; a state survives when some plan through it could be
                outside their weakly dominated region, and every complete state is kept in
                :attr:`finals`.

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
        th, tr = self.live_h, self.live_r
        use_h, use_r = use_eff and self.use_h, use_eff and self.use_r
        rep_h, rep_r = self.rep_h, self.rep_r
        rel, options = c.release, c.options
        static_lb = self.static_lb
        lambdas = self.lambdas
        # without transition efforts, moving a task into an earlier idle gap (in a mode of no
        # more effort) never makes a plan worse: no start gets later, so only "active" orders
        # are needed
        active = not (use_h or use_r)
        cheapest = [min(o[2] for o in opts) for opts in options] if use_eff else None
        ub0, ub1 = best.key
        # a state survives when its bound key beats the incumbent's, as :func:`better` compares;
        # with integral times a makespan below the incumbent's is at least 1 below it
        step = 1.0 if self.integral else 0.0
        cut0, hi0 = ub0 - tol(ub0, ub0), ub0 + tol(ub0, ub0)
        cut1 = ub1 - step + tol(ub1, ub1) if step else ub1 - tol(ub1, ub1)
        if kind is ObjectiveKind.MAKESPAN and step:
            cut0 = ub0 - step + tol(ub0, ub0)
        root_vec = (0.0, c.problem.start, c.ready_h, c.ready_r)
        rem0 = self.ideal(0).rem_effort
        root_f = rem0 if lex else (we * rem0 if use_eff else 0.0) + wm * static_lb
        root = (root_vec, root_f, static_lb, sum(root_vec), None, -1, -1)
        layer: dict[tuple[int, int, int], list[tuple[Any, ...]]] = {
            (0, rep_h[0] if use_h else -1, rep_r[0] if use_r else -1): [root]
        }
        for _ in range(c.n):
            nxt: dict[tuple[int, int, int], list[tuple[Any, ...]]] = {}
            bound = min(e[1] for lst in layer.values() for e in lst)
            for (s, lh, lr), entries in layer.items():
                moves = self._moves(s)
                for entry in entries:
                    self._tick(min(bound, ub0))
                    vec = entry[0]
                    eff, mk, fh, fr = vec[0], vec[1], vec[2], vec[3]
                    cands = []
                    for k, s2, predpos, src, nx in moves:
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
                            cands.append(
                                (start, start + dur, k, m, e, uh, ur, lh2, lr2, s2, src, nx)
                            )
                    if active:
                        early = _earliest_finishes(cands, cheapest)
                    for start, fin, k, m, e, uh, ur, lh2, lr2, s2, src, nx in cands:
                        if active and _fits_before(early, k, uh, ur, start):
                            # another ready task fits in this lane before k would start: doing
                            # it first delays nothing, so this order is never needed
                            continue
                        fh2 = fin if uh else fh
                        fr2 = fin if ur else fr
                        mk2 = fin if fin > mk else mk
                        eff2 = eff + e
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
                            # C >= lam (fh + H) + (1 - lam) (fr + R) (LP duality); a lane
                            # that may get no work only counts from the earliest free time
                            fhe = fh2 if nx.rem_h > -_INF else lo2
                            fre = fr2 if nx.rem_r > -_INF else lo2
                            for lam, work in zip(lambdas, nx.lanes, strict=True):
                                v = lam * fhe + (1.0 - lam) * fre + work
                                if v > lb:
                                    lb = v
                            if lb >= lb_cut:
                                continue
                            ends = tuple(
                                fin if j < 0 else (vec[j] if vec[j] > lo else lo) for j in src
                            )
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
                        vec2 = (eff2 if use_eff else 0.0, mk2, fh2, fr2, *ends)
                        key = (s2, lh2, lr2)
                        lst = nxt.get(key)
                        total = sum(vec2)
                        new = (vec2, f0, lb, total, entry, k, m)
                        if lst is None:
                            nxt[key] = [new]
                            continue
                        # a vector can only dominate one of no smaller sum
                        dominated = False
                        keep = []
                        for old in lst:
                            if old[3] <= total:
                                if all(map(le, old[0], vec2)):
                                    dominated = True
                                    break
                                keep.append(old)
                            elif not all(map(le, vec2, old[0])):
                                keep.append(old)
                        if not dominated:
                            keep.append(new)
                            nxt[key] = keep
            count = sum(len(v) for v in nxt.values())
            self.generated += count
            if beam is not None and count > beam:
                kept = sorted(
                    (
                        (e[1], e[2], i, key, e)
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
                order, modes = _path(entry)
                eff, mk = evaluate(c, order, modes)
                found = objective_key(obj, eff, mk)
                if better(found, best.key):
                    best = _Best(found, order, modes)
        return best


def _live(
    trans: tuple[dict[int, float], ...], able: list[bool], anc: list[int]
) -> tuple[dict[int, float], ...]:
    """The transitions that can still happen (row 0: the agent's initial position): between
    tasks the agent is ``able`` to do, never into an ancestor of the task left (done before it).
    Class representatives are looked up in these rows, so they must hold only such entries."""
    rows: list[dict[int, float]] = [{j: w for j, w in trans[0].items() if able[j]}]
    for i in range(len(anc)):
        row = trans[i + 1] if able[i] else {}
        rows.append({j: w for j, w in row.items() if able[j] and not anc[i] >> j & 1})
    return tuple(rows)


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
    cuts = {0.0, 0.5, 1.0}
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
    """

    name: ClassVar[str] = "exact"

    def solve(self, problem: SchedulingProblem, options: SolveOptions) -> Plan:
        """Plan optimally.

        Raises:
            PlanningError: a weighted objective with a negative weight.
        """
        objective = options.objective
        check_weights(objective)
        deadline = time.perf_counter() + options.time_limit
        c = compile_problem(problem)
        search = _Search(c, objective, deadline)
        key, order, modes, rule = greedy_schedule(c, objective, deadline, search.root_key())
        status, bound = ProofStatus.OPTIMAL, -_INF
        best = _Best(key, order, modes)
        try:
            best = _solve(search, best)
        except _OutOfTime as out:
            status, bound = ProofStatus.FEASIBLE, out.bound
            best = out.best if out.best is not None else best
        info = {
            "expanded": search.expanded,
            "generated": search.generated,
            "ideals": len(search.ideals),
            "greedy_rule": rule,
        }
        return make_plan(c, best.order, best.modes, objective, status, bound, info)


def _solve(search: _Search, best: _Best) -> _Best:
    """Dispatch on the objective kind.

    Raises:
        _OutOfTime: with the bound in objective units and the best plan found so far.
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
        try:
            found = search.effort_search(best.key[0] / scale)
        except _OutOfTime as out:
            raise _OutOfTime(scale * out.bound) from None
        return best if found is None else _keyed(c, objective, *found)
    if kind is ObjectiveKind.LEXICOGRAPHIC:
        # the effort optimum first; the timed search then keeps only states that reach it
        if search.reduce(best.key):
            return best
        found = search.effort_search(best.key[0])
        if found is not None:
            candidate = _keyed(c, objective, *found)
            if better(candidate.key, best.key):
                best = candidate
        try:
            return _timed(search, best)
        except _OutOfTime:
            # the effort part, the reported cost, is proven
            raise _OutOfTime(best.key[0], best) from None
    return _timed(search, best)


def _timed(search: _Search, best: _Best) -> _Best:
    """Reduce the options, find a better incumbent quickly, then search exhaustively."""
    if search.reduce(best.key):
        return best
    # the priority rules again on the reduced options, whose modes are often forced by now
    key, order, modes, _ = greedy_schedule(search.c, search.objective)
    if better(key, best.key):
        best = _Best(key, order, modes)
    for width in _BEAMS:
        if search.reduce(best.key):
            return best
        try:
            best = search.timed_search(best, width)
        except _OutOfTime:
            # a beam drops states, so only the root bound holds
            raise _OutOfTime(search.root_value(), best) from None
    if search.reduce(best.key):
        return best
    try:
        return search.timed_search(best)
    except _OutOfTime as out:
        raise _OutOfTime(max(out.bound, search.root_value()), best) from None


def _keyed(c: Compiled, objective: Objective, order: list[int], modes: list[int]) -> _Best:
    """The incumbent record of a solution."""
    eff, mk = evaluate(c, order, modes)
    return _Best(objective_key(objective, eff, mk), order, modes)
