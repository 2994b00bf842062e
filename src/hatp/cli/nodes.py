"""``hatp node ROLE`` (one node of a distributed cell as a process, each role with its own
options) and ``hatp up`` (all of them on loopback, the central node in the foreground with the
live view)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, NoReturn, TypeVar

import typer
from rich.console import Console

from hatp.cli.common import (
    DASHBOARD_PORT,
    CellDir,
    CoalesceOpt,
    CommandRateOpt,
    GanttOpt,
    LiveOpt,
    LogOpt,
    MaxReplansOpt,
    MaxRetriesOpt,
    ThreadsOpt,
    console,
)
from hatp.cli.recognition import (
    ClassThresholdOpt,
    HopOpt,
    InferenceThreadsOpt,
    MarginOpt,
    MaxGapOpt,
    MinCoverageOpt,
    RearmDropOpt,
    RefractoryOpt,
    ReleaseOpt,
    RepeatOpt,
    SmoothingOpt,
    StreamOptions,
    ThresholdOpt,
    WindowOpt,
)
from hatp.cli.run import real_time_factor
from hatp.errors import Issue, ModelError
from hatp.execution.central import DEFAULT_MAX_REPLANS
from hatp.execution.commands import DEFAULT_COMMAND_RATE
from hatp.execution.recovery import DEFAULT_MAX_RETRIES
from hatp.planning.objective import ObjectiveKind
from hatp.planning.solvers.base import DEFAULT_THREADS

T = TypeVar("T")

if TYPE_CHECKING:
    from hatp.execution.central import RunResult
    from hatp.execution.config import RunOptions
    from hatp.execution.runner import RunConfig
    from hatp.model.cell import Cell
    from hatp.nodes.process import NodeMain
    from hatp.nodes.ros2 import ExecutorFactory, RunSetup
    from hatp.transport.keys import CellKeys
    from hatp.transport.ros2_bus import Ros2BusConfig
    from hatp.transport.zenoh_bus import ZenohConfig

POSE_ENV = Path(".venv-pose")
"""The pose node's own environment (``make pose-env``): MediaPipe needs numpy<2, protobuf<5."""

# The options the roles share, so that each role's command lists only its own.
ListenOpt = Annotated[list[str] | None, typer.Option(help="Zenoh endpoints to listen on.")]
ConnectOpt = Annotated[list[str] | None, typer.Option(help="Zenoh endpoints to connect to.")]
AuthOpt = Annotated[
    Path | None,
    typer.Option(
        "--auth-file",
        help="The cell's user:password file (one user per role): log in as this node's role "
        "and let in only its users, each on its own keys (needed to listen beyond loopback).",
    ),
]
TlsOpt = Annotated[
    Path | None,
    typer.Option(
        "--tls-dir",
        help="Folder with the cell's ca.pem and this role's ROLE.pem/ROLE.key (common name: the "
        "role): every link TLS, certificates checked both ways, each role on its own keys.",
    ),
]
SpeedOpt = Annotated[
    float,
    typer.Option(help="Real-time factor (central and cell agree).", callback=real_time_factor),
]
SeedOpt = Annotated[int, typer.Option(help="Seed of the simulated cell.")]
FaultsOpt = Annotated[str, typer.Option(help="Fault rates of the simulated cell.")]
SolverOpt = Annotated[str, typer.Option(help="Solver name.")]
ObjectiveOpt = Annotated[ObjectiveKind, typer.Option(help="What plans minimise.")]
TimeLimitOpt = Annotated[float, typer.Option(help="Planning budget per plan, seconds.")]
WatchOpt = Annotated[
    list[str] | None,
    typer.Option(help="NODE=SECONDS: stop the robot lane when NODE is silent."),
]


class Transport(StrEnum):
    """The bus a node process joins."""

    zenoh = "zenoh"
    """hatp's Zenoh bus (``hatp up``, ``hatp node central``)."""
    ros2 = "ros2"
    """The ROS 2 graph: hatp's keys as ``/hatp/<cell>/...`` topics (``hatp node ros2``)."""


