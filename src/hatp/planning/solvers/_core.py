"""Integer-indexed view of a problem for the solvers' inner loops, and what they share.

The solvers search over (order, modes) pairs and evaluate thousands to millions of them, so they
work on plain tuples, ints and bitmasks instead of the dataclasses of
:mod:`hatp.planning.problem`. Every returned plan is rebuilt with :func:`hatp.planning.plan.decode`
and :func:`hatp.planning.objective.cost_terms`, so the reported times and costs never depend on
this module's arithmetic.

Effort is kept *signed* here: a human or joint task adds its effort, a robot task subtracts it,
and every transition (either agent's) adds its effort, which turns Eq. (1) into a plain sum over
the chosen options and lane successions.

Lanes are the crew's agents in declared order. The hand-tuned two-lane searches (``exact``, the
greedy and enumeration fast paths) read lane 0 and lane 1 through ``ready_h``/``trans_h`` and
``ready_r``/``trans_r`` and an option's two lane flags (names from the paper's cell: on the
default crew lane 0 is the human, lane 1 the robot); they serve every crew of at most two agents,
whatever their names and kinds. A larger crew is compiled with per-lane tables (``ready``,
``trans``, ``lanes_of``) that the general paths read.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any

from hatp.errors import PlanningError
from hatp.planning.objective import CostTerms, Objective, ObjectiveKind, cost_terms
from hatp.planning.plan import Plan, ProofStatus, decode
from hatp.planning.problem import INITIAL, Agent, Mode, SchedulingProblem

MODES: tuple[Mode, Mode, Mode] = (Mode.HUMAN, Mode.ROBOT, Mode.BOTH)
"""Mode of each mode code of the default crew (0 human, 1 robot, 2 both); any crew's codes are
its compiled problem's :attr:`Compiled.modes`."""

Option = tuple[int, float, float, bool, bool]
"""``(mode code, duration, signed effort, uses lane 0, uses lane 1)``; the lane flags are False
for a crew of more than two agents (see :attr:`Compiled.lanes_of`)."""

REL_TOL = 1e-9
"""Relative tolerance under which two objective values count as equal (float sums differ in
their last bits depending on the order of addition)."""


@dataclass(frozen=True)
class Compiled:
    """A problem as tuples indexed by task.

    Attributes:
        problem: The original problem.
        n: Number of tasks.
        pred_mask: Bitmask of the direct predecessors of each task.
        succ_mask: Bitmask of the direct successors of each task.
        preds: Direct predecessors of each task.
        succs: Direct successors of each task.
        options: The allowed options of each task (see :data:`Option`).
        release: Earliest start of each task, the plan start included.
        ready_h: When the human is free.
        ready_r: When the robot is free.
        trans_h: ``trans_h[i + 1][j]``: human transition effort from ``i`` (``INITIAL`` at
            index 0) to ``j``; missing keys are 0.
        trans_r: The same for the robot, also a cost (not negated like its task efforts).
        has_trans_h: Whether any human transition is non-zero.
        has_trans_r: Whether any robot transition is non-zero.
        min_dur: Shortest duration of each task over its options.
        tail: Longest path of shortest durations from each task's start to the end of the DAG.
        topo: A topological order.
        agents: The lanes: the crew's agents in declared order.
        modes: Mode of each mode code. For a crew of at most two agents: lane 0 alone, lane 1
            alone, both (the default crew's human, robot, both).
        lanes_of: The lanes each mode code occupies.
        ready: When each lane's agent is free.
        trans: ``trans[lane][i + 1][j]``, as ``trans_h``, for every lane.
    """

    problem: SchedulingProblem
    n: int
    pred_mask: tuple[int, ...]
    succ_mask: tuple[int, ...]
    preds: tuple[tuple[int, ...], ...]
    succs: tuple[tuple[int, ...], ...]
    options: tuple[tuple[Option, ...], ...]
    release: tuple[float, ...]
    ready_h: float
    ready_r: float
    trans_h: tuple[dict[int, float], ...]
    trans_r: tuple[dict[int, float], ...]
    has_trans_h: bool
    has_trans_r: bool
    min_dur: tuple[float, ...]
    tail: tuple[float, ...]
    topo: tuple[int, ...]
    agents: tuple[Agent, ...]
    modes: tuple[Mode, ...]
    lanes_of: tuple[tuple[int, ...], ...]
    ready: tuple[float, ...]
    trans: tuple[tuple[dict[int, float], ...], ...]

    @cached_property
    def mode_code(self) -> dict[tuple[int, ...], int]:
        """The mode code of each lane set that is a mode (see :attr:`lanes_of`)."""
        return {lanes: m for m, lanes in enumerate(self.lanes_of)}

    @property
    def two_lane(self) -> bool:
        """Whether the crew has at most two agents (the two-lane searches apply)."""
        return len(self.agents) <= 2


