"""Solvers: exact == enumerate on random instances for every objective, every plan valid.

The strategies and the plan checker here are also used by ``test_pareto.py``.
"""

from __future__ import annotations

import itertools
import math
import os
import threading
import time
from collections.abc import Iterable, Sequence
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from hatp.bench.instances import draping_instance, layered_instance
from hatp.common import DEFAULT_CREW
from hatp.errors import PlanningError
from hatp.model.cell import load_cell
from hatp.planning.dag import PlanDAG
from hatp.planning.objective import Objective, ObjectiveKind, cost_terms
from hatp.planning.plan import Plan, PlannedTask, ProofStatus, decode
from hatp.planning.problem import (
    INITIAL,
    Agent,
    Mode,
    ModeOption,
    SchedulingProblem,
    TaskNode,
    make_problem,
)
from hatp.planning.replan import Planner
from hatp.planning.solvers._core import MODES, compile_problem
from hatp.planning.solvers.auto import GAP_TARGET
from hatp.planning.solvers.base import Progress, SolveOptions
from hatp.planning.solvers.cpsat import CpSatSolver
from hatp.planning.solvers.enumerate import EnumerateSolver
from hatp.planning.solvers.exact import ExactSolver, solve_compiled
from hatp.planning.solvers.greedy import GreedySolver
from hatp.planning.solvers.registry import SOLVERS, get_solver, solver_class
from tests.conftest import EXAMPLES

OBJECTIVES = (
    Objective(ObjectiveKind.EFFORT),
    Objective(ObjectiveKind.MAKESPAN),
    Objective(ObjectiveKind.WEIGHTED, 1.0, 0.5),
    Objective(ObjectiveKind.LEXICOGRAPHIC),
)
"""One objective of each kind."""

MODE_SETS = (
    (Mode.HUMAN,),
    (Mode.ROBOT,),
    (Mode.BOTH,),
    (Mode.HUMAN, Mode.ROBOT),
    (Mode.HUMAN, Mode.BOTH),
    (Mode.ROBOT, Mode.BOTH),
    (Mode.HUMAN, Mode.ROBOT, Mode.BOTH),
)


def leaves(problem: SchedulingProblem) -> int:
    """(topological order, mode assignment) pairs: what enumerate visits."""
    n = len(problem)
    pred = [0] * n
    for i, j in problem.precedence:
        pred[j] |= 1 << i
    ways = {0: 1}
    for _ in range(n):
        nxt: dict[int, int] = {}
        for s, w in ways.items():
            for k in range(n):
                if not s >> k & 1 and not pred[k] & ~s:
                    nxt[s | 1 << k] = nxt.get(s | 1 << k, 0) + w
        ways = nxt
    return sum(ways.values()) * math.prod(len(t.options) for t in problem.tasks)


# Values are multiples of 0.5 so that sums are exact and "equal effort" means equal: the
# lexicographic objective breaks effort ties by makespan, and float noise would make the
# reference answer depend on the order of addition.
_half = st.integers(-6, 18).map(lambda x: x / 2)
_duration = st.integers(0, 12).map(lambda x: x / 2)


@st.composite
def problems(draw: st.DrawFn, max_tasks: int = 7, max_leaves: int = 20_000) -> SchedulingProblem:
    """Random small problems: a DAG, allowed modes, durations (some 0), efforts (some < 0),
    release times, agent ready times and sequence-dependent transitions of both agents.

    Above ``max_leaves`` enumeration leaves, tasks lose modes and then gain arcs until the
    instance is small enough to enumerate quickly.
    """
    n = draw(st.integers(1, max_tasks))
    tasks = []
    for k in range(n):
        modes = draw(st.sampled_from(MODE_SETS))
        options = tuple(ModeOption(m, draw(_duration), draw(_half)) for m in modes)
        release = draw(st.sampled_from((0.0, 0.0, 0.0, 1.5, 4.0)))
        tasks.append(TaskNode(f"t{k}", options, release))
    density = draw(st.sampled_from((0.0, 0.2, 0.4, 0.7)))
    arcs = {(i, j) for i in range(n) for j in range(i + 1, n) if draw(st.floats(0, 1)) < density}
    trans: dict[tuple[Agent, int, int], float] = {}
    for _ in range(draw(st.integers(0, 3 * n))):
        agent = draw(st.sampled_from(list(DEFAULT_CREW)))
        i = draw(st.integers(INITIAL, n - 1))
        j = draw(st.integers(0, n - 1))
        if i != j:
            trans[(agent, i, j)] = draw(_half)
    ready = {
        Agent.HUMAN: draw(st.sampled_from((0.0, 0.0, 2.0))),
        Agent.ROBOT: draw(st.sampled_from((0.0, 0.0, 3.5))),
    }
    start = draw(st.sampled_from((0.0, 0.0, 1.0)))
    problem = SchedulingProblem(tuple(tasks), tuple(sorted(arcs)), trans, ready, start)
    while leaves(problem) > max_leaves:
        problem = _shrink(problem)
    return problem