@dataclass(frozen=True)
class Endpoints:
    """Where a node's bus listens and connects.

    Attributes:
        listen: Zenoh endpoints to listen on (empty: the role's default).
        connect: Zenoh endpoints to connect to (empty: the role's default).
        auth: The cell's dictionary file (:mod:`hatp.transport.security`).
        tls: The cell's TLS folder (every endpoint becomes ``tls/``). Neither: no
            authentication, loopback only.
    """

    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    auth: Path | None = None
    tls: Path | None = None

    def of(self, role: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """(listen, connect). By default the central node listens on the default endpoint and
        the others connect to it; every node also listens on a free loopback port, which
        Zenoh's gossip tells the others, so that nodes reach each other directly (a peer does
        not forward between two peers: the pose node's frames would never reach the
        recogniser through the central node)."""
        from hatp.transport.zenoh_bus import DEFAULT_ENDPOINT

        if role == "central":
            return self.listen or (DEFAULT_ENDPOINT,), self.connect
        return self.listen or ("tcp/127.0.0.1:0",), self.connect or (DEFAULT_ENDPOINT,)

    def config(self, role: str, keys: CellKeys) -> ZenohConfig:
        """The bus of ``role``: its endpoints, and its credentials and access control with
        :attr:`auth` or :attr:`tls`.

        Raises:
            ModelError: a listen endpoint beyond loopback without authentication, a
                dictionary file that is unreadable, malformed or lacks the role's user, or a
                TLS file missing.
        """
        from hatp.transport.security import check_listen, load_credentials, load_tls, tls_endpoint
        from hatp.transport.zenoh_bus import ZenohConfig

        listen, connect = self.of(role)
        user = USER_OF[role]
        creds = None if self.auth is None else load_credentials(self.auth, user)
        tls = None if self.tls is None else load_tls(self.tls, user)
        if tls is not None:
            listen = tuple(tls_endpoint(e) for e in listen)
            connect = tuple(tls_endpoint(e) for e in connect)
        check_listen(listen, creds, tls)
        return ZenohConfig(listen, connect, credentials=creds, tls=tls, keys=keys)


USER_OF = {
    "central": "central",
    "sim-cell": "cell",
    "planner": "planner",
    "recogniser": "recogniser",
    "pose": "pose",
}
"""Node role -> its user in the cell's dictionary file (the sim-cell node by its heartbeat name)."""


def _endpoints(
    listen: list[str] | None, connect: list[str] | None, auth: Path | None, tls: Path | None
) -> Endpoints:
    return Endpoints(tuple(listen or ()), tuple(connect or ()), auth=auth, tls=tls)


@dataclass(frozen=True)
class CentralOptions:
    """``hatp node central``.

    Attributes:
        endpoints: Its bus.
        speed: Real-time factor (the cell node must agree).
        seed: Seed of the simulated cell (when it executes here).
        faults: Fault rates of the simulated cell (when it executes here).
        commands: Scenario file whose commands it plays.
        solver: Solver name.
        objective: What plans minimise.
        time_limit: Planning budget per plan (seconds).
        watch: ``NODE=SECONDS`` heartbeat deadlines.
        remote_cell: Execute on the cell node (``sim-cell``) over the bus.
        wait_for: Nodes to hear from before the run starts.
        planner_node: Plan through the planner node (``hatp node planner``), falling back to
            the local planner when it is silent or slow.
        command_rate: Operator commands per second accepted from each source.
        coalesce_requests: Merge a request repeated while pending into the first.
        max_retries: Retry budget of each task (every agent counted).
        max_replans: Replan budget of the run.
    """

    endpoints: Endpoints = field(default_factory=Endpoints)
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
    planner_node: bool = False
    command_rate: float = DEFAULT_COMMAND_RATE
    coalesce_requests: bool = True
    max_retries: int = DEFAULT_MAX_RETRIES
    max_replans: int = DEFAULT_MAX_REPLANS


@dataclass(frozen=True)
class PlannerOptions:
    """``hatp node planner``: the plan service.

    Attributes:
        endpoints: Its bus.
        solver: Solver name.
        objective: What plans minimise.
        time_limit: Planning budget per plan (seconds).
        threads: Solver worker threads.
    """

    endpoints: Endpoints = field(default_factory=Endpoints)
    solver: str = "auto"
    objective: ObjectiveKind = ObjectiveKind.LEXICOGRAPHIC
    time_limit: float = 2.0
    threads: int = DEFAULT_THREADS


@dataclass(frozen=True)
class SimCellOptions:
    """``hatp node sim-cell``: the simulated cell's executors and sensors.

    Attributes:
        endpoints: Its bus.
        speed: Real-time factor (the central node must agree).
        seed: Seed of the simulated cell.
        faults: Fault rates (``grasp=0.1,...``).
        commands: Scenario file whose scripted faults it plays.
    """

    endpoints: Endpoints = field(default_factory=Endpoints)
    speed: float = 1.0
    seed: int = 0
    faults: str = ""
    commands: Path | None = None


@dataclass(frozen=True)
class RecogniserOptions:
    """``hatp node recogniser``: skeleton frames in, gestures out.

    Attributes:
        endpoints: Its bus.
        model: Gesture model (None: the shipped one).
        threads: torch CPU threads for inference. One by default: the node shares a 2-core
            cell computer with the central node and the planner, and on such a machine a
            second thread made inference slower, not faster (the pool spins against the other
            nodes).
        ros2_topic: A ROS 2 topic of ``visualization_msgs/MarkerArray`` body-tracking markers
            to recognise too (the ``[ros2]`` extra).
        ros2_bus: Its bus is the ROS graph (``/hatp/<cell>/...`` topics: the gestures reach
            ``hatp node ros2``), not Zenoh (``endpoints`` then unused).
        stream: The streaming recogniser's window, hop, threshold and coverage.
    """

    endpoints: Endpoints = field(default_factory=Endpoints)
    model: Path | None = None
    threads: int = 1
    ros2_topic: str | None = None
    ros2_bus: bool = False
    stream: StreamOptions = field(default_factory=StreamOptions)


@dataclass(frozen=True)
class PoseOptions:
    """``hatp node pose``: skeleton frames from a recording, or from MediaPipe on a video.

    Attributes:
        endpoints: Its bus.
        replay: A recorded skeleton stream to play.
        source: A video file or camera index (MediaPipe, in its own environment).
        camera: The camera name its frames carry.
        speed: Real-time factor of a replay.
        after_plan: Play once the central node made its first plan.
    """

    endpoints: Endpoints = field(default_factory=Endpoints)
    replay: Path | None = None
    source: str | None = None
    camera: str = "cam0"
    speed: float = 1.0
    after_plan: bool = False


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


def _keys(cell: Cell) -> CellKeys:
    from hatp.transport.keys import CellKeys, check_chunk

    return CellKeys(check_chunk(cell.path.name))


def _serve(
    console: Console,
    role: str,
    bus: ZenohConfig | Ros2BusConfig,
    main: NodeMain[T],
    report: Callable[[T], str],
) -> int:
    """Run a node's ``main`` on its bus until it is stopped, then print ``report`` of what it
    returned; the exit code."""
    from hatp.nodes.process import run_process

    # One line, however long: scripts and tests read the report by its fields.
    console.print(report(run_process(main, bus)), highlight=False, soft_wrap=True)
    return 0


def _exit(code: int) -> None:
    if code:
        raise typer.Exit(code)


# --- hatp node ROLE ---------------------------------------------------------------------------


def central(
    cell: CellDir,
    listen: ListenOpt = None,
    connect: ConnectOpt = None,
    auth: AuthOpt = None,
    tls: TlsOpt = None,
    speed: SpeedOpt = 1.0,
    seed: SeedOpt = 0,
    faults: FaultsOpt = "",
    commands: Annotated[
        Path | None, typer.Option(help="Scenario file whose commands the node plays.")
    ] = None,
    solver: SolverOpt = "auto",
    objective: ObjectiveOpt = ObjectiveKind.LEXICOGRAPHIC,
    time_limit: TimeLimitOpt = 2.0,
    watch: WatchOpt = None,
    remote_cell: Annotated[
        bool, typer.Option(help="Execute on the sim-cell node over the bus.")
    ] = False,
    wait_for: Annotated[
        list[str] | None, typer.Option(help="Start once NODE sent a heartbeat.")
    ] = None,
    planner_node: Annotated[
        bool,
        typer.Option(help="Plan through the planner node (local planner when it is silent)."),
    ] = False,
    command_rate: CommandRateOpt = DEFAULT_COMMAND_RATE,
    coalesce: CoalesceOpt = True,
    max_retries: MaxRetriesOpt = DEFAULT_MAX_RETRIES,
    max_replans: MaxReplansOpt = DEFAULT_MAX_REPLANS,
) -> None:
    """The central node: plans, dispatches and recovers; every event printed as a line."""
    options = CentralOptions(
        endpoints=_endpoints(listen, connect, auth, tls),
        speed=speed,
        seed=seed,
        faults=faults,
        commands=commands,
        solver=solver,
        objective=objective,
        time_limit=time_limit,
        watch=tuple(watch or ()),
        remote_cell=remote_cell,
        wait_for=tuple(wait_for or ()),
        planner_node=planner_node,
        command_rate=command_rate,
        coalesce_requests=coalesce,
        max_retries=max_retries,
        max_replans=max_replans,
    )
    _exit(run_central(console, cell, options))


def run_central(console: Console, cell_dir: Path, options: CentralOptions) -> int:
    """Run the central node until the goal or a safe stop; 0 at the goal, else 1."""
    from hatp.execution.config import RunOptions
    from hatp.execution.eventlog import format_event
    from hatp.model.cell import load_cell
    from hatp.nodes.central import serve_node

    cell = load_cell(cell_dir)
    bus_config = options.endpoints.config("central", _keys(cell))
    config = RunOptions(
        seed=options.seed,
        faults=options.faults,
        commands=options.commands,
        realtime=True,
        speed=options.speed,
        solver=options.solver,
        objective=options.objective,
        time_limit=options.time_limit,
        deadlines=parse_watch(options.watch),
        command_rate=options.command_rate,
        coalesce_requests=options.coalesce_requests,
        max_retries=options.max_retries,
        max_replans=options.max_replans,
    ).config(cell)
    # Stopped before its run ends, the node still closes its bus on the way out.
    signal.signal(signal.SIGTERM, _exit_on_sigterm)
    result = serve_node(
        cell,
        config,
        bus_config,
        lambda e: console.print(format_event(e), markup=False, highlight=False, soft_wrap=True),
        remote_cell=options.remote_cell,
        wait_for=options.wait_for,
        planner_node=options.planner_node,
    )
    return 0 if result.reached_goal else 1


def planner(
    cell: CellDir,
    listen: ListenOpt = None,
    connect: ConnectOpt = None,
    auth: AuthOpt = None,
    tls: TlsOpt = None,
    solver: SolverOpt = "auto",
    objective: ObjectiveOpt = ObjectiveKind.LEXICOGRAPHIC,
    time_limit: TimeLimitOpt = 2.0,
    threads: ThreadsOpt = DEFAULT_THREADS,
) -> None:
    """The planner node: plans on request until stopped."""
    options = PlannerOptions(
        endpoints=_endpoints(listen, connect, auth, tls),
        solver=solver,
        objective=objective,
        time_limit=time_limit,
        threads=threads,
    )
    _exit(run_planner_node(console, cell, options))


def run_planner_node(console: Console, cell_dir: Path, options: PlannerOptions) -> int:
    """Serve plans until stopped; the exit code."""
    import asyncio

    from hatp.model.cell import load_cell
    from hatp.nodes.planner import PlannerService, run_planner
    from hatp.planning.objective import Objective
    from hatp.planning.replan import Planner
    from hatp.planning.solvers.base import SolveOptions
    from hatp.planning.solvers.registry import get_solver
    from hatp.transport.bus import Bus

    cell = load_cell(cell_dir)
    keys = _keys(cell)
    bus_config = options.endpoints.config("planner", keys)
    solve = SolveOptions(Objective(options.objective), options.time_limit, threads=options.threads)
    service = PlannerService(Planner(cell, get_solver(options.solver), solve))

    async def main(bus: Bus, stop: asyncio.Event) -> int:
        return await run_planner(service, bus, keys, stop)

    return _serve(console, "planner", bus_config, main, "planner: {} plans served".format)


def sim_cell(
    cell: CellDir,
    listen: ListenOpt = None,
    connect: ConnectOpt = None,
    auth: AuthOpt = None,
    tls: TlsOpt = None,
    speed: SpeedOpt = 1.0,
    seed: SeedOpt = 0,
    faults: FaultsOpt = "",
    commands: Annotated[
        Path | None, typer.Option(help="Scenario file whose scripted faults the cell plays.")
    ] = None,
) -> None:
    """The simulated cell's executors and sensors: executes until stopped."""
    options = SimCellOptions(
        endpoints=_endpoints(listen, connect, auth, tls),
        speed=speed,
        seed=seed,
        faults=faults,
        commands=commands,
    )
    _exit(run_sim_cell_node(console, cell, options))


def run_sim_cell_node(console: Console, cell_dir: Path, options: SimCellOptions) -> int:
    """Serve executions until stopped; the exit code."""
    import asyncio

    from hatp.execution.config import RunOptions
    from hatp.execution.runner import simulated_cell
    from hatp.model.cell import load_cell
    from hatp.nodes.sim_cell import run_sim_cell
    from hatp.transport.bus import Bus

    cell = load_cell(cell_dir)
    keys = _keys(cell)
    bus_config = options.endpoints.config("sim-cell", keys)
    config = RunOptions(
        seed=options.seed,
        faults=options.faults,
        commands=options.commands,
        realtime=True,
        speed=options.speed,
    ).config(cell)
    sim = simulated_cell(config, cell.crew)

    async def main(bus: Bus, stop: asyncio.Event) -> int:
        return await run_sim_cell(cell, sim, bus, keys, stop)

    report = "sim-cell: {} executions served".format
    return _serve(console, "sim-cell", bus_config, main, report)


def recogniser(
    cell: CellDir,
    listen: ListenOpt = None,
    connect: ConnectOpt = None,
    auth: AuthOpt = None,
    tls: TlsOpt = None,
    model: Annotated[
        Path | None, typer.Option(help="Gesture model (default: the shipped one).")
    ] = None,
    threads: InferenceThreadsOpt = 1,
    window: WindowOpt = None,
    hop: HopOpt = None,
    threshold: ThresholdOpt = None,
    min_coverage: MinCoverageOpt = None,
    max_gap: MaxGapOpt = None,
    rearm_drop: RearmDropOpt = None,
    repeat: RepeatOpt = None,
    smoothing: SmoothingOpt = None,
    release: ReleaseOpt = None,
    refractory: RefractoryOpt = None,
    margin: MarginOpt = None,
    class_threshold: ClassThresholdOpt = None,
    ros2_topic: Annotated[
        str | None,
        typer.Option(
            help="Also recognise the body-tracking markers (visualization_msgs/MarkerArray, "
            "Azure Kinect ROS driver) on this ROS 2 topic (ros2 extra)."
        ),
    ] = None,
    transport: Annotated[
        Transport,
        typer.Option(
            help="zenoh: the cell bus of hatp up / hatp node central; ros2: the ROS graph "
            "(gestures to hatp node ros2; ros2 extra)."
        ),
    ] = Transport.zenoh,
) -> None:
    """The gesture recogniser (recognition extra): skeleton frames in, gestures out."""
    endpoints = _endpoints(listen, connect, auth, tls)
    if transport is Transport.ros2 and endpoints != Endpoints():
        raise ModelError(
            Issue("--listen, --connect, --auth-file, --tls-dir are Zenoh's", field="--transport")
        )
    options = RecogniserOptions(
        endpoints=endpoints,
        model=model,
        threads=threads,
        ros2_topic=ros2_topic,
        ros2_bus=transport is Transport.ros2,
        stream=StreamOptions(
            window=window,
            hop=hop,
            threshold=threshold,
            min_coverage=min_coverage,
            max_gap=max_gap,
            rearm_drop=rearm_drop,
            repeat=repeat,
            smoothing=smoothing,
            release=release,
            refractory=refractory,
            margin=margin,
            class_threshold=tuple(class_threshold or ()),
        ),
    )
    _exit(run_recogniser_node(console, cell, options))


def run_recogniser_node(console: Console, cell_dir: Path, options: RecogniserOptions) -> int:
    """Recognise until stopped; the exit code.

    Raises:
        ModelError: torch is not installed.
    """
    import asyncio
    import importlib.util

    if importlib.util.find_spec("torch") is None:
        raise ModelError(Issue("the recogniser needs the recognition extra (torch)", field="ROLE"))
    import torch

    from hatp.model.cell import load_cell
    from hatp.nodes.recogniser import RecogniserNode, run_recogniser
    from hatp.recognition.model import DRAPING_MODEL, GestureModel
    from hatp.recognition.stream import StreamingRecogniser
    from hatp.recognition.tuning import rule_line
    from hatp.transport.bus import Bus

    torch.set_num_threads(options.threads)
    if options.ros2_topic is not None:
        _check_ros2_topic(options.ros2_topic)
    keys = _keys(load_cell(cell_dir))
    bus_config: ZenohConfig | Ros2BusConfig
    if options.ros2_bus:
        from hatp.transport.ros2 import EXTRA_HINT, ros_available
        from hatp.transport.ros2_bus import Ros2BusConfig, ros_name

        if not ros_available():
            raise ModelError(Issue(EXTRA_HINT, field="--transport"))
        bus_config = Ros2BusConfig(f"hatp_{ros_name(keys.cell)}_recogniser")
    else:
        bus_config = options.endpoints.config("recogniser", keys)
    model_path = options.model or DRAPING_MODEL
    gesture_model = GestureModel.load(model_path)
    stream_config = options.stream.config(gesture_model)
    line = rule_line(gesture_model, stream_config)
    if line is not None:
        # Which rule the node runs with is in its log (hatp up passes on only options given).
        console.print(f"recogniser: {line}", highlight=False, soft_wrap=True)
    # A model without a window and no --window: refused here, before the node starts.
    StreamingRecogniser(gesture_model, stream_config)

    async def main(bus: Bus, stop: asyncio.Event) -> RecogniserNode:
        node = RecogniserNode(gesture_model, bus, keys, stream_config)
        return await run_recogniser(node, stop, ros2_topic=options.ros2_topic)

    def report(node: RecogniserNode) -> str:
        markers = "".join(f"; {t}: {r.stats.describe()}" for t, r in node.markers.items())
        return (
            f"recogniser: {node.frames} frames, {len(node.gestures)} gestures, "
            f"{node.dropped} dropped ({torch.get_num_threads()} torch thread){markers}; "
            f"model {model_path}"
        )

    return _serve(console, "recogniser", bus_config, main, report)


def _check_ros2_topic(topic: str) -> None:
    """Refuse a ROS 2 topic before the node starts: no rclpy, or a name ROS refuses.

    Raises:
        ModelError: naming the option.
    """
    from hatp.transport.ros2 import EXTRA_HINT, ros_available

    if not ros_available():
        raise ModelError(Issue(EXTRA_HINT, field="--ros2-topic"))
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_topic_name import validate_topic_name

    try:
        validate_topic_name(topic)
    except InvalidTopicNameException as exc:
        why = str(exc).splitlines()[0]
        raise ModelError(
            Issue(f"{topic!r} is no ROS 2 topic name: {why}", field="--ros2-topic")
        ) from None


def pose(
    cell: CellDir,
    listen: ListenOpt = None,
    connect: ConnectOpt = None,
    auth: AuthOpt = None,
    tls: TlsOpt = None,
    replay: Annotated[
        Path | None, typer.Option(help="Play a recorded skeleton stream (.npz).")
    ] = None,
    source: Annotated[
        str | None, typer.Option(help="Video file or camera index (MediaPipe env).")
    ] = None,
    camera: Annotated[str, typer.Option(help="The camera name of its frames.")] = "cam0",
    speed: Annotated[
        float, typer.Option(help="Real-time factor of a replay.", callback=real_time_factor)
    ] = 1.0,
    after_plan: Annotated[
        bool, typer.Option(help="Play once the central node made its first plan.")
    ] = False,
) -> None:
    """The pose node: skeleton frames from a recording (--replay) or MediaPipe (--source)."""
    options = PoseOptions(
        endpoints=_endpoints(listen, connect, auth, tls),
        replay=replay,
        source=source,
        camera=camera,
        speed=speed,
        after_plan=after_plan,
    )
    _exit(run_pose(console, cell, options))


def run_pose(console: Console, cell_dir: Path, options: PoseOptions) -> int:
    """Play a recording until stopped, or hand over to the MediaPipe pose node; the exit code.

    Raises:
        ModelError: neither --replay nor --source, or no pose environment for --source.
    """
    import asyncio

    from hatp.model.cell import load_cell
    from hatp.nodes.replay import replay
    from hatp.recognition.stream import load_recording
    from hatp.transport.bus import Bus

    if options.replay is None:
        _pose_env(console, cell_dir, options)
    assert options.replay is not None
    keys = _keys(load_cell(cell_dir))
    bus_config = options.endpoints.config("pose", keys)
    recording = load_recording(options.replay)

    async def main(bus: Bus, stop: asyncio.Event) -> int:
        return await replay(
            recording,
            bus,
            keys,
            stop,
            camera=options.camera,
            speed=options.speed,
            after_plan=options.after_plan,
        )

    return _serve(console, "pose", bus_config, main, "pose (replay): {} frames sent".format)


def _pose_env(console: Console, cell_dir: Path, options: PoseOptions) -> NoReturn:
    """The MediaPipe pose node runs in its own environment: this process becomes its Python,
    so that the signal that stops the node reaches it (one process, one signal).

    Raises:
        ModelError: no --source, or no pose environment.
    """
    from hatp.transport.keys import check_chunk

    if options.source is None:
        raise ModelError(Issue("the pose node needs --source VIDEO|CAMERA or --replay FILE"))
    python = POSE_ENV / "bin" / "python"
    if not python.exists():
        raise ModelError(
            Issue(f"no pose environment at {POSE_ENV}: run `make pose-env` first", field="pose")
        )
    listen, connect = options.endpoints.of("pose")
    cmd = [str(python), "-m", "hatp.nodes.pose", "--source", options.source]
    cmd += ["--cell", check_chunk(cell_dir.resolve().name), "--camera", options.camera]
    for endpoint in connect:
        cmd += ["--connect", endpoint]
    for endpoint in listen:
        cmd += ["--listen", endpoint]
    if options.endpoints.auth is not None:
        cmd += ["--auth-file", str(options.endpoints.auth)]
    if options.endpoints.tls is not None:
        cmd += ["--tls-dir", str(options.endpoints.tls)]
    console.print("pose: " + " ".join(cmd), highlight=False)
    sys.stdout.flush()
    os.execv(cmd[0], cmd)
    raise AssertionError("unreachable")  # os.execv does not return; mypy's stub says None


@dataclass(frozen=True)
class Ros2Options:
    """``hatp node ros2``: the central node on the ROS 2 graph.

    Attributes:
        run: How its runs go (solver, objective, speed, seed, faults, scenario, deadlines,
            command rate, budgets).
        autostart: Start a run at once (else on ``~/start``).
        once: Exit when the first run ends (0 at the goal, else 1); else stay on the graph.
        bindings: A ROS 2 bindings file: the robot's primitives go to its actions and services
            (the ROS 2 executor) instead of the simulated cell.
        domain_id: The DDS domain (None: ``ROS_DOMAIN_ID`` or 0).
    """

    run: RunOptions
    autostart: bool = True
    once: bool = False
    bindings: Path | None = None
    domain_id: int | None = None


def ros2(
    cell: CellDir,
    speed: SpeedOpt = 1.0,
    seed: SeedOpt = 0,
    faults: FaultsOpt = "",
    commands: Annotated[
        Path | None, typer.Option(help="Scenario file whose commands and faults it plays.")
    ] = None,
    solver: SolverOpt = "auto",
    objective: ObjectiveOpt = ObjectiveKind.LEXICOGRAPHIC,
    time_limit: TimeLimitOpt = 2.0,
    watch: WatchOpt = None,
    autostart: Annotated[
        bool, typer.Option(help="Start a run at once (else on the ~/start service).")
    ] = True,
    once: Annotated[
        bool, typer.Option(help="Exit when the first run ends (else stay on the graph).")
    ] = False,
    bindings: Annotated[
        Path | None,
        typer.Option(help="ROS 2 bindings file: robot primitives to actions and services."),
    ] = None,
    domain_id: Annotated[
        int | None, typer.Option(min=0, max=232, help="DDS domain (default: ROS_DOMAIN_ID).")
    ] = None,
    command_rate: CommandRateOpt = DEFAULT_COMMAND_RATE,
    coalesce: CoalesceOpt = True,
    max_retries: MaxRetriesOpt = DEFAULT_MAX_RETRIES,
    max_replans: MaxReplansOpt = DEFAULT_MAX_REPLANS,
) -> None:
    """The central node on the ROS 2 graph (ros2 extra): /hatp/CELL/ topics, Trigger services."""
    from hatp.execution.config import RunOptions

    options = Ros2Options(
        run=RunOptions(
            seed=seed,
            faults=faults,
            commands=commands,
            realtime=True,
            speed=speed,
            solver=solver,
            objective=objective,
            time_limit=time_limit,
            deadlines=parse_watch(tuple(watch or ())),
            command_rate=command_rate,
            coalesce_requests=coalesce,
            max_retries=max_retries,
            max_replans=max_replans,
        ),
        autostart=autostart,
        once=once,
        bindings=bindings,
        domain_id=domain_id,
    )
    _exit(run_ros2_node(console, cell, options))


def ros2_executor(bindings: Path, cell_dir: Path) -> ExecutorFactory:
    """The executor factory of a ROS 2 bindings file: each run drives the bound primitives
    over ROS 2 (:func:`~hatp.execution.ros2.open_ros2_run`), the file read again for the run's
    cell (the ``cell_dir`` parameter may have changed it).

    Raises:
        ModelError: the bindings file does not fit the cell (checked before the node starts).
    """
    from hatp.execution.ros2 import open_ros2_run
    from hatp.model.bindings import load_bindings
    from hatp.model.cell import load_cell

    load_bindings(bindings, load_cell(cell_dir))

    def factory(cell: Cell, config: RunConfig) -> RunSetup:
        return open_ros2_run(cell, config, load_bindings(bindings, cell), "hatp_central_executor")

    return factory


def run_ros2_node(console: Console, cell_dir: Path, options: Ros2Options) -> int:
    """Serve the cell on the ROS graph until SIGTERM or Ctrl-C (or, with ``once``, the end of
    the first run); the exit code: 0, or with ``once`` 0 at the goal and 1 otherwise.

    Raises:
        ModelError: the cell does not load, the [ros2] extra is missing, a bad option.
    """
    import threading

    from hatp.execution.eventlog import format_event
    from hatp.nodes.process import STOP_SIGNALS
    from hatp.nodes.ros2 import RosCentral
    from hatp.transport.ros2 import RosUnavailable

    factory = None if options.bindings is None else ros2_executor(options.bindings, cell_dir)
    try:
        central = RosCentral(
            cell_dir,
            options.run,
            executor=factory,
            listener=lambda e: console.print(
                format_event(e), markup=False, highlight=False, soft_wrap=True
            ),
            domain_id=options.domain_id,
        )
    except RosUnavailable as exc:
        raise ModelError(Issue(str(exc), field="hatp node ros2")) from None
    done = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: done.set()) for sig in STOP_SIGNALS}
    try:
        name = central.ros.node.get_fully_qualified_name()
        console.print(f"ros2: {name} on /hatp/{central.keys.cell}/", highlight=False)
        if options.autostart:
            started, why = central.start()
            if not started:
                raise ModelError(Issue(why, field="hatp node ros2"))
        while not done.wait(0.1):
            if options.once and central.finished:
                break
    finally:
        central.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    runs = central.runs
    ended = [r.result for r in runs if r.result is not None]
    console.print(
        f"ros2: {len(runs)} run(s), "
        + (f"last: {ended[-1].reason}" if ended else "none ended by itself"),
        highlight=False,
    )
    drops = central.bus.drops.counts
    if drops:
        counts = ", ".join(f"{kind}: {n}" for kind, n in sorted(drops.items()))
        console.print(f"ros2: dropped {counts}", highlight=False, soft_wrap=True)
    if options.once:
        return 0 if ended and ended[-1].reached_goal and not runs[-1].stopped else 1
    return 0