def compile_problem(problem: SchedulingProblem, objective: Objective | None = None) -> Compiled:
    """Build the tuple view of ``problem``.

    Args:
        problem: The problem.
        objective: When given and without an effort term (the makespan objective), the
            transition tables are left empty: on large cells they are most of the work, and
            nothing compared under that objective depends on them.
    """
    n = len(problem.tasks)
    agents = problem.crew.agents
    lane = {a: i for i, a in enumerate(agents)}
    if len(agents) <= 2:
        # lane 0 alone, lane 1 alone, both: the codes the two-lane searches are written for
        modes: list[Mode] = list(problem.crew.pair_modes)
    else:
        modes = sorted(
            {o.mode for t in problem.tasks for o in t.options}, key=problem.crew.team_order
        )
    lanes_of = tuple(tuple(sorted(lane[a] for a in m.agents)) for m in modes)
    two = len(agents) <= 2
    # per mode once: its code, the sign of its effort in Eq. 1 and its two lane flags
    of = {
        m: (
            c,
            1.0 if problem.crew.human(m) else -1.0,
            two and 0 in lanes_of[c],
            two and 1 in lanes_of[c],
        )
        for c, m in enumerate(modes)
    }
    options: list[tuple[Option, ...]] = []
    for t in problem.tasks:
        opts = []
        for o in t.options:
            m, sign, first, second = of[o.mode]
            opts.append((m, o.duration, sign * o.effort, first, second))
        options.append(tuple(opts))
    trans: list[list[dict[int, float]]] = [
        [{} for _ in range(n + 1)] for _ in range(max(2, len(agents)))
    ]
    timed_only = objective is not None and not uses_effort(objective)
    for (agent, i, j), w in () if timed_only else problem.transitions.items():
        if w:
            trans[lane[agent]][i + 1][j] = w
    pred_mask = [0] * n
    succ_mask = [0] * n
    for i, j in problem.precedence:
        pred_mask[j] |= 1 << i
        succ_mask[i] |= 1 << j
    topo = _topological(n, problem.predecessors, problem.successors)
    min_dur, tail = _paths(problem, topo, options)
    assert INITIAL == -1  # the ``i + 1`` indexing above relies on it
    ready = tuple(problem.ready_time(a) for a in agents)
    padded = (*ready, problem.start)  # a one-agent crew's lane 1 is never used
    return Compiled(
        problem=problem,
        n=n,
        pred_mask=tuple(pred_mask),
        succ_mask=tuple(succ_mask),
        preds=problem.predecessors,
        succs=problem.successors,
        options=tuple(options),
        release=tuple(max(problem.start, t.release) for t in problem.tasks),
        ready_h=padded[0],
        ready_r=padded[1],
        trans_h=tuple(trans[0]),
        trans_r=tuple(trans[1]),
        has_trans_h=any(trans[0]),
        has_trans_r=any(trans[1]),
        min_dur=min_dur,
        tail=tail,
        topo=topo,
        agents=agents,
        modes=tuple(modes),
        lanes_of=lanes_of,
        ready=ready,
        trans=tuple(tuple(t) for t in trans[: len(agents)]),
    )