def _shrink(problem: SchedulingProblem) -> SchedulingProblem:
    """Drop a mode of the task with most modes, or else chain two unordered tasks."""
    tasks = list(problem.tasks)
    widest = max(range(len(tasks)), key=lambda k: len(tasks[k].options))
    if len(tasks[widest].options) > 1:
        t = tasks[widest]
        tasks[widest] = TaskNode(t.name, t.options[:-1], t.release)
        return SchedulingProblem(
            tuple(tasks),
            problem.precedence,
            problem.transitions,
            problem.agent_ready,
            problem.start,
        )
    arcs = set(problem.precedence)
    for i in range(len(tasks)):
        for j in range(i + 1, len(tasks)):
            if (i, j) not in arcs:
                arcs.add((i, j))
                return SchedulingProblem(
                    problem.tasks,
                    tuple(sorted(arcs)),
                    problem.transitions,
                    problem.agent_ready,
                    problem.start,
                )
    raise AssertionError("a total order with single modes is always small enough")


def check_plan(problem: SchedulingProblem, plan: Plan, eps: float = 1e-9) -> None:
    """Assert that ``plan`` is a valid schedule of ``problem`` and its terms are right.

    Written independently of the solvers and of :func:`hatp.planning.objective.cost_terms`.
    """
    names = [t.task for t in plan.tasks]
    assert sorted(names) == sorted(t.name for t in problem.tasks), "each task exactly once"
    by_name = {t.task: t for t in plan.tasks}
    for k, node in enumerate(problem.tasks):
        entry = by_name[node.name]
        option = next((o for o in node.options if o.mode is entry.mode), None)
        assert option is not None, f"{node.name}: mode {entry.mode} not allowed"
        assert math.isclose(entry.end - entry.start, option.duration, abs_tol=eps)
        assert entry.start >= max(problem.start, node.release) - eps
        for agent in entry.mode.agents:
            assert entry.start >= problem.agent_ready.get(agent, 0.0) - eps
        for p in problem.predecessors[k]:
            assert by_name[problem.tasks[p].name].end <= entry.start + eps, "precedence"
    for agent in DEFAULT_CREW:
        lane = [t for t in plan.tasks if agent in t.mode.agents]  # plan order = lane order
        for a, b in itertools.pairwise(lane):
            assert a.end <= b.start + eps, f"{agent} overlaps {a.task} and {b.task}"
    assert plan.terms is not None
    assert math.isclose(plan.terms.effort, reference_effort(problem, plan.tasks), abs_tol=1e-6)
    makespan = max([problem.start, *(t.end for t in plan.tasks)])
    assert math.isclose(plan.terms.makespan, makespan, abs_tol=1e-9)


def reference_effort(problem: SchedulingProblem, entries: Sequence[PlannedTask]) -> float:
    """Eq. (1) of a schedule whose entries are in lane order: human and joint task efforts minus
    robot task efforts, plus every transition of either agent (a transition is always a cost)."""
    effort = 0.0
    for agent in DEFAULT_CREW:
        prev = INITIAL
        for t in entries:
            if agent in t.mode.agents:
                k = problem.index[t.task]
                effort += problem.transitions.get((agent, prev, k), 0.0)
                prev = k
    for t in entries:
        e = problem.tasks[problem.index[t.task]].option(t.mode).effort
        effort += -e if t.mode is Mode.ROBOT else e
    return effort


