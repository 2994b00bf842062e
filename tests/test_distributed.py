"""The cell with its nodes as separate processes on Zenoh (loopback): the scripted scenario gives
the in-process event sequence, a killed cell or recogniser node stops the robot lane safely,
the planner answers as a service, and ``hatp up`` runs everything end to end."""

from __future__ import annotations

import asyncio
import contextlib
import importlib.util
import os
import re
import secrets
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from hatp.execution.central import RunResult
from hatp.execution.events import Event, EventKind
from hatp.execution.runner import RunConfig, run_cell
from hatp.model.cell import load_cell
from hatp.planning.validate import validate_plan
from tests.conftest import EXAMPLES

pytest.importorskip("zenoh", reason="eclipse-zenoh is not installed (the [distributed] extra)")

from hatp.cli.nodes import free_endpoint
from hatp.nodes.process import stop_process
from hatp.transport.keys import CellKeys
from hatp.transport.zenoh_bus import ZenohBus, ZenohConfig

DRAPING = EXAMPLES / "draping"
SCENARIO = DRAPING / "scenario.yaml"
SPEED = 40.0


@contextlib.contextmanager
def node(role: str, endpoint: str, *args: str) -> Iterator[subprocess.Popen[bytes]]:
    """``hatp node ROLE`` connected to ``endpoint``; killed at the end."""
    cmd = [sys.executable, "-m", "hatp.cli", "node", role, str(DRAPING), "--connect", endpoint]
    proc = subprocess.Popen([*cmd, *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        yield proc
    finally:
        stop_process(proc)


class Central:
    """The central node on Zenoh in a thread of this process, stoppable from the test."""

    def __init__(self, endpoint: str, config: RunConfig, **kwargs: object) -> None:
        self.events: list[Event] = []
        self.result: RunResult | None = None
        self.error: BaseException | None = None
        self._changed = threading.Condition()
        self._bus = ZenohBus(ZenohConfig(listen=(endpoint,)))
        self._loop: asyncio.AbstractEventLoop | None = None
        self._task: asyncio.Task[RunResult] | None = None
        self._thread = threading.Thread(target=self._run, args=(config, kwargs), daemon=True)
        self._thread.start()

    def _on_event(self, event: Event) -> None:
        with self._changed:
            self.events.append(event)
            self._changed.notify_all()

    def _run(self, config: RunConfig, kwargs: dict[str, object]) -> None:
        from hatp.nodes.central import run_central

        cell = load_cell(DRAPING)

        async def main() -> RunResult:
            self._loop = asyncio.get_running_loop()
            coro = run_central(
                cell, config, self._bus, CellKeys("draping"), self._on_event, **kwargs
            )  # type: ignore[arg-type]
            self._task = asyncio.ensure_future(coro)
            return await self._task

        try:
            self.result = asyncio.run(main())
        except BaseException as exc:  # re-raised by join()
            self.error = exc
        with self._changed:
            self._changed.notify_all()

    def wait_for(self, test: Callable[[list[Event]], bool], timeout: float) -> bool:
        with self._changed:
            return self._changed.wait_for(
                lambda: test(self.events) or not self._thread.is_alive(), timeout
            ) and test(self.events)

    def join(self, timeout: float) -> RunResult:
        self._thread.join(timeout)
        assert not self._thread.is_alive(), "the central node did not finish"
        if self.error is not None:
            raise self.error
        assert self.result is not None
        return self.result

    def stop(self) -> None:
        if self._loop is not None and self._task is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._task.cancel)
        self._thread.join(10)
        self._bus.close()


def _scenario_config(seed: int, realtime: bool) -> RunConfig:
    from hatp.execution.commands import load_scenario
    from hatp.planning.solvers.registry import get_solver

    cell = load_cell(DRAPING)
    scenario = load_scenario(SCENARIO, set(cell.gestures))
    return RunConfig(
        get_solver("auto"), scenario=scenario, seed=seed, realtime=realtime, speed=SPEED
    )


def _threads(events: list[Event]) -> dict[str, list[tuple[str, str | None]]]:
    """The run's events as threads that real time cannot reorder: each task's own events in
    order, and the plans, the commands and each ply's sensor readings in order. Between two
    threads the order depends on a few milliseconds of wall clock (a replan after the robot's
    failure against an operator's command half a second of cell time later, 12 ms at 40x
    speed), so it is not compared."""
    skip = {EventKind.NODE_ALIVE, EventKind.NODE_SILENT}
    out: dict[str, list[tuple[str, str | None]]] = {}
    for e in events:
        if e.kind in skip:
            continue
        if e.task is not None:
            thread = e.task
        elif e.kind is EventKind.SENSOR:
            thread = "sensor " + str(e.data.get("name", "")).rpartition(": ")[2]
        else:
            thread = e.kind.value
        out.setdefault(thread, []).append((e.kind.value, e.task))
    return out


@pytest.mark.slow
def test_the_scenario_with_a_cell_node_process_gives_the_in_process_events() -> None:
    reference = run_cell(load_cell(DRAPING), _scenario_config(3, realtime=False))
    endpoint = free_endpoint()
    central = Central(
        endpoint, _scenario_config(3, realtime=True), remote_cell=True, wait_for=["cell"]
    )
    try:
        with node(
            "sim-cell", endpoint, "--seed", "3", "--speed", str(SPEED), "--commands", str(SCENARIO)
        ) as cell_node:
            result = central.join(120)
    finally:
        central.stop()
    assert cell_node.returncode == 0, "the cell node did not stop cleanly on one SIGTERM"
    assert result.reached_goal and reference.reached_goal
    assert len(result.events) == len(reference.events)
    assert _threads(result.events) == _threads(reference.events)
    kinds = {e.kind for e in result.events}
    assert {EventKind.RECOVERY, EventKind.COMMAND, EventKind.GOAL} <= kinds
    assert validate_plan(load_cell(DRAPING), result.first_plan) == []  # type: ignore[arg-type]


def _robot_dispatch_after(events: list[Event], t: float) -> bool:
    return any(
        e.kind is EventKind.DISPATCH and e.data.get("mode") in ("robot", "both") and e.time > t
        for e in events
    )


def _stop_event(events: list[Event], role: str) -> Event | None:
    return next(
        (e for e in events if e.kind is EventKind.STOP and role in str(e.data.get("reason", ""))),
        None,
    )


@pytest.mark.slow
def test_killing_the_cell_node_stops_the_robot_lane_and_says_why() -> None:
    endpoint = free_endpoint()
    config = _scenario_config(1, realtime=True)
    config.deadlines = {"cell": 1.0}
    central = Central(endpoint, config, remote_cell=True, wait_for=["cell"])
    try:
        with node("sim-cell", endpoint, "--seed", "1", "--speed", str(SPEED)) as proc:
            assert central.wait_for(
                lambda ev: sum(e.kind is EventKind.TASK_DONE for e in ev) >= 2, 60
            ), "the cell node executed nothing"
            proc.kill()
            killed = time.monotonic()
            assert central.wait_for(lambda ev: _stop_event(ev, "cell") is not None, 10)
            noticed = time.monotonic() - killed
        events = list(central.events)
    finally:
        central.stop()
    silent = [e for e in events if e.kind is EventKind.NODE_SILENT]
    assert silent and silent[0].data["node"] == "cell"
    stop = _stop_event(events, "cell")
    assert stop is not None and "deadline 1 s" in stop.data["reason"]
    assert noticed < 3.0  # the deadline plus the watchdog's quarter-deadline period, with slack
    assert not _robot_dispatch_after(events, stop.time)
    assert not any(e.kind is EventKind.GOAL for e in events)


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("torch") is None, reason="torch is not installed")
def test_killing_the_recogniser_node_stops_the_robot_lane() -> None:
    endpoint = free_endpoint()
    config = _scenario_config(1, realtime=True)
    config.deadlines = {"recogniser": 1.0}
    with node("recogniser", endpoint) as proc:
        central = Central(endpoint, config, wait_for=["recogniser"])
        try:
            assert central.wait_for(lambda ev: any(e.kind is EventKind.DISPATCH for e in ev), 60), (
                "the run did not start"
            )
            proc.kill()
            assert central.wait_for(lambda ev: _stop_event(ev, "recogniser") is not None, 10)
            events = list(central.events)
        finally:
            central.stop()
    stop = _stop_event(events, "recogniser")
    assert stop is not None
    assert not _robot_dispatch_after(events, stop.time)


