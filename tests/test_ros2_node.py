"""``hatp node ros2`` as its own process: a test rclpy node starts and stops its runs, sends it
commands over a topic and Trigger services, reads its parameters, and sees its plans, events and
heartbeats on /hatp/draping/ topics; a malformed command is logged and dropped."""

from __future__ import annotations

import gc
import json
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from hatp.cli import app
from hatp.nodes.process import stop_process
from hatp.transport.heartbeat import HeartbeatThread
from hatp.transport.keys import CellKeys
from hatp.transport.messages import (
    Command,
    GestureEvent,
    Heartbeat,
    JournalEvent,
    Message,
    PlanMessage,
)
from hatp.transport.ros2 import import_interface
from hatp.transport.ros2_bus import LATCHED, Ros2Bus
from tests.conftest import EXAMPLES, until

KEYS = CellKeys("draping")
CENTRAL = "/hatp/draping/central"


class Client:
    """The test's node: what the central node publishes, and its services."""

    def __init__(self) -> None:
        self.bus = Ros2Bus(name="hatp_test_client")
        self.events: list[JournalEvent] = []
        self.plans: list[PlanMessage] = []
        self.beats: list[Heartbeat] = []
        self.lock = threading.Lock()
        self.bus.subscribe(KEYS.event, self._on)
        self.bus.subscribe(KEYS.plan, self._on)
        self.bus.subscribe(KEYS.heartbeat("*"), self._on)
        self.trigger = import_interface("std_srvs/srv/Trigger")
        # The lanes topic is JSON of its own, for ROS tools: a plain rclpy subscription.
        self.lanes: list[dict[str, Any]] = []
        self.bus.ros.node.create_subscription(
            import_interface("std_msgs/msg/String"),
            "/hatp/draping/lanes",
            lambda m: self.lanes.append(json.loads(m.data)),
            LATCHED.profile(),
        )

    def _on(self, _key: str, message: Message) -> None:
        with self.lock:
            if isinstance(message, JournalEvent):
                self.events.append(message)
            elif isinstance(message, PlanMessage):
                self.plans.append(message)
            elif isinstance(message, Heartbeat):
                self.beats.append(message)

    def kinds(self) -> list[str]:
        with self.lock:
            return [e.kind for e in self.events]

    def call(self, srv: Any, name: str, request: Any, timeout: float = 15.0, tries: int = 1) -> Any:
        """Call ``name``; ``tries`` > 1 sends the request again when no answer came (for an
        idempotent request only): a request sent as the service is discovered, before both
        sides of the service are matched, can be lost (a known Fast DDS race; it lost the
        first call to a node just started once in a full suite)."""
        client = self.bus.ros.node.create_client(srv, name)
        future = None
        try:
            assert client.wait_for_service(timeout_sec=timeout), f"no service {name}"
            for _ in range(tries):
                done = threading.Event()
                future = client.call_async(request)
                future.add_done_callback(lambda _f, done=done: done.set())
                if done.wait(timeout / tries):
                    return future.result()
                future.cancel()
            raise AssertionError(f"{name} did not answer")
        finally:
            if future is not None and not future.done():
                future.cancel()
            self.bus.ros.node.destroy_client(client)

    def trig(self, name: str, tries: int = 1) -> tuple[bool, str]:
        reply = self.call(self.trigger, name, self.trigger.Request(), tries=tries)
        return reply.success, reply.message

    def close(self) -> None:
        self.bus.close()


@pytest.fixture
def client() -> Iterator[Client]:
    c = Client()
    yield c
    c.close()


def start_node(tmp_path: Path, *args: str) -> tuple[subprocess.Popen[bytes], Path]:
    cmd = [sys.executable, "-m", "hatp.cli", "node", "ros2", str(EXAMPLES / "draping"), *args]
    log = tmp_path / "node.log"
    with log.open("wb") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT)
    return proc, log


