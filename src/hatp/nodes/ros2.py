"""``hatp node ros2``: the central node on the ROS 2 graph (the ``[ros2]`` extra).

It is the ROS node ``/hatp/<cell>/central`` and talks hatp's bus on ROS 2 topics
(:class:`~hatp.transport.ros2_bus.Ros2Bus`: ``std_msgs/msg/String`` carrying hatp's JSON):

=====================================  =========================  ==============================
name                                   kind                       what
=====================================  =========================  ==============================
``/hatp/<cell>/plan``                  topic out (latched)        every plan (first and replans)
``/hatp/<cell>/dispatch``              topic out                  tasks sent to their lanes
``/hatp/<cell>/status``                topic out                  steps, task done/failed, ...
``/hatp/<cell>/world``                 topic out (latched)        the world state after a change
``/hatp/<cell>/event``                 topic out                  every journaled event
``/hatp/<cell>/heartbeat/central``     topic out                  this node is alive (4 a second)
``/hatp/<cell>/lanes``                 topic out (latched)        each lane's task, the robot
                                                                  lane paused or not (JSON)
``/hatp/<cell>/gesture``               topic in                   gestures (a recogniser)
``/hatp/<cell>/command``               topic in                   operator commands
``/hatp/<cell>/heartbeat/<node>``      topic in                   watched nodes (``--watch``)
``/hatp/<cell>/gesture/<Gesture>``     ``std_srvs/srv/Trigger``   send that gesture's command
``/hatp/<cell>/stop``, ``.../resume``  ``std_srvs/srv/Trigger``   pause / resume the robot lane
``/hatp/<cell>/central/start``         ``std_srvs/srv/Trigger``   start a run (none going on)
``/hatp/<cell>/central/stop``          ``std_srvs/srv/Trigger``   end the run: robot goals
                                                                  cancelled, a safe stop
=====================================  =========================  ==============================

The lanes topic's ``data`` is JSON of its own (no hatp message: it is for ROS tools, ``ros2
topic echo``): ``{"time": 12.5, "running": true, "robot_paused": false, "lanes": {"human":
"draping(ply1)", "robot": null}}``, published whenever it changes (:class:`Lanes`). The same
can be read from the plan (each task's mode), the dispatches and the status topic.

Lifecycle: with ``autostart`` (the default) a run starts at once; ``~/start`` starts one when
none is going on (the first, or after the last ended or was stopped), ``~/stop`` ends it. The
node stays on the graph between runs (``once``: it exits when its first run ends).

Parameters ``cell_dir`` and ``objective`` are declared on the node with the command line's
values; ``ros2 param set`` changes them for the next run (a directory that is no cell, or a cell
of another name, which would move the topics, is refused; so is an unknown objective).

A cell without a stop or resume gesture gets one for the ROS node (labels ``stop`` and
``resume``), so ``/hatp/<cell>/stop`` works on every cell.

The primitives run on the simulated cell in this process unless an executor factory is given
(the ROS 2 executor of a bindings file).
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import json
import logging
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from hatp.common import DEFAULT_CREW, Mode
from hatp.errors import Issue, ModelError
from hatp.execution.central import CentralNode, RunResult
from hatp.execution.commands import OperatorCommand
from hatp.execution.config import RunOptions
from hatp.execution.events import Event, EventKind
from hatp.execution.executor import Executor
from hatp.execution.runner import RunConfig, run_node
from hatp.model.cell import Cell, load_cell
from hatp.model.gestures import CommandKind, GestureCommand
from hatp.planning.objective import ObjectiveKind
from hatp.transport.bridge import EventPublisher, attach_commands, attach_heartbeats
from hatp.transport.heartbeat import HeartbeatThread
from hatp.transport.keys import CellKeys, check_chunk
from hatp.transport.ros2 import RosNode, import_interface
from hatp.transport.ros2_bus import LATCHED, STRING, Ros2Bus, own_group, ros_name

log = logging.getLogger("hatp.ros2")

ROLE = "central"
"""The node's name on the ROS graph and its heartbeat name."""

