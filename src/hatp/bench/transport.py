"""``hatp bench transport``: gesture event -> new plan dispatched, in-process, over Zenoh and ROS 2
(the central node in a second process on loopback), the messages per second the central node
takes, and the two plan paths of the central node: its local planner and the planner node.

Gesture latency is timed at the gesture's sender: from publishing a ``Detection`` gesture to
receiving the replan it causes (``hatp/<cell>/plan``), so over Zenoh it is a full round trip. It
includes the replan itself, reported apart as the node's own planning time.

Plan-path latency is timed at the central node's side of its plan service: from an execution
snapshot (a third of the first plan done, the next inspection requested) to a validated plan,
with the local planner, and with the planner node on the in-process bus and as a second process
over Zenoh (request, planning, reply, and the central node's check of the plan).

ROS 2 also has two round trips of a robot's work: a goal to a trivial action server, and a bound
primitive through the ROS 2 executor to ``hatp node fake-robot`` (an action goal and a service
call, the robot's durations scaled to 0), which is what a primitive costs a run beyond its own
duration.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import importlib
import math
import os
import socket
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from rich.console import Console

from hatp.bench.common import markdown_table, write_results
from hatp.execution.runner import RunConfig
from hatp.model.cell import Cell, load_cell
from hatp.model.refs import ActionRef
from hatp.nodes.planner import BusPlanService, PlannerService
from hatp.nodes.process import stop_process
from hatp.planning.replan import ExecutionSnapshot, Planner, Request
from hatp.planning.service import LocalPlanService, PlanService
from hatp.planning.solvers.registry import get_solver
from hatp.transport.bus import Bus
from hatp.transport.inproc import InProcBus
from hatp.transport.keys import CellKeys
from hatp.transport.messages import GestureEvent, JournalEvent, Message, PlanMessage

GESTURE = "Detection"
"""A request every press of which the draping cell replans for."""
IGNORED = "unknown"
"""A gesture the node takes and ignores: the throughput probe."""


class _Probe:
    """The sender's side: publishes gestures and waits for what they cause."""

    def __init__(self, bus: Bus, keys: CellKeys) -> None:
        self.bus = bus
        self.keys = keys
        self._plan = threading.Condition()
        self.plans: list[PlanMessage] = []
        self.commands = 0
        self._commands = threading.Condition()
        bus.subscribe(keys.plan, self._on_plan)
        bus.subscribe(keys.event, self._on_event)

    def _on_plan(self, _key: str, message: Message) -> None:
        if isinstance(message, PlanMessage):
            with self._plan:
                self.plans.append(message)
                self._plan.notify_all()

    def _on_event(self, _key: str, message: Message) -> None:
        if isinstance(message, JournalEvent) and message.kind == "command":
            with self._commands:
                self.commands += 1
                self._commands.notify_all()

    def wait_plans(self, count: int, timeout: float) -> bool:
        with self._plan:
            return self._plan.wait_for(lambda: len(self.plans) >= count, timeout)

    def settle(self, quiet: float = 0.5, timeout: float = 10.0) -> None:
        """Wait until no plan came for ``quiet`` seconds: a warm-up press answered late would
        otherwise be taken for the next sample's answer (a round trip shorter than its own
        planning)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            n = len(self.plans)
            if not self.wait_plans(n + 1, quiet):
                return

    def _answer(self, start: int, timeout: float) -> PlanMessage | None:
        """The first plan from index ``start`` on that a press of :data:`GESTURE` made (its
        reason names the gesture), within ``timeout`` seconds."""

        def found() -> PlanMessage | None:
            tag = f"{GESTURE}:"
            return next((p for p in self.plans[start:] if p.reason.startswith(tag)), None)

        with self._plan:
            self._plan.wait_for(lambda: found() is not None, timeout)
            return found()

    def latencies(self, samples: int) -> tuple[list[float], list[float], int]:
        """Gesture -> replan round trips (ms), the node's planning times (ms), misses."""
        out: list[float] = []
        planning: list[float] = []
        missed = 0
        for _ in range(samples):
            n = len(self.plans)
            t0 = time.perf_counter()
            self.bus.publish(self.keys.gesture, GestureEvent(time.time(), GESTURE, 1.0, "bench"))
            answer = self._answer(n, 2.0)
            if answer is not None:
                out.append((time.perf_counter() - t0) * 1e3)
                planning.append(answer.planning_ms)
            else:
                missed += 1
            # Lets the cell go on between presses, as an operator's gestures would.
            time.sleep(0.01)
        return out, planning, missed

    def throughput(self, count: int) -> tuple[float, int]:
        """Messages per second the node took (``count`` gestures sent back to back), and how
        many it did not take (a keep-last history on the way can overflow: ROS 2's does)."""
        with self._commands:
            start = self.commands
        t0 = time.perf_counter()
        for _ in range(count):
            self.bus.publish(self.keys.gesture, GestureEvent(0.0, IGNORED, 1.0, "bench"))
        last = time.perf_counter()
        with self._commands:
            # Until every message is in, or none came for a second (the rest is lost).
            seen = self.commands
            while self.commands - start < count:
                self._commands.wait_for(lambda: self.commands - start >= count, 1.0)
                if self.commands == seen:
                    break
                seen, last = self.commands, time.perf_counter()
            got = self.commands - start
        return got / (last - t0), count - got