@pytest.mark.ros2
def test_lifecycle_services_topics_and_parameters(client: Client, tmp_path: Path) -> None:
    proc, log = start_node(
        tmp_path,
        *("--no-autostart", "--speed", "20", "--objective", "makespan"),
        *("--watch", "recogniser=1"),
    )
    beats = HeartbeatThread(client.bus, KEYS, "recogniser", 0.1)
    beats.__enter__()
    try:
        # the node's first call, just after it started: idempotent, so sent again if lost
        assert client.trig("/hatp/draping/gesture/Detection", tries=3) == (
            False,
            "no run is going on (call ~/start)",
        )
        params = import_interface("rcl_interfaces/srv/GetParameters")
        got = client.call(
            params, f"{CENTRAL}/get_parameters", params.Request(names=["cell_dir", "objective"])
        )
        assert [v.string_value for v in got.values] == [str(EXAMPLES / "draping"), "makespan"]
        setp = import_interface("rcl_interfaces/srv/SetParameters")
        param = import_interface("rcl_interfaces/msg/Parameter")

        def set_string(name: str, text: str) -> tuple[bool, str]:
            value = param(name=name)
            value.value.type = 4  # a string
            value.value.string_value = text
            done = client.call(setp, f"{CENTRAL}/set_parameters", setp.Request(parameters=[value]))
            return done.results[0].successful, done.results[0].reason

        ok, why = set_string("objective", "fastest")
        assert not ok and "one of" in why
        ok, why = set_string("cell_dir", str(tmp_path / "nowhere"))
        assert not ok and why.startswith("cell_dir")
        assert set_string("objective", "lexicographic") == (True, "")

        # Between runs a command is dropped (counted), not kept for the next run.
        assert until(lambda: client.bus.subscribers(KEYS.command) >= 1)
        client.bus.publish(KEYS.command, Command("Detection", "test"))
        assert until(lambda: "a command with no run going on" in log.read_text())

        assert client.trig(f"{CENTRAL}/start") == (True, "run 1 started")
        assert until(lambda: any(not p.replan for p in client.plans))
        assert until(lambda: any(b.node == "central" for b in client.beats))
        assert until(lambda: bool(client.lanes) and client.lanes[-1]["lanes"]["robot"] is not None)
        assert client.lanes[-1]["running"] and not client.lanes[-1]["robot_paused"]
        assert client.trig(f"{CENTRAL}/start")[0] is False

        # A malformed command is dropped, the next one is taken.
        client.bus.publish_raw(KEYS.command, b'{"type": "command", "body": {"gesture": 7}}')
        client.bus.publish(KEYS.command, Command("Detection", "test"))
        assert until(lambda: any(p.replan for p in client.plans))
        # A gesture on the gesture topic, as a recogniser sends it.
        client.bus.publish(KEYS.gesture, GestureEvent(time.time(), "unknown", 0.9, "test"))
        assert until(lambda: any(e.data.get("gesture") == "unknown" for e in list(client.events)))
        assert client.trig("/hatp/draping/stop") == (True, "stop sent")
        assert until(lambda: "stop" in client.kinds())
        assert until(lambda: client.lanes[-1]["robot_paused"])
        assert client.trig("/hatp/draping/resume") == (True, "resume sent")
        assert until(lambda: "resume" in client.kinds())
        assert client.trig("/hatp/draping/gesture/Inspection") == (True, "Inspection sent")
        assert until(
            lambda: any(e.data.get("gesture") == "Inspection" for e in list(client.events))
        )

        # The watched recogniser goes silent: the robot lane stops.
        beats.__exit__()
        assert until(lambda: "node-silent" in client.kinds(), 5.0)
        silent = next(e for e in client.events if e.kind == "node-silent")
        assert silent.data["node"] == "recogniser"

        assert client.trig(f"{CENTRAL}/stop") == (True, "stopped")
        assert until(lambda: "safe-stop" in client.kinds())
        last = client.events[-1]
        assert (last.kind, last.data["reason"]) == ("safe-stop", "stopped (~/stop)")
        assert until(lambda: not client.lanes[-1]["running"])
        assert set(client.lanes[-1]["lanes"].values()) == {None}
        assert client.trig(f"{CENTRAL}/stop") == (False, "no run is going on")
        firsts = sum(not p.replan for p in client.plans)
        assert client.trig(f"{CENTRAL}/start") == (True, "run 2 started")
        assert until(lambda: sum(not p.replan for p in client.plans) == firsts + 1)
    finally:
        beats.__exit__()
        stop_process(proc)
    out = log.read_text()
    assert proc.returncode == 0, out
    assert out.count("dropped a malformed message on hatp/draping/command") == 1, out
    assert "ros2: 2 run(s)" in out
    assert "a malformed message on hatp/draping/command: 1" in out