def keys_equal(a: Iterable[float], b: Iterable[float], tol: float = 1e-6) -> bool:
    """Two objective keys agree."""
    return all(math.isclose(x, y, abs_tol=tol) for x, y in zip(a, b, strict=True))


def key_at_least(a: tuple[float, float], b: tuple[float, float], tol: float = 1e-6) -> bool:
    """Key ``a`` is no better than key ``b``."""
    if not math.isclose(a[0], b[0], abs_tol=tol):
        return a[0] > b[0]
    return a[1] >= b[1] - tol


def _key(plan: Plan) -> tuple[float, float]:
    assert plan.terms is not None
    return plan.objective.key(plan.terms)


WEIGHTS = st.sampled_from(((1.0, 0.5), (0.0, 1.0), (1.0, 0.0), (2.0, 3.0), (0.25, 1.0)))


def _ancestor_transition_case() -> SchedulingProblem:
    """Found by the CP-SAT comparison: t1 and t2 leave the robot with the same transitions
    towards what can follow them, except t0, which can follow t2 but is t1's ancestor."""
    tasks = [
        TaskNode("t0", (ModeOption(Mode.ROBOT, 0.0, -1.0),)),
        TaskNode("t1", (ModeOption(Mode.HUMAN, 0.0, 0.0), ModeOption(Mode.ROBOT, 0.0, 0.0))),
        TaskNode("t2", (ModeOption(Mode.HUMAN, 0.0, 0.0), ModeOption(Mode.ROBOT, 0.0, 0.0))),
        *(TaskNode(f"t{k}", (ModeOption(Mode.HUMAN, 0.0, 0.0),)) for k in (3, 4, 5)),
    ]
    arcs = [("t0", "t1"), ("t0", "t3"), ("t1", "t3"), ("t2", "t3"), ("t3", "t4"), ("t4", "t5")]
    transitions = {
        (Agent.ROBOT, None, "t0"): 0.5,
        (Agent.ROBOT, "t0", "t1"): 0.5,
        (Agent.ROBOT, "t1", "t0"): 1.0,
    }
    return make_problem(tasks, arcs, transitions, agent_ready={Agent.HUMAN: 2.0})


@settings(max_examples=250, deadline=None)
@given(problems(max_leaves=5_000), WEIGHTS)
@example(_ancestor_transition_case(), (1.0, 0.5))
def test_exact_equals_enumerate_for_every_objective(
    problem: SchedulingProblem, weights: tuple[float, float]
) -> None:
    objectives = [*OBJECTIVES, Objective(ObjectiveKind.WEIGHTED, *weights)]
    for objective in objectives:
        options = SolveOptions(objective=objective, time_limit=60.0)
        reference = EnumerateSolver().solve(problem, options)
        exact = ExactSolver().solve(problem, options)
        greedy = GreedySolver().solve(problem, options)
        assert reference.status is ProofStatus.OPTIMAL
        assert exact.status is ProofStatus.OPTIMAL
        assert keys_equal(_key(exact), _key(reference)), objective
        assert key_at_least(_key(greedy), _key(exact))
        assert exact.bound == pytest.approx(exact.cost)
        assert greedy.status is ProofStatus.HEURISTIC
        for plan in (reference, exact, greedy):
            check_plan(problem, plan)


@settings(max_examples=40, deadline=None)
@given(problems(max_leaves=5_000))
def test_cpsat_equals_exact(problem: SchedulingProblem) -> None:
    for objective in OBJECTIVES:
        options = SolveOptions(objective=objective, time_limit=20.0)
        exact = ExactSolver().solve(problem, options)
        cpsat = get_solver("cpsat").solve(problem, options)
        check_plan(problem, cpsat)
        assert cpsat.status is ProofStatus.OPTIMAL, cpsat.info
        assert keys_equal(_key(cpsat), _key(exact)), objective


