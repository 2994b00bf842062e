"""``hatp node recogniser``: skeleton frames in, gestures out (recognition extra).

Frames arrive on ``hatp/<cell>/skeleton/<camera>``; each camera has its own streaming recogniser
(:mod:`hatp.recognition.stream`). A frame in another layout than the model's is retargeted
(:mod:`hatp.recognition.retarget`: MediaPipe's 33 landmarks into the model's 19 keypoints); a
frame that cannot be is dropped and logged once per layout. Gestures go out on
``hatp/<cell>/gesture`` and the node sends heartbeats as ``recogniser``.

With a ROS 2 topic (``hatp node recogniser CELL --ros2-topic /body_tracking_data``, the
``[ros2]`` extra) the node also takes ``visualization_msgs/MarkerArray`` body-tracking markers
(the Azure Kinect ROS driver's): each array becomes a ``k4abt32`` frame
(:mod:`hatp.recognition.markers`: hatp's axes, the body nearest the camera, malformed markers
dropped), retargeted like any other, on a stream of its own named after the topic. The
subscription is reliable, keep last :data:`MARKER_QUEUE`, volatile: the driver's publisher is
reliable, and on a loaded 2-core machine both a best-effort subscription and a reliable one 10
deep lost between a tenth and half of a 90 Hz stream of arrays (32 markers, ~8 kB each: rclpy
takes ~5 ms to deserialise one, and the spin thread stalls behind other processes), where 100
deep lost none. A best-effort publisher does not connect to a reliable subscription (ROS logs
the incompatible QoS): republish it reliable. The frames' times are their header stamps (the
node's ROS clock where a publisher leaves them zero).
"""

from __future__ import annotations

import asyncio
import logging
import re
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from hatp.errors import ModelError
from hatp.recognition.layouts import K4ABT32, get_layout
from hatp.recognition.markers import MARKER_ARRAY, MarkerReader
from hatp.recognition.model import GestureModel
from hatp.recognition.retarget import reorient, retarget, retarget_map
from hatp.recognition.stream import StreamConfig, StreamingRecogniser
from hatp.transport.bus import Bus, on_loop
from hatp.transport.heartbeat import PERIOD, beating
from hatp.transport.keys import CellKeys
from hatp.transport.messages import GestureEvent, Message, SkeletonFrame

if TYPE_CHECKING:
    from hatp.transport.ros2 import RosNode

log = logging.getLogger("hatp.nodes")

MARKER_QUEUE = 100
"""MarkerArrays the subscription holds while the spin thread is behind (3 s at 30 fps)."""
ROLE = "recogniser"
"""The heartbeat name of the recogniser node (what ``--watch recogniser=SECONDS`` watches)."""


