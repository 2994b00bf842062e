"""A fake robot on ROS 2: the cell's robot primitives as actions and services, for the tests and
``make ros2-demo`` (``hatp node fake-robot CELL``, its own process).

For every executor binding name of a primitive the robot may do (``actions.yaml``) it serves
``<namespace>/<binding>``: a ``test_msgs/action/NestedMessage`` action, or for the bindings in
``services`` a ``test_msgs/srv/BasicTypes`` service. No installed ROS 2 package has an action
whose goal carries a string; NestedMessage's goal carries numbers, so the goal names the
primitive by its number among the cell's ground primitives (``{primitive_id}``, the same in every
process that reads the cell) and its nominal duration (``float64_value``, seconds). The result
says whether it worked (``bool_value``) and why not (``int32_value``: :data:`CODES`); the feedback
is the fraction done. The service carries the primitive's name as text and answers with
``bool_value`` and the reason as ``string_value``. ``examples/draping/ros2.yaml`` binds them.

A primitive takes its nominal duration times ``durations_scale`` (0.02 for a run at
``--speed 50``), with no random spread, so a run is repeatable. Faults as the simulated cell
draws them, in the same order (:class:`~hatp.execution.sim.Faults`: ``grasp``, ``detect``,
``timeout`` for a goal never answered; seeded), plus scripted ones: a scenario's faults (the
``piece-detection`` finds nothing, the grasp fails, any other primitive fails), goals to reject
and goals never to answer. Sensors: ``ply_detected``, ``ply_not_found`` and ``grasp_lost``
(``std_msgs/msg/String``, the ply) are published before the result. A ``std_msgs/msg/Header`` on
``alive`` at :data:`HEARTBEAT_HZ` says the robot is alive. Each goal's fate is printed as a line
(``cancel move(ply3, home, table)``), which the tests read.
"""

from __future__ import annotations

import importlib
import random
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TextIO

from hatp.execution.sim import Faults, ScriptedFault
from hatp.model.bindings import primitive_ids
from hatp.model.cell import Cell
from hatp.transport.ros2 import RosNode, import_interface

ACTION_TYPE = "test_msgs/action/NestedMessage"
"""The type of every action the fake robot serves."""
SERVICE_TYPE = "test_msgs/srv/BasicTypes"
"""The type of every service it serves."""
HEARTBEAT_HZ = 20.0
"""Heartbeats per second on ``alive``."""
CODES = {0: "", 1: "ply not found", 2: "grasp failed", 3: "scripted fault"}
"""Result codes (``int32_value``) and the reasons they stand for, the simulated cell's words."""
_TICK = 0.01  # seconds between two looks at a running goal's cancel flag


@dataclass(frozen=True)
class FakeRobotConfig:
    """How the fake robot behaves.

    Attributes:
        namespace: Where its servers and topics live.
        durations_scale: Wall-clock seconds per nominal second.
        faults: Random faults (``grasp``, ``detect``, ``timeout``), seeded by ``seed``.
        seed: Seed of the random faults.
        scripted: Primitive instances that fail their first ``times`` times.
        reject: Primitive instances whose goal is rejected (once per mention).
        hang: Primitive instances never answered (once per mention) until cancelled.
        services: Binding names served as services instead of actions.
    """

    namespace: str = "/fake_robot"
    durations_scale: float = 1.0
    faults: Faults = field(default_factory=Faults)
    seed: int = 0
    scripted: tuple[ScriptedFault, ...] = ()
    reject: tuple[str, ...] = ()
    hang: tuple[str, ...] = ()
    services: frozenset[str] = frozenset({"gripper"})


@dataclass(frozen=True)
class _Fate:
    ok: bool
    code: int
    hang: bool
    sensor: tuple[str, str] | None  # (topic, ply)


