"""The ROS 2 executor against the fake robot in a process of its own (real rclpy, real DDS on
loopback): the scripted scenario as in-process, a robot killed and restarted, a rejected and a
hung goal, a server absent, and interfaces that do not fit the bindings."""

from __future__ import annotations

import asyncio
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from hatp.common import DEFAULT_CREW
from hatp.errors import ModelError
from hatp.execution.config import RunOptions
from hatp.execution.events import Event, EventKind
from hatp.execution.executor import ExecutionRequest, ExecutionStatus
from hatp.execution.ros2 import Ros2Executor, run_over_ros2
from hatp.execution.runner import run_cell
from hatp.execution.sim import SimulatedCell
from hatp.model.actions import ExecutorBinding
from hatp.model.bindings import load_bindings
from hatp.model.cell import Cell, load_cell
from hatp.model.refs import parse_ref
from hatp.planning.problem import Agent, Mode
from hatp.transport.ros2 import RosNode

from .conftest import EXAMPLES, edit

pytestmark = pytest.mark.ros2

CELL = EXAMPLES / "draping"
BINDINGS = CELL / "ros2.yaml"
SCENARIO = CELL / "scenario.yaml"


class Robot:
    """``hatp node fake-robot`` as a process; its output lines collected as they come."""

    def __init__(self, speed: float, *args: str) -> None:
        cmd = [sys.executable, "-m", "hatp", "node", "fake-robot", str(CELL)]
        cmd += ["--durations-scale", str(1 / speed), *args]
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        self.lines: list[str] = []
        self.ready = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())
            if "fake-robot: ready" in line:
                self.ready.set()

    def wait_ready(self) -> None:
        assert self.ready.wait(20), "\n".join(self.lines)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        self.proc.wait(10)
        self._reader.join(5)


@contextmanager
def robot(speed: float, *args: str) -> Iterator[Robot]:
    r = Robot(speed, *args)
    try:
        r.wait_ready()
        yield r
    finally:
        r.stop()


def lanes(events: list[Event]) -> dict[Agent, list[tuple[str, str | None]]]:
    """Per lane, what its tasks did, in order."""
    mode: dict[str, Mode] = {}
    out: dict[Agent, list[tuple[str, str | None]]] = {a: [] for a in DEFAULT_CREW}
    kinds = (EventKind.DISPATCH, EventKind.TASK_DONE, EventKind.TASK_FAILED, EventKind.INTERRUPTED)
    for e in events:
        if e.kind not in kinds or e.task is None:
            continue
        if e.kind is EventKind.DISPATCH:
            mode[e.task] = Mode(e.data["mode"])
        for agent in mode[e.task].agents:
            out[agent].append((e.kind.value, e.task))
    return out


def story(events: list[Event]) -> dict[str, object]:
    """What a run did, without its times: lanes, commands, failures, recoveries, plans."""
    return {
        "lanes": lanes(events),
        "commands": [
            (e.data["gesture"], e.data["command"], e.task)
            for e in events
            if e.kind is EventKind.COMMAND
        ],
        "failures": [
            (e.task, e.data["step"], e.data["reason"])
            for e in events
            if e.kind is EventKind.FAILURE
        ],
        "recoveries": [
            (e.task, e.data["name"], e.data["outcome"])
            for e in events
            if e.kind is EventKind.RECOVERY
        ],
        "plans": [e.data["reason"] for e in events if e.kind is EventKind.PLAN],
    }


def ros2_run(cell: Cell, speed: float, bindings: Path = BINDINGS, listener=None, **options: object):
    config = RunOptions(realtime=True, speed=speed, **options).config(cell)  # type: ignore[arg-type]
    return run_over_ros2(cell, config, bindings, listener)


