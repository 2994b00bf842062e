"""Dispatch: the tasks of the plan that may start now (next of their lanes, agents free,
predecessors done, the robot lane not paused), and what a task waits for."""

from __future__ import annotations

import pytest

from hatp.execution.dispatch import Active, dispatchable, precedence, task_action
from hatp.model.cell import Cell, load_cell
from hatp.model.refs import parse_ref
from hatp.planning.plan import Plan
from hatp.planning.problem import Agent
from hatp.planning.replan import Planner
from hatp.planning.solvers.exact import ExactSolver
from tests.conftest import EXAMPLES


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell(EXAMPLES / "draping")


@pytest.fixture(scope="module")
def planner(cell: Cell) -> Planner:
    return Planner(cell, ExactSolver())


def _active(plan: Plan, task: str) -> Active:
    e = plan.entry(task)
    return Active(e.task, e.mode, e.start, e.end, 0)


def test_at_the_start_only_tasks_without_predecessors_start_one_per_agent(
    cell: Cell, planner: Planner
) -> None:
    plan = planner.plan()
    preds = precedence(cell, planner.problem(), cell.init, ())
    ready = dispatchable(plan, preds, {}, [], paused=())
    assert ready and all(not preds[e.task] for e in ready)
    agents = [a for e in ready for a in e.agents]
    assert len(agents) == len(set(agents))
    # Each is the first task of its lanes.
    for e in ready:
        assert all(plan.lane(a)[0].task == e.task for a in e.agents)


def test_a_paused_robot_lane_and_busy_agents_hold_their_tasks(cell: Cell, planner: Planner) -> None:
    plan = planner.plan()
    preds = precedence(cell, planner.problem(), cell.init, ())
    ready = dispatchable(plan, preds, {}, [], paused=(Agent.ROBOT,))
    assert all(Agent.ROBOT not in e.agents for e in ready)
    first = dispatchable(plan, preds, {}, [], paused=())[0]
    busy = {first.task: _active(plan, first.task)}
    after = dispatchable(plan, preds, busy, [], paused=())
    assert first.task not in {e.task for e in after}
    assert all(not set(e.agents) & set(first.agents) for e in after)
    assert dispatchable(None, preds, {}, [], paused=()) == []


def test_a_task_waits_for_a_running_task_that_makes_what_it_needs(
    cell: Cell, planner: Planner
) -> None:
    # The draping of ply1 needs ply1 at the mould: while its transport runs (out of the
    # problem), the draping waits for it.
    state = cell.init
    preds = precedence(cell, planner.problem(), state, ["transport(ply1)"])
    assert "transport(ply1)" in preds["draping(ply1)"]
    assert "transport(ply1)" not in preds["transport(ply2)"]


def test_an_inserted_action_instance_is_grounded_like_a_task(cell: Cell) -> None:
    assert task_action(cell, "draping(ply1)") is cell.tasks["draping(ply1)"].action
    picture = task_action(cell, "take-picture(ply1)")
    assert picture == cell.ground(parse_ref("take-picture(ply1)"))  # type: ignore[arg-type]
