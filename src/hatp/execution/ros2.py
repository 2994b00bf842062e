"""The ROS 2 executor: robot primitives run as the ROS 2 actions and services of a bindings file
(:mod:`hatp.model.bindings`); the others (the operator's) run on a fallback executor.

For a bound primitive :class:`Ros2Executor` builds the goal (or request) from the binding's
template, sends it and reads the outcome: a goal the server rejects, aborts or cancels on its own
fails with that reason; a succeeded goal succeeds when the binding's ``success`` rule holds on its
result, else fails with the reason its ``message`` rule reads. Feedback becomes ``progress``
events (at most one per goal per :data:`PROGRESS_INTERVAL` of cell time). Nothing waits without
a bound: a server absent when the goal is due fails it at once, a binding's ``timeout`` fails a
goal whose result is late (and cancels it), and the central node's own timeout covers the rest.
A robot that dies mid-goal is noticed through its liveness topic: its heartbeats stop, the
central node's watchdog stops the robot lane (cancelling the goal) within the deadline, and lets
it go on when the heartbeats come back. DDS alone notices a killed process only after its 20 s
lease.

Cancelling an action goal sends the cancel request and, while the robot's heartbeats are recent,
waits up to :data:`CANCEL_WAIT` for the server's answer (a stopped robot before the next plan); a
service call cannot be cancelled, so its answer is dropped. Messages on the sensor topics become
sensor events of the central node.

Callbacks run on the :class:`~hatp.transport.ros2.RosNode`'s spin thread; each hands its data to
the asyncio loop with ``call_soon_threadsafe`` and nothing else.
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hatp.errors import Issue, ModelError
from hatp.execution.commands import Scenario
from hatp.execution.events import Event, EventKind
from hatp.execution.executor import (
    ExecutionRequest,
    ExecutionResult,
    ExecutionStatus,
    Executor,
    SensorEvent,
)
from hatp.model.bindings import Bindings, RosBinding, SensorTopic, atom_of, load_bindings, render
from hatp.model.cell import Cell
from hatp.model.conditions import Atom
from hatp.transport.ros2 import RosNode, RosUnavailable, import_interface

if TYPE_CHECKING:
    from hatp.execution.central import CentralNode, RunResult
    from hatp.execution.runner import RunConfig

log = logging.getLogger("hatp.ros2")

PROGRESS_INTERVAL = 5.0
"""Cell seconds between two progress events of one goal (and before its first): a 7 s move at
real speed shows one, a 40 s inspection seven."""
CANCEL_WAIT = 1.0
"""Wall-clock seconds a cancel waits for the action server's answer."""
_STATUS_SUCCEEDED, _STATUS_CANCELED, _STATUS_ABORTED = 4, 5, 6  # action_msgs/msg/GoalStatus


# --- messages by field path ---------------------------------------------------------------------


def _fields(message: Any) -> dict[str, str]:
    return dict(message.get_fields_and_field_types())


def field_value(message: Any, path: str) -> Any:
    """The value of a dotted field path of a ROS message (only declared fields are read).

    Raises:
        KeyError: the path names no field.
    """
    value = message
    for part in path.split("."):
        if not hasattr(value, "get_fields_and_field_types") or part not in _fields(value):
            raise KeyError(f"no field {part!r}" + (f" in {path!r}" if path != part else ""))
        value = getattr(value, part)
    return value