def test_the_scripted_scenario_over_ros2_tells_the_in_process_story(tmp_path: Path) -> None:
    cell = load_cell(CELL)
    options = {"commands": SCENARIO, "faults": "spread=0"}
    speed = 60.0
    # The story, not the liveness (the kill test's): a heartbeat late on a loaded machine must
    # not stop the robot lane and change what happens.
    bindings = tmp_path / "ros2.yaml"
    text = BINDINGS.read_text()
    assert "deadline: 0.5," in text
    bindings.write_text(text.replace("deadline: 0.5,", "deadline: 5,"))
    fake = Robot(speed, "--commands", str(SCENARIO))  # it starts while the cell runs in-process
    try:
        local = run_cell(cell, RunOptions(**options).config(cell))  # type: ignore[arg-type]
        fake.wait_ready()
        result = ros2_run(cell, speed, bindings, **options)
    finally:
        fake.stop()
    assert result.reached_goal, result.reason
    assert story(result.events) == story(local.events)
    # Inspection stopped transport(ply3) mid-move: the action server saw the cancel.
    assert "fake-robot: cancel move(ply3, home, table)" in fake.lines
    assert "fake-robot: cancelled move(ply3, home, table)" in fake.lines
    # Sensor topics became sensor events; feedback became progress.
    sensed = [
        (e.data["name"], e.data["delete"]) for e in result.events if e.kind is EventKind.SENSOR
    ]
    assert ("grasp lost: ply4", ["gripped(ply4)"]) in sensed
    assert any(name == "ply detected: ply3" for name, _ in sensed)
    assert result.count(EventKind.PROGRESS) > 0
    assert result.unmet_dispatches == 0


def test_a_robot_killed_mid_goal_stops_the_robot_lane_and_a_restart_resumes_it() -> None:
    cell = load_cell(CELL)
    speed = 80.0
    deadline = load_bindings(BINDINGS, cell).liveness.deadline  # type: ignore[union-attr]
    first = Robot(speed)
    first.wait_ready()
    restarted: list[Robot] = []
    seen: dict[str, float] = {}
    killed: list[str] = []
    robot_dispatches_while_stopped: list[str] = []

    def listener(event: Event) -> None:
        now = asyncio.get_running_loop().time()
        robot_task = (
            event.kind is EventKind.DISPATCH and Agent.ROBOT in Mode(event.data["mode"]).agents
        )
        # A robot inspection is a long goal (40 s, 0.5 s here; its timeout 1.6 s): killed as it
        # starts, the robot dies mid-goal and only the silence can stop the lane in time.
        if robot_task and str(event.task).startswith("inspection(") and not killed:
            first.proc.send_signal(signal.SIGKILL)
            killed.append(str(event.task))
            seen["killed"] = now
        elif event.kind is EventKind.STOP and "stopped" not in seen:
            seen["stopped"] = now
            restarted.append(Robot(speed))
        elif event.kind is EventKind.RESUME:
            seen.setdefault("resumed", now)
        elif robot_task and "stopped" in seen and "resumed" not in seen:
            robot_dispatches_while_stopped.append(str(event.task))

    try:
        result = ros2_run(cell, speed, listener=listener, faults="spread=0")
    finally:
        first.stop()
        for r in restarted:
            r.stop()
    assert result.reached_goal, result.reason
    assert killed, "no robot inspection was dispatched"
    silent = next(e for e in result.events if e.kind is EventKind.NODE_SILENT)
    assert silent.data["node"] == "robot"
    stop = next(e for e in result.events if e.kind is EventKind.STOP)
    assert stop.data["reason"].startswith("robot silent for")
    assert stop.data["reason"].endswith(f"(deadline {deadline:g} s)")
    # Within the deadline and the watchdog's period (a quarter of it), plus scheduling slack.
    assert seen["stopped"] - seen["killed"] <= deadline * 1.25 + 0.25
    interrupted = [e.task for e in result.events if e.kind is EventKind.INTERRUPTED]
    assert interrupted[:1] == killed
    assert robot_dispatches_while_stopped == []
    resume = next(e for e in result.events if e.kind is EventKind.RESUME)
    assert resume.data["reason"] == "robot is back"
    done = [e.task for e in result.events if e.kind is EventKind.TASK_DONE]
    assert killed[0] in done