def _topological(
    n: int, preds: Sequence[Sequence[int]], succs: Sequence[Sequence[int]]
) -> tuple[int, ...]:
    """A topological order (Kahn's algorithm; the problem guarantees there is no cycle)."""
    indeg = [len(p) for p in preds]
    order = [k for k in range(n) if not indeg[k]]
    for k in order:  # the list grows while it is walked
        for j in succs[k]:
            indeg[j] -= 1
            if not indeg[j]:
                order.append(j)
    return tuple(order)


def _paths(
    problem: SchedulingProblem, topo: Sequence[int], options: Sequence[tuple[Option, ...]]
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Shortest duration of each task and the longest path of those from it to the end."""
    min_dur = tuple(min([o[1] for o in opts]) for opts in options)
    tail = [0.0] * len(options)
    succs = problem.successors
    for k in reversed(topo):
        longest = 0.0
        for s in succs[k]:
            if tail[s] > longest:
                longest = tail[s]
        tail[k] = min_dur[k] + longest
    return min_dur, tuple(tail)


def with_options(c: Compiled, options: Sequence[tuple[Option, ...]]) -> Compiled:
    """``c`` restricted to ``options`` (each a non-empty subset of the task's options)."""
    min_dur, tail = _paths(c.problem, c.topo, options)
    return replace(c, options=tuple(options), min_dur=min_dur, tail=tail)


def within_effort(c: Compiled, effort: float) -> Compiled:
    """``c`` with only the options that can be part of a plan of signed effort ``effort`` or
    less: an option costing more than its task's cheapest by over the slack of ``effort``
    against the cheapest options of all tasks cannot (transitions only add)."""
    cheap = [min(o[2] for o in opts) for opts in c.options]
    slack = effort - sum(cheap) + 1e-9 * max(1.0, abs(effort))
    return with_options(
        c, [tuple(o for o in opts if o[2] - cheap[k] <= slack) for k, opts in enumerate(c.options)]
    )


def interchangeable(c: Compiled) -> tuple[tuple[int, ...], ...]:
    """The classes (two lanes or more, in lane order) of lanes whose agents are
    interchangeable: of one kind, free at once, with the same transitions, and with every
    option of every task matched, the one for the other, by an option of the same duration and
    effort (two identical robots). Relabelling them in any plan gives a plan of the same
    times and cost."""
    crew = c.problem.crew
    options = [{(c.lanes_of[o[0]], o[1], o[2]) for o in opts} for opts in c.options]

    def swappable(a: int, b: int) -> bool:
        if crew.kind(c.agents[a]) is not crew.kind(c.agents[b]):
            return False
        if c.ready[a] != c.ready[b] or c.trans[a] != c.trans[b]:
            return False
        swap = {a: b, b: a}
        return all(
            {(tuple(sorted(swap.get(x, x) for x in used)), d, e) for used, d, e in opts} == opts
            for opts in options
        )

    # swaps compose, so a lane like one of a class's members is like all of them
    classes: list[list[int]] = []
    for lane in range(len(c.agents)):
        for members in classes:
            if swappable(members[0], lane):
                members.append(lane)
                break
        else:
            classes.append([lane])
    return tuple(tuple(members) for members in classes if len(members) > 1)


def relabelled(c: Compiled, relabel: dict[int, int], modes: Sequence[int]) -> list[int]:
    """``modes`` (mode codes) with each lane ``x`` in them replaced by ``relabel[x]``."""
    return [c.mode_code[tuple(sorted(relabel.get(x, x) for x in c.lanes_of[m]))] for m in modes]


def apart_first(c: Compiled, classes: Sequence[tuple[int, ...]], modes: Sequence[int]) -> list[int]:
    """``modes`` (a mode code per task, in task order) with interchangeable agents relabelled
    so that, of two consecutive agents ``a < b`` of a class of :func:`interchangeable`, the
    first task that uses one of them without the other uses ``a``: the one plan of each set of
    relabelled plans that CP-SAT's symmetry breaking keeps. Sorting a class's agents by their
    task-use vectors (greatest first, in task order) is such a relabelling."""

    def uses(lane: int) -> tuple[bool, ...]:
        return tuple(lane in c.lanes_of[m] for m in modes)

    relabel: dict[int, int] = {}
    for members in classes:
        ranked = sorted(members, key=uses, reverse=True)
        relabel.update(zip(ranked, members, strict=True))
    return relabelled(c, relabel, modes)


def transition_classes(trans: Sequence[dict[int, float]]) -> list[int]:
    """Representative of each last task's class (index ``i + 1``; ``INITIAL`` included): two
    last tasks of a lane are interchangeable when their transition rows agree."""
    seen: dict[tuple[tuple[int, float], ...], int] = {}
    return [
        seen.setdefault(tuple(sorted(trans[i + 1].items())), i)
        for i in range(INITIAL, len(trans) - 1)
    ]


def evaluate(c: Compiled, order: Sequence[int], modes: Sequence[int]) -> tuple[float, float]:
    """Signed effort and makespan of decoding ``order`` with mode codes ``modes``.

    The time arithmetic is the same as :func:`~hatp.planning.plan.decode` (maxima and one
    addition per task), so the makespan is bit-identical to the decoded schedule's.
    """
    free = list(c.ready)
    last = [INITIAL] * len(free)
    end = [0.0] * c.n
    effort = 0.0
    makespan = c.problem.start
    for k, m in zip(order, modes, strict=True):
        opt = next(o for o in c.options[k] if o[0] == m)
        dur, eff = opt[1], opt[2]
        start = c.release[k]
        lanes = c.lanes_of[m]
        for lane in lanes:
            start = max(start, free[lane])
            eff += c.trans[lane][last[lane] + 1].get(k, 0.0)
        for p in c.preds[k]:
            start = max(start, end[p])
        fin = start + dur
        end[k] = fin
        for lane in lanes:
            free[lane], last[lane] = fin, k
        effort += eff
        makespan = max(makespan, fin)
    return effort, makespan


def objective_key(objective: Objective, effort: float, makespan: float) -> tuple[float, float]:
    """:meth:`Objective.key` from just the Eq. (1) effort and the makespan."""
    return objective.key(CostTerms(effort, 0.0, 0.0, makespan, 0.0))


def tol(a: float, b: float) -> float:
    """Absolute tolerance for comparing ``a`` and ``b``."""
    return REL_TOL * max(1.0, abs(a), abs(b))


def close(a: float, b: float) -> bool:
    """``a`` and ``b`` are equal up to rounding."""
    return abs(a - b) <= tol(a, b)


def better(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Key ``a`` is strictly better than key ``b`` (lexicographic, rounding ignored)."""
    if not close(a[0], b[0]):
        return a[0] < b[0]
    return a[1] < b[1] - tol(a[1], b[1])


def uses_effort(objective: Objective) -> bool:
    """Whether the effort (and so the transitions) is part of the objective."""
    return objective.kind is not ObjectiveKind.MAKESPAN and not (
        objective.kind is ObjectiveKind.WEIGHTED and objective.effort_weight == 0.0
    )


def check_weights(objective: Objective) -> None:
    """Bounding needs non-negative weights; negative ones would reward a longer makespan."""
    if objective.kind is ObjectiveKind.WEIGHTED and (
        objective.effort_weight < 0 or objective.makespan_weight < 0
    ):
        raise PlanningError(
            "the weighted objective needs effort_weight >= 0 and makespan_weight >= 0, got "
            f"{objective.effort_weight} and {objective.makespan_weight}"
        )


def make_plan(
    c: Compiled,
    order: Sequence[int],
    modes: Sequence[int],
    objective: Objective,
    status: ProofStatus,
    bound: float | None,
    info: dict[str, Any] | None = None,
) -> Plan:
    """Decode ``order`` with mode codes ``modes`` into a :class:`Plan` with its cost terms.

    For an optimal plan the bound is its own cost as computed from the decoded schedule.
    """
    entries = decode(c.problem, order, [c.modes[m] for m in modes])
    terms = cost_terms(c.problem, entries)
    if status is ProofStatus.OPTIMAL:
        bound = objective.value(terms)
    elif bound is not None and math.isfinite(bound):
        bound = min(bound, objective.value(terms))
    else:
        bound = None
    return Plan(
        tasks=tuple(entries),
        objective=objective,
        terms=terms,
        status=status,
        bound=bound,
        info=dict(info or {}),
    )
