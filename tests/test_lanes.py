"""The exact search for crews of more than two agents (:mod:`hatp.planning.solvers.lanes`): its
one-lane bound, its proofs against enumeration, and the state merges that keep it small."""

from __future__ import annotations

import itertools
import math
import random
import time
from dataclasses import replace

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hatp.bench.variation import vary
from hatp.common import Agent, Crew, Mode
from hatp.model.cell import load_cell
from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan, ProofStatus
from hatp.planning.problem import INITIAL, ModeOption, SchedulingProblem, TaskNode
from hatp.planning.replan import Planner
from hatp.planning.solvers._core import apart_first, compile_problem, evaluate, interchangeable
from hatp.planning.solvers.base import SolveOptions
from hatp.planning.solvers.lanes import one_lane_bound, solve_lanes
from hatp.planning.solvers.registry import get_solver
from tests.conftest import EXAMPLES
from tests.test_agents import OBJECTIVES, _key, check_schedule, crew_problems

LEX = Objective(ObjectiveKind.LEXICOGRAPHIC)

jobs_strategy = st.lists(
    st.tuples(
        st.sampled_from((0.0, 1.0, 2.5, 4.0)),
        st.sampled_from((0.5, 1.0, 3.0)),
        st.sampled_from((0.0, 0.0, 2.0, 5.0)),
    ),
    min_size=1,
    max_size=6,
)


def _sequenced(jobs: list[tuple[float, float, float]]) -> float:
    """The best end of ``jobs`` done one after another on one lane, by brute force."""
    best = math.inf
    for order in itertools.permutations(jobs):
        t, end = -math.inf, -math.inf
        for head, dur, tail in order:
            t = max(t, head) + dur
            end = max(end, t + tail)
        best = min(best, end)
    return best


@settings(max_examples=200, deadline=None)
@given(jobs_strategy)
def test_the_one_lane_bound_is_below_every_sequence_and_above_each_job(
    jobs: list[tuple[float, float, float]],
) -> None:
    value = one_lane_bound(jobs)
    assert value <= _sequenced(jobs) + 1e-9
    assert value >= max(h + d + t for h, d, t in jobs) - 1e-9
    # the lane's whole work from the earliest head, and the least tail after it
    assert (
        value
        >= min(h for h, _, _ in jobs)
        + sum(d for _, d, _ in jobs)
        + min(t for _, _, t in jobs)
        - 1e-9
    )


def test_the_one_lane_bound_preempts_for_a_job_of_longer_tail() -> None:
    # the first job starts at 0; the second, released at 1 with a tail of 5, interrupts it:
    # 1-2 for the second (ends 7 with its tail), the first resumes 2-4
    assert one_lane_bound([(0.0, 3.0, 0.0), (1.0, 1.0, 5.0)]) == 7.0
    # a lane that idles until a head: the work counts from there
    assert one_lane_bound([(10.0, 2.0, 0.0), (10.0, 3.0, 1.0)]) == 15.0


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(crew_problems(max_tasks=6), st.sampled_from(OBJECTIVES))
def test_the_search_of_a_crew_proves_enumerations_optimum(
    problem: SchedulingProblem, objective: Objective
) -> None:
    options = SolveOptions(objective, time_limit=60.0, max_tasks=6)
    reference = get_solver("enumerate").solve(problem, options)
    assert reference.status is ProofStatus.OPTIMAL
    plan = solve_lanes(compile_problem(problem, objective), objective, time.perf_counter() + 60)
    _assert_proven_optimum(problem, plan, reference)


def _assert_proven_optimum(problem: SchedulingProblem, plan: Plan, reference: Plan) -> None:
    """``plan`` is a valid schedule of ``problem``, proven, of ``reference``'s objective key."""
    assert plan.status is ProofStatus.OPTIMAL
    check_schedule(problem, plan)
    assert plan.terms is not None and reference.terms is not None
    for got, want in zip(_key(plan), _key(reference), strict=True):
        assert math.isclose(got, want, abs_tol=1e-6)