# --- hatp up ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class UpOptions:
    """What ``hatp up`` was asked for.

    Attributes:
        speed: Real-time factor of every node.
        seed: Seed of the simulated cell.
        faults: Fault rates of the simulated cell.
        commands: Scenario file: the central node plays its commands, the cell node its faults.
        solver: Solver of the central and planner nodes.
        objective: What plans minimise.
        skeletons: A recorded skeleton stream for the pose node to play.
        video: A video file or camera index for the MediaPipe pose node (its own env).
        recogniser: Start the recogniser node (needs torch).
        deadline: Seconds of silence after which a watched node stops the robot lane.
        logs: Folder for the nodes' output.
        dashboard: Serve the dashboard on this port (None: no dashboard; 0: any free port).
        auth: The cell's dictionary file: every node logs in as its role and takes each key
            only from its owners.
        tls: The cell's TLS folder: the same with certificates, every link TLS. Neither:
            loopback without authentication.
        ros2_topic: A ROS 2 topic of body-tracking markers for the recogniser node to
            recognise (a body tracker on the ROS graph instead of, or beside, a pose node).
        threads: Solver worker threads of the planner node and the central node's local
            planner.
        stream: The recogniser node's window, hop, threshold and coverage.
        model: The recogniser node's gesture model (None: the shipped one).
        listen: More endpoints the central node listens on, for nodes on other computers
            (``hatp node pose --connect ...`` on a camera PC); beyond loopback only with
            ``auth`` or ``tls``.
    """

    speed: float = 10.0
    seed: int = 0
    faults: str = ""
    commands: Path | None = None
    solver: str = "auto"
    objective: ObjectiveKind = ObjectiveKind.LEXICOGRAPHIC
    skeletons: Path | None = None
    video: str | None = None
    recogniser: bool = True
    deadline: float = 2.0
    logs: Path = Path("out/up")
    dashboard: int | None = None
    auth: Path | None = None
    tls: Path | None = None
    ros2_topic: str | None = None
    listen: tuple[str, ...] = ()
    threads: int = DEFAULT_THREADS
    stream: StreamOptions = field(default_factory=StreamOptions)
    model: Path | None = None