SOURCE = "ros2-service"
"""The source (rate limit) of commands sent through the Trigger services."""


class RunSetup(Protocol):
    """A run's executor as a factory sets it up (:class:`~hatp.execution.ros2.Ros2Run`)."""

    @property
    def executor(self) -> Executor:
        """Runs the primitives."""

    @property
    def config(self) -> RunConfig:
        """The run's configuration as the executor changes it (its watched nodes, the faults
        it leaves to the simulated cell)."""

    def on_node(self, central: CentralNode) -> None:
        """Connect to the run's central node (on its loop, before it runs: sensor events,
        heartbeats, progress)."""

    def close(self) -> None:
        """Release what the run used (once its primitives have ended)."""


ExecutorFactory = Callable[[Cell, RunConfig], RunSetup]
"""Sets a run's executor up from the cell and the run's configuration. A ROS 2 executor brings
its own :class:`~hatp.transport.ros2.RosNode`: this node's one thread blocks while a run starts
or stops (``~/start``, ``~/stop``), and an action client's answers must not wait for it."""

TRIGGER = "std_srvs/srv/Trigger"


def with_lane_gestures(cell: Cell) -> Cell:
    """``cell`` with a ``stop`` and a ``resume`` gesture where it has no gesture of that kind.

    Raises:
        ModelError: the label is taken by a gesture of another kind.
    """
    gestures = dict(cell.gestures)
    for label, kind in (("stop", CommandKind.STOP), ("resume", CommandKind.RESUME)):
        if any(g.kind is kind for g in gestures.values()):
            continue
        if label in gestures:
            raise ModelError(
                Issue(
                    f"gesture {label!r} is no {kind.value} command, and the cell has none",
                    cell.path / "gestures.yaml",
                    field=f"gestures.{label}",
                )
            )
        gestures[label] = GestureCommand(label, kind)
    return dataclasses.replace(cell, gestures=gestures)


def lane_gesture(cell: Cell, kind: CommandKind) -> str:
    """The label of the cell's first gesture of ``kind``."""
    return next(label for label, g in cell.gestures.items() if g.kind is kind)


@dataclasses.dataclass
class Lanes:
    """What each agent's lane is doing, followed from the central node's events.

    Attributes:
        tasks: Agent (``human``, ``robot``, or the cell's own) -> the task it is doing (None:
            idle), one entry per agent of the crew.
        robot_paused: A robot lane is stopped (an operator's stop, a silent node).
        running: A run is going on.
        time: Cell time of the last change.
    """

    tasks: dict[str, str | None] = dataclasses.field(
        default_factory=lambda: {a.value: None for a in DEFAULT_CREW}
    )
    robot_paused: bool = False
    running: bool = False
    time: float = 0.0
    _stops: set[str] = dataclasses.field(default_factory=set, repr=False)

    def update(self, event: Event) -> bool:
        """Follow ``event``; whether the lanes changed."""
        before = self.to_json()
        kind = event.kind
        if kind is EventKind.PLAN and not self.running:
            self.running = True
        elif kind is EventKind.DISPATCH and event.task:
            for agent in Mode(str(event.data.get("mode", "robot"))).agents:
                self.tasks[agent.value] = event.task
        elif kind in _LANE_ENDS and event.task:
            for lane, task in self.tasks.items():
                if task == event.task:
                    self.tasks[lane] = None
        elif kind is EventKind.STOP or kind is EventKind.RESUME:
            # a stop names its robots ("agents") or stands for all of them (""), as run_chart
            key = "+".join(str(a) for a in event.data.get("agents") or ())
            if kind is EventKind.STOP:
                self._stops.add(key)
            else:
                self._stops = {k for k in self._stops if key and k != key}
            self.robot_paused = bool(self._stops)
        elif kind is EventKind.GOAL or kind is EventKind.SAFE_STOP:
            self.tasks = {a: None for a in self.tasks}
            self.running = self.robot_paused = False
            self._stops = set()
        changed = self.to_json() != before
        if changed:
            self.time = event.time
        return changed

    def to_json(self) -> str:
        """The lanes topic's ``data``."""
        return json.dumps(
            {
                "time": round(self.time, 3),
                "running": self.running,
                "robot_paused": self.robot_paused,
                "lanes": self.tasks,
            }
        )


