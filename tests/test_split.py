"""The lanes' best split of the work (``_split``) and the exact search's use of it."""

from __future__ import annotations

import itertools
import random
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import ProofStatus
from hatp.planning.problem import Agent, Mode, ModeOption, SchedulingProblem, TaskNode
from hatp.planning.solvers._core import Option, compile_problem
from hatp.planning.solvers._split import best_split
from hatp.planning.solvers.base import SolveOptions
from hatp.planning.solvers.enumerate import EnumerateSolver
from hatp.planning.solvers.exact import ExactSolver, _Search
from tests.test_solvers import MODE_SETS, check_plan

MAKESPAN = Objective(ObjectiveKind.MAKESPAN)


@st.composite
def integral_problems(draw: st.DrawFn, max_tasks: int = 6) -> SchedulingProblem:
    """Small problems with integral times: the split applies to all of them."""
    n = draw(st.integers(1, max_tasks))
    tasks = []
    for k in range(n):
        modes = draw(st.sampled_from(MODE_SETS))
        options = tuple(ModeOption(m, draw(st.integers(0, 9)), 1.0) for m in modes)
        tasks.append(TaskNode(f"t{k}", options, draw(st.sampled_from((0.0, 0.0, 3.0)))))
    density = draw(st.sampled_from((0.0, 0.2, 0.5)))
    arcs = {(i, j) for i in range(n) for j in range(i + 1, n) if draw(st.floats(0, 1)) < density}
    ready = {
        Agent.HUMAN: draw(st.sampled_from((0.0, 0.0, 2.0))),
        Agent.ROBOT: draw(st.sampled_from((0.0, 0.0, 5.0))),
    }
    start = draw(st.sampled_from((0.0, 0.0, 1.0)))
    return SchedulingProblem(tuple(tasks), tuple(sorted(arcs)), {}, ready, start)


def _ends(choice: tuple[Option, ...], ready: tuple[float, float], start: float) -> float:
    """The lanes' latest end for one choice of options, each lane's work from its ready time."""
    work = [sum(o[1] for o in choice if o[3]), sum(o[1] for o in choice if o[4])]
    return max([start, *(r + w for r, w in zip(ready, work, strict=True) if w > 0)])


@settings(max_examples=200, deadline=None)
@given(integral_problems())
def test_the_split_is_the_least_end_over_every_choice_of_modes(
    problem: SchedulingProblem,
) -> None:
    c = compile_problem(problem, MAKESPAN)
    ready = (c.ready_h, c.ready_r)
    split = best_split(c.options, ready, c.problem.start)
    assert split is not None
    least = min(_ends(choice, ready, c.problem.start) for choice in itertools.product(*c.options))
    assert split.bound == least
    chosen = tuple(opts[j] for opts, j in zip(c.options, split.choice, strict=True))
    assert _ends(chosen, ready, c.problem.start) == split.bound  # its choice reaches it
    assert split.work == (sum(o[1] for o in chosen if o[3]), sum(o[1] for o in chosen if o[4]))


@settings(max_examples=150, deadline=None)
@given(integral_problems())
def test_the_exact_search_with_the_split_equals_enumeration(problem: SchedulingProblem) -> None:
    options = SolveOptions(objective=MAKESPAN, time_limit=60.0)
    reference = EnumerateSolver().solve(problem, options)
    exact = ExactSolver().solve(problem, options)
    assert exact.status is ProofStatus.OPTIMAL
    assert exact.makespan == pytest.approx(reference.makespan)
    assert exact.bound == pytest.approx(exact.cost)
    assert exact.info["split_bound"] <= exact.makespan + 1e-9  # a lower bound
    check_plan(problem, exact)


@settings(max_examples=100, deadline=None)
@given(integral_problems(), st.integers(0, 10**6))
def test_a_drawn_split_reaches_the_same_bound_and_depends_only_on_its_seed(
    problem: SchedulingProblem, seed: int
) -> None:
    c = compile_problem(problem, MAKESPAN)
    ready = (c.ready_h, c.ready_r)
    least = best_split(c.options, ready, c.problem.start)
    drawn = best_split(c.options, ready, c.problem.start, seed=seed)
    assert least is not None and drawn is not None
    assert drawn.bound == least.bound
    chosen = tuple(opts[j] for opts, j in zip(c.options, drawn.choice, strict=True))
    assert _ends(chosen, ready, c.problem.start) == drawn.bound
    assert sum(drawn.work) >= sum(least.work)  # the least work's split has the least work
    assert best_split(c.options, ready, c.problem.start, seed=seed) == drawn