def test_tasks_done_in_any_order_before_a_common_successor_leave_one_state() -> None:
    # A replan of the kitting cell (a varied trial, a quarter done): six screws, each cheapest
    # for the arm, then a check and a cover. At the effort optimum the arm drives all six, and
    # what the check waits for is the last screw alone; with a state per order of the screws,
    # 1 961 states were expanded (4 s), against 68.
    crew = Crew.of(left="human", right="human", arm="robot")
    screws = (
        (13.65, 0.58, 10.47, 0.79, 9.94, -0.45),
        (15.58, 0.69, 14.75, 0.69, 11.61, -0.43),
        (13.7, 0.8, 13.12, 0.77, 11.75, -0.41),
        (14.34, 0.73, 11.97, 0.57, 12.61, -0.49),
        (14.14, 0.81, 14.11, 0.82, 10.54, -0.56),
        (12.71, 0.82, 14.97, 0.59, 9.4, -0.44),
    )
    tasks = [
        TaskNode(
            f"s{k}",
            (
                ModeOption(Mode("left"), lt, le),
                ModeOption(Mode("right"), rt, re),
                ModeOption(Mode("arm"), at, ae),
            ),
        )
        for k, (lt, le, rt, re, at, ae) in enumerate(screws)
    ]
    tasks.append(
        TaskNode(
            "check",
            (
                ModeOption(Mode("left"), 7.12, 0.19),
                ModeOption(Mode("right"), 6.3, 0.18),
                ModeOption(Mode("arm"), 8.02, -0.1),
            ),
        )
    )
    tasks.append(
        TaskNode(
            "cover",
            (
                ModeOption(Mode("left"), 11.43, 0.72),
                ModeOption(Mode("right"), 10.69, 0.52),
                ModeOption(Mode("left+right"), 6.87, 0.59),
            ),
        )
    )
    # the arm's move from its home to its first screw
    moves = {(Agent("arm"), INITIAL, k): 0.1 for k in range(6)}
    arcs = (*((k, 6) for k in range(6)), (6, 7))
    problem = SchedulingProblem(tuple(tasks), arcs, moves, crew=crew)
    plan = solve_lanes(compile_problem(problem, LEX), LEX, time.perf_counter() + 30)
    assert plan.status is ProofStatus.OPTIMAL
    assert {t.mode for t in plan.tasks if t.task.startswith("s")} == {Mode("arm")}
    assert plan.info["expanded"] < 200, plan.info


def test_the_lexicographic_search_of_the_two_robot_cell_compares_makespans() -> None:
    # Its operator's transitions keep the effort bound below the optimum: unless the bound's
    # effort is raised to the proven optimum, no state is ever cut on its makespan bound
    # (2 673 states on this trial, against about 350 now).
    cell = vary(load_cell(EXAMPLES / "draping-two-robots"), 1)
    c = compile_problem(Planner(cell, get_solver("auto")).problem(), LEX)
    plan = solve_lanes(c, LEX, time.perf_counter() + 30)
    cp = get_solver("cpsat").solve(c.problem, SolveOptions(LEX, 30.0))
    assert plan.status is ProofStatus.OPTIMAL
    assert plan.makespan <= cp.makespan + 1e-6
    assert plan.info["expanded"] < 1000, plan.info


# --- interchangeable agents ------------------------------------------------------------------


def _robots_problem(seed: int, n: int = 12) -> SchedulingProblem:
    """An operator and three identical robots: most tasks any robot may do, in one time."""
    rng = random.Random(seed)
    crew = Crew.of(op="human", r1="robot", r2="robot", r3="robot")
    tasks = []
    for k in range(n):
        opts = []
        if rng.random() < 0.7:
            d = float(rng.randint(5, 20))
            opts += [ModeOption(Mode(r), d, 0.5) for r in ("r1", "r2", "r3")]
        if rng.random() < 0.6 or not opts:
            opts.append(ModeOption(Mode("op"), float(rng.randint(4, 15)), 1.0))
        tasks.append(TaskNode(f"t{k}", tuple(opts)))
    arcs = tuple(sorted({(i, j) for i in range(n) for j in range(i + 1, n) if rng.random() < 0.1}))
    return SchedulingProblem(tuple(tasks), arcs, crew=crew)


def test_identical_robots_are_found_interchangeable_and_different_ones_not() -> None:
    assert interchangeable(compile_problem(_robots_problem(0))) == ((1, 2, 3),)
    two = compile_problem(
        Planner(load_cell(EXAMPLES / "draping-two-robots"), get_solver("auto")).problem()
    )
    assert interchangeable(two) == ()  # the kuka is slower than the ur10


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 10_000))
def test_relabelling_puts_the_first_agent_first_and_changes_no_time_or_effort(seed: int) -> None:
    c = compile_problem(_robots_problem(seed, 8))
    rng = random.Random(seed)
    modes = [rng.choice(opts)[0] for opts in c.options]
    order = list(c.topo)
    canon = apart_first(c, interchangeable(c), modes)
    assert evaluate(c, order, [canon[k] for k in order]) == evaluate(
        c, order, [modes[k] for k in order]
    )
    for a, b in ((1, 2), (2, 3)):
        first = next((m for m in canon if (a in c.lanes_of[m]) != (b in c.lanes_of[m])), None)
        assert first is None or a in c.lanes_of[first]


