"""The central node: each branch of Alg. 2, operator commands, the scripted scenario, resume
after a crash, and the safety property under random faults."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hatp.execution.central import RunResult
from hatp.execution.commands import Scenario, ScriptEntry, load_scenario
from hatp.execution.events import EventKind
from hatp.execution.journal import Journal
from hatp.execution.runner import RunConfig, run_cell
from hatp.execution.sim import Faults, ScriptedFault
from hatp.model.cell import Cell, load_cell
from hatp.planning.problem import Mode
from hatp.planning.solvers.exact import ExactSolver
from tests.conftest import EXAMPLES


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell(EXAMPLES / "draping")


def _run(cell: Cell, **kw: object) -> RunResult:
    return run_cell(cell, RunConfig(ExactSolver(), **kw))  # type: ignore[arg-type]


def _kinds(result: RunResult, task: str | None = None) -> list[EventKind]:
    return [e.kind for e in result.events if task is None or e.task == task]


def test_clean_run_reaches_the_goal_following_the_plan(cell: Cell) -> None:
    result = _run(cell, faults=Faults(spread=0.0))
    assert result.reached_goal
    done = [e.task for e in result.events if e.kind is EventKind.TASK_DONE]
    assert sorted(done) == sorted(cell.tasks)
    assert result.count(EventKind.PLAN) == 1 and result.unmet_dispatches == 0
    # With exact durations the execution is the plan.
    assert result.makespan == pytest.approx(result.first_plan.makespan)  # type: ignore[union-attr]


def test_failed_detection_is_recovered_by_rescanning(cell: Cell) -> None:
    faults = Faults(spread=0.0, scripted=(ScriptedFault("piece-detection(ply2, cam-top)", 1),))
    result = _run(cell, faults=faults)
    assert result.reached_goal
    seq = [k for k in _kinds(result, "transport(ply2)") if k is not EventKind.STEP]
    i = seq.index(EventKind.FAILURE)
    assert seq[i + 1] is EventKind.RECOVERY
    rec = next(e for e in result.events if e.kind is EventKind.RECOVERY)
    assert rec.data == {"name": "rescan-from-second-pose", "outcome": "ok"}
    assert EventKind.TASK_FAILED not in seq
    assert result.count(EventKind.PLAN) == 1  # recovered: no replan
    # The rescan ran from the second pose, and achieved the step: no second scan from the first.
    steps = [
        e.data["step"]
        for e in result.events
        if e.kind is EventKind.STEP and e.task == "transport(ply2)"
    ]
    assert steps[:3] == [
        "move(ply2, home, table)",
        "piece-detection(ply2, cam-side)",
        "piece-detection(ply2, cam-top)",
    ]


def test_recovery_that_fails_leads_to_a_replan_without_the_failed_mode(cell: Cell) -> None:
    faults = Faults(spread=0.0, scripted=(ScriptedFault("gripper-activation(ply1)", 2),))
    result = _run(cell, faults=faults)
    assert result.reached_goal
    seq = _kinds(result, "transport(ply1)")
    assert seq.count(EventKind.FAILURE) == 2
    assert EventKind.RECOVERY in seq and EventKind.TASK_FAILED in seq
    replans = [e for e in result.events if e.kind is EventKind.PLAN and e.data["replan"]]
    assert replans and replans[0].data["reason"] == "transport(ply1) failed"
    redo = [
        e for e in result.events if e.kind is EventKind.DISPATCH and e.task == "transport(ply1)"
    ]
    assert redo[0].data["mode"] == "robot" and redo[-1].data["mode"] != "robot"
    # The retry continues from the step that failed, not from the start.
    assert redo[-1].data["from_step"] == 2


def test_precondition_failure_then_recovery_then_reexecution(cell: Cell) -> None:
    # A sensor reports the grasp lost right after the grasp: the ply lies on the table again, so
    # the carry step's precondition (gripped) fails, the composite's regrasp recovery restores
    # it, and the carry runs.
    from hatp.execution.central import CentralNode
    from hatp.execution.clock import run_simulated
    from hatp.execution.executor import SensorEvent
    from hatp.execution.sim import SimulatedCell
    from hatp.planning.replan import Planner

    node = CentralNode(cell, Planner(cell, ExactSolver()), SimulatedCell(Faults(spread=0.0)))
    lost = {"done": False}

    def listener(event):  # type: ignore[no-untyped-def]
        if (
            not lost["done"]
            and event.kind is EventKind.STEP
            and event.data.get("step") == "gripper-activation(ply1)"
        ):
            lost["done"] = True
            node.sensor(
                SensorEvent(
                    "grasp lost: ply1",
                    add=frozenset({("ply-at", "ply1", "table")}),
                    delete=frozenset({("gripped", "ply1")}),
                )
            )

    node.listener = listener
    res = run_simulated(node.run())
    assert res.reached_goal
    seq = [
        (e.kind, e.data.get("step"), e.data.get("name"))
        for e in res.events
        if e.task == "transport(ply1)"
    ]
    kinds = [k for k, _, _ in seq]
    p = kinds.index(EventKind.PRECONDITION)
    assert seq[p][1] == "carry(ply1, table, mould)"
    after = [x for x in seq[p + 1 :] if x[0] is not EventKind.STEP]
    assert after[0] == (EventKind.RECOVERY, None, "regrasp")
    carried = [x for x in seq[p:] if x[0] is EventKind.STEP and x[1] == "carry(ply1, table, mould)"]
    assert carried, "the carry ran again after the recovery"
    assert EventKind.TASK_DONE in kinds[p:] and EventKind.TASK_FAILED not in kinds
    assert res.count(EventKind.PLAN) == 1 and res.unmet_dispatches == 0


def test_done_command_ends_the_human_action(cell: Cell) -> None:
    base = _run(cell, faults=Faults(spread=0.0))
    first_drape = next(
        e for e in base.events if e.kind is EventKind.DISPATCH and e.task.startswith("draping")
    )
    scenario = Scenario((ScriptEntry("DrapeNext", on=f"start:{first_drape.task}", delay=10.0),))
    result = _run(cell, faults=Faults(spread=0.0), scenario=scenario)
    start = next(
        e.time for e in result.events if e.kind is EventKind.DISPATCH and e.task == first_drape.task
    )
    end = next(
        e.time
        for e in result.events
        if e.kind is EventKind.TASK_DONE and e.task == first_drape.task
    )
    assert end - start == pytest.approx(10.0)
    assert result.makespan < base.makespan


def test_requested_action_is_planned_first_and_inserted(cell: Cell) -> None:
    scenario = Scenario((ScriptEntry("TakePicture", on="done:inspection(ply2)", delay=0.0),))
    result = _run(cell, faults=Faults(spread=0.0), scenario=scenario)
    assert result.reached_goal
    cmd = next(e for e in result.events if e.kind is EventKind.COMMAND)
    assert cmd.task == "take-picture(ply2)"
    plan = next(e for e in result.events if e.kind is EventKind.PLAN and e.data["replan"])
    assert plan.data["tasks"][0][0] == "take-picture(ply2)"
    assert any(
        e.kind is EventKind.TASK_DONE and e.task == "take-picture(ply2)" for e in result.events
    )


def test_stop_pauses_the_robot_and_resume_lets_it_go_on(cell: Cell) -> None:
    cell.gestures = dict(cell.gestures)
    from hatp.model.gestures import CommandKind, GestureCommand

    cell.gestures["Halt"] = GestureCommand("Halt", CommandKind.STOP)
    cell.gestures["Go"] = GestureCommand("Go", CommandKind.RESUME)
    scenario = Scenario((ScriptEntry("Halt", at=5.0), ScriptEntry("Go", at=100.0)))
    result = _run(cell, faults=Faults(spread=0.0), scenario=scenario)
    assert result.reached_goal
    stop = next(e.time for e in result.events if e.kind is EventKind.STOP)
    resume = next(e.time for e in result.events if e.kind is EventKind.RESUME)
    assert (stop, resume) == (pytest.approx(5.0), pytest.approx(100.0))
    robot_starts = [
        e.time
        for e in result.events
        if e.kind is EventKind.DISPATCH and e.data["mode"] in ("robot", "both")
    ]
    assert not any(stop < t < resume for t in robot_starts)
    assert any(e.kind is EventKind.INTERRUPTED for e in result.events)


def test_scripted_scenario_event_sequence(cell: Cell) -> None:
    scenario = load_scenario(EXAMPLES / "draping" / "scenario.yaml", set(cell.gestures))
    result = _run(cell, scenario=scenario, seed=0)
    assert result.reached_goal
    marks = []
    for e in result.events:
        if e.kind is EventKind.RECOVERY:
            marks.append(f"recovery:{e.data['name']}:{e.data['outcome']}")
        elif e.kind is EventKind.TASK_FAILED:
            marks.append(f"failed:{e.task}")
        elif e.kind is EventKind.COMMAND:
            marks.append(f"command:{e.data['gesture']}")
        elif e.kind is EventKind.INTERRUPTED:
            marks.append(f"interrupted:{e.task}")
    assert marks[0] == "recovery:rescan-from-second-pose:ok"
    assert "failed:transport(ply4)" in marks
    assert marks.index("recovery:release-detect-retry:ok") < marks.index("failed:transport(ply4)")
    assert "command:DrapeNext" in marks and "command:TakePicture" in marks
    i = marks.index("command:Inspection")
    assert marks[i + 1].startswith("interrupted:transport")
    assert result.count(EventKind.PLAN) >= 4 and result.unmet_dispatches == 0


@settings(max_examples=10, deadline=None)
@given(
    st.integers(0, 10_000),
    st.floats(0.0, 0.6),
    st.floats(0.0, 0.6),
    st.floats(1.0, 1.8),
    st.floats(0.0, 0.05),
)
def test_random_faults_never_dispatch_with_unmet_preconditions(
    seed: int, grasp: float, detect: float, slow: float, timeout: float
) -> None:
    cell = load_cell(EXAMPLES / "draping")
    # The greedy solver keeps the many replans cheap; its plans are validated like any other.
    from hatp.planning.solvers.greedy import GreedySolver

    result = run_cell(
        cell, RunConfig(GreedySolver(), seed=seed, faults=Faults(grasp, detect, slow, timeout, 0.2))
    )
    assert result.unmet_dispatches == 0
    # Every run ends: at the goal, or in a safe stop that says why.
    assert result.reached_goal or result.reason
    done = Counter(e.task for e in result.events if e.kind is EventKind.TASK_DONE)
    assert all(n == 1 for n in done.values())


def _journal_events(path: Path) -> list[tuple[str, str | None]]:
    db = sqlite3.connect(path)
    rows = db.execute("SELECT kind, task FROM events ORDER BY seq").fetchall()
    db.close()
    return rows


@pytest.mark.slow
def test_resume_after_kill_9_runs_no_task_twice_and_loses_none(tmp_path: Path) -> None:
    journal = tmp_path / "run.sqlite"
    cmd = [
        sys.executable,
        "-m",
        "hatp.cli",
        "run",
        str(EXAMPLES / "draping"),
        "--journal",
        str(journal),
        "--solver",
        "exact",
        "--no-live",
        "--gantt",
        str(tmp_path / "g.png"),
        "--seed",
        "3",
    ]
    proc = subprocess.Popen(
        [*cmd, "--realtime", "--speed", "60"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        time.sleep(0.2)
        if journal.exists():
            try:
                done = [t for k, t in _journal_events(journal) if k == "task-done"]
            except sqlite3.OperationalError:
                continue
            if len(done) >= 5:
                break
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = _journal_events(journal)
    assert not any(k == "goal" for k, _ in before), "killed too late"
    rerun = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, check=False)
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    events = _journal_events(journal)
    assert events[: len(before)] == before  # nothing lost
    done = Counter(t for k, t in events if k == "task-done")
    cell = load_cell(EXAMPLES / "draping")
    assert set(done) == set(cell.tasks)
    assert all(n == 1 for n in done.values()), done
    assert events[-1][0] == "goal"
    j = Journal(journal)
    assert any(e.kind is EventKind.PLAN and e.data["replan"] for e in j.events()[len(before) :])
    j.close()
    _ = Mode


def test_random_commands_are_seeded_and_reach_the_node(cell: Cell) -> None:
    from hatp.execution.commands import random_scenario

    a = random_scenario(5, ["DrapeNext", "TakePicture", "Detection"], 4)
    assert a == random_scenario(5, ["DrapeNext", "TakePicture", "Detection"], 4)
    assert a != random_scenario(6, ["DrapeNext", "TakePicture", "Detection"], 4)
    times = [e.at for e in a.commands]
    assert times == sorted(times) and all(t is not None and 30 <= t <= 540 for t in times)
    result = _run(cell, scenario=a, faults=Faults(spread=0.0))
    # A refused request is journaled twice (received, then refused): count each once.
    got = list(
        dict.fromkeys(
            (e.time, e.data["gesture"]) for e in result.events if e.kind is EventKind.COMMAND
        )
    )
    assert [g for _, g in got] == [e.gesture for e in a.commands]
    assert [t for t, _ in got] == pytest.approx(times)


def test_a_repeated_request_is_planned_once_in_its_first_place() -> None:
    cell = load_cell(EXAMPLES / "draping")
    # The operator presses Detection five times while the robot is busy with the first ply.
    presses = tuple(ScriptEntry("Detection", at=1.0 + k * 0.5) for k in range(5))
    config = RunConfig(ExactSolver(), scenario=Scenario(presses), faults=Faults(spread=0.0))
    result = run_cell(cell, config)
    assert result.reached_goal
    # One request, one replan: the four repeats are merged into the pending one.
    assert result.replans == 1 and result.coalesced_commands == 4
    merged = [e for e in result.events if e.kind is EventKind.COMMAND_LIMITED]
    assert [e.data["limit"] for e in merged] == ["coalesced"] * 4
    scans = Counter(
        e.task for e in result.events if e.kind is EventKind.DISPATCH and "scan" in str(e.task)
    )
    assert scans and all(n == 1 for n in scans.values())


def test_detection_skips_the_ply_the_robot_is_carrying_away() -> None:
    cell = load_cell(EXAMPLES / "draping")
    quiet = run_cell(cell, RunConfig(ExactSolver(), faults=Faults(spread=0.0)))
    # The second transport: the plies planned before its own are at the mould by then, so
    # the next ply a Detection can name is the one the robot is about to carry away.
    start = [
        e
        for e in quiet.events
        if e.kind is EventKind.DISPATCH and str(e.task).startswith("transport")
    ][1]
    carried = str(start.task)[len("transport(") : -1]
    # Pressed while that transport runs: its ply is still on the table, but not for long.
    press = Scenario((ScriptEntry("Detection", at=start.time + 1.0),))
    result = run_cell(cell, RunConfig(ExactSolver(), scenario=press, faults=Faults(spread=0.0)))
    assert result.reached_goal and result.refused_requests == 0
    command = next(e for e in result.events if e.kind is EventKind.COMMAND)
    assert command.task is not None and carried not in command.task
    assert any(
        e.kind is EventKind.PLAN and str(e.data.get("reason", "")).startswith("Detection")
        for e in result.events
    )