def test_draws_give_other_splits_of_the_bound() -> None:
    # eight tasks of 3 for two lanes: every split of four and four has the bound 12
    both = (Mode.HUMAN, Mode.ROBOT)
    problem = SchedulingProblem(
        tuple(TaskNode(f"t{k}", tuple(ModeOption(m, 3.0, 1.0) for m in both)) for k in range(8))
    )
    c = compile_problem(problem, MAKESPAN)
    draws = {best_split(c.options, (0.0, 0.0), 0.0, seed=s) for s in range(20)}
    assert {d.bound for d in draws if d is not None} == {12}
    assert len({d.choice for d in draws if d is not None}) > 5


def test_no_split_for_fractional_times_or_a_table_too_large() -> None:
    both = (Mode.HUMAN, Mode.ROBOT)
    half = SchedulingProblem(
        (TaskNode("a", tuple(ModeOption(m, 2.5, 1.0) for m in both)),), name="half"
    )
    c = compile_problem(half, MAKESPAN)
    assert best_split(c.options, (c.ready_h, c.ready_r), 0.0) is None
    whole = SchedulingProblem(
        tuple(TaskNode(f"t{k}", tuple(ModeOption(m, 1000.0, 1.0) for m in both)) for k in range(4))
    )
    c = compile_problem(whole, MAKESPAN)
    assert best_split(c.options, (0.0, 0.0), 0.0, max_cells=4 * 4001) is not None
    assert best_split(c.options, (0.0, 0.0), 0.0, max_cells=4 * 4001 - 1) is None
    # the exact search still plans without it
    plan = ExactSolver().solve(half, SolveOptions(objective=MAKESPAN))
    assert plan.status is ProofStatus.OPTIMAL and "split_bound" not in plan.info


def test_the_split_bounds_what_the_lp_bound_cannot() -> None:
    # three tasks of 10 for two lanes: the LP bound splits one task (15), a plan cannot (20)
    both = (Mode.HUMAN, Mode.ROBOT)
    problem = SchedulingProblem(
        tuple(TaskNode(f"t{k}", tuple(ModeOption(m, 10.0, 1.0) for m in both)) for k in range(3))
    )
    c = compile_problem(problem, MAKESPAN)
    assert _Search(c, MAKESPAN, time.perf_counter() + 5, split=False).root_value() == 15
    assert _Search(c, MAKESPAN, time.perf_counter() + 5).root_value() == 20
    plan = ExactSolver().solve(problem, SolveOptions(objective=MAKESPAN))
    assert plan.makespan == 20 and plan.info["split_bound"] == 20
    assert plan.status is ProofStatus.OPTIMAL


def _line_balancing(n: int, seed: int, share: float = 0.2) -> SchedulingProblem:
    """An hrc_alb-like task set: human time t, ``share`` of the tasks also robot (2 t), as many
    drawn alike also joint (floor(0.7 t)); sparse precedence."""
    rng = random.Random(seed)
    robot = set(rng.sample(range(n), int(share * n)))
    joint = set(rng.sample(range(n), int(share * n)))
    tasks = []
    for k in range(n):
        t = rng.randint(10, 120)
        opts = [ModeOption(Mode.HUMAN, t, t)]
        if k in robot:
            opts.append(ModeOption(Mode.ROBOT, 2 * t, 0.0))
        if k in joint:
            opts.append(ModeOption(Mode.BOTH, int(0.7 * t), int(0.7 * t)))
        tasks.append(TaskNode(f"t{k}", tuple(opts)))
    arcs = {(rng.randrange(j), j) for j in range(1, n) for _ in range(rng.randint(0, 2))}
    return SchedulingProblem(tuple(tasks), tuple(sorted(arcs)), name=f"lb{n}-{seed}")


def test_further_splits_prove_a_line_balancing_set_whose_lanes_are_both_full() -> None:
    # with two robot tasks in five the split leaves neither lane idle, and the first split's
    # modes admit no plan that meets its bound; one drawn later does
    problem = _line_balancing(80, seed=0, share=0.4)
    plan = ExactSolver().solve(problem, SolveOptions(objective=MAKESPAN, time_limit=20.0))
    check_plan(problem, plan)
    assert plan.info["dive"] == "optimal" and plan.info["dive_tries"] > 1, plan.info
    assert plan.status is ProofStatus.OPTIMAL
    assert plan.makespan == plan.info["split_bound"]


def test_the_dive_proves_a_line_balancing_set_whose_robot_has_time_to_spare() -> None:
    # the robot takes all it can and still idles; the human's work is the bound, and the dive
    # on the split's modes finds a plan that keeps the human busy throughout
    problem = _line_balancing(80, seed=3)
    plan = ExactSolver().solve(problem, SolveOptions(objective=MAKESPAN, time_limit=20.0))
    check_plan(problem, plan)
    assert plan.info["dive"] == "optimal", plan.info
    assert plan.status is ProofStatus.OPTIMAL
    assert plan.makespan == plan.info["split_bound"]
    split = best_split(compile_problem(problem, MAKESPAN).options, (0.0, 0.0), 0.0)
    assert split is not None and split.work[1] < split.work[0]  # the robot has slack