def test_the_planner_node_answers_over_zenoh() -> None:
    from hatp.errors import PlanningError
    from hatp.model.state import WorldState
    from hatp.nodes.planner import BusPlanService
    from hatp.planning.replan import Planner
    from hatp.planning.snapshot import ExecutionSnapshot
    from hatp.planning.solvers.exact import ExactSolver

    endpoint = free_endpoint()
    keys = CellKeys("draping")
    with (
        ZenohBus(ZenohConfig(listen=(endpoint,))) as bus,
        node("planner", endpoint, "--solver", "exact") as planner,
    ):
        from hatp.transport.heartbeat import wait_for_nodes

        asyncio.run(wait_for_nodes(bus, keys, {"planner"}, 60))
        # The central node's client of the node (it checks every plan here too).
        service = BusPlanService(bus, keys, Planner(load_cell(DRAPING), ExactSolver()), 30.0)
        plan = service.replan(None)
        # A snapshot the node cannot plan from is a planning error, not a node to fall back from.
        unknown = ExecutionSnapshot(WorldState(), partial={"transport(ply9)": 1})
        with pytest.raises(PlanningError, match="unknown task"):
            service.replan(unknown)
    assert validate_plan(load_cell(DRAPING), plan) == []
    assert plan.status.value == "optimal"
    assert planner.returncode == 0, "the planner node did not stop cleanly on one SIGTERM"