_INTS = {"int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "char"}


def _coerce(value: Any, typ: str, where: str) -> Any:
    if typ == "boolean":
        if isinstance(value, str):
            if value.lower() not in ("true", "false"):
                raise ValueError(f"{where}: {value!r} is not true or false")
            return value.lower() == "true"
        return bool(value)
    if typ in ("double", "float"):
        return float(value)
    if typ in _INTS:
        number = float(value) if not isinstance(value, int) else value
        if isinstance(number, float) and not number.is_integer():
            raise ValueError(f"{where}: {value!r} is not a whole number ({typ})")
        return int(number)
    if typ.startswith(("string", "wstring")):
        return str(value)
    return value


def fill(message: Any, data: dict[str, Any], where: str = "") -> Any:
    """Set the fields of ``message`` from a rendered template; returns the message.

    Raises:
        ValueError: an unknown field, a mapping for a plain field or a value of a wrong type.
    """
    types = _fields(message)
    for key, value in data.items():
        path = f"{where}.{key}" if where else key
        if key not in types:
            raise ValueError(f"no field {path!r} (fields: {', '.join(types)})")
        if isinstance(value, dict):
            nested = getattr(message, key)
            if not hasattr(nested, "get_fields_and_field_types"):
                raise ValueError(f"{path} is a {types[key]}, not a message")
            fill(nested, value, path)
            continue
        try:
            setattr(message, key, _coerce(value, types[key], path))
        except (AssertionError, TypeError, ValueError) as exc:
            raise ValueError(f"{path} ({types[key]}): {value!r} does not fit ({exc})") from None
    return message


def _check_paths(message: Any, paths: list[str]) -> list[str]:
    bad = []
    for path in paths:
        try:
            field_value(message, path)
        except KeyError as exc:
            bad.append(str(exc.args[0]))
    return bad


def _check_template(message: Any, template: Any, where: str = "") -> list[str]:
    types = _fields(message)
    bad = []
    for key, value in template.items():
        path = f"{where}.{key}" if where else key
        if key not in types:
            bad.append(f"no field {path!r} (fields: {', '.join(types)})")
        elif isinstance(value, dict):
            nested = getattr(message, key)
            if hasattr(nested, "get_fields_and_field_types"):
                bad += _check_template(nested, value, path)
            else:
                bad.append(f"{path} is a {types[key]}, not a message")
    return bad


@dataclass(frozen=True)
class _Interfaces:
    """The imported types of a binding: the class, and what its goal, result, feedback are."""

    type: Any
    goal: Any
    result: Any
    feedback: Any | None


def resolve(bindings: Bindings) -> tuple[dict[str, _Interfaces], dict[str, Any]]:
    """Import every interface of ``bindings`` and check its templates and field paths.

    Returns:
        Binding key -> its interfaces; topic -> its message type (sensors and liveness).

    Raises:
        ModelError: an interface not installed or a field it does not have (file and line).
        RosUnavailable: rclpy is not installed.
    """
    issues: list[Issue] = []
    out: dict[str, _Interfaces] = {}
    path = bindings.path
    for key, b in bindings.bindings.items():
        where = f"bindings.{key}"
        try:
            cls = import_interface(b.interface, b.kind)
        except (ValueError, RosUnavailable) as exc:
            issues.append(Issue(str(exc), path, b.lines.get(b.kind, b.line), f"{where}.{b.kind}"))
            continue
        if b.kind == "action":
            iface = _Interfaces(cls, cls.Goal, cls.Result, cls.Feedback)
        else:
            iface = _Interfaces(cls, cls.Request, cls.Response, None)
        template = "goal" if b.kind == "action" else "request"
        for why in _check_template(iface.goal(), b.goal):
            issues.append(Issue(why, path, b.lines.get(template, b.line), f"{where}.{template}"))
        result_paths = list(b.success.fields) if b.success is not None else []
        result_paths += [b.message.path] if b.message is not None else []
        for why in _check_paths(iface.result(), result_paths):
            issues.append(Issue(f"result: {why}", path, b.line, where))
        if b.feedback is not None and iface.feedback is not None:
            for why in _check_paths(iface.feedback(), [b.feedback]):
                line = b.lines.get("feedback", b.line)
                issues.append(Issue(f"feedback: {why}", path, line, f"{where}.feedback"))
        out[key] = iface
    topics: dict[str, Any] = {}
    streams: list[tuple[str, str, int | None, str, list[str]]] = [
        (s.topic, s.type, s.line, f"sensors[{k}]", _sensor_paths(s))
        for k, s in enumerate(bindings.sensors)
    ]
    if bindings.liveness is not None:
        live = bindings.liveness
        streams.append((live.topic, live.type, live.line, "liveness", []))
    for topic, typ, line, where, paths in streams:
        try:
            cls = import_interface(typ, "message")
        except (ValueError, RosUnavailable) as exc:
            issues.append(Issue(str(exc), path, line, f"{where}.type"))
            continue
        for why in _check_paths(cls(), paths):
            issues.append(Issue(why, path, line, where))
        topics[topic] = cls
    if issues:
        raise ModelError(issues)
    return out, topics


def _sensor_paths(sensor: SensorTopic) -> list[str]:
    from hatp.model.bindings import placeholders

    paths = [n for text in (sensor.name, *sensor.add, *sensor.delete) for n in placeholders(text)]
    return paths + (list(sensor.when.fields) if sensor.when is not None else [])


# --- the executor -------------------------------------------------------------------------------


@dataclass
class _Goal:
    """A bound primitive in flight."""

    request: ExecutionRequest
    binding: RosBinding
    outcome: asyncio.Future[ExecutionResult]
    goal_handle: Any = None
    call: Any = None
    cancel_wanted: bool = False
    timer: asyncio.TimerHandle | None = None
    last_progress: float = field(default_factory=time.monotonic)


@dataclass
class _Delegated:
    """A primitive run by the fallback executor, under its handle."""

    handle: int


class Ros2Executor(Executor):
    """Runs bound primitives over ROS 2 and the others on ``fallback``.

    Args:
        bindings: The bindings file, read against ``cell``.
        cell: The cell.
        fallback: Runs what no binding runs (the operator's primitives: the simulated cell).
        ros: The ROS 2 node the clients and subscriptions are made on.

    Raises:
        ModelError: an interface not installed or a template field it does not have.
    """

    def __init__(self, bindings: Bindings, cell: Cell, fallback: Executor, ros: RosNode) -> None:
        # Imported as modules of type Any: rclpy ships no type hints.
        action = importlib.import_module("rclpy.action")
        qos_module = importlib.import_module("rclpy.qos")

        self.bindings = bindings
        self.cell = cell
        self.fallback = fallback
        self.ros = ros
        self._interfaces, topics = resolve(bindings)
        self._clients: dict[str, Any] = {}
        for key, b in bindings.bindings.items():
            iface = self._interfaces[key]
            if b.kind == "action":
                self._clients[key] = action.ActionClient(ros.node, iface.type, b.name)
            else:
                self._clients[key] = ros.node.create_client(iface.type, b.name)
        self._runs: dict[int, _Goal | _Delegated] = {}
        self._next = 1
        self._loop: asyncio.AbstractEventLoop | None = None
        self._central: CentralNode | None = None
        self._dropped: set[str] = set()
        self._last_beat = -math.inf
        for sensor in bindings.sensors:
            ros.node.create_subscription(
                topics[sensor.topic],
                sensor.topic,
                lambda msg, s=sensor: self._handoff(self._on_sensor, s, msg),
                10,
            )
        if bindings.liveness is not None:
            live = bindings.liveness
            # Best effort: matches a publisher of either reliability (a heartbeat is a stream).
            qos = qos_module.QoSProfile(
                depth=1, reliability=qos_module.ReliabilityPolicy.BEST_EFFORT
            )
            ros.node.create_subscription(
                topics[live.topic],
                live.topic,
                lambda _msg: self._handoff(self._on_heartbeat),
                qos,
            )

    # --- wiring -----------------------------------------------------------------------------

    def attach(self, central: CentralNode) -> None:
        """Deliver heartbeats, sensor events and progress to ``central`` (call on its loop,
        before it runs: ``run_node(on_node=executor.attach)``)."""
        self._central = central
        self._loop = asyncio.get_running_loop()

    def wait_for_servers(self, timeout: float) -> list[str]:
        """Wait up to ``timeout`` seconds for every bound server; the names still absent."""
        deadline = time.monotonic() + timeout
        while True:
            absent = [b.name for k, b in self.bindings.bindings.items() if not self._ready(k)]
            if not absent or time.monotonic() >= deadline:
                return sorted(set(absent))
            time.sleep(0.02)

    def _ready(self, key: str) -> bool:
        client = self._clients[key]
        if self.bindings.bindings[key].kind == "action":
            return bool(client.server_is_ready())
        return bool(client.service_is_ready())

    def _handoff(self, fn: Callable[..., None], *args: Any) -> None:
        # On the spin thread: only hand over; before the run (no loop yet) the data is dropped.
        loop = self._loop
        if loop is None:
            return
        # After the run the loop closes; a message still arriving then is dropped.
        with contextlib.suppress(RuntimeError):
            loop.call_soon_threadsafe(fn, *args)

    def _on_heartbeat(self) -> None:
        self._last_beat = time.monotonic()
        if self._central is not None and self.bindings.liveness is not None:
            self._central.heartbeat(self.bindings.liveness.role)

    def _drop_once(self, kind: str, detail: str) -> None:
        if kind not in self._dropped:
            self._dropped.add(kind)
            log.warning("%s: %s (logged once)", kind, detail)

    def _on_sensor(self, sensor: SensorTopic, msg: Any) -> None:
        if self._central is None:
            return
        try:

            def lookup(path: str) -> Any:
                return field_value(msg, path)

            if sensor.when is not None and not sensor.when.evaluate(lookup):
                return
            name = str(render(sensor.name, lookup))
            add = self._atoms(sensor.add, lookup)
            delete = self._atoms(sensor.delete, lookup)
        except (KeyError, TypeError, ValueError) as exc:
            self._drop_once(f"a message on {sensor.topic} that does not fit", str(exc))
            return
        unknown = [a for a in add | delete if not self._known(a)]
        if unknown:
            self._drop_once(
                f"a sensor event on {sensor.topic} naming unknown objects", repr(unknown)
            )
            return
        self._central.sensor(SensorEvent(name, frozenset(add), frozenset(delete)))

    def _atoms(self, templates: tuple[str, ...], lookup: Callable[[str], Any]) -> set[Atom]:
        out = set()
        for text in templates:
            atom = atom_of(str(render(text, lookup)))
            if atom is None:
                raise ValueError(f"{text!r} renders to no atom")
            out.add(atom)
        return out

    def _known(self, atom: Atom) -> bool:
        return atom[0] in self.cell.domain.predicates and all(
            a in self.cell.objects for a in atom[1:]
        )

    # --- Executor ---------------------------------------------------------------------------

    async def start(self, request: ExecutionRequest) -> int:
        """Send a bound primitive's goal (or request); run the others on the fallback."""
        handle = self._next
        self._next += 1
        if self._loop is None:
            self._loop = asyncio.get_running_loop()
        prim = request.primitive
        binding = self.bindings.lookup(prim.action, request.binding.name, request.mode)
        if binding is None:
            self._runs[handle] = _Delegated(await self.fallback.start(request))
            return handle
        loop = self._loop
        goal = _Goal(request, binding, loop.create_future())
        self._runs[handle] = goal
        what = f"{binding.kind} server {binding.name}"
        if not self._ready(binding.key):
            self._end(goal, ExecutionStatus.FAILED, f"{what} ({binding.interface}) not available")
            return handle
        try:
            message = self._message(goal)
        except (KeyError, ValueError) as exc:
            self._end(goal, ExecutionStatus.FAILED, f"cannot build the goal for {what}: {exc}")
            return handle
        client = self._clients[binding.key]
        if binding.kind == "action":
            future = client.send_goal_async(
                message,
                feedback_callback=lambda fb: self._handoff(self._on_feedback, handle, fb),
            )
            future.add_done_callback(lambda f: self._handoff(self._on_response, handle, f))
        else:
            goal.call = client.call_async(message)
            goal.call.add_done_callback(lambda f: self._handoff(self._on_reply, handle, f))
        if binding.timeout is not None:
            goal.timer = loop.call_later(binding.timeout, self._on_timeout, handle)
        return handle

    def _message(self, goal: _Goal) -> Any:
        request, binding = goal.request, goal.binding
        prim = request.primitive
        parameters = self.cell.library.primitives[prim.action].parameters
        spec_params = {p.name: a for p, a in zip(parameters, prim.args, strict=True)}
        values: dict[str, Any] = {
            "primitive": prim.name,
            "action": prim.action,
            "task": request.task,
            "mode": request.mode.value,
            "nominal": request.nominal,
            "primitive_id": self.bindings.primitive_ids.get(prim.name, 0),
            **dict(request.binding.params),
            **dict(binding.params),
            **spec_params,
        }
        data = render(dict(binding.goal), lambda name: values[name])
        return fill(self._interfaces[binding.key].goal(), data)

    def _end(self, goal: _Goal, status: ExecutionStatus, message: str = "") -> None:
        if goal.timer is not None:
            goal.timer.cancel()
        if not goal.outcome.done():
            goal.outcome.set_result(ExecutionResult(status, message))
            if status is ExecutionStatus.FAILED:
                log.info("%s: %s", goal.request.primitive.name, message)

    def _on_response(self, handle: int, future: Any) -> None:
        goal = self._runs[handle]
        assert isinstance(goal, _Goal)
        name = goal.binding.name
        if future.exception() is not None:
            self._end(goal, ExecutionStatus.FAILED, f"goal to {name} failed: {future.exception()}")
            return
        goal_handle = future.result()
        if not goal_handle.accepted:
            self._end(goal, ExecutionStatus.FAILED, f"goal rejected by {name}")
            return
        goal.goal_handle = goal_handle
        if goal.cancel_wanted or goal.outcome.done():
            # Cancelled or timed out before the server took it: the server stops it now.
            goal_handle.cancel_goal_async()
            return
        result = goal_handle.get_result_async()
        result.add_done_callback(lambda f: self._handoff(self._on_result, handle, f))

    def _outcome(self, goal: _Goal, result: Any) -> tuple[ExecutionStatus, str]:
        b = goal.binding

        def lookup(path: str) -> Any:
            return field_value(result, path)

        reason = ""
        if b.message is not None:
            try:
                reason = b.message.text(lookup(b.message.path))
            except KeyError:
                reason = ""
        try:
            ok = True if b.success is None else bool(b.success.evaluate(lookup))
        except (KeyError, TypeError) as exc:
            return ExecutionStatus.FAILED, f"{b.name}: the success rule cannot be read ({exc})"
        if ok:
            return ExecutionStatus.SUCCEEDED, ""
        rule = b.success.source if b.success is not None else ""
        return ExecutionStatus.FAILED, reason or f"{b.name}: {rule} is false"

    def _on_result(self, handle: int, future: Any) -> None:
        goal = self._runs[handle]
        assert isinstance(goal, _Goal)
        if goal.outcome.done():
            return
        name = goal.binding.name
        if future.exception() is not None:
            self._end(goal, ExecutionStatus.FAILED, f"no result from {name}: {future.exception()}")
            return
        response = future.result()
        if response.status == _STATUS_SUCCEEDED:
            self._end(goal, *self._outcome(goal, response.result))
        elif response.status == _STATUS_ABORTED:
            _, reason = self._outcome(goal, response.result)
            self._end(goal, ExecutionStatus.FAILED, f"aborted by {name}: {reason}")
        elif response.status == _STATUS_CANCELED and goal.cancel_wanted:
            self._end(goal, ExecutionStatus.CANCELLED, "cancelled")
        else:
            self._end(
                goal, ExecutionStatus.FAILED, f"{name} ended the goal (status {response.status})"
            )

    def _on_reply(self, handle: int, future: Any) -> None:
        goal = self._runs[handle]
        assert isinstance(goal, _Goal)
        if goal.outcome.done():
            return
        if future.exception() is not None:
            self._end(goal, ExecutionStatus.FAILED, f"{goal.binding.name}: {future.exception()}")
            return
        self._end(goal, *self._outcome(goal, future.result()))

    def _on_feedback(self, handle: int, feedback: Any) -> None:
        goal = self._runs[handle]
        assert isinstance(goal, _Goal)
        path = goal.binding.feedback
        now = time.monotonic()
        central = self._central
        if path is None or central is None or goal.outcome.done():
            return
        if (now - goal.last_progress) * central.time_scale < PROGRESS_INTERVAL:
            return
        try:
            value = field_value(feedback.feedback, path)
        except KeyError:
            return
        goal.last_progress = now
        central.emit(
            EventKind.PROGRESS,
            goal.request.task,
            step=goal.request.primitive.name,
            value=value if isinstance(value, int | float | str | bool) else str(value),
            server=goal.binding.name,
        )

    def _on_timeout(self, handle: int) -> None:
        goal = self._runs[handle]
        assert isinstance(goal, _Goal)
        if goal.outcome.done():
            return
        timeout = goal.binding.timeout
        self._end(
            goal, ExecutionStatus.FAILED, f"no result from {goal.binding.name} within {timeout:g} s"
        )
        self._stop(goal)

    def _stop(self, goal: _Goal) -> Any:
        """Ask the server to stop ``goal``; the cancel's future (None: nothing to wait for)."""
        goal.cancel_wanted = True
        if goal.goal_handle is not None:
            return goal.goal_handle.cancel_goal_async()
        if goal.call is not None:
            self._clients[goal.binding.key].remove_pending_request(goal.call)
        return None

    async def result(self, handle: int) -> ExecutionResult:
        """Wait for the outcome."""
        run = self._runs[handle]
        if isinstance(run, _Delegated):
            return await self.fallback.result(run.handle)
        return await asyncio.shield(run.outcome)

    async def cancel(self, handle: int) -> None:
        """Cancel: the action server is asked to stop, and while the robot is alive its answer
        is awaited a moment (the robot has stopped when the next plan starts)."""
        run = self._runs[handle]
        if isinstance(run, _Delegated):
            await self.fallback.cancel(run.handle)
            return
        if run.outcome.done():
            return
        pending = self._stop(run)
        # The outcome is set only after the wait: until then the task still holds the robot
        # lane, so nothing else is dispatched to the robot meanwhile.
        if pending is not None and self._loop is not None and self._alive():
            answered: asyncio.Future[None] = self._loop.create_future()

            def settle() -> None:
                if not answered.done():
                    answered.set_result(None)

            pending.add_done_callback(lambda _f: self._handoff(settle))
            try:
                await asyncio.wait_for(answered, CANCEL_WAIT)
            except TimeoutError:
                log.warning(
                    "%s did not answer the cancel of %s within %g s",
                    run.binding.name,
                    run.request.primitive.name,
                    CANCEL_WAIT,
                )
        self._end(run, ExecutionStatus.CANCELLED, "cancelled")

    def _alive(self) -> bool:
        """Whether the robot's heartbeats are recent (no liveness topic: assumed)."""
        live = self.bindings.liveness
        return live is None or time.monotonic() - self._last_beat <= live.deadline

    def status(self, handle: int) -> ExecutionStatus:
        """Poll."""
        run = self._runs[handle]
        if isinstance(run, _Delegated):
            return self.fallback.status(run.handle)
        return run.outcome.result().status if run.outcome.done() else ExecutionStatus.RUNNING

    def finish(self, handle: int) -> bool:
        """End a human action now (the fallback's)."""
        run = self._runs.get(handle)
        return isinstance(run, _Delegated) and self.fallback.finish(run.handle)


# --- a run --------------------------------------------------------------------------------------


@dataclass
class Ros2Run:
    """One run's ROS 2 side: the executor on a node of its own, and the run's configuration as
    the bindings change it.

    Attributes:
        executor: The executor (:meth:`Ros2Executor.attach` it to the central node).
        config: The run's configuration: of the scenario's scripted faults only those on
            primitives no binding runs (the others are the robot's), and the liveness topic's
            deadline among the watched nodes'.
        ros: The executor's ROS 2 node (its own: an action client's answers never wait for
            another node's callbacks).
        absent: The bound servers not available when the run was set up.
    """

    executor: Ros2Executor
    config: RunConfig
    ros: RosNode
    absent: list[str]

    def on_node(self, central: CentralNode) -> None:
        """Connect the executor to the run's central node (on its loop, before it runs)."""
        self.executor.attach(central)

    def close(self) -> None:
        """Leave the ROS graph."""
        self.ros.close()


def open_ros2_run(
    cell: Cell, config: RunConfig, bindings: Bindings, node_name: str = "hatp_executor"
) -> Ros2Run:
    """Set a run up to drive the bound primitives over ROS 2 (the fallback, the simulated cell,
    runs the others); waits up to the bindings' ``connect_timeout`` for the servers.

    Raises:
        ModelError: the run is not on the wall clock, or an interface the bindings name is
            wrong.
        RosUnavailable: rclpy is not installed.
    """
    from hatp.execution.runner import simulated_cell

    if not config.realtime:
        raise ModelError(Issue("a ROS 2 run is on the wall clock: use --realtime", field="--ros2"))
    own = tuple(f for f in config.scenario.faults if not _bound_fault(cell, bindings, f.primitive))
    config = replace(config, scenario=Scenario(config.scenario.commands, own))
    if bindings.liveness is not None:
        live = bindings.liveness
        config = replace(config, deadlines={**config.deadlines, live.role: live.deadline})
    ros = RosNode(node_name)  # one callback thread: every callback here only hands over
    try:
        executor = Ros2Executor(bindings, cell, simulated_cell(config, cell.crew), ros)
        absent = executor.wait_for_servers(bindings.connect_timeout)
    except BaseException:
        ros.close()
        raise
    if absent:
        log.warning("not available after %g s: %s", bindings.connect_timeout, ", ".join(absent))
    return Ros2Run(executor, config, ros, absent)


def run_over_ros2(
    cell: Cell,
    config: RunConfig,
    bindings_path: Path,
    listener: Callable[[Event], None] | None = None,
    *,
    node_name: str = "hatp_executor",
    on_absent: Callable[[list[str]], None] | None = None,
) -> RunResult:
    """Run ``cell`` on the wall clock with its robot primitives over ROS 2
    (:func:`open_ros2_run`: give the scenario's scripted faults of bound primitives to the
    robot, ``hatp node fake-robot --commands``).

    Raises:
        ModelError: the bindings file or an interface it names is wrong.
        RosUnavailable: rclpy is not installed.
    """
    from hatp.execution.runner import run_node

    run = open_ros2_run(cell, config, load_bindings(bindings_path, cell), node_name)
    try:
        if run.absent and on_absent is not None:
            on_absent(run.absent)
        return asyncio.run(run_node(cell, run.config, listener, run.on_node, run.executor))
    finally:
        run.close()


def _bound_fault(cell: Cell, bindings: Bindings, primitive: str) -> bool:
    action = primitive.split("(", 1)[0].strip()
    return bindings.binds(cell, action)