@settings(max_examples=25, deadline=None)
@given(problems(max_leaves=5_000), st.sampled_from(OBJECTIVES))
def test_every_solver_returns_a_valid_plan(
    problem: SchedulingProblem, objective: Objective
) -> None:
    options = SolveOptions(objective=objective, time_limit=10.0)
    best = ExactSolver().solve(problem, options)
    for name in SOLVERS:
        plan = get_solver(name).solve(problem, options)
        check_plan(problem, plan)
        assert key_at_least(_key(plan), _key(best))
        if plan.status is ProofStatus.OPTIMAL:
            assert keys_equal(_key(plan), _key(best)), name
        if plan.bound is not None:
            assert plan.cost is not None and plan.bound <= plan.cost + 1e-6


def test_decimal_values_are_scaled_for_cpsat() -> None:
    problem = make_problem(
        [
            TaskNode("a", (ModeOption(Mode.HUMAN, 1.25, 0.3), ModeOption(Mode.ROBOT, 2.5, 0.1))),
            TaskNode("b", (ModeOption(Mode.HUMAN, 0.75, 0.2), ModeOption(Mode.BOTH, 0.5, 0.45))),
            TaskNode("c", (ModeOption(Mode.ROBOT, 1.05, 0.05),)),
        ],
        [("a", "c")],
        {(Agent.ROBOT, "a", "c"): 0.15},
    )
    for objective in OBJECTIVES:
        options = SolveOptions(objective=objective)
        cpsat = get_solver("cpsat").solve(problem, options)
        exact = ExactSolver().solve(problem, options)
        check_plan(problem, cpsat)
        assert cpsat.status is ProofStatus.OPTIMAL
        assert keys_equal(_key(cpsat), _key(exact))
    assert cpsat.info["time_scale"] == 100 and cpsat.info["effort_scale"] == 100


def test_cpsat_uses_a_warm_start_and_is_deterministic() -> None:
    problem = layered_instance(30, width=6, seed=3)
    options = SolveOptions(objective=Objective(ObjectiveKind.MAKESPAN), time_limit=1.0, seed=7)
    hint = GreedySolver().solve(problem, options)
    from hatp.planning.solvers.cpsat import CpSatSolver

    warm = CpSatSolver(hint=hint).solve(problem, options)
    check_plan(problem, warm)
    assert key_at_least(_key(hint), _key(warm))
    small = draping_instance(2)
    first = CpSatSolver().solve(small, options)
    second = CpSatSolver().solve(small, options)
    assert [(t.task, t.mode, t.start) for t in first.tasks] == [
        (t.task, t.mode, t.start) for t in second.tasks
    ]


def test_enumerate_refuses_large_instances() -> None:
    tasks = [TaskNode(f"t{k}", (ModeOption(Mode.HUMAN, 1.0, 1.0),)) for k in range(11)]
    chain = [(f"t{k}", f"t{k + 1}") for k in range(10)]
    problem = make_problem(tasks, chain)
    with pytest.raises(PlanningError, match=r"11 tasks.*limit of 10"):
        EnumerateSolver().solve(problem, SolveOptions())
    plan = EnumerateSolver().solve(problem, SolveOptions(max_tasks=11))
    assert plan.status is ProofStatus.OPTIMAL
    check_plan(problem, plan)


def test_enumerate_stops_at_the_time_limit() -> None:
    tasks = [TaskNode(f"t{k}", tuple(ModeOption(m, 1.0 + k, 1.0) for m in MODES)) for k in range(9)]
    problem = make_problem(tasks)
    t0 = time.perf_counter()
    plan = EnumerateSolver().solve(problem, SolveOptions(time_limit=0.2))
    assert time.perf_counter() - t0 < 2.0
    assert plan.status is ProofStatus.HEURISTIC and plan.info["complete"] is False
    check_plan(problem, plan)