def up(
    cell: CellDir,
    commands: Annotated[
        Path | None,
        typer.Option(
            help="Scenario file: scripted gestures and faults (default: the cell's scenario.yaml)."
        ),
    ] = None,
    scenario: Annotated[bool, typer.Option(help="Play the cell's scenario.yaml.")] = True,
    skeletons: Annotated[
        Path | None,
        typer.Option(help="A recorded skeleton stream for a pose node to play (.npz)."),
    ] = None,
    video: Annotated[
        str | None,
        typer.Option(help="A video file or camera index for the MediaPipe pose node."),
    ] = None,
    speed: Annotated[
        float, typer.Option(help="Real-time factor.", callback=real_time_factor)
    ] = 10.0,
    seed: SeedOpt = 0,
    faults: FaultsOpt = "",
    solver: SolverOpt = "auto",
    objective: ObjectiveOpt = ObjectiveKind.LEXICOGRAPHIC,
    recogniser: Annotated[bool, typer.Option(help="Start the recogniser node.")] = True,
    deadline: Annotated[
        float, typer.Option(help="Seconds a cell or recogniser node may stay silent.")
    ] = 2.0,
    dashboard: Annotated[
        bool, typer.Option(help="Serve the dashboard on 127.0.0.1 (web extra) until Ctrl-C.")
    ] = False,
    port: Annotated[int, typer.Option(help="The dashboard's port (0: any free one).")] = (
        DASHBOARD_PORT
    ),
    auth: AuthOpt = None,
    tls: TlsOpt = None,
    listen: Annotated[
        list[str] | None,
        typer.Option(
            help="Also listen here for nodes on other computers (repeatable; beyond loopback "
            "only with --auth-file or --tls-dir).",
        ),
    ] = None,
    ros2_topic: Annotated[
        str | None,
        typer.Option(
            help="The recogniser also reads body-tracking markers (visualization_msgs/"
            "MarkerArray) from this ROS 2 topic (ros2 extra).",
        ),
    ] = None,
    threads: ThreadsOpt = DEFAULT_THREADS,
    window: WindowOpt = None,
    hop: HopOpt = None,
    threshold: ThresholdOpt = None,
    min_coverage: MinCoverageOpt = None,
    max_gap: MaxGapOpt = None,
    rearm_drop: RearmDropOpt = None,
    repeat: RepeatOpt = None,
    smoothing: SmoothingOpt = None,
    release: ReleaseOpt = None,
    refractory: RefractoryOpt = None,
    margin: MarginOpt = None,
    class_threshold: ClassThresholdOpt = None,
    model: Annotated[
        Path | None, typer.Option(help="The recogniser's gesture model (default: the shipped one).")
    ] = None,
    gantt: GanttOpt = Path("out/up-gantt.png"),
    live: LiveOpt = True,
    log: LogOpt = False,
) -> None:
    """The cell distributed on loopback: sim-cell, planner, recogniser and a pose node (playing
    --skeletons, or MediaPipe on --video) as processes, the central node here with the live
    view."""
    if commands is None and scenario and (cell / "scenario.yaml").exists():
        commands = cell / "scenario.yaml"
    options = UpOptions(
        speed=speed,
        seed=seed,
        faults=faults,
        commands=commands,
        solver=solver,
        objective=objective,
        skeletons=skeletons,
        video=video,
        recogniser=recogniser,
        deadline=deadline,
        dashboard=port if dashboard else None,
        auth=auth,
        tls=tls,
        listen=tuple(listen or ()),
        ros2_topic=ros2_topic,
        threads=threads,
        stream=StreamOptions(
            window=window,
            hop=hop,
            threshold=threshold,
            min_coverage=min_coverage,
            max_gap=max_gap,
            rearm_drop=rearm_drop,
            repeat=repeat,
            smoothing=smoothing,
            release=release,
            refractory=refractory,
            margin=margin,
            class_threshold=tuple(class_threshold or ()),
        ),
        model=model,
    )
    result = run_up(console, cell, options, live=live, log=log, gantt=gantt)
    if not result.reached_goal:
        raise typer.Exit(1)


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