def test_a_node_signalled_again_while_it_stops_still_exits_0() -> None:
    # SIGTERM after SIGTERM, every millisecond until the node has closed its bus and says so:
    # none of them may kill it halfway (exit -15).
    endpoint = free_endpoint()
    keys = CellKeys("draping")
    cmd = [sys.executable, "-m", "hatp.cli", "node", "planner", str(DRAPING), "--connect", endpoint]
    with ZenohBus(ZenohConfig(listen=(endpoint,))) as bus:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            from hatp.transport.heartbeat import wait_for_nodes

            asyncio.run(wait_for_nodes(bus, keys, {"planner"}, 60))
            closed = threading.Event()
            out: list[str] = []

            def read() -> None:
                assert proc.stdout is not None
                for line in proc.stdout:
                    out.append(line)
                    if "plans served" in line:
                        closed.set()

            reader = threading.Thread(target=read, daemon=True)
            reader.start()
            while not closed.is_set() and proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                time.sleep(0.001)
            proc.wait(30)
            reader.join(5)
        finally:
            stop_process(proc)
    assert proc.returncode == 0, "".join(out)


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("torch") is None, reason="torch is not installed")
def test_hatp_up_runs_the_cell_distributed_with_gestures_from_the_pose_stream(
    tmp_path: Path,
) -> None:
    from hatp.recognition.model import DRAPING_MODEL, GestureModel

    stream = DRAPING / "skeletons" / "synthetic_stream.npz"
    # The user's model reaches the recogniser node (here the shipped one), and so does the rule
    # its file carries (as hatp evaluate --tune --out stores it), with no option given.
    model = tmp_path / "my-model.pt"
    mine = GestureModel.load(DRAPING_MODEL)
    mine.info["stream"] = {"threshold": 0.55, "refractory_s": 1.0}
    mine.save(model)
    cmd = [sys.executable, "-m", "hatp.cli", "up", str(DRAPING), "--skeletons", str(stream)]
    cmd += ["--speed", str(SPEED), "--no-live", "--gantt", str(tmp_path / "gantt.png")]
    cmd += ["--model", str(model)]
    # Without the tests' OMP_NUM_THREADS: the recogniser node sets its own thread count.
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path, env=env)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "goal reached" in done.stdout
    logs = tmp_path / "out" / "up"
    recogniser = (logs / "recogniser.log").read_text()
    assert "0 gestures" not in recogniser and "gestures" in recogniser
    # Inference on one thread, as the node sets it.
    assert "(1 torch thread)" in recogniser
    assert f"model {model}" in recogniser
    assert "decision rule: the model's rule: --threshold 0.55 --smoothing 3" in recogniser
    assert "--refractory 1 " in recogniser
    assert "frames sent" in (logs / "pose.log").read_text()
    served = (logs / "sim-cell.log").read_text()
    assert "executions served" in served and " 0 executions" not in served
    assert (tmp_path / "gantt.png").stat().st_size > 0
    assert node_exit_codes(done.stdout) == dict.fromkeys(NODES, 0), done.stdout
    # Every plan came from the planner node: the first and the replans that the gestures'
    # requests and the scenario's faults make.
    counts = re.search(r"plans: (\d+), served by the planner node: (\d+)", done.stdout)
    assert counts is not None, done.stdout
    plans, served = int(counts.group(1)), int(counts.group(2))
    assert plans > 1 and served == plans, done.stdout