def test_exact_out_of_time_returns_a_feasible_plan_with_a_bound() -> None:
    # not proven in 2 s (seed 1 is now proven at once: its lanes' best split is met)
    problem = layered_instance(60, width=12, density=0.2, seed=2)
    options = SolveOptions(objective=Objective(ObjectiveKind.MAKESPAN), time_limit=0.2)
    t0 = time.perf_counter()
    plan = ExactSolver().solve(problem, options)
    assert time.perf_counter() - t0 < 2.0
    check_plan(problem, plan)
    assert plan.status is ProofStatus.FEASIBLE
    assert plan.bound is not None and plan.cost is not None
    assert 0 < plan.bound <= plan.cost
    assert plan.gap is not None and 0 <= plan.gap < 1


def test_exact_proves_the_draping_cell_quickly() -> None:
    problem = draping_instance(5)
    for kind in (ObjectiveKind.EFFORT, ObjectiveKind.MAKESPAN):
        options = SolveOptions(objective=Objective(kind))
        t0 = time.perf_counter()
        plan = ExactSolver().solve(problem, options)
        elapsed = time.perf_counter() - t0
        assert plan.status is ProofStatus.OPTIMAL
        assert elapsed < 0.5, f"{kind}: {elapsed:.3f} s"
        check_plan(problem, plan)
    # the effort optimum lets the robot do everything it can and the operator only drape
    effort = ExactSolver().solve(problem, SolveOptions(objective=Objective(ObjectiveKind.EFFORT)))
    assert {t.mode for t in effort.tasks if not t.task.startswith("drape")} == {Mode.ROBOT}


def test_weighted_objective_with_negative_weight_is_refused() -> None:
    problem = draping_instance(1)
    objective = Objective(ObjectiveKind.WEIGHTED, 1.0, -1.0)
    with pytest.raises(PlanningError, match="makespan_weight"):
        ExactSolver().solve(problem, SolveOptions(objective=objective))


def test_zero_duration_tasks_keep_their_lane_order() -> None:
    # "z" must precede "a", both take no time: the lane is z, a although "a" < "z"
    tasks = [
        TaskNode("z", (ModeOption(Mode.HUMAN, 0.0, 1.0),)),
        TaskNode("a", (ModeOption(Mode.HUMAN, 0.0, 1.0),)),
    ]
    problem = make_problem(
        tasks, [("z", "a")], {(Agent.HUMAN, "z", "a"): 5.0, (Agent.HUMAN, "a", "z"): 1.0}
    )
    entries = decode(problem, [0, 1], [Mode.HUMAN, Mode.HUMAN])
    assert cost_terms(problem, entries).human_effort == 7.0
    plan = Plan(tuple(entries))
    assert [t.task for t in plan.tasks] == ["z", "a"]
    for name in SOLVERS:
        planned = get_solver(name).solve(problem, SolveOptions())
        assert planned.terms is not None and planned.terms.effort == 7.0, name


def test_empty_problem() -> None:
    problem = SchedulingProblem(())
    for name in SOLVERS:
        plan = get_solver(name).solve(problem, SolveOptions())
        assert plan.tasks == () and plan.cost == 0.0


def test_registry() -> None:
    assert set(SOLVERS) == {"auto", "exact", "cpsat", "greedy", "enumerate"}
    for name in SOLVERS:
        cls = solver_class(name)
        assert cls.name == name
        assert isinstance(get_solver(name), cls)
    assert get_solver("exact") is not get_solver("exact")
    with pytest.raises(PlanningError, match="auto, cpsat, enumerate, exact, greedy"):
        get_solver("simplex")


def test_facade_stamps_solver_and_time() -> None:
    from hatp.planning.facade import solve

    problem = draping_instance(2)
    plan = solve(problem, objective="makespan", time_limit=5.0)
    assert plan.solver == "auto" and plan.solve_time > 0
    assert plan.objective.kind is ObjectiveKind.MAKESPAN
    check_plan(problem, plan)
    assert solve(problem, solver="greedy", seed=3).solver == "greedy"
    with pytest.raises(PlanningError, match="unknown solver"):
        solve(problem, solver="nope")