def node_command(role: str, cell_dir: Path, endpoint: str, options: UpOptions) -> list[str]:
    """The command line that starts ``role`` connected to ``endpoint`` (its own options only)."""
    cmd = [sys.executable, "-m", "hatp.cli", "node", role, str(cell_dir), "--connect", endpoint]
    if options.auth is not None:
        cmd += ["--auth-file", str(options.auth)]
    if options.tls is not None:
        cmd += ["--tls-dir", str(options.tls)]
    if role == "sim-cell":
        cmd += ["--speed", repr(options.speed), "--seed", str(options.seed)]
        if options.faults:
            cmd += ["--faults", options.faults]
        if options.commands is not None:
            cmd += ["--commands", str(options.commands)]
    if role == "planner":
        cmd += ["--solver", options.solver, "--objective", options.objective.value]
        cmd += ["--threads", str(options.threads)]
    if role == "recogniser":
        cmd += options.stream.args()
        if options.model is not None:
            cmd += ["--model", str(options.model)]
    if role == "recogniser" and options.ros2_topic is not None:
        cmd += ["--ros2-topic", options.ros2_topic]
    if role == "pose" and options.skeletons is not None:
        cmd += ["--replay", str(options.skeletons), "--speed", repr(options.speed)]
        cmd += ["--after-plan"]
    elif role == "pose" and options.video is not None:
        cmd += ["--source", options.video]
    return cmd