def _threads(events: list[JournalEvent]) -> dict[str, list[tuple[str, str | None]]]:
    """Events as threads real time cannot reorder (as tests/test_distributed.py compares):
    each task's own events in order, and the plans, commands and each ply's sensor readings."""
    out: dict[str, list[tuple[str, str | None]]] = {}
    for e in events:
        if e.kind in ("node-alive", "node-silent"):
            continue
        if e.task is not None:
            thread = e.task
        elif e.kind == "sensor":
            thread = "sensor " + str(e.data.get("name", "")).rpartition(": ")[2]
        else:
            thread = e.kind
        out.setdefault(thread, []).append((e.kind, e.task))
    return out


@pytest.mark.ros2
def test_a_scripted_run_over_ros2_gives_the_in_process_events_and_the_node_exits(
    client: Client, tmp_path: Path
) -> None:
    from hatp.execution.config import RunOptions
    from hatp.execution.runner import run_cell
    from hatp.model.cell import load_cell

    scenario = EXAMPLES / "draping" / "scenario.yaml"
    proc, log = start_node(
        tmp_path, "--once", "--no-autostart", "--speed", "60", "--commands", str(scenario)
    )
    try:
        # Every event of the run, from its first plan: started once the client hears the node.
        assert until(lambda: client.bus.ros.node.count_publishers("/hatp/draping/event") > 0, 30)
        assert until(lambda: bool(client.beats), 30), log.read_text()
        assert client.trig(f"{CENTRAL}/start") == (True, "run 1 started")
        proc.wait(60)
    finally:
        stop_process(proc)
    out = log.read_text()
    assert proc.returncode == 0, out
    assert until(lambda: "goal" in client.kinds(), 5.0), out
    gestures = [e.data["gesture"] for e in client.events if e.kind == "command"]
    assert gestures == ["DrapeNext", "Inspection", "TakePicture"]
    # The same run in simulated time, in this process: the same tasks, recoveries and
    # commands, in the same order per thread.
    cell = load_cell(EXAMPLES / "draping")
    reference = run_cell(cell, RunOptions(commands=scenario).config(cell))
    assert reference.reached_goal
    expected = [JournalEvent.from_event(e) for e in reference.events]
    assert _threads(client.events) == _threads(expected)
    assert "recovery" in client.kinds()


@pytest.mark.ros2
def test_with_bindings_the_node_drives_the_fake_robot_to_the_goal(
    client: Client, tmp_path: Path
) -> None:
    # hatp on the ROS graph and the robot behind ROS 2 actions: the node's runs go through the
    # ROS 2 executor (the fake robot, its own process, plays the scenario's robot faults).
    from tests.test_ros2_executor import BINDINGS, robot

    scenario = str(EXAMPLES / "draping" / "scenario.yaml")
    with robot(60.0, "--commands", scenario) as fake:
        proc, log = start_node(
            tmp_path, "--once", "--speed", "60", "--commands", scenario, "--bindings", str(BINDINGS)
        )
        try:
            proc.wait(90)
        finally:
            stop_process(proc)
    out = log.read_text()
    assert proc.returncode == 0, out
    assert until(lambda: "goal" in client.kinds(), 5.0), out
    goals = [ln for ln in fake.lines if "fake-robot: done" in ln or "fake-robot: failed" in ln]
    assert len(goals) >= 10, fake.lines  # the robot's primitives ran on the fake robot
    assert [e.data["gesture"] for e in client.events if e.kind == "command"] == [
        "DrapeNext",
        "Inspection",
        "TakePicture",
    ]


