"""``hatp node ROLE`` (one node of a distributed cell as a process) and ``hatp up`` (all of them
on loopback, the central node in the foreground with the live view)."""

from __future__ import annotations

import asyncio
import dataclasses
import importlib.util
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from rich.console import Console

from hatp.cli_run import LiveView, RunOptions, summary
from hatp.errors import Issue, ModelError
from hatp.execution.central import RunResult
from hatp.execution.events import Event
from hatp.execution.runner import RunConfig
from hatp.model.cell import Cell, load_cell
from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.solvers.registry import get_solver
from hatp.transport.bus import Bus
from hatp.transport.keys import CellKeys, check_chunk

ROLES = ("central", "planner", "sim-cell", "recogniser", "pose")
"""The nodes ``hatp node`` runs."""

POSE_ENV = Path(".venv-pose")
"""The pose node's own environment (``make pose-env``): MediaPipe needs numpy<2, protobuf<5."""


@dataclass(frozen=True)
class NodeOptions:
    """The command line of ``hatp node`` (each role reads the options it needs).

    Attributes:
        listen: Zenoh endpoints to listen on.
        connect: Zenoh endpoints to connect to.
        speed: Real-time factor (the cell node and the central node must agree).
        seed: Seed of the simulated cell.
        faults: Fault rates of the simulated cell (``grasp=0.1,...``).
        commands: Scenario file: the central node plays its commands, the cell node its
            scripted faults.
        solver: Solver of the central and planner nodes.
        objective: What plans minimise.
        time_limit: Planning budget per plan (seconds).
        watch: ``NODE=SECONDS`` heartbeat deadlines of the central node.
        remote_cell: The central node executes on the cell node (``sim-cell``) over the bus.
        wait_for: Nodes the central node waits to hear before it starts.
        model: Gesture model of the recogniser (default: the shipped one).
        replay: A recorded skeleton stream the pose node plays.
        source: A video file or camera index the pose node reads (MediaPipe, its own env).
        camera: The camera name the pose node's frames carry.
        after_plan: The pose node waits for the first plan before it plays.
    """

    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    speed: float = 1.0
    seed: int = 0
    faults: str = ""
    commands: Path | None = None
    solver: str = "auto"
    objective: ObjectiveKind = ObjectiveKind.LEXICOGRAPHIC
    time_limit: float = 2.0
    watch: tuple[str, ...] = ()
    remote_cell: bool = False
    wait_for: tuple[str, ...] = ()
    model: Path | None = None
    replay: Path | None = None
    source: str | None = None
    camera: str = "cam0"
    after_plan: bool = False

    def endpoints(self, role: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """(listen, connect). By default the central node listens on the default endpoint and
        the others connect to it; every node also listens on a free loopback port, which
        Zenoh's gossip tells the others, so that nodes reach each other directly (a peer does
        not forward between two peers: the pose node's frames would never reach the
        recogniser through the central node)."""
        from hatp.transport.zenoh_bus import DEFAULT_ENDPOINT

        any_port = ("tcp/127.0.0.1:0",)
        if role == "central":
            return self.listen or (DEFAULT_ENDPOINT,), self.connect
        return self.listen or any_port, self.connect or (DEFAULT_ENDPOINT,)


def parse_watch(items: tuple[str, ...]) -> dict[str, float]:
    """``NODE=SECONDS`` items -> deadlines.

    Raises:
        ModelError: an item that is not ``NODE=SECONDS`` with SECONDS > 0.
    """
    deadlines: dict[str, float] = {}
    for item in items:
        node, _, seconds = item.partition("=")
        try:
            value = float(seconds)
        except ValueError:
            raise ModelError(Issue(f"{item!r}: expected NODE=SECONDS", field="--watch")) from None
        if not node or not value > 0:
            raise ModelError(Issue(f"{item!r}: expected SECONDS > 0", field="--watch"))
        deadlines[node] = value
    return deadlines


def _run_config(cell: Cell, opts: NodeOptions, deadlines: Mapping[str, float]) -> RunConfig:
    """The run configuration ``hatp run`` would make of these options, on the wall clock."""
    run = RunOptions(
        seed=opts.seed,
        faults=opts.faults,
        commands=opts.commands,
        realtime=True,
        speed=opts.speed,
        solver=opts.solver,
        objective=opts.objective,
        time_limit=opts.time_limit,
    )
    return dataclasses.replace(run.config(cell), deadlines=deadlines)


def run_node_process(console: Console, role: str, cell_dir: Path, opts: NodeOptions) -> int:
    """Run one node until it is done (central) or stopped (the others); the exit code.

    Raises:
        ModelError: an unknown role, bad options, or a cell that does not load.
    """
    if role not in ROLES:
        raise ModelError(Issue(f"unknown node {role!r} ({', '.join(ROLES)})", field="ROLE"))
    if role == "pose" and opts.replay is None:
        return _pose_env(console, cell_dir, opts)
    cell = load_cell(cell_dir)
    keys = CellKeys(check_chunk(cell.path.name))
    listen, connect = opts.endpoints(role)
    if role == "central":
        return _central(console, cell, opts, listen, connect)
    from hatp.nodes.process import run_process

    if role == "sim-cell":
        from hatp.execution.runner import simulated_cell
        from hatp.nodes.sim_cell import run_sim_cell

        sim = simulated_cell(_run_config(cell, opts, {}))

        async def sim_main(bus: Bus, stop: asyncio.Event) -> int:
            return await run_sim_cell(cell, sim, bus, keys, stop)

        served = run_process(sim_main, listen, connect)
        console.print(f"sim-cell: {served} executions served")
        return 0
    if role == "planner":
        return _planner(console, cell, keys, opts, listen, connect)
    if role == "recogniser":
        return _recogniser(console, keys, opts, listen, connect)
    return _replay(console, keys, opts, listen, connect)


def _central(
    console: Console,
    cell: Cell,
    opts: NodeOptions,
    listen: tuple[str, ...],
    connect: tuple[str, ...],
) -> int:
    from hatp.nodes.central import serve_node

    config = _run_config(cell, opts, parse_watch(opts.watch))
    result = serve_node(
        cell,
        config,
        listen,
        connect,
        lambda e: console.print(e.describe(), highlight=False),
        remote_cell=opts.remote_cell,
        wait_for=opts.wait_for,
    )
    return 0 if result.reached_goal else 1


def _planner(
    console: Console,
    cell: Cell,
    keys: CellKeys,
    opts: NodeOptions,
    listen: tuple[str, ...],
    connect: tuple[str, ...],
) -> int:
    from hatp.nodes.planner import PlannerService, run_planner
    from hatp.nodes.process import run_process
    from hatp.planning.replan import Planner
    from hatp.planning.solvers.base import SolveOptions

    options = SolveOptions(Objective(opts.objective), opts.time_limit)
    service = PlannerService(cell, Planner(cell, get_solver(opts.solver), options))

    async def main(bus: Bus, stop: asyncio.Event) -> int:
        return await run_planner(service, bus, keys, stop)

    served = run_process(main, listen, connect)
    console.print(f"planner: {served} plans served")
    return 0


def _recogniser(
    console: Console,
    keys: CellKeys,
    opts: NodeOptions,
    listen: tuple[str, ...],
    connect: tuple[str, ...],
) -> int:
    if importlib.util.find_spec("torch") is None:
        raise ModelError(Issue("the recogniser needs the recognition extra (torch)", field="ROLE"))
    from hatp.nodes.process import run_process
    from hatp.nodes.recogniser import RecogniserNode, run_recogniser
    from hatp.recognition.model import DRAPING_MODEL, GestureModel

    model = GestureModel.load(opts.model or DRAPING_MODEL)

    async def main(bus: Bus, stop: asyncio.Event) -> RecogniserNode:
        return await run_recogniser(RecogniserNode(model, bus, keys), stop)

    node = run_process(main, listen, connect)
    console.print(
        f"recogniser: {node.frames} frames, {len(node.gestures)} gestures, {node.dropped} dropped"
    )
    return 0


def _replay(
    console: Console,
    keys: CellKeys,
    opts: NodeOptions,
    listen: tuple[str, ...],
    connect: tuple[str, ...],
) -> int:
    from hatp.nodes.process import run_process
    from hatp.nodes.replay import replay
    from hatp.recognition.stream import load_recording

    assert opts.replay is not None
    recording = load_recording(opts.replay)

    async def main(bus: Bus, stop: asyncio.Event) -> int:
        return await replay(
            recording,
            bus,
            keys,
            stop,
            camera=opts.camera,
            speed=opts.speed,
            after_plan=opts.after_plan,
        )

    sent = run_process(main, listen, connect)
    console.print(f"pose (replay): {sent} frames sent")
    return 0


def _pose_env(console: Console, cell_dir: Path, opts: NodeOptions) -> int:
    """The MediaPipe pose node runs in its own environment: hand over to its Python."""
    if opts.source is None:
        raise ModelError(Issue("the pose node needs --source VIDEO|CAMERA or --replay FILE"))
    python = POSE_ENV / "bin" / "python"
    if not python.exists():
        raise ModelError(
            Issue(f"no pose environment at {POSE_ENV}: run `make pose-env` first", field="pose")
        )
    listen, connect = opts.endpoints("pose")
    cmd = [str(python), "-m", "hatp.nodes.pose", "--source", opts.source]
    cmd += ["--cell", check_chunk(cell_dir.resolve().name), "--camera", opts.camera]
    for endpoint in connect:
        cmd += ["--connect", endpoint]
    for endpoint in listen:
        cmd += ["--listen", endpoint]
    console.print("pose: " + " ".join(cmd), highlight=False)
    return subprocess.call(cmd)


# --- hatp up ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class UpOptions:
    """What ``hatp up`` was asked for.

    Attributes:
        node: Options shared with the nodes (speed, seed, faults, scenario, solver).
        skeletons: A recorded skeleton stream for the pose node to play.
        video: A video file or camera index for the MediaPipe pose node (its own env).
        recogniser: Start the recogniser node (needs torch).
        deadline: Seconds of silence after which a watched node stops the robot lane.
        logs: Folder for the nodes' output.
        dashboard: Serve the dashboard on this port (None: no dashboard; 0: any free port).
    """

    node: NodeOptions = field(default_factory=NodeOptions)
    skeletons: Path | None = None
    video: str | None = None
    recogniser: bool = True
    deadline: float = 2.0
    logs: Path = Path("out/up")
    dashboard: int | None = None


@dataclass
class Child:
    """A node process started by ``hatp up``."""

    role: str
    proc: subprocess.Popen[bytes]
    log: Path

    def describe(self) -> str:
        """How it stands."""
        code = self.proc.poll()
        return "running" if code is None else f"exited with code {code} (log: {self.log})"


def free_endpoint() -> str:
    """A free TCP endpoint on loopback."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def node_command(role: str, cell_dir: Path, endpoint: str, opts: NodeOptions) -> list[str]:
    """The command line that starts ``role`` connected to ``endpoint``."""
    cmd = [sys.executable, "-m", "hatp.cli", "node", role, str(cell_dir), "--connect", endpoint]
    cmd += ["--speed", repr(opts.speed)]
    if role == "sim-cell":
        cmd += ["--seed", str(opts.seed)]
        if opts.faults:
            cmd += ["--faults", opts.faults]
        if opts.commands is not None:
            cmd += ["--commands", str(opts.commands)]
    if role == "planner":
        cmd += ["--solver", opts.solver, "--objective", opts.objective.value]
    if role == "recogniser" and opts.model is not None:
        cmd += ["--model", str(opts.model)]
    if role == "pose" and opts.replay is not None:
        cmd += ["--replay", str(opts.replay), "--camera", opts.camera, "--after-plan"]
    elif role == "pose" and opts.source is not None:
        cmd += ["--source", opts.source, "--camera", opts.camera]
    return cmd


def start_child(role: str, cmd: list[str], logs: Path) -> Child:
    """Start a node with its output in ``logs/<role>.log``."""
    logs.mkdir(parents=True, exist_ok=True)
    log = logs / f"{role}.log"
    with log.open("wb") as out:
        # Its own process group: Ctrl-C in the terminal reaches hatp up, which stops the nodes.
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    return Child(role, proc, log)


def stop_children(children: list[Child], timeout: float = 10.0) -> None:
    """SIGTERM every node at once, then SIGKILL what did not stop in time."""
    from hatp.nodes.process import stop_process

    for child in children:
        if child.proc.poll() is None:
            child.proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + timeout
    for child in children:
        stop_process(child.proc, max(0.1, deadline - time.monotonic()))


def _exit_on_sigterm(signum: int, _frame: object) -> None:
    raise SystemExit(128 + signum)


def up(
    console: Console,
    cell_dir: Path,
    opts: UpOptions,
    live: bool = True,
    gantt: Path | None = None,
) -> RunResult:
    """Start the nodes on loopback, run the central node here, stop the nodes at the end and
    print the summary; with the dashboard, it stays up until Ctrl-C.

    Raises:
        ModelError: the cell does not load, or a node never sent a heartbeat (named, with its
            log).
    """
    from rich.live import Live

    from hatp.nodes.central import run_on_bus
    from hatp.transport.zenoh_bus import ZenohBus, ZenohConfig
    from hatp.web.serve import wait_for_ctrl_c

    cell = load_cell(cell_dir)
    keys = CellKeys(check_chunk(cell.path.name))
    endpoint = free_endpoint()
    roles = ["sim-cell", "planner"]
    if opts.recogniser:
        if importlib.util.find_spec("torch") is None:
            raise ModelError(Issue("the recogniser needs torch: --no-recogniser, or install it"))
        roles.append("recogniser")
    if opts.skeletons is not None and opts.video is not None:
        raise ModelError(Issue("give --skeletons or --video, not both", field="hatp up"))
    if opts.video is not None and not (POSE_ENV / "bin" / "python").exists():
        raise ModelError(Issue(f"--video needs {POSE_ENV}: run `make pose-env`", field="hatp up"))
    node_opts = dataclasses.replace(opts.node, replay=opts.skeletons, source=opts.video)
    if opts.skeletons is not None or opts.video is not None:
        roles.append("pose")
    watched = {"cell": opts.deadline}
    if "recogniser" in roles:
        watched["recogniser"] = opts.deadline
    config = _run_config(cell, dataclasses.replace(opts.node, faults=""), watched)
    # The cell node plays the scenario's faults; the central node only its commands.
    config = dataclasses.replace(config, scenario=dataclasses.replace(config.scenario, faults=()))
    if opts.node.commands is not None:
        console.print(f"scenario: {opts.node.commands}", highlight=False)
    heartbeat_of = {"sim-cell": "cell", "planner": "planner", "recogniser": "recogniser"}
    # SIGTERM would end this process without stopping the nodes it started (their own session
    # keeps Ctrl-C from reaching them): turn it into an exit that runs the clean-up below.
    signal.signal(signal.SIGTERM, _exit_on_sigterm)
    children: list[Child] = []
    view = LiveView()
    with ZenohBus(ZenohConfig(listen=(endpoint,))) as bus:
        server = None
        try:
            for role in roles:
                cmd = node_command(role, cell.path, endpoint, node_opts)
                children.append(start_child(role, cmd, opts.logs))
            console.print(
                f"nodes on {endpoint}: "
                + ", ".join(f"{c.role} (pid {c.proc.pid})" for c in children),
                highlight=False,
            )
            listeners: list[Callable[[Event], None]] = []
            if opts.dashboard is not None:
                from hatp.web.hub import DashboardHub
                from hatp.web.serve import command_sender, start_server

                hub = DashboardHub(keys.cell, cell.gestures, command_sender(bus, keys))
                server = start_server(hub, port=opts.dashboard)
                console.print(f"dashboard: {server.command_url}", highlight=False)
                listeners.append(hub.push)
            wait_for = tuple(heartbeat_of[r] for r in roles if r in heartbeat_of)

            def run() -> RunResult:
                def on_event(event: Event) -> None:
                    for listener in listeners:
                        listener(event)

                try:
                    return run_on_bus(
                        cell, config, bus, keys, on_event, remote_cell=True, wait_for=wait_for
                    )
                except TimeoutError as exc:
                    logs = ", ".join(f"{c.role}: {c.describe()}" for c in children)
                    raise ModelError(Issue(f"{exc} ({logs})", field="hatp up")) from None

            if live:
                with Live(view.render(), console=console, refresh_per_second=8) as screen:

                    def show(event: Event) -> None:
                        view.update(event)
                        screen.update(view.render())

                    listeners.append(show)
                    result = run()
            else:
                result = run()
        except BaseException:
            if server is not None:
                server.stop()
            raise
        finally:
            stop_children(children)
    for child in children:
        console.print(f"{child.role}: {child.describe()}", highlight=False)
    summary(console, result, gantt)
    if server is not None:
        wait_for_ctrl_c(console, server)
    return result