class FakeRobot:
    """Serves ``cell``'s robot primitives on ``ros`` until the node closes.

    Args:
        cell: The cell.
        config: Durations and faults.
        ros: The ROS 2 node to serve on.
        out: Where each goal's fate is printed.
    """

    def __init__(
        self, cell: Cell, config: FakeRobotConfig, ros: RosNode, out: TextIO = sys.stdout
    ) -> None:
        action = importlib.import_module("rclpy.action")
        groups = importlib.import_module("rclpy.callback_groups")
        self.cell = cell
        self.config = config
        self.ros = ros
        self.out = out
        self._lock = threading.Lock()
        self._rng = random.Random(config.seed)
        self._scripted = {f.primitive: f.times for f in config.scripted}
        self._reject = _counts(config.reject)
        self._hang = _counts(config.hang)
        self._names = {k: name for name, k in primitive_ids(cell).items()}
        self._action_type = import_interface(ACTION_TYPE, "action")
        self._service_type = import_interface(SERVICE_TYPE, "service")
        string = import_interface("std_msgs/msg/String", "message")
        header = import_interface("std_msgs/msg/Header", "message")
        ns = config.namespace.rstrip("/")
        node = ros.node
        # Goals run side by side (and the heartbeat with them) on the node's threads.
        group = groups.ReentrantCallbackGroup()
        self.servers: list[str] = []
        for name in sorted(_robot_bindings(cell)):
            path = f"{ns}/{name}"
            if name in config.services:
                node.create_service(
                    self._service_type, path, self._serve_call, callback_group=group
                )
            else:
                action.ActionServer(
                    node,
                    self._action_type,
                    path,
                    self._execute,
                    goal_callback=self._on_goal,
                    cancel_callback=self._on_cancel,
                    callback_group=group,
                )
            self.servers.append(path)
        self._sensors = {
            topic: node.create_publisher(string, f"{ns}/{topic}", 10)
            for topic in ("ply_detected", "ply_not_found", "grasp_lost")
        }
        self._string = string
        alive = node.create_publisher(header, f"{ns}/alive", 10)
        clock = node.get_clock()

        def beat() -> None:
            alive.publish(header(frame_id="fake_robot", stamp=clock.now().to_msg()))

        node.create_timer(1.0 / HEARTBEAT_HZ, beat, callback_group=group)

    def say(self, line: str) -> None:
        """Print one line about a goal."""
        with self._lock:
            print(f"fake-robot: {line}", file=self.out, flush=True)

    # --- fates, as the simulated cell draws them --------------------------------------------

    def _take(self, counts: dict[str, int], name: str) -> bool:
        if counts.get(name, 0) > 0:
            counts[name] -= 1
            return True
        return False

    def _fate(self, name: str, action: str, args: tuple[str, ...]) -> _Fate:
        faults = self.config.faults
        with self._lock:
            hang = self._take(self._hang, name) or self._rng.random() < faults.timeout
            scripted = self._take(self._scripted, name)
            ply = args[0] if args else ""
            if action == "piece-detection":
                if scripted or self._rng.random() < faults.detect:
                    return _Fate(False, 1, hang, ("ply_not_found", ply))
                return _Fate(True, 0, hang, ("ply_detected", ply))
            if action == "gripper-activation" and (scripted or self._rng.random() < faults.grasp):
                return _Fate(False, 2, hang, ("grasp_lost", ply))
            return _Fate(not scripted, 3 if scripted else 0, hang, None)

    def _publish(self, fate: _Fate) -> None:
        if fate.sensor is not None:
            topic, ply = fate.sensor
            self._sensors[topic].publish(self._string(data=ply))

    def _wait(self, seconds: float, cancelled: Callable[[], bool]) -> bool:
        """Sleep ``seconds`` (forever when negative); whether ``cancelled()`` cut it short."""
        end = time.monotonic() + seconds
        while seconds < 0 or time.monotonic() < end:
            if cancelled() or self.ros.closed:
                return True
            time.sleep(_TICK)
        return False

    # --- actions ----------------------------------------------------------------------------

    def _goal_name(self, goal: Any) -> str | None:
        return self._names.get(int(goal.nested_field.int32_value))

    def _on_goal(self, goal: Any) -> Any:
        action = importlib.import_module("rclpy.action")
        name = self._goal_name(goal)
        if name is None:
            self.say(f"reject unknown primitive number {goal.nested_field.int32_value}")
            return action.GoalResponse.REJECT
        with self._lock:
            rejected = self._take(self._reject, name)
        if rejected:
            self.say(f"reject {name}")
            return action.GoalResponse.REJECT
        self.say(f"accept {name}")
        return action.GoalResponse.ACCEPT

    def _on_cancel(self, goal_handle: Any) -> Any:
        action = importlib.import_module("rclpy.action")
        self.say(f"cancel {self._goal_name(goal_handle.request)}")
        return action.CancelResponse.ACCEPT

    def _execute(self, goal_handle: Any) -> Any:
        goal = goal_handle.request
        name = self._goal_name(goal)
        assert name is not None  # refused by _on_goal
        ref = self.cell.ground_primitive(_ref(name))
        fate = self._fate(name, ref.action, ref.args)
        duration = max(0.0, float(goal.nested_field.float64_value)) * self.config.durations_scale
        result = self._action_type.Result()
        feedback = self._action_type.Feedback()
        if fate.hang:
            self.say(f"hang {name}")
        start = time.monotonic()

        def cancelled() -> bool:
            if goal_handle.is_cancel_requested:
                return True
            if duration > 0:
                feedback.nested_field.float64_value = min(
                    1.0, (time.monotonic() - start) / duration
                )
                goal_handle.publish_feedback(feedback)
            return False

        if self._wait(-1.0 if fate.hang else duration, cancelled):
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
                self.say(f"cancelled {name}")
            else:
                goal_handle.abort()
            return result
        self._publish(fate)
        result.nested_field.bool_value = fate.ok
        result.nested_field.int32_value = fate.code
        goal_handle.succeed()
        self.say(f"{'done' if fate.ok else 'failed'} {name}{_why(fate)}")
        return result

    # --- services ---------------------------------------------------------------------------

    def _serve_call(self, request: Any, response: Any) -> Any:
        name = request.string_value
        try:
            ref = self.cell.ground_primitive(_ref(name))
        except Exception as exc:  # a request naming no primitive of the cell is answered
            response.bool_value, response.string_value = False, f"unknown primitive: {exc}"
            return response
        with self._lock:
            rejected = self._take(self._reject, name)
        if rejected:
            self.say(f"reject {name}")
            response.bool_value, response.string_value = False, "rejected"
            return response
        fate = self._fate(name, ref.action, ref.args)
        self.say(f"{'hang' if fate.hang else 'call'} {name}")
        duration = max(0.0, float(request.float64_value)) * self.config.durations_scale
        if self._wait(-1.0 if fate.hang else duration, lambda: False):
            return response
        self._publish(fate)
        response.bool_value, response.string_value = fate.ok, CODES[fate.code]
        self.say(f"{'done' if fate.ok else 'failed'} {name}{_why(fate)}")
        return response


def _why(fate: _Fate) -> str:
    return f" ({CODES[fate.code]})" if fate.code else ""


def _ref(name: str) -> Any:
    from hatp.model.refs import parse_ref

    ref = parse_ref(name)
    if ref is None:
        raise ValueError(f"{name!r} is not a primitive instance")
    return ref


def _counts(names: tuple[str, ...]) -> dict[str, int]:
    out: dict[str, int] = {}
    for n in names:
        out[n] = out.get(n, 0) + 1
    return out


def _robot_bindings(cell: Cell) -> set[str]:
    """The executor binding names of the primitives a robot may do."""
    return {
        p.executor.name
        for p in cell.library.primitives.values()
        if any(cell.crew.robotic(m) for m in p.costs)
    }