def test_option_errors_are_one_line_before_any_ros() -> None:
    draping = str(EXAMPLES / "draping")
    # Earlier tests' rclpy tasks that failed on a client destroyed while the executor spun print
    # "exception was never retrieved" when collected; collected during the command below, that
    # line lands in its captured output (seen once in a full suite). Collect them before each.
    for args, words in [
        (["node", "ros2", draping, "--watch", "cell"], "expected NODE=SECONDS"),
        (["node", "ros2", draping, "--bindings", "nope.yaml"], "nope.yaml: cannot read"),
    ]:
        gc.collect()
        result = CliRunner().invoke(app, args)
        assert result.exit_code == 2, (args, result.output)
        assert words in result.output, result.output
        assert len(result.output.strip().splitlines()) == 1, result.output


@pytest.mark.ros2
def test_an_executor_factory_runs_the_primitives_and_its_sensor_events_land(
    client: Client,
) -> None:
    import asyncio
    from dataclasses import dataclass, field

    from hatp.execution.central import CentralNode
    from hatp.execution.config import RunOptions
    from hatp.execution.executor import Executor, SensorEvent
    from hatp.execution.runner import RunConfig, simulated_cell
    from hatp.model.cell import Cell
    from hatp.nodes.ros2 import RosCentral

    @dataclass
    class Setup:
        executor: Executor
        config: RunConfig
        nodes: list[tuple[CentralNode, asyncio.AbstractEventLoop]] = field(default_factory=list)
        closed: int = 0

        def on_node(self, central: CentralNode) -> None:
            self.nodes.append((central, asyncio.get_running_loop()))

        def close(self) -> None:
            self.closed += 1

    setups: list[Setup] = []

    def factory(_cell: Cell, config: RunConfig) -> Setup:
        setups.append(Setup(simulated_cell(config), config))
        return setups[-1]

    central = RosCentral(EXAMPLES / "draping", RunOptions(speed=20), executor=factory)
    try:
        assert central.start() == (True, "run 1 started")
        [(node, loop)] = setups[0].nodes
        # The factory's executor runs the steps (and the client hears the node by then).
        assert until(lambda: "step" in client.kinds())
        event = SensorEvent("grasp lost: ply9", delete=frozenset({("grasped", "ply9")}))
        loop.call_soon_threadsafe(node.sensor, event)
        # Among the simulated cell's own sensor events (a ply detected).
        assert until(
            lambda: any(
                e.kind == "sensor" and e.data["name"] == "grasp lost: ply9"
                for e in list(client.events)
            )
        )
    finally:
        central.close()
    # Closed while its run goes on: the run is stopped safely, and says so; the setup closed.
    assert until(lambda: "safe-stop" in client.kinds(), 5.0)
    assert setups[0].closed == 1


@pytest.mark.ros2
def test_the_transport_bench_times_gestures_over_ros2_and_a_goal_round_trip() -> None:
    from hatp.bench.transport import executor_round_trip, goal_round_trip, over_ros2
    from hatp.model.cell import load_cell

    cell = load_cell(EXAMPLES / "draping")
    r = over_ros2(cell, "greedy", 5, 50)
    # Every press caused a replan over ROS 2, and the burst was taken whole.
    assert r["missed"] == 0 and r["latency_ms"]["n"] == 5
    assert r["latency_ms"]["min"] >= r["planning_ms"]["min"] > 0
    assert r["messages_lost"] == 0 and r["messages_per_s"] > 0
    goals = goal_round_trip(5)
    assert goals is not None and goals["n"] == 5 and goals["min"] > 0
    # Through the executor to the fake robot: each primitive succeeded (or it raises), per kind.
    primitives = executor_round_trip(cell, 5)
    assert sorted(primitives) == ["action", "service"]
    assert all(st is not None and st["n"] == 5 and st["min"] > 0 for st in primitives.values())


def test_a_run_being_set_up_counts_as_going() -> None:
    # `--once` polls whether the run ended while ~/start sets it up on the loop: a run without
    # its task yet ended the node once (its bus closed under the starting run).
    from hatp.nodes.ros2 import _Run

    run = _Run()
    assert run.going
    run.abandoned = True
    assert not run.going