@pytest.mark.parametrize("seed", [0, 1, 3, 5, 6, 7])
def test_cpsat_keeps_the_plan_whose_first_robot_task_is_the_first_robots(seed: int) -> None:
    # the model breaks the robots' symmetry: of the plans that only swap robots, the one kept
    # gives the first robot task (by index) to r1, and the optimum is that of enumeration's
    # peers without the constraint (the exact search)
    problem = _robots_problem(seed, 10)
    objective = Objective(ObjectiveKind.MAKESPAN)
    plan = get_solver("cpsat").solve(problem, SolveOptions(objective, 30.0, threads=1))
    exact = solve_lanes(compile_problem(problem, objective), objective, time.perf_counter() + 60)
    assert plan.status is ProofStatus.OPTIMAL and exact.status is ProofStatus.OPTIMAL
    assert math.isclose(plan.makespan, exact.makespan)
    by_task = {t.task: t.mode for t in plan.tasks}
    robots = [by_task[t.name] for t in problem.tasks if by_task[t.name] != Mode("op")]
    assert not robots or robots[0] == Mode("r1"), robots


def test_swapped_states_of_identical_robots_merge() -> None:
    # the two-robot cell with the kuka given the ur10's times: the robots are interchangeable,
    # and states that only swap them are one; a kuka 1 ms slower splits them again
    cell = load_cell(EXAMPLES / "draping-two-robots")
    base = Planner(cell, get_solver("auto")).problem()
    objective = Objective(ObjectiveKind.MAKESPAN)

    def like_ur10(slower: float) -> SchedulingProblem:
        tasks = []
        for t in base.tasks:
            by = {o.mode: o for o in t.options}
            opts = []
            for o in t.options:
                if Agent("kuka") in o.mode.agents:
                    names = sorted("ur10" if a.value == "kuka" else a.value for a in o.mode.agents)
                    twin = by[Mode("+".join(names))]
                    opts.append(ModeOption(o.mode, twin.duration + slower, twin.effort))
                else:
                    opts.append(o)
            tasks.append(replace(t, options=tuple(opts)))
        return replace(base, tasks=tuple(tasks))

    twins = compile_problem(like_ur10(0.0), objective)
    apart = compile_problem(like_ur10(0.001), objective)
    assert interchangeable(twins) == ((1, 2),) and interchangeable(apart) == ()
    merged = solve_lanes(twins, objective, time.perf_counter() + 60)
    split = solve_lanes(apart, objective, time.perf_counter() + 60)
    assert merged.status is ProofStatus.OPTIMAL and split.status is ProofStatus.OPTIMAL
    assert merged.makespan <= split.makespan
    assert merged.info["expanded"] < 0.8 * split.info["expanded"], (merged.info, split.info)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(OBJECTIVES))
def test_with_interchangeable_robots_both_symmetry_breaks_keep_the_optimum(
    seed: int, objective: Objective
) -> None:
    # the search merges swapped states, CP-SAT's model keeps one of each set of swapped plans:
    # either way the optimum is enumeration's, which swaps nothing
    problem = _robots_problem(seed, 5)
    reference = get_solver("enumerate").solve(problem, SolveOptions(objective, 60.0, max_tasks=6))
    assert interchangeable(compile_problem(problem, objective)) == ((1, 2, 3),)
    for plan in (
        solve_lanes(compile_problem(problem, objective), objective, time.perf_counter() + 60),
        get_solver("cpsat").solve(problem, SolveOptions(objective, 30.0, threads=1)),
    ):
        _assert_proven_optimum(problem, plan, reference)


def test_auto_proves_a_crew_of_identical_robots_by_cpsat_beside_the_search() -> None:
    # 18 tasks, most of which any of three identical robots may do: the crews' search needs
    # a minute for its proof, CP-SAT (started beside it in auto's portfolio) a tenth of a second
    problem = _robots_problem(2, 18)
    objective = Objective(ObjectiveKind.MAKESPAN)
    plan = get_solver("auto").solve(problem, SolveOptions(objective, 20.0))
    assert plan.status is ProofStatus.OPTIMAL
    assert plan.info["auto"] == ["exact", "cpsat"] and plan.info["cpsat"] == "optimal"
    check_schedule(problem, plan)
