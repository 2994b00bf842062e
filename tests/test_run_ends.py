"""Every run ends: a retry budget per task (every agent counted) and a replan budget per run;
past either a safe stop that says why (issue 13, item 1)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from hatp.cli import app
from hatp.execution.central import DEFAULT_MAX_REPLANS, RunResult
from hatp.execution.commands import Scenario, ScriptEntry
from hatp.execution.events import EventKind
from hatp.execution.recovery import DEFAULT_MAX_RETRIES
from hatp.execution.runner import RunConfig, run_cell
from hatp.execution.sim import Faults, ScriptedFault
from hatp.model.cell import Cell, load_cell
from hatp.model.refs import parse_ref
from hatp.planning.problem import Mode
from hatp.planning.replan import Planner
from hatp.planning.snapshot import ExecutionSnapshot, Failure, Running
from hatp.planning.solvers.exact import ExactSolver
from hatp.planning.solvers.greedy import GreedySolver
from tests.conftest import EXAMPLES


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell(EXAMPLES / "draping")


def _run(cell: Cell, faults: Faults, **kw: object) -> RunResult:
    # The greedy solver keeps the many replans cheap; its plans are validated like any other.
    return run_cell(cell, RunConfig(GreedySolver(), faults=faults, **kw))  # type: ignore[arg-type]


def _failures(result: RunResult) -> Counter[str | None]:
    return Counter(e.task for e in result.events if e.kind is EventKind.TASK_FAILED)


def _assert_ended_within_budget(result: RunResult, retries: int, replans: int) -> None:
    last = result.events[-1]
    if result.reached_goal:
        assert last.kind is EventKind.GOAL
    else:
        assert last.kind is EventKind.SAFE_STOP and result.reason
        assert last.data["reason"] == result.reason
    assert result.replans <= replans
    assert all(n <= retries + 1 for n in _failures(result).values())
    assert result.unmet_dispatches == 0


@settings(max_examples=8, deadline=None)
@given(
    st.integers(0, 10_000),
    st.floats(0.0, 1.0),
    st.floats(0.0, 1.0),
    st.floats(0.0, 1.0),
    st.floats(0.5, 4.0),
)
def test_every_run_ends_in_the_goal_or_a_safe_stop_within_its_budgets(
    seed: int, grasp: float, detect: float, timeout: float, slow: float
) -> None:
    cell = load_cell(EXAMPLES / "draping")
    faults = Faults(grasp, detect, slow, timeout, 0.2)
    result = run_cell(cell, RunConfig(GreedySolver(), seed=seed, faults=faults))
    _assert_ended_within_budget(result, DEFAULT_MAX_RETRIES, DEFAULT_MAX_REPLANS)


@pytest.mark.parametrize("fault", ["grasp=1", "detect=1", "timeout=1"])
def test_a_fault_that_always_happens_ends_in_a_safe_stop_naming_the_task(
    cell: Cell, fault: str
) -> None:
    result = _run(cell, Faults.parse(fault))
    assert not result.reached_goal
    task = next(t for t, n in _failures(result).items() if n == DEFAULT_MAX_RETRIES + 1)
    assert result.reason.startswith(f"{task} failed {DEFAULT_MAX_RETRIES + 1} times (")
    assert result.reason.endswith(f"retry budget of {DEFAULT_MAX_RETRIES} per task used up")
    # Before: robot <-> both forever (thousands of replans); now the budget ends it.
    assert result.replans < 20
    _assert_ended_within_budget(result, DEFAULT_MAX_RETRIES, DEFAULT_MAX_REPLANS)


def test_a_grasp_that_nearly_always_fails_stops_after_its_retry_budget(cell: Cell) -> None:
    # Before: up to 492 replans until the goal; now a bounded number of tries.
    for seed in range(3):
        result = _run(cell, Faults(grasp=0.99), seed=seed)
        _assert_ended_within_budget(result, DEFAULT_MAX_RETRIES, DEFAULT_MAX_REPLANS)
        assert result.replans < 20


def test_alternating_agents_count_against_one_budget(cell: Cell) -> None:
    # The optimal plan hands the failed transport to joint work (greedy keeps the robot).
    config = RunConfig(ExactSolver(), faults=Faults(grasp=1.0, spread=0.0), max_retries=1)
    result = run_cell(cell, config)
    assert not result.reached_goal
    modes = [
        e.data["mode"]
        for e in result.events
        if e.kind is EventKind.DISPATCH and e.task == "transport(ply2)"
    ]
    # The robot, then joint transport, then a safe stop: not back to the robot.
    assert modes == ["robot", "both"]
    assert result.reason == (
        "transport(ply2) failed 2 times (robot, both): retry budget of 1 per task used up"
    )


def test_the_replan_budget_stops_a_run_that_keeps_failing(cell: Cell) -> None:
    # Three transports fail past their recoveries once each: three replans for a budget of 2.
    scripted = tuple(ScriptedFault(f"gripper-activation(ply{k})", 2) for k in (1, 2, 3))
    result = _run(cell, Faults(spread=0.0, scripted=scripted), max_replans=2)
    assert not result.reached_goal
    assert result.reason.startswith("replan budget of 2 per run used up (next: transport(ply")
    assert result.replans == 2 and result.events[-1].kind is EventKind.SAFE_STOP
    # With the default budget the same run reaches the goal.
    assert _run(cell, Faults(spread=0.0, scripted=scripted)).reached_goal


def test_a_request_past_the_replan_budget_is_refused_and_the_run_goes_on(cell: Cell) -> None:
    scenario = Scenario((ScriptEntry("Detection", at=1.0),))
    result = _run(cell, Faults(spread=0.0), scenario=scenario, max_replans=0)
    assert result.reached_goal and result.replans == 0 and result.refused_requests == 1


def test_hatp_run_takes_the_budgets_and_stops_safely(tmp_path: Path) -> None:
    args = ["run", str(EXAMPLES / "draping"), "--faults", "grasp=1", "--solver", "greedy"]
    args += ["--no-live", "--gantt", str(tmp_path / "g.png"), "--max-retries", "0"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 1, result.output
    assert "failed 1 time (robot): retry budget of 0 per task used up" in result.output
    bad = CliRunner().invoke(app, [*args, "--max-replans", "-1"])
    assert bad.exit_code == 2 and "--max-replans: must be >= 0" in bad.output


def test_a_task_failing_while_a_requested_scan_runs_is_replanned(cell: Cell) -> None:
    # Found by the fault trials at rates up to 1.0: the replan refused the running inserted
    # scan as an unknown task and the run stopped with "no valid plan".
    scan = "piece-detection-scan(ply4)"
    ref = parse_ref(scan)
    assert ref is not None
    snapshot = ExecutionSnapshot(
        state=cell.init,
        running={scan: Running(Mode.ROBOT, 2.0), "draping(ply2)": Running(Mode.HUMAN, 5.0)},
        inserted=(ref,),
        failed=Failure("transport(ply1)", Mode.ROBOT),
    )
    plan = Planner(cell, GreedySolver()).replan(snapshot)
    tasks = [e.task for e in plan.tasks]
    assert scan not in tasks and "transport(ply1)" in tasks