@st.composite
def walk_problems(draw: st.DrawFn) -> SchedulingProblem:
    """Random small problems where one agent's transitions into some tasks cost the same from
    every other task (a walk to a station), sometimes from its start too: the transitions the
    exact search folds into the options when every possible lane predecessor pays them."""
    base = draw(problems())
    n = len(base)
    targets = draw(st.sets(st.integers(0, n - 1), max_size=n))
    agent = draw(st.sampled_from(list(DEFAULT_CREW)))
    walk = draw(st.sampled_from((0.5, 2.0, -1.0)))
    first = INITIAL if draw(st.booleans()) else 0
    transitions = dict(base.transitions)
    for j in targets:
        for i in range(first, n):
            if i != j:
                transitions[(agent, i, j)] = walk
    return SchedulingProblem(base.tasks, base.precedence, transitions, base.agent_ready, base.start)


@settings(max_examples=120, deadline=None)
@given(walk_problems())
def test_exact_equals_enumerate_with_walk_transitions(problem: SchedulingProblem) -> None:
    for objective in OBJECTIVES:
        options = SolveOptions(objective=objective, time_limit=60.0)
        reference = EnumerateSolver().solve(problem, options)
        exact = ExactSolver().solve(problem, options)
        assert exact.status is ProofStatus.OPTIMAL
        assert keys_equal(_key(exact), _key(reference)), objective
        check_plan(problem, exact)


def test_the_draping_cell_effort_optimum_is_proven_at_the_root() -> None:
    # the walk back to the kit table is paid by every transport after a draping: with the
    # lane-predecessor bound the priority rules' plan meets the root bound, no state is expanded
    options = SolveOptions(objective=Objective(ObjectiveKind.EFFORT))
    plan = Planner(load_cell(EXAMPLES / "draping"), ExactSolver(), options).plan()
    assert plan.status is ProofStatus.OPTIMAL
    assert plan.info["expanded"] == 0


def test_exact_stops_at_the_requested_gap() -> None:
    problem = layered_instance(60, width=12, density=0.2, seed=1)
    objective = Objective(ObjectiveKind.MAKESPAN)
    compiled = compile_problem(problem, objective)
    plan = solve_compiled(compiled, objective, time.perf_counter() + 5.0, gap=0.05)
    check_plan(problem, plan)
    assert plan.status is ProofStatus.FEASIBLE and plan.info["stop"] == "gap"
    assert plan.gap is not None and plan.gap <= 0.05
    assert plan.bound is not None and plan.cost is not None and plan.bound <= plan.cost


def test_auto_answers_large_instances_once_within_the_gap_target() -> None:
    problem = draping_instance(100)
    for kind in (ObjectiveKind.EFFORT, ObjectiveKind.MAKESPAN, ObjectiveKind.LEXICOGRAPHIC):
        options = SolveOptions(objective=Objective(kind))
        t0 = time.perf_counter()
        plan = get_solver("auto").solve(problem, options)
        elapsed = time.perf_counter() - t0
        check_plan(problem, plan)
        # the anytime rule, not the budget, ended the solve
        assert elapsed < 0.25 * options.time_limit, kind
        assert plan.status is ProofStatus.OPTIMAL or plan.info["stop"] == "gap", kind
        assert plan.gap is not None and plan.gap <= GAP_TARGET, kind
        assert plan.bound is not None and plan.cost is not None
        assert plan.bound <= plan.cost + 1e-6


def _portfolio_threads() -> list[str]:
    return [t.name for t in threading.enumerate() if t.name == "hatp-auto-cpsat"]


def test_auto_runs_cpsat_beside_the_exact_search() -> None:
    # 60 tasks: neither method proves it in a second and a half
    problem = layered_instance(60, seed=0)
    options = SolveOptions(objective=Objective(ObjectiveKind.MAKESPAN), time_limit=1.5)
    plan = get_solver("auto").solve(problem, options)
    check_plan(problem, plan)
    assert plan.info["cpsat"] in ("feasible", "optimal"), plan.info  # CP-SAT ran and answered
    # CP-SAT's workers as asked (2 by default), the exact search beside them
    assert plan.info["cpsat_workers"] == min(2, os.cpu_count() or 1)
    one = get_solver("auto").solve(problem, replace(options, time_limit=0.5, threads=1))
    assert one.info["cpsat_workers"] == 1
    assert not _portfolio_threads()  # and its thread is gone
    assert plan.bound is not None and plan.cost is not None and plan.bound <= plan.cost + 1e-6