class RecogniserNode:
    """Turns the skeleton streams on the bus into gesture events.

    Args:
        model: The gesture model.
        bus: The cell bus.
        keys: The cell's keys.
        config: Streaming tuning (default: the shipped model's).
    """

    def __init__(
        self, model: GestureModel, bus: Bus, keys: CellKeys, config: StreamConfig | None = None
    ) -> None:
        self.model = model
        self.bus = bus
        self.keys = keys
        self.config = config
        self.frames = 0
        self.dropped = 0
        self.gestures: list[GestureEvent] = []
        self.markers: dict[str, MarkerReader] = {}
        """ROS 2 topic -> the reader of its MarkerArrays (its stats: what it took, dropped)."""
        self._streams: dict[str, StreamingRecogniser] = {}
        self._maps: dict[str, tuple[tuple[int, ...], ...] | None] = {}
        self._several_logged: set[str] = set()
        self._problem_logged: set[str] = set()

    def _mapping(self, layout: str) -> tuple[tuple[int, ...], ...] | None:
        if layout not in self._maps:
            try:
                self._maps[layout] = retarget_map(get_layout(layout), self.model.layout)
            except ModelError as exc:
                log.warning("dropping frames in layout %r: %s", layout, exc)
                self._maps[layout] = None
        return self._maps[layout]

    def on_frame(self, key: str, message: Message) -> None:
        """Take one frame (on the node's loop)."""
        if not isinstance(message, SkeletonFrame):
            self.bus.drops.other_kind(key, message)
            return
        # A coordinate not seen travels as None: numpy makes it the NaN the recogniser expects.
        joints = np.asarray(message.joints, dtype=np.float32)
        self.take(message.camera, message.time, message.layout, joints, key)

    def on_markers(self, topic: str, message: Any, fallback: float) -> None:
        """Take one MarkerArray of a ROS 2 topic (on the node's loop); ``fallback``: the time
        of a frame whose stamp is zero."""
        reader = self.markers.setdefault(topic, MarkerReader())
        frame = reader.read(message, fallback)
        if frame is None:
            return
        if len(frame.bodies) > 1 and topic not in self._several_logged:
            self._several_logged.add(topic)
            log.info(
                "%s: several bodies (%s): the one nearest the camera is taken (body %d)",
                topic,
                ", ".join(map(str, frame.bodies)),
                frame.body,
            )
        self.take(topic, frame.time, K4ABT32.name, frame.joints, topic)

    def take(
        self, camera: str, time: float, layout: str, joints: NDArray[np.float32], where: str
    ) -> None:
        """Recognise one frame of ``camera``'s stream (retargeted from ``layout`` to the
        model's); ``where`` it came from is named when it is dropped."""
        if layout != self.model.layout.name:
            mapping = self._mapping(layout)
            if mapping is None or joints.shape != (len(get_layout(layout).joints), 3):
                self.dropped += 1
                return
            joints = reorient(retarget(joints, mapping), get_layout(layout), self.model.layout)
        stream = self._streams.get(camera)
        if stream is None:
            stream = self._streams[camera] = StreamingRecogniser(self.model, self.config)
        try:
            events = stream.push(time, joints)
        except ModelError as exc:
            self.dropped += 1
            self.bus.drops.drop(f"a frame the recogniser cannot use on {where}", str(exc))
            return
        self.frames += 1
        if (
            camera not in self._problem_logged
            and stream.skipped
            and stream.skipped * stream.config.hop_s >= 2 * stream.window_s
        ):
            # Said once per stream, after two windows' worth of skipped classifications.
            problem = stream.problem()
            if problem is not None:
                self._problem_logged.add(camera)
                log.warning("%s: no gesture can be recognised yet: %s", where, problem)
        for e in events:
            gesture = GestureEvent(e.time, e.label, e.confidence, ROLE)
            self.gestures.append(gesture)
            self.bus.publish(self.keys.gesture, gesture)


def ros_node_name(cell: str) -> str:
    """The recogniser's name on the ROS graph: ``hatp_<cell>_recogniser`` (what a ROS name
    may not hold as ``_``)."""
    return re.sub(r"[^A-Za-z0-9_]", "_", f"hatp_{cell}_recogniser")


async def run_recogniser(
    node: RecogniserNode,
    stop: asyncio.Event,
    period: float = PERIOD,
    ros2_topic: str | None = None,
) -> RecogniserNode:
    """Recognise until ``stop`` is set; with ``ros2_topic``, also the MarkerArrays on it.

    Raises:
        RosUnavailable: ``ros2_topic`` without rclpy or visualization_msgs.
    """
    loop = asyncio.get_running_loop()
    sub = node.bus.subscribe(node.keys.skeleton(), on_loop(loop, node.on_frame))
    ros = None
    try:
        if ros2_topic is not None:
            ros = _subscribe_markers(node, ros2_topic, loop)
        async with beating(node.bus, node.keys, ROLE, period):
            await stop.wait()
    finally:
        if ros is not None:
            ros.close()
        sub.close()
    return node


def _subscribe_markers(
    node: RecogniserNode, topic: str, loop: asyncio.AbstractEventLoop
) -> RosNode:
    """A ROS 2 node of its own whose subscription hands every MarkerArray to the loop."""
    from hatp.transport.ros2 import RosNode, import_interface

    marker_array = import_interface(MARKER_ARRAY)
    ros = RosNode(ros_node_name(node.keys.cell))
    try:
        clock = ros.node.get_clock()
        node.markers[topic] = MarkerReader()

        def on_message(message: Any) -> None:
            # On the ROS spin thread: the frame is read and recognised on the node's loop.
            now = clock.now().nanoseconds * 1e-9
            loop.call_soon_threadsafe(node.on_markers, topic, message, now)

        # A depth alone is ROS's default profile at that depth: reliable, keep last, volatile.
        ros.node.create_subscription(marker_array, topic, on_message, MARKER_QUEUE)
    except BaseException:
        ros.close()
        raise
    return ros