def _stats(samples: list[float]) -> dict[str, float] | None:
    if not samples:
        return None
    ordered = sorted(samples)
    p99 = ordered[min(len(ordered) - 1, round(0.99 * (len(ordered) - 1)))]
    return {"median": statistics.median(ordered), "p99": p99, "min": ordered[0], "n": len(ordered)}


def _measure(probe: _Probe, samples: int, messages: int) -> dict[str, Any]:
    probe.settle()
    lat, planning, missed = probe.latencies(samples)
    rate, lost = probe.throughput(messages)
    return {
        "latency_ms": _stats(lat),
        "planning_ms": _stats(planning),
        "missed": missed,
        "messages_per_s": rate,
        "messages_lost": lost,
    }


def inprocess(
    cell: Cell, solver: str, samples: int, messages: int, planner_node: bool = False
) -> dict[str, Any]:
    """Central node and sender as tasks of one asyncio loop on the in-process bus (a sender on
    another thread would time the interpreter's thread switching instead); with
    ``planner_node``, the central node plans through a planner service on the same bus."""
    from hatp.nodes.central import run_central

    keys = CellKeys(cell.path.name)
    plans: list[PlanMessage] = []
    commands = [0]

    async def main() -> dict[str, Any]:
        bus = InProcBus()
        changed = asyncio.Event()

        def on_message(_key: str, message: Message) -> None:
            if isinstance(message, PlanMessage):
                plans.append(message)
            elif isinstance(message, JournalEvent) and message.kind == "command":
                commands[0] += 1
            changed.set()

        async def until(test: Callable[[], bool], timeout: float) -> bool:
            deadline = time.perf_counter() + timeout
            while not test():
                changed.clear()
                left = deadline - time.perf_counter()
                if left <= 0:
                    return False
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(changed.wait(), left)
            return True

        bus.subscribe(keys.plan, on_message)
        bus.subscribe(keys.event, on_message)
        # Every press is timed to its replan: no rate limit, no merging of repeated requests.
        config = RunConfig(
            get_solver(solver),
            realtime=True,
            speed=1.0,
            command_rate=math.inf,
            coalesce_requests=False,
            max_replans=samples + 100,
        )
        if planner_node:
            bus.serve(keys.planner, PlannerService(Planner(cell, get_solver(solver))))
        node = asyncio.ensure_future(
            run_central(cell, config, bus, keys, planner_node=planner_node)
        )
        try:
            if not await until(lambda: bool(plans), 30.0):
                raise RuntimeError("the central node made no first plan")
            lat: list[float] = []
            planning: list[float] = []
            missed = 0
            for _ in range(samples):
                n = len(plans)
                t0 = time.perf_counter()
                bus.publish(keys.gesture, GestureEvent(time.time(), GESTURE, 1.0, "bench"))
                if await until(lambda n=n: len(plans) > n, 2.0):  # type: ignore[misc]
                    lat.append((time.perf_counter() - t0) * 1e3)
                    planning.append(plans[n].planning_ms)
                else:
                    missed += 1
                await asyncio.sleep(0.01)
            start = commands[0]
            t0 = time.perf_counter()
            for _ in range(messages):
                bus.publish(keys.gesture, GestureEvent(0.0, IGNORED, 1.0, "bench"))
            await until(lambda: commands[0] - start >= messages, 30.0)
            rate = (commands[0] - start) / (time.perf_counter() - t0)
            lost = messages - (commands[0] - start)
        finally:
            node.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await node
            bus.close()
        return {
            "latency_ms": _stats(lat),
            "planning_ms": _stats(planning),
            "missed": missed,
            "messages_per_s": rate,
            "messages_lost": lost,
        }

    return asyncio.run(main())