def start_child(role: str, cmd: list[str], logs: Path) -> Child:
    """Start a node with its output in ``logs/<role>.log``."""
    logs.mkdir(parents=True, exist_ok=True)
    log = logs / f"{role}.log"
    with log.open("wb") as out:
        # Its own process group: Ctrl-C in the terminal reaches hatp up, which stops the nodes.
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    return Child(role, proc, log)


def _exit_on_sigterm(signum: int, _frame: object) -> None:
    raise SystemExit(128 + signum)


def _up_config(cell: Cell, options: UpOptions, roles: list[str]) -> RunConfig:
    """The central node's configuration: the scenario's commands (the cell node plays its
    faults), the watched nodes' deadlines, on the wall clock."""
    import dataclasses

    from hatp.execution.config import RunOptions

    watched = {"cell": options.deadline}
    if "recogniser" in roles:
        watched["recogniser"] = options.deadline
    config = RunOptions(
        seed=options.seed,
        commands=options.commands,
        realtime=True,
        speed=options.speed,
        solver=options.solver,
        objective=options.objective,
        deadlines=watched,
        threads=options.threads,
    ).config(cell)
    return dataclasses.replace(config, scenario=dataclasses.replace(config.scenario, faults=()))


def run_up(
    console: Console,
    cell_dir: Path,
    options: UpOptions,
    *,
    live: bool = True,
    log: bool = False,
    gantt: Path | None = None,
) -> RunResult:
    """Start the nodes on loopback, run the central node here, stop the nodes at the end and
    print each node's exit code and the summary; with the dashboard, it stays up until Ctrl-C.

    Raises:
        ModelError: the cell does not load, or a node never sent a heartbeat (named, with its
            log).
    """
    import importlib.util

    from hatp.cli.view import showing, summary
    from hatp.execution.events import Event
    from hatp.model.cell import load_cell
    from hatp.nodes.central import run_on_bus
    from hatp.nodes.process import stop_processes
    from hatp.transport.zenoh_bus import ZenohBus
    from hatp.web.serve import wait_for_ctrl_c

    cell = load_cell(cell_dir)
    keys = _keys(cell)
    endpoint = free_endpoint()
    # The nodes started here connect to the first endpoint; nodes elsewhere to the others.
    bus_config = Endpoints((endpoint, *options.listen), auth=options.auth, tls=options.tls).config(
        "central", keys
    )
    roles = ["sim-cell", "planner"]
    if options.recogniser:
        if importlib.util.find_spec("torch") is None:
            raise ModelError(Issue("the recogniser needs torch: --no-recogniser, or install it"))
        roles.append("recogniser")
    if options.skeletons is not None and options.video is not None:
        raise ModelError(Issue("give --skeletons or --video, not both", field="hatp up"))
    if options.model is not None and not options.model.is_file():
        raise ModelError(Issue(f"{options.model}: no such model file", field="--model"))
    if options.video is not None and not (POSE_ENV / "bin" / "python").exists():
        raise ModelError(Issue(f"--video needs {POSE_ENV}: run `make pose-env`", field="hatp up"))
    if options.ros2_topic is not None:
        if not options.recogniser:
            raise ModelError(Issue("--ros2-topic needs the recogniser", field="hatp up"))
        _check_ros2_topic(options.ros2_topic)
    if options.skeletons is not None or options.video is not None:
        roles.append("pose")
    config = _up_config(cell, options, roles)
    if options.commands is not None:
        console.print(f"scenario: {options.commands}", highlight=False)
    # The pose node too: a replay waits for the first plan, and the central node must not plan
    # before the pose node listens for it.
    heartbeat_of = {
        "sim-cell": "cell",
        "planner": "planner",
        "recogniser": "recogniser",
        "pose": "pose",
    }
    # SIGTERM would end this process without stopping the nodes it started (their own session
    # keeps Ctrl-C from reaching them): turn it into an exit that runs the clean-up below.
    signal.signal(signal.SIGTERM, _exit_on_sigterm)
    children: list[Child] = []
    with ZenohBus(bus_config) as bus:
        server = None
        try:
            for role in roles:
                cmd = node_command(role, cell.path, endpoint, options)
                children.append(start_child(role, cmd, options.logs))
            console.print(
                f"nodes on {bus_config.listen[0]}: "
                + ", ".join(f"{c.role} (pid {c.proc.pid})" for c in children),
                highlight=False,
            )
            if bus_config.listen[1:]:
                console.print(
                    "listening for other computers on " + ", ".join(bus_config.listen[1:]),
                    highlight=False,
                )
            listeners: list[Callable[[Event], None]] = []
            if options.dashboard is not None:
                from hatp.web.hub import DashboardHub
                from hatp.web.serve import command_sender, start_server

                hub = DashboardHub(
                    keys.cell, cell.gestures, command_sender(bus, keys), cell.crew, cell.modes
                )
                server = start_server(hub, port=options.dashboard)
                console.print(f"dashboard: {server.command_url}", highlight=False)
                listeners.append(hub.push)
            wait_for = tuple(heartbeat_of[r] for r in roles if r in heartbeat_of)

            def run(show: Callable[[Event], None]) -> RunResult:
                def on_event(event: Event) -> None:
                    for listener in (*listeners, show):
                        listener(event)

                try:
                    return run_on_bus(
                        cell,
                        config,
                        bus,
                        keys,
                        on_event,
                        remote_cell=True,
                        wait_for=wait_for,
                        planner_node=True,
                    )
                except TimeoutError as exc:
                    logs = ", ".join(f"{c.role}: {c.describe()}" for c in children)
                    raise ModelError(Issue(f"{exc} ({logs})", field="hatp up")) from None

            result = showing(console, live, log, run, cell.crew.agents)
        except BaseException:
            if server is not None:
                server.stop()
            raise
        finally:
            stop_processes([c.proc for c in children])
            # Also when the run is cut short (Ctrl-C, SIGTERM): how each node ended.
            for child in children:
                console.print(f"{child.role}: {child.describe()}", highlight=False)
    served = result.planned_by.count("planner node")
    console.print(f"plans: {len(result.planned_by)}, served by the planner node: {served}")
    summary(console, result, gantt, cell.crew)
    if server is not None:
        wait_for_ctrl_c(console, server)
    return result
