"""Replanning (Alg. 1 with state): finished and running tasks are kept, failed tasks change
agent or are postponed, requested actions come first, and every plan validates."""

from __future__ import annotations

import itertools
import json

import networkx as nx
import pytest

from hatp.errors import PlanningError
from hatp.model.cell import Cell, load_cell
from hatp.model.refs import parse_ref
from hatp.model.state import WorldState
from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan
from hatp.planning.problem import Agent, Mode
from hatp.planning.replan import (
    ExecutionSnapshot,
    Failure,
    InvalidPlanError,
    Planner,
    Request,
    Running,
)
from hatp.planning.solvers.base import SolveOptions
from hatp.planning.solvers.exact import ExactSolver
from tests.conftest import EXAMPLES


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell(EXAMPLES / "draping")


@pytest.fixture(scope="module")
def planner(cell: Cell) -> Planner:
    return Planner(cell, ExactSolver(), SolveOptions(Objective(ObjectiveKind.LEXICOGRAPHIC), 10.0))


def _execute(cell: Cell, plan: Plan, n: int) -> tuple[WorldState, list[str], float]:
    """Apply the first ``n`` tasks of ``plan``: the state, the finished tasks and the time."""
    state, done = cell.init, []
    for e in plan.tasks[:n]:
        action = cell.tasks[e.task].action
        state = state.apply(action.add, action.delete)
        done.append(e.task)
    return state, done, max(e.end for e in plan.tasks[:n])


def test_first_plan_is_optimal_and_covers_every_task(cell: Cell, planner: Planner) -> None:
    plan = planner.plan()
    assert plan.status.value == "optimal"
    assert sorted(e.task for e in plan.tasks) == sorted(cell.tasks)


def test_requested_action_outside_the_process_is_inserted_first(
    cell: Cell, planner: Planner
) -> None:
    plan = planner.plan()
    k = next(i for i, e in enumerate(plan.tasks) if e.task.startswith("inspection"))
    state, done, now = _execute(cell, plan, k + 1)
    ply = plan.tasks[k].task[len("inspection(") : -1]
    picture = f"take-picture({ply})"
    new = planner.replan(
        ExecutionSnapshot(state, tuple(done), requested=(Request(parse_ref(picture)),), now=now)
    )
    assert new.tasks[0].task == picture
    assert all(e.start >= now for e in new.tasks)
    assert {e.task for e in new.tasks} == (set(cell.tasks) - set(done)) | {picture}
    # It comes before every task not started, and the rest wait for it.
    first = new.tasks[0]
    assert all(e.start >= first.start for e in new.tasks)


def test_requested_process_task_comes_first_with_the_asked_mode(
    cell: Cell, planner: Planner
) -> None:
    plan = planner.plan()
    state, done, now = _execute(cell, plan, 2)
    pending = [e.task for e in plan.tasks[2:] if e.task.startswith("transport")]
    target = pending[-1] if pending else "transport(ply5)"
    new = planner.replan(
        ExecutionSnapshot(
            state, tuple(done), requested=(Request(parse_ref(target), Mode.BOTH),), now=now
        )
    )
    entry = new.entry(target)
    assert entry.mode is Mode.BOTH
    # Nothing that does not feed it starts before it.
    ancestors = nx.ancestors(planner.dag.graph, target)
    for e in new.tasks:
        if e.task != target and e.task not in ancestors:
            assert e.start >= entry.start


def test_failed_task_is_replanned_without_the_failed_mode(cell: Cell, planner: Planner) -> None:
    plan = planner.plan()
    robot_transports = [
        e for e in plan.tasks if e.task.startswith("transport") and e.mode is Mode.ROBOT
    ]
    assert robot_transports, "the effort-optimal plan lets the robot carry plies"
    target = robot_transports[-1].task
    k = next(i for i, e in enumerate(plan.tasks) if e.task == target)
    state, done, now = _execute(cell, plan, k)
    new = planner.replan(
        ExecutionSnapshot(state, tuple(done), failed=Failure(target, Mode.ROBOT), now=now)
    )
    assert new.entry(target).mode in {Mode.HUMAN, Mode.BOTH}


def test_failed_task_can_be_postponed(cell: Cell, planner: Planner) -> None:
    new = planner.replan(
        ExecutionSnapshot(cell.init, failed=Failure("transport(ply1)", postpone=True))
    )
    t1 = new.entry("transport(ply1)")
    below = {
        "draping(ply1)",
        "inspection(ply1)",
        "annotation(ply1)",
        "transport(ply3)",
        "draping(ply3)",
        "inspection(ply3)",
        "annotation(ply3)",
        "transport(ply5)",
        "draping(ply5)",
        "inspection(ply5)",
        "annotation(ply5)",
    }
    for e in new.tasks:
        if e.task not in below and e.task != "transport(ply1)":
            assert e.end <= t1.start + 1e-9, e.task


def test_running_tasks_are_kept_and_block_their_agents(cell: Cell, planner: Planner) -> None:
    plan = planner.plan()
    state, done, _ = _execute(cell, plan, 1)
    run = plan.tasks[1]
    new = planner.replan(
        ExecutionSnapshot(state, tuple(done), {run.task: Running(run.mode, run.end)}, now=run.start)
    )
    assert run.task not in {e.task for e in new.tasks}
    for e in new.tasks:
        if set(e.agents) & set(run.agents):
            assert e.start >= run.end - 1e-9


def test_no_mode_left_is_a_planning_error(cell: Cell, planner: Planner) -> None:
    with pytest.raises(PlanningError, match="no other agent"):
        planner.replan(ExecutionSnapshot(cell.init, failed=Failure("draping(ply1)", Mode.HUMAN)))