def test_the_portfolio_shows_one_progress_for_both_methods() -> None:
    from hatp.planning.solvers.auto import _Merged

    told: list[Progress] = []
    merged = _Merged(told.append, time.perf_counter())
    merged(Progress("makespan", 404.0, 363.0, 0.1))  # the exact search
    merged(Progress("makespan", 410.0, 365.0, 0.2))  # CP-SAT: a worse plan, a better bound
    merged(Progress("makespan", 400.0, 363.0, 0.3))  # the exact search improves
    merged(Progress("makespan", 402.0, 364.0, 0.4))  # nothing new
    assert [(p.best, p.bound) for p in told] == [(404, 363), (404, 365), (400, 365)]
    # end to end: best never rises, the bound never falls
    told.clear()
    options = SolveOptions(
        objective=Objective(ObjectiveKind.MAKESPAN), time_limit=1.5, progress=told.append
    )
    plan = get_solver("auto").solve(layered_instance(60, seed=0), options)
    assert told and plan.cost is not None and told[-1].best >= plan.cost - 1e-6
    assert all(a.best >= b.best and a.bound <= b.bound for a, b in itertools.pairwise(told))


def test_auto_does_not_start_cpsat_when_the_exact_search_proves_first() -> None:
    # proven by the exact search in about 0.3 s, long before CP-SAT's start at 5 % of 60 s (the
    # solve ends at the proof, not at the budget)
    problem = layered_instance(40, seed=1)
    plan = get_solver("auto").solve(
        problem, SolveOptions(objective=Objective(ObjectiveKind.MAKESPAN), time_limit=60.0)
    )
    check_plan(problem, plan)
    assert plan.status is ProofStatus.OPTIMAL and plan.info["auto"] == ["exact"]
    assert plan.info["cpsat"] == "not started" and not _portfolio_threads()


def test_a_cancelled_exact_search_returns_its_best_plan_at_once() -> None:
    problem = layered_instance(60, seed=0)
    objective = Objective(ObjectiveKind.MAKESPAN)
    cancel = threading.Event()
    threading.Timer(0.3, cancel.set).start()
    t0 = time.perf_counter()
    plan = solve_compiled(compile_problem(problem, objective), objective, t0 + 60.0, cancel=cancel)
    # cancelled, not run to its 60 s deadline (a proof takes far longer on this instance)
    assert time.perf_counter() - t0 < 10.0
    check_plan(problem, plan)
    assert plan.status is ProofStatus.FEASIBLE and plan.info["stop"] == "time"


def test_cpsat_stopped_from_another_thread_returns_its_best_plan() -> None:
    problem = layered_instance(60, seed=0)
    solver = CpSatSolver()
    plans: list[Plan] = []
    options = SolveOptions(objective=Objective(ObjectiveKind.MAKESPAN), time_limit=60.0)
    worker = threading.Thread(target=lambda: plans.append(solver.solve(problem, options)))
    worker.start()
    time.sleep(0.5)
    while worker.is_alive():  # a stop landing before the solve began is lost: repeat it
        solver.stop()
        worker.join(0.05)
    [plan] = plans
    check_plan(problem, plan)
    assert plan.status is not ProofStatus.OPTIMAL and plan.info["wall_time"] < 10.0


@st.composite
def costly_robot_transition_problems(draw: st.DrawFn) -> SchedulingProblem:
    """Random small problems whose robot transitions (20-60 effort points, on about half the
    lane successions) outweigh every task effort, so they decide the plan: a solver that
    subtracted them would seek them."""
    base = draw(problems(max_tasks=5, max_leaves=2_000))
    n = len(base)
    transitions = {key: w for key, w in base.transitions.items() if key[0] is Agent.HUMAN}
    for i in range(INITIAL, n):
        for j in range(n):
            if i != j and draw(st.booleans()):
                transitions[(Agent.ROBOT, i, j)] = draw(st.integers(40, 120)) / 2
    return SchedulingProblem(base.tasks, base.precedence, transitions, base.agent_ready, base.start)