def test_a_rejected_goal_and_a_timeout_each_take_the_recovery_path(tmp_path: Path) -> None:
    cell = load_cell(CELL)
    speed = 50.0
    bindings = tmp_path / "ros2.yaml"
    shutil.copy(BINDINGS, bindings)
    # A 7 s move takes 0.14 s here: 0.6 s is late for it with room for a loaded machine's round
    # trips (0.15 s was not, once), and before the central node's own timeout (at least 1 s).
    edit(bindings, "    timeout: 60\n", "    timeout: 0.6\n")
    with robot(
        speed, "--reject", "move(ply2, home, table)", "--hang", "move(ply1, home, table)"
    ) as fake:
        result = ros2_run(cell, speed, bindings, faults="spread=0")
    assert result.reached_goal, result.reason
    failures = [(e.task, e.data["reason"]) for e in result.events if e.kind is EventKind.FAILURE]
    assert ("transport(ply2)", "goal rejected by /fake_robot/motion") in failures
    assert ("transport(ply1)", "no result from /fake_robot/motion within 0.6 s") in failures
    assert "fake-robot: reject move(ply2, home, table)" in fake.lines
    assert "fake-robot: cancel move(ply1, home, table)" in fake.lines  # the late goal stopped
    failed = [e.task for e in result.events if e.kind is EventKind.TASK_FAILED]
    replans = [e.data["reason"] for e in result.events if e.kind is EventKind.PLAN]
    for task in ("transport(ply2)", "transport(ply1)"):
        assert task in failed
        assert f"{task} failed" in replans


def _request(cell: Cell, name: str, mode: Mode, binding: str, nominal: float) -> ExecutionRequest:
    ref = parse_ref(name)
    assert ref is not None
    return ExecutionRequest(
        "t", cell.ground_primitive(ref), mode, ExecutorBinding(binding), nominal
    )


def test_an_absent_server_fails_at_once_and_human_primitives_go_to_the_fallback() -> None:
    cell = load_cell(CELL)
    bindings = load_bindings(BINDINGS, cell)

    async def main(executor: Ros2Executor) -> tuple[object, object, float]:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        robot = await executor.start(
            _request(cell, "move(ply1, home, table)", Mode.ROBOT, "motion", 7)
        )
        missing = await executor.result(robot)
        took = loop.time() - t0
        human = await executor.start(
            _request(cell, "move(ply1, home, table)", Mode.HUMAN, "motion", 4)
        )
        return missing, await executor.result(human), took

    with RosNode("hatp_test_absent") as ros:
        executor = Ros2Executor(bindings, cell, SimulatedCell(speed=1000.0), ros)
        assert executor.wait_for_servers(0.3) == sorted(b.name for b in bindings.bindings.values())
        missing, human, took = asyncio.run(main(executor))
    assert missing.status is ExecutionStatus.FAILED  # type: ignore[attr-defined]
    assert missing.message == (  # type: ignore[attr-defined]
        "action server /fake_robot/motion (test_msgs/action/NestedMessage) not available"
    )
    assert took < 0.5
    assert human.status is ExecutionStatus.SUCCEEDED  # type: ignore[attr-defined]


def test_bindings_that_do_not_fit_their_interfaces_are_refused_with_file_and_line(
    draping_copy: Path,
) -> None:
    cell = load_cell(draping_copy)
    path = draping_copy / "ros2.yaml"
    edit(path, "service: test_msgs/srv/BasicTypes", "service: test_msgs/srv/NoSuchType")
    edit(path, "success: &success nested_field.bool_value", "success: &success nested_field.ok")
    edit(
        path,
        'type: std_msgs/msg/String\n    name: "ply detected: {data}"',
        'type: std_msgs/msg/String\n    name: "ply detected: {text}"',
    )
    with RosNode("hatp_test_bad") as ros, pytest.raises(ModelError) as err:
        Ros2Executor(load_bindings(path, cell), cell, SimulatedCell(), ros)
    text = [str(i) for i in err.value.issues]
    assert any(
        "ros2.yaml:54: bindings.gripper.service" in t and "has no NoSuchType" in t for t in text
    ), text
    assert any("bindings.motion" in t and "no field 'ok'" in t for t in text), text
    assert any("sensors[0]" in t and "no field 'text'" in t for t in text), text