NODES = ("sim-cell", "planner", "recogniser", "pose")


def node_exit_codes(summary: str) -> dict[str, int]:
    """Each node's exit code from ``hatp up``'s summary (``ROLE: exited with code N``)."""
    found = re.findall(r"^(\S+): exited with code (-?\d+)", summary, re.MULTILINE)
    return {role: int(code) for role, code in found}


@pytest.mark.slow
@pytest.mark.parametrize(("signum", "auth"), [(signal.SIGTERM, False), (signal.SIGINT, True)])
def test_every_node_of_hatp_up_exits_0_when_up_is_stopped(
    tmp_path: Path, signum: int, auth: bool
) -> None:
    # Stopped mid-run (Ctrl-C or SIGTERM), hatp up stops its nodes with one SIGTERM each: none
    # is killed while it closes its bus. With --auth-file every node logs in as its role and the
    # access control lets each do its part (the planner node's plans reach the central node).
    cmd = [sys.executable, "-m", "hatp.cli", "up", str(DRAPING), "--no-recogniser", "--no-live"]
    cmd += ["--speed", "2", "--gantt", str(tmp_path / "gantt.png")]
    if auth:
        users = tmp_path / "users.txt"
        roles = ("central", "cell", "planner", "recogniser", "pose", "operator")
        users.write_text("".join(f"{r}:{secrets.token_hex(8)}\n" for r in roles))
        cmd += ["--auth-file", str(users)]
        # A second endpoint for nodes on other computers (loopback here; any address with
        # authentication).
        extra = free_endpoint()
        cmd += ["--listen", extra]
    up = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    assert up.stdout is not None
    for line in up.stdout:
        lines.append(line)
        if " dispatch " in line:  # the run is on: every node is up
            break
    up.send_signal(signum)
    rest, _ = up.communicate(timeout=60)
    out = "".join(lines) + rest
    assert up.returncode != 0, out  # it did not reach the goal
    assert node_exit_codes(out) == {"sim-cell": 0, "planner": 0}, out
    assert "planner=planner node" in out, out
    if auth:
        assert f"listening for other computers on {extra}" in out, out


def test_hatp_up_refuses_a_missing_model_in_one_line(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "hatp.cli", "up", str(DRAPING), "--no-live"]
    cmd += ["--model", str(tmp_path / "nope.pt")]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0 and "nope.pt: no such model file" in done.stderr
    assert "Traceback" not in done.stderr + done.stdout