def _brute_force_effort(problem: SchedulingProblem) -> float:
    """The least Eq. (1) effort over every topological order and mode assignment, costed by
    :func:`reference_effort` (not by the solvers' code)."""
    best = math.inf
    n = len(problem)
    for order in itertools.permutations(range(n)):
        pos = {k: i for i, k in enumerate(order)}
        if any(pos[i] > pos[j] for i, j in problem.precedence):
            continue
        for modes in itertools.product(*(problem.tasks[k].modes for k in order)):
            best = min(best, reference_effort(problem, decode(problem, order, modes)))
    return best


@settings(max_examples=60, deadline=None)
@given(costly_robot_transition_problems())
def test_robot_transitions_are_a_cost_in_every_solver(problem: SchedulingProblem) -> None:
    effort = Objective(ObjectiveKind.EFFORT)
    options = SolveOptions(objective=effort, time_limit=20.0)
    best = _brute_force_effort(problem)
    for name in ("exact", "enumerate", "cpsat", "auto"):
        plan = get_solver(name).solve(problem, options)
        check_plan(problem, plan)
        assert plan.status is ProofStatus.OPTIMAL, name
        assert plan.terms is not None
        assert math.isclose(plan.terms.effort, best, abs_tol=1e-6), name
    greedy = GreedySolver().solve(problem, options)
    check_plan(problem, greedy)
    assert greedy.terms is not None and greedy.terms.effort >= best - 1e-6
    # a transition that costs nothing more can only make the optimum cheaper, never dearer
    free = {key: w for key, w in problem.transitions.items() if key[0] is Agent.HUMAN}
    relieved = ExactSolver().solve(
        SchedulingProblem(
            problem.tasks, problem.precedence, free, problem.agent_ready, problem.start
        ),
        options,
    )
    assert relieved.terms is not None and relieved.terms.effort <= best + 1e-6


def test_a_cell_with_costly_robot_transitions_does_not_seek_them(draping_copy: Path) -> None:
    # Robot transitions of 6 effort points between transports and inspections: subtracted,
    # they made the effort optimum -24.35 (the robot hopping between plies); as a cost, the
    # plan avoids them.
    with (draping_copy / "process.yaml").open("a") as f:
        f.write(
            "  robot:\n    - foreach: {?p: ply, ?q: ply}\n      transitions:\n"
            + "".join(
                f'        - {{from: "{a}(?p)", to: "{b}(?q)", effort: 6.0}}\n'
                for a in ("transport", "inspection")
                for b in ("transport", "inspection")
            )
        )
    problem = PlanDAG(load_cell(draping_copy)).problem()
    # 2 s: CP-SAT takes about 9 s to prove this cell, and only its plan's validity and sign of
    # effort are checked here
    effort = SolveOptions(Objective(ObjectiveKind.EFFORT), time_limit=2.0)
    plans = {name: get_solver(name).solve(problem, effort) for name in ("exact", "cpsat", "greedy")}
    for name, plan in plans.items():
        check_plan(problem, plan)
        assert plan.terms is not None and plan.terms.effort > 0, name
    # a cost added to some successions can only make the optimum dearer
    plain = ExactSolver().solve(PlanDAG(load_cell(EXAMPLES / "draping")).problem(), effort)
    exact = plans["exact"].terms
    assert plain.terms is not None and exact is not None
    assert exact.effort >= plain.terms.effort - 1e-9


def test_the_exact_search_tells_its_progress_as_it_finds_better_plans() -> None:
    told: list[Progress] = []
    problem = layered_instance(24, seed=4)
    options = SolveOptions(Objective(ObjectiveKind.MAKESPAN), 20.0, progress=told.append)
    plan = ExactSolver().solve(problem, options)
    assert told, "no progress told"
    values = [p.best for p in told]
    assert values == sorted(values, reverse=True) and len(set(values)) == len(values)
    assert all(p.bound <= p.best + 1e-9 and p.phase == "makespan" for p in told)
    assert plan.cost is not None and told[-1].best == pytest.approx(plan.cost)