@contextlib.contextmanager
def _central_process(
    cell_dir: Path, endpoint: str | None, solver: str, replans: int
) -> Iterator[subprocess.Popen[str]]:
    """``hatp node central`` listening on ``endpoint`` (Zenoh), or ``hatp node ros2`` (None)."""
    role = ["central", str(cell_dir), "--listen", endpoint] if endpoint else ["ros2", str(cell_dir)]
    cmd = [sys.executable, "-m", "hatp.cli", "node", *role]
    # Every press is timed to its replan: no rate limit, no merging of repeated requests, and
    # replans enough for the warm-up and every sample.
    cmd += ["--solver", solver, "--command-rate", "inf", "--no-coalesce"]
    cmd += ["--max-replans", str(replans)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        yield proc
    finally:
        stop_process(proc)


def over_zenoh(cell: Cell, solver: str, samples: int, messages: int) -> dict[str, Any]:
    """The central node in a second process; the sender connects to it on 127.0.0.1."""
    from hatp.transport.zenoh_bus import ZenohBus, ZenohConfig

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    endpoint = f"tcp/127.0.0.1:{port}"
    keys = CellKeys(cell.path.name)
    # The warm-up presses until a plan answers (at most 40 in its 20 s), then every sample.
    with _central_process(cell.path, endpoint, solver, samples + 100) as proc:
        # The node listens only once it has loaded the cell: connect when the port answers.
        deadline = time.monotonic() + 60
        while not _port_open(port):
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the central node did not start: {proc.stderr}")
            time.sleep(0.05)
        with ZenohBus(ZenohConfig(listen=(), connect=(endpoint,))) as bus:
            probe = _Probe(bus, keys)
            # Its first plan may have gone before we connected: a first press shows it is there.
            _warm_up(probe, bus, keys)
            return _measure(probe, samples, messages)


def _port_open(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


def _warm_up(probe: _Probe, bus: Bus, keys: CellKeys) -> None:
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        n = len(probe.plans)
        bus.publish(keys.gesture, GestureEvent(0.0, GESTURE, 1.0, "bench"))
        if probe.wait_plans(n + 1, 0.5):
            return
    raise RuntimeError("the central node answers no gesture over Zenoh")


def over_ros2(cell: Cell, solver: str, samples: int, messages: int) -> dict[str, Any]:
    """The central node as ``hatp node ros2`` in a second process; the sender is a ROS 2 node
    of this one, on the cell's topics (:mod:`hatp.transport.ros2_bus`)."""
    from hatp.transport.ros2_bus import Ros2Bus

    keys = CellKeys(cell.path.name)
    with _central_process(cell.path, None, solver, samples + 100) as proc:
        bus = Ros2Bus(name="hatp_bench")
        try:
            probe = _Probe(bus, keys)
            # A gesture before the node's subscription matched would be lost: wait for it.
            deadline = time.monotonic() + 60
            while bus.subscribers(keys.gesture) == 0:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"the ROS 2 central node did not start: {proc.stderr}")
                time.sleep(0.05)
            _warm_up(probe, bus, keys)
            return _measure(probe, samples, messages)
        finally:
            bus.close()


FIBONACCI = "test_msgs/action/Fibonacci"
"""The trivial action of the goal round trip: the bench times the transport, not a robot."""
ACTION = "/hatp_bench/fibonacci"


def fibonacci_server() -> None:
    """A trivial action server (:data:`FIBONACCI` on :data:`ACTION`) until SIGTERM: every goal
    succeeds at once. Run by :func:`goal_round_trip` in a process of its own."""
    import signal

    from hatp.transport.ros2 import RosNode, import_interface

    action = import_interface(FIBONACCI)
    rclpy_action: Any = importlib.import_module("rclpy.action")

    def execute(goal: Any) -> Any:
        goal.succeed()
        return action.Result(sequence=[0, 1][: goal.request.order + 1])

    with RosNode("hatp_bench_server") as ros:
        server = rclpy_action.ActionServer(ros.node, action, ACTION, execute)
        print("ready", flush=True)
        signal.sigwait({signal.SIGTERM, signal.SIGINT})
        server.destroy()


def goal_round_trip(samples: int) -> dict[str, float] | None:
    """A robot goal's round trip (ms) to an action server in a second process: sending the
    goal, its acceptance, and its result, as the ROS 2 executor does for every primitive."""
    from hatp.transport.ros2 import RosNode, import_interface

    action = import_interface(FIBONACCI)
    rclpy_action: Any = importlib.import_module("rclpy.action")
    code = "from hatp.bench.transport import fibonacci_server; fibonacci_server()"
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        with RosNode("hatp_bench_client") as ros:
            client = rclpy_action.ActionClient(ros.node, action, ACTION)
            if not client.wait_for_server(timeout_sec=60.0):
                raise RuntimeError("the bench's action server did not start")

            def once() -> float:
                done = threading.Event()
                t0 = time.perf_counter()

                def accepted(future: Any) -> None:
                    future.result().get_result_async().add_done_callback(lambda _f: done.set())

                client.send_goal_async(action.Goal(order=1)).add_done_callback(accepted)
                if not done.wait(5.0):
                    raise RuntimeError("a goal of the bench got no result within 5 s")
                return (time.perf_counter() - t0) * 1e3

            for _ in range(10):  # the first goals open the routes
                once()
            return _stats([once() for _ in range(samples)])
    finally:
        stop_process(proc)


EXECUTOR_PRIMITIVES = {"action": "move(ply1, home, table)", "service": "gripper-activation(ply1)"}
"""A bound primitive of each kind in the draping cell's ``ros2.yaml``: an action goal (motion)
and a service call (gripper)."""


def executor_round_trip(cell: Cell, samples: int) -> dict[str, dict[str, float] | None]:
    """A bound primitive's round trip (ms) through the ROS 2 executor to ``hatp node
    fake-robot`` in a second process, its durations scaled to 0, per kind of binding
    (:data:`EXECUTOR_PRIMITIVES`): the goal or request built from the cell's ``ros2.yaml``,
    sent, answered, and its result read back on the asyncio loop, which is what each robot
    primitive of a run costs beyond its own duration."""
    from hatp.execution.executor import ExecutionRequest, ExecutionStatus
    from hatp.execution.ros2 import Ros2Executor
    from hatp.execution.sim import SimulatedCell
    from hatp.model.bindings import load_bindings
    from hatp.model.refs import parse_ref
    from hatp.planning.problem import Mode
    from hatp.transport.ros2 import RosNode

    bindings = load_bindings(cell.path / "ros2.yaml", cell)
    requests = {}
    for kind, name in EXECUTOR_PRIMITIVES.items():
        ref = parse_ref(name)
        assert ref is not None
        primitive = cell.ground_primitive(ref)
        binding = cell.library.primitives[primitive.action].executor
        requests[kind] = ExecutionRequest("bench", primitive, Mode.ROBOT, binding, 1.0)
    cmd = [sys.executable, "-m", "hatp", "node", "fake-robot", str(cell.path)]
    proc = subprocess.Popen([*cmd, "--durations-scale", "0"], stdout=subprocess.DEVNULL)
    try:
        with RosNode("hatp_bench_executor") as ros:
            executor = Ros2Executor(bindings, cell, SimulatedCell(), ros)
            absent = executor.wait_for_servers(60.0)
            if absent:
                raise RuntimeError(f"the fake robot's servers did not start: {absent}")

            async def once(request: ExecutionRequest) -> float:
                t0 = time.perf_counter()
                result = await executor.result(await executor.start(request))
                if result.status is not ExecutionStatus.SUCCEEDED:
                    raise RuntimeError(f"{request.primitive.name}: {result.message}")
                return (time.perf_counter() - t0) * 1e3

            async def main() -> dict[str, dict[str, float] | None]:
                out = {}
                for kind, request in requests.items():
                    for _ in range(10):  # the first goals open the routes
                        await once(request)
                    out[kind] = _stats([await once(request) for _ in range(samples)])
                return out

            return asyncio.run(main())
    finally:
        stop_process(proc)


def ros2_here() -> str | None:
    """Why the ROS 2 rows do not run here by default (None: they do): DDS multicasts
    discovery, so only inside ``scripts/loopback-only`` unless asked for."""
    from hatp.transport.ros2 import LOOPBACK_ENV, ros_available

    if not ros_available():
        return "rclpy is not installed (the [ros2] extra)"
    if os.environ.get(LOOPBACK_ENV) != "1":
        return "not inside scripts/loopback-only (give --ros2 to run them anyway)"
    return None


def replan_snapshot(cell: Cell, planner: Planner) -> ExecutionSnapshot:
    """A third of the first plan done, and the first inspection not done yet requested."""
    plan = planner.plan()
    k = len(plan.tasks) // 3
    state = cell.init
    for e in plan.tasks[:k]:
        action = cell.tasks[e.task].action
        state = state.apply(action.add, action.delete)
    done = tuple(e.task for e in plan.tasks[:k])
    ask = next(cell.tasks[e.task].action for e in plan.tasks[k:] if e.task.startswith("inspe"))
    request = Request(ActionRef(ask.action, ask.args))
    return ExecutionSnapshot(state, done, requested=(request,), now=plan.tasks[k - 1].end)


def _time_service(service: PlanService, snapshot: ExecutionSnapshot, samples: int) -> list[float]:
    out = []
    for _ in range(samples):
        t0 = time.perf_counter()
        service.replan(snapshot)
        out.append((time.perf_counter() - t0) * 1e3)
    return out


@contextlib.contextmanager
def _planner_process(cell_dir: Path, endpoint: str, solver: str) -> Iterator[None]:
    cmd = [sys.executable, "-m", "hatp.cli", "node", "planner", str(cell_dir)]
    cmd += ["--listen", endpoint, "--solver", solver]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        yield
    finally:
        stop_process(proc)


def plan_paths(cell: Cell, solver: str, samples: int, zenoh: bool) -> dict[str, Any]:
    """Snapshot -> validated plan (ms) through each plan path of the central node."""
    planner = Planner(cell, get_solver(solver))
    snapshot = replan_snapshot(cell, planner)
    keys = CellKeys(cell.path.name)
    out: dict[str, Any] = {
        "local": _stats(_time_service(LocalPlanService(planner), snapshot, samples))
    }
    with InProcBus() as bus:
        bus.serve(keys.planner, PlannerService(Planner(cell, get_solver(solver))))
        remote = BusPlanService(bus, keys, planner, 30.0)
        out["planner node, in-process bus"] = _stats(_time_service(remote, snapshot, samples))
    if zenoh:
        from hatp.transport.heartbeat import wait_for_nodes
        from hatp.transport.zenoh_bus import ZenohBus, ZenohConfig

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
        with (
            _planner_process(cell.path, endpoint, solver),
            ZenohBus(ZenohConfig(listen=(), connect=(endpoint,))) as bus,
        ):
            # Connect once the node listens: retried until its first heartbeat comes.
            asyncio.run(wait_for_nodes(bus, keys, {"planner"}, 60))
            remote = BusPlanService(bus, keys, planner, 30.0)
            remote.replan(snapshot)  # the first query opens the route
            out["planner node, zenoh (2 processes)"] = _stats(
                _time_service(remote, snapshot, samples)
            )
    return out


def bench_transport(
    console: Console,
    cell_dir: Path,
    out: Path,
    samples: int,
    solvers: list[str],
    zenoh: bool,
    ros2: bool | None = None,
) -> None:
    """Run the benchmark for each solver and write ``transport.json`` and ``transport.md``.

    Args:
        console: Where progress and the tables go.
        cell_dir: The cell.
        out: The results folder.
        samples: Gestures timed per transport (and goals for the goal round trip).
        solvers: Solvers of the replans.
        zenoh: Also over Zenoh, two processes.
        ros2: Also over ROS 2, two processes (None: where :func:`ros2_here` allows it).
    """
    cell = load_cell(cell_dir)
    if ros2 is None:
        why = ros2_here()
        ros2 = why is None
        if why is not None:
            console.print(f"ROS 2 rows skipped: {why}", highlight=False)
    messages = max(200, samples * 10)
    runs: dict[str, Callable[[Cell, str, int, int], dict[str, Any]]] = {
        "in-process": inprocess,
        "in-process, planner node": functools.partial(inprocess, planner_node=True),
    }
    if zenoh:
        runs["zenoh (2 processes, loopback)"] = over_zenoh
    if ros2:
        runs["ros2 (2 processes, loopback)"] = over_ros2
    results: dict[str, dict[str, Any]] = {}
    for solver in solvers:
        for name, fn in runs.items():
            console.print(f"{name}, solver {solver}: {samples} gestures, {messages} messages ...")
            results[f"{name} / {solver}"] = {"transport": name, "solver": solver} | fn(
                cell, solver, samples, messages
            )
    rows = []
    for r in results.values():
        lat, plan = r["latency_ms"] or {}, r["planning_ms"] or {}
        rows.append(
            [
                r["transport"],
                r["solver"],
                lat.get("median", float("nan")),
                lat.get("p99", float("nan")),
                plan.get("median", float("nan")),
                r["missed"],
                r["messages_per_s"],
                r["messages_lost"],
            ]
        )
    headers = [
        "transport",
        "solver",
        "gesture->plan median (ms)",
        "p99 (ms)",
        "of which planning, median (ms)",
        "missed",
        "messages/s",
        "lost",
    ]
    table = markdown_table(headers, rows)
    goals = None
    primitives: dict[str, dict[str, float] | None] = {}
    if ros2:
        console.print(f"ROS 2 goal round trip: {samples} goals ...")
        goals = goal_round_trip(samples)
        if (cell.path / "ros2.yaml").is_file():
            console.print(f"ROS 2 executor to the fake robot: {samples} primitives a kind ...")
            primitives = executor_round_trip(cell, samples)
    paths: dict[str, dict[str, Any]] = {}
    for solver in solvers:
        console.print(f"plan paths, solver {solver}: {samples} replans each ...")
        paths[solver] = plan_paths(cell, solver, samples, zenoh)
    path_rows = [
        [path, solver, st["median"], st["p99"], st["min"]]
        for solver, by_path in paths.items()
        for path, st in by_path.items()
    ]
    path_table = markdown_table(
        ["plan path", "solver", "snapshot->plan median (ms)", "p99 (ms)", "min (ms)"], path_rows
    )
    md = (
        f"# Transport: gesture -> new plan, {cell.path.name}\n\n{table}\n"
        "\nLatency: from publishing a Detection gesture to receiving the replan it causes (round"
        " trip; the plan's first tasks are dispatched in the same step). Planning: the central"
        " node's own time for the replan, validation included (through the planner node: the"
        " request, the node's planning, the reply and the central node's check of the plan)."
        " Objective: lexicographic (the"
        " central node's default); `auto` proves its plans optimal, `greedy` does not.\n"
        f"\n## Plan paths: snapshot -> validated plan\n\n{path_table}\n"
        "\nFrom an execution snapshot (a third of the first plan done, the next inspection"
        " requested) to a validated plan at the central node: its local planner, or the planner"
        " node (request, planning, reply, and the central node's own check of the plan) on the"
        " in-process bus and as a second process over Zenoh on loopback.\n"
    )
    if goals is not None:
        goal_table = markdown_table(
            ["action", "goal round trip median (ms)", "p99 (ms)", "min (ms)", "goals"],
            [[FIBONACCI, goals["median"], goals["p99"], goals["min"], goals["n"]]],
        )
        md += (
            f"\n## ROS 2: a robot goal's round trip\n\n{goal_table}\n"
            "\nFrom sending a goal to a trivial action server in a second process (it succeeds"
            " at once) to receiving its result: the goal request, its acceptance, the result"
            " request and the result, as the ROS 2 executor does for each primitive; rclpy on"
            " both sides, Fast DDS on loopback.\n"
        )
    if primitives:
        primitive_rows = [
            [kind, EXECUTOR_PRIMITIVES[kind], st["median"], st["p99"], st["min"], st["n"]]
            for kind, st in primitives.items()
            if st is not None
        ]
        primitive_table = markdown_table(
            ["binding", "primitive", "round trip median (ms)", "p99 (ms)", "min (ms)", "runs"],
            primitive_rows,
        )
        md += (
            f"\n## ROS 2: a bound primitive through the executor to the fake robot\n\n"
            f"{primitive_table}\n"
            "\nFrom the ROS 2 executor's start of a robot primitive to its result on the"
            " asyncio loop, against `hatp node fake-robot` in a second process with its"
            " durations scaled to 0: the goal or request built from the cell's `ros2.yaml`,"
            " sent, answered (an action's acceptance and result; a service's reply) and read"
            " back. What each robot primitive of a run costs beyond its own duration.\n"
        )
    ros2_note = (
        "ROS 2: the central node as `hatp node ros2`, the sender a ROS 2 node of the bench"
        " process, hatp's JSON in std_msgs/String on /hatp/<cell>/ topics (Fast DDS, loopback);"
        " lost: gestures of the back-to-back burst the node never took (a ROS 2 topic's history"
        " holds the last 1000 gestures not yet taken; older ones are overwritten).\n"
    )
    md = md.replace("\n## Plan paths", f"\n{ros2_note}\n## Plan paths", 1) if ros2 else md
    data = {
        "results": results,
        "plan_paths": paths,
        "goal_round_trip_ms": goals,
        "executor_round_trip_ms": primitives or None,
    }
    path = write_results(out, "transport", data, md)
    console.print(table)
    console.print(path_table)
    if goals is not None:
        console.print(goal_table)
    if primitives:
        console.print(primitive_table)
    console.print(f"results: {path}")