_LANE_ENDS = frozenset({EventKind.TASK_DONE, EventKind.TASK_FAILED, EventKind.INTERRUPTED})


@dataclasses.dataclass(eq=False)
class _Run:
    """One run of the central node: a task on the node's loop."""

    task: asyncio.Task[None] | None = None
    node: CentralNode | None = None
    setup: RunSetup | None = None
    result: RunResult | None = None
    stopped: bool = False
    abandoned: bool = False
    """Never got going on the loop (its start timed out before the run's task existed)."""

    @property
    def going(self) -> bool:
        # From its making on: a run still being set up on the loop (no task yet) is going, or
        # `--once` would end the node, and a second ~/start begin another run, meanwhile.
        if self.task is None:
            return not self.abandoned
        return not self.task.done()


class RosCentral:
    """The central node on the ROS graph: runs on demand, topics and services as listed in the
    module's docstring.

    Args:
        cell_dir: The cell.
        options: How its runs go (solver, objective, speed, seed, faults, scenario, watched
            nodes, command rate, budgets); on the wall clock whatever ``options.realtime``.
        executor: Makes each run's executor (None: the simulated cell of ``options``).
        listener: Called with every event (on the run's thread).
        domain_id: The DDS domain (None: ``ROS_DOMAIN_ID`` or 0).

    Raises:
        ModelError: the cell does not load, or its gestures cannot take ``stop``/``resume``.
        RosUnavailable: rclpy or std_srvs is not installed.
    """

    def __init__(
        self,
        cell_dir: Path,
        options: RunOptions,
        *,
        executor: ExecutorFactory | None = None,
        listener: Callable[[Event], None] | None = None,
        domain_id: int | None = None,
    ) -> None:
        self.cell = with_lane_gestures(load_cell(cell_dir))
        self.keys = CellKeys(check_chunk(self.cell.path.name))
        self.options = dataclasses.replace(options, realtime=True)
        self.executor = executor
        self.listener = listener
        self.runs: list[_Run] = []
        self._lock = threading.Lock()
        self._trigger = import_interface(TRIGGER)
        self._string = import_interface(STRING)
        root = f"/hatp/{ros_name(self.keys.cell)}"
        # Everything to close, in the reverse order of its making (here on a failure too).
        stack = contextlib.ExitStack()
        try:
            # Every run on one loop, for the node's life: the gesture, command and heartbeat
            # subscriptions stay matched between runs (a command sent right after ~/start is
            # not lost to a subscription still being matched).
            self._loop = asyncio.new_event_loop()
            self._thread = threading.Thread(
                target=self._loop.run_forever, name="hatp-central", daemon=True
            )
            self._thread.start()
            stack.callback(self._end_loop)
            # One callback thread: the fastest (see RosNode); the callbacks only hand over to
            # the loop, but for ~/start and ~/stop, which wait for the run.
            self.ros = RosNode(ROLE, namespace=root, domain_id=domain_id, threads=1)
            stack.callback(self.ros.close)
            self.bus = Ros2Bus(self.ros)
            stack.callback(self.bus.close)
            # Before any run: a ROS tool that subscribes between runs misses none of a run's
            # events.
            k = self.keys
            self.bus.advertise(k.event, k.plan, k.dispatch, k.status, k.world)
            self._declare_parameters(cell_dir, options.objective)
            self._service("~/start", lambda: self.start())
            self._service("~/stop", lambda: self.stop())
            self._service(
                f"{root}/stop", lambda: self.send(lane_gesture(self.cell, CommandKind.STOP))
            )
            self._service(
                f"{root}/resume", lambda: self.send(lane_gesture(self.cell, CommandKind.RESUME))
            )
            for label in self.cell.gestures:
                self._service(f"{root}/gesture/{ros_name(label)}", self._sender(label))
            self.lanes = Lanes({a.value: None for a in self.cell.crew})
            self._lanes = self.ros.node.create_publisher(
                self._string, f"{root}/lanes", LATCHED.profile()
            )
            self._lanes.publish(self._string(data=self.lanes.to_json()))
            for sub in (
                *attach_commands(self.bus, self.keys, self._loop, self._command),
                attach_heartbeats(self.bus, self.keys, self._loop, self._heartbeat),
            ):
                stack.callback(sub.close)
            stack.enter_context(HeartbeatThread(self.bus, self.keys, ROLE))
        except BaseException:
            stack.close()
            raise
        self._closing = stack

    # --- parameters ---------------------------------------------------------------------------

    def _declare_parameters(self, cell_dir: Path, objective: ObjectiveKind) -> None:
        node = self.ros.node
        node.declare_parameter("cell_dir", str(cell_dir))
        node.declare_parameter("objective", objective.value)
        node.add_on_set_parameters_callback(self._check_parameters)

    def _check_parameters(self, params: list[Any]) -> Any:
        result = import_interface("rcl_interfaces/msg/SetParametersResult")
        for param in params:
            why = self._refusal(param.name, param.value)
            if why:
                return result(successful=False, reason=why)
        return result(successful=True)

    def _refusal(self, name: str, value: object) -> str:
        """Why a parameter cannot take ``value`` ("": it can)."""
        if name == "objective":
            kinds = [k.value for k in ObjectiveKind]
            return "" if value in kinds else f"objective {value!r}: one of {', '.join(kinds)}"
        if name == "cell_dir":
            try:
                cell = load_cell(Path(str(value)))
            except ModelError as exc:
                return f"cell_dir {value!r}: {exc.issues[0]}"
            if cell.path.name != self.keys.cell:
                return f"cell_dir {value!r}: cell {cell.path.name!r}, not {self.keys.cell!r}"
        return ""

    def parameter(self, name: str) -> str:
        """A parameter's value."""
        return str(self.ros.node.get_parameter(name).value)

    # --- services -----------------------------------------------------------------------------

    def _service(self, name: str, act: Callable[[], tuple[bool, str]]) -> None:
        # The node keeps its services until it is destroyed.
        def on_call(_request: Any, response: Any) -> Any:
            try:
                response.success, response.message = act()
            except Exception as exc:
                log.exception("service %s failed", name)
                response.success, response.message = False, f"{type(exc).__name__}: {exc}"
            return response

        self.ros.node.create_service(self._trigger, name, on_call, callback_group=own_group())

    def _sender(self, label: str) -> Callable[[], tuple[bool, str]]:
        return lambda: self.send(label)

    def send(self, label: str, source: str = SOURCE) -> tuple[bool, str]:
        """Give the running central node the command of gesture ``label``; (sent, why)."""
        if self.current() is None:
            return False, "no run is going on (call ~/start)"
        self._loop.call_soon_threadsafe(self._command, OperatorCommand(label, source=source))
        return True, f"{label} sent"

    def _command(self, cmd: OperatorCommand) -> None:
        """To the running central node (on the loop); dropped, counted, between runs."""
        run = self.current()
        if run is None or run.node is None:
            self.bus.drops.drop("a command with no run going on", cmd.gesture)
        else:
            run.node.command(cmd)

    def _heartbeat(self, node: str) -> None:
        run = self.current()
        if run is not None and run.node is not None:
            run.node.heartbeat(node)

    # --- lifecycle ----------------------------------------------------------------------------

    def current(self) -> _Run | None:
        """The run going on, if any."""
        with self._lock:
            run = self.runs[-1] if self.runs else None
        return run if run is not None and run.going else None

    def start(self, timeout: float = 30.0) -> tuple[bool, str]:
        """Start a run if none is going on, with the parameters' cell and objective; (started,
        why). Returns once the central node takes commands."""
        with self._lock:
            if self.runs and self.runs[-1].going:
                return False, "a run is going on (call ~/stop first)"
            try:
                cell, config = self._configure()
            except ModelError as exc:
                return False, str(exc.issues[0])
            run = _Run()
            self.runs.append(run)
            begun = asyncio.run_coroutine_threadsafe(self._begin(run, cell, config), self._loop)
        try:
            begun.result(timeout)
        except TimeoutError:
            run.abandoned = run.task is None
            return False, f"the run did not start within {timeout:g} s"
        if run.node is None:
            return False, "the run failed to start (see the node's log)"
        return True, f"run {len(self.runs)} started"

    def _configure(self) -> tuple[Cell, RunConfig]:
        cell = self.cell
        cell_dir = Path(self.parameter("cell_dir"))
        if cell_dir.resolve() != cell.path.resolve():
            cell = self.cell = with_lane_gestures(load_cell(cell_dir))
        options = dataclasses.replace(
            self.options, objective=ObjectiveKind(self.parameter("objective"))
        )
        return cell, options.config(cell)

    def stop(self, timeout: float = 30.0) -> tuple[bool, str]:
        """End the run going on: its running primitives cancelled (a robot's goals with them),
        then a safe stop; (stopped, why)."""
        run = self.current()
        if run is None:
            return False, "no run is going on"
        run.stopped = True
        halted = asyncio.run_coroutine_threadsafe(_halt(run), self._loop)
        try:
            halted.result(timeout)
        except TimeoutError:
            return False, f"the run did not stop within {timeout:g} s"
        return True, "stopped"

    async def _begin(self, run: _Run, cell: Cell, config: RunConfig) -> None:
        """Start ``run`` on the loop; return once its central node exists or it failed."""
        ready = asyncio.get_running_loop().create_future()

        def connect(node: CentralNode) -> None:
            run.node = node
            ready.set_result(None)

        run.task = asyncio.ensure_future(self._run(run, cell, config, connect))
        await asyncio.wait({ready, run.task}, return_when=asyncio.FIRST_COMPLETED)

    async def _run(
        self, run: _Run, cell: Cell, config: RunConfig, connect: Callable[[CentralNode], None]
    ) -> None:
        executor = None
        if self.executor is not None:
            # Off the loop: setting up waits for the robot's servers.
            run.setup = await asyncio.to_thread(self.executor, cell, config)
            config, executor = run.setup.config, run.setup.executor

        def on_node(node: CentralNode) -> None:
            if run.setup is not None:
                run.setup.on_node(node)
            connect(node)

        publisher = EventPublisher(self.bus, self.keys, self._on_event)
        try:
            run.result = await run_node(cell, config, publisher, on_node, executor=executor)
        except Exception:
            log.exception("the run failed")
        finally:
            # A halted run's primitives are still cancelling their executions: _halt closes
            # the executor once they are done.
            if not run.stopped and run.setup is not None:
                run.setup.close()

    def _on_event(self, event: Event) -> None:
        if self.lanes.update(event):
            self._lanes.publish(self._string(data=self.lanes.to_json()))
        if self.listener is not None:
            self.listener(event)

    @property
    def finished(self) -> bool:
        """Whether a run was started and none is going on."""
        with self._lock:
            return bool(self.runs) and not self.runs[-1].going

    def _end_loop(self) -> None:
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join()
        self._loop.close()

    def close(self) -> None:
        """Stop the run going on, then leave the graph."""
        self.stop()
        self._closing.close()


async def _halt(run: _Run) -> None:
    """End a run from outside: the run and its running primitives cancelled (each cancels its
    execution: a robot's goal), then the safe stop journaled."""
    node, task = run.node, run.task
    if task is None:
        return
    runners = [] if node is None else [a.runner for a in node.running.values() if a.runner]
    task.cancel()
    for runner in runners:
        runner.cancel()
    await asyncio.gather(task, *runners, return_exceptions=True)
    if run.setup is not None:
        run.setup.close()
    if node is not None:
        node.emit(EventKind.SAFE_STOP, reason="stopped (~/stop)")