def test_several_requests_keep_their_order_and_inserted_actions_stay(
    cell: Cell, planner: Planner
) -> None:
    plan = planner.plan()
    k = next(i for i, e in enumerate(plan.tasks) if e.task.startswith("inspection"))
    state, done, now = _execute(cell, plan, k + 1)
    ply = plan.tasks[k].task[len("inspection(") : -1]
    picture = Request(parse_ref(f"take-picture({ply})"))
    pending = next(e.task for e in plan.tasks[k + 1 :] if e.task.startswith("inspection"))
    inspect = Request(parse_ref(pending), Mode.HUMAN)
    new = planner.replan(
        ExecutionSnapshot(state, tuple(done), requested=(picture, inspect), now=now)
    )
    assert new.entry(picture.task).end <= new.entry(pending).start + 1e-9
    # A later replan for another reason keeps the inserted picture in the plan.
    later = planner.replan(
        ExecutionSnapshot(state, tuple(done), inserted=(picture.action,), now=now)
    )
    assert picture.task in {e.task for e in later.tasks}


def test_plan_graph_links_each_lane_in_start_order(planner: Planner) -> None:
    plan = planner.plan()
    g = plan.to_graph()
    assert set(g.nodes) == {e.task for e in plan.tasks}
    for agent in (Agent.HUMAN, Agent.ROBOT):
        lane = [e.task for e in plan.lane(agent)]
        edges = [(u, v) for u, v, d in g.edges(data=True) if d["agent"] == agent.value]
        assert edges == list(itertools.pairwise(lane))


def test_a_snapshot_survives_its_json_form_and_a_bad_one_is_named(cell: Cell) -> None:
    snapshot = ExecutionSnapshot(
        cell.init,
        ("transport(ply1)",),
        {"draping(ply1)": Running(Mode.HUMAN, 120.0)},
        {"transport(ply2)": 2},
        {Agent.ROBOT: "transport(ply1)"},
        (
            Request(parse_ref("take-picture(ply1)")),
            Request(parse_ref("inspection(ply1)"), Mode.HUMAN),
        ),
        (parse_ref("take-picture(ply1)"),),
        Failure("transport(ply3)", Mode.ROBOT),
        80.5,
    )
    assert ExecutionSnapshot.from_dict(json.loads(json.dumps(snapshot.to_dict()))) == snapshot
    bad = snapshot.to_dict() | {"running": {"draping(ply1)": {"mode": "Alien!", "end": 1.0}}}
    with pytest.raises(ValueError, match=r"snapshot.running.draping\(ply1\).mode: 'Alien!'"):
        ExecutionSnapshot.from_dict(bad)
    # A well-formed name the cell's crew lacks is the planner's to refuse, by its field.
    alien = snapshot.to_dict() | {"running": {"draping(ply1)": {"mode": "alien", "end": 1.0}}}
    with pytest.raises(PlanningError, match=r"running.draping\(ply1\).mode: unknown agent 'alien'"):
        Planner(cell, ExactSolver()).replan(ExecutionSnapshot.from_dict(alien))
    with pytest.raises(ValueError, match="unknown field"):
        ExecutionSnapshot.from_dict(snapshot.to_dict() | {"clock": 3})


def test_default_objective_is_lexicographic(cell: Cell) -> None:
    planner = Planner(cell, ExactSolver())
    assert planner.options.objective.kind is ObjectiveKind.LEXICOGRAPHIC
    assert planner.plan().objective.kind is ObjectiveKind.LEXICOGRAPHIC
    # Options of one call override the planner's own for that plan only.
    effort = SolveOptions(Objective(ObjectiveKind.EFFORT), 10.0)
    assert planner.plan(effort).objective.kind is ObjectiveKind.EFFORT


def test_every_entry_point_defaults_to_the_lexicographic_objective(cell: Cell) -> None:
    from hatp.execution.runner import RunConfig
    from hatp.planning.dag import PlanDAG
    from hatp.planning.facade import solve

    lexicographic = ObjectiveKind.LEXICOGRAPHIC
    assert SolveOptions().objective.kind is lexicographic
    assert RunConfig(ExactSolver()).objective.kind is lexicographic
    assert solve(PlanDAG(cell).problem(), "exact").objective.kind is lexicographic


def test_check_refuses_a_plan_that_does_not_fit_the_snapshot(cell: Cell, planner: Planner) -> None:
    plan = planner.plan()
    planner.check(plan)
    state, done, now = _execute(cell, plan, 2)
    with pytest.raises(InvalidPlanError, match="invalid plan"):
        # The first plan still holds the two tasks done.
        planner.check(plan, ExecutionSnapshot(state, tuple(done), now=now))
    rest = planner.replan(ExecutionSnapshot(state, tuple(done), now=now))
    planner.check(rest, ExecutionSnapshot(state, tuple(done), now=now))


def test_a_replans_precedence_is_built_once_for_its_snapshot(cell: Cell) -> None:
    planner = Planner(cell, ExactSolver())
    plan = planner.plan()
    state, done, now = _execute(cell, plan, 2)
    snapshot = ExecutionSnapshot(state, tuple(done), now=now)
    planner.replan(snapshot)
    # The central node asks for the precedence of the snapshot it just planned from.
    assert planner.problem(snapshot) is planner.problem(snapshot)
    other = ExecutionSnapshot(state, tuple(done), now=now)
    assert planner.problem(other) is not planner.problem(snapshot)
    assert planner.problem(other) == planner.problem(snapshot)
