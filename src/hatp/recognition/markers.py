"""Body-tracking markers -> skeleton frames: ``visualization_msgs/MarkerArray`` as the Azure Kinect
ROS driver publishes it on ``body_tracking_data``, into ``k4abt32`` frames.

The driver sends one MarkerArray per depth frame: one SPHERE marker per joint of every tracked
body, ``id = body id x 100 + joint index`` (the joint's ``k4abt_joint_id_t``, the order of
:data:`~hatp.recognition.layouts.K4ABT32`), ``pose.position`` in metres in the depth camera's
optical frame (x right, y down, z away from the camera), ``header.stamp`` the capture time. An
array without markers means nobody is tracked.

:class:`MarkerReader` reads only those fields, by attribute, so rclpy messages (the recogniser
node's subscription) and rosbags-deserialised ones (``hatp import-bag``) go through the same
code. Each array gives at most one frame (hatp's streams are one person's):

- joints are turned into hatp's axes (y up; :func:`hatp.recognition.retarget.from_optical`);
- with several bodies, the one nearest the camera is taken (the distance of its pelvis, or of
  the mean of its joints where the pelvis is missing, from the camera); the body taken stays
  until another is nearer by more than ``switch_margin_m``, so that two people at about the
  same distance do not make a stream that jumps between them every frame;
- malformed markers are dropped and counted: an id that names no K4ABT joint, a DELETE or
  DELETEALL action (no position), a position that is not finite or beyond
  :data:`~hatp.recognition.data.MAX_COORDINATE` (millimetres, not metres), a joint given twice,
  or a marker without the fields above; a body with fewer than :data:`MIN_BODY_JOINTS` joints
  left is dropped whole (a stray marker id is not a person, and must not become the nearest);
- the frame's time is its body's header stamp, seconds (the latest of its markers'); a zero
  stamp (a publisher that sets none) takes the ``fallback`` time given (the bag's log time,
  the receive time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hatp.recognition.data import MAX_COORDINATE, FloatArray
from hatp.recognition.layouts import K4ABT32
from hatp.recognition.retarget import from_optical

ID_STRIDE = 100
"""Marker id = body id x ID_STRIDE + joint index (the Azure Kinect ROS driver's rule)."""
MIN_BODY_JOINTS = 8
"""Fewest valid joints a body needs to count as one (the driver always sends all 32)."""
SWITCH_MARGIN_M = 0.3
"""How much nearer (metres) another body must be before the stream switches to it."""
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
"""The message type read."""
_ADD, _MODIFY = 0, 1
_PELVIS = K4ABT32.index("pelvis")


@dataclass(frozen=True)
class MarkerFrame:
    """One skeleton frame from one MarkerArray.

    Attributes:
        time: The body's header stamp, seconds (or the fallback time).
        joints: ``(32, 3)`` ``k4abt32`` joints, metres, hatp's axes (y up), NaN where missing.
        body: The body id taken.
        bodies: Every body id in the array (several: ``body`` was the nearest the camera).
    """

    time: float
    joints: FloatArray
    body: int
    bodies: tuple[int, ...]


@dataclass
class MarkerStats:
    """What a :class:`MarkerReader` has seen so far.

    Attributes:
        messages: Arrays read.
        frames: Frames made.
        empty: Arrays with no body (nobody tracked).
        dropped_markers: Malformed markers dropped (module docstring: which).
        dropped_bodies: Bodies with too few valid joints dropped.
        several_bodies: Frames made from an array with more than one body.
        bodies: Every body id seen.
        taken: Every body id a frame was made from.
    """

    messages: int = 0
    frames: int = 0
    empty: int = 0
    dropped_markers: int = 0
    dropped_bodies: int = 0
    several_bodies: int = 0
    bodies: set[int] = field(default_factory=set)
    taken: set[int] = field(default_factory=set)

    def describe(self) -> str:
        """One line: frames, bodies, what was dropped (for the command's output)."""
        parts = [f"{self.frames} frames from {self.messages} MarkerArrays"]
        if self.empty:
            parts.append(f"{self.empty} without a body")
        if self.bodies:
            parts.append("bodies " + ", ".join(str(b) for b in sorted(self.bodies)))
        if self.several_bodies:
            taken = ", ".join(str(b) for b in sorted(self.taken))
            parts.append(
                f"{self.several_bodies} frames with several bodies: the nearest the camera "
                f"taken (body {taken})"
            )
        if self.dropped_markers:
            parts.append(f"{self.dropped_markers} malformed markers dropped")
        if self.dropped_bodies:
            parts.append(
                f"{self.dropped_bodies} bodies with under {MIN_BODY_JOINTS} joints dropped"
            )
        return "; ".join(parts)


def _stamp(header: Any) -> float:
    stamp = header.stamp
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def _distance(joints: FloatArray) -> float:
    """Distance of a body from the camera (the optical frame's origin)."""
    if np.isfinite(joints[_PELVIS]).all():
        return float(np.linalg.norm(joints[_PELVIS]))
    seen = np.isfinite(joints).all(axis=1)
    return float(np.linalg.norm(joints[seen].mean(axis=0)))


class MarkerReader:
    """MarkerArrays in, ``k4abt32`` frames out (module docstring: the rules), one stream.

    Args:
        switch_margin_m: How much nearer another body must be to be switched to.
    """

    def __init__(self, switch_margin_m: float = SWITCH_MARGIN_M) -> None:
        self.switch_margin_m = switch_margin_m
        self.stats = MarkerStats()
        self._body: int | None = None

    def _bodies(self, message: Any) -> dict[int, tuple[float, FloatArray]]:
        """Body id -> (stamp, optical-frame joints) of the valid markers of one array."""
        stamps: dict[int, float] = {}
        joints: dict[int, FloatArray] = {}
        try:
            markers = list(message.markers)
        except (AttributeError, TypeError):
            self.stats.dropped_markers += 1
            return {}
        v = K4ABT32.num_joints
        for marker in markers:
            try:
                marker_id = int(marker.id)
                action = int(marker.action)
                p = marker.pose.position
                xyz = (float(p.x), float(p.y), float(p.z))
                stamp = _stamp(marker.header)
            except (AttributeError, TypeError, ValueError, OverflowError):
                self.stats.dropped_markers += 1
                continue
            body, joint = divmod(marker_id, ID_STRIDE)
            if (
                marker_id < 0
                or joint >= v
                or action not in (_ADD, _MODIFY)
                or not all(math.isfinite(c) and abs(c) <= MAX_COORDINATE for c in xyz)
            ):
                self.stats.dropped_markers += 1
                continue
            frame = joints.get(body)
            if frame is None:
                frame = joints[body] = np.full((v, 3), np.nan, dtype=np.float32)
            if np.isfinite(frame[joint]).all():
                self.stats.dropped_markers += 1
                continue
            frame[joint] = xyz
            stamps[body] = max(stamps.get(body, 0.0), stamp)
        out: dict[int, tuple[float, FloatArray]] = {}
        for body, frame in joints.items():
            if int(np.isfinite(frame).all(axis=1).sum()) < MIN_BODY_JOINTS:
                self.stats.dropped_bodies += 1
            else:
                out[body] = (stamps[body], frame)
        return out

    def read(self, message: Any, fallback: float | None = None) -> MarkerFrame | None:
        """The frame of one MarkerArray; None when it holds no (valid) body.

        Args:
            message: A ``visualization_msgs/msg/MarkerArray`` (rclpy or rosbags).
            fallback: The time of a body whose stamp is zero (None: zero stays).
        """
        self.stats.messages += 1
        bodies = self._bodies(message)
        if not bodies:
            self.stats.empty += 1
            return None
        distance = {b: _distance(j) for b, (_, j) in bodies.items()}
        nearest = min(distance, key=lambda b: (distance[b], b))
        body = nearest
        if (
            self._body in distance
            and distance[self._body] <= distance[nearest] + self.switch_margin_m
        ):
            body = self._body
        self._body = body
        stamp, joints = bodies[body]
        if stamp == 0.0 and fallback is not None:
            stamp = fallback
        self.stats.frames += 1
        self.stats.bodies.update(bodies)
        self.stats.taken.add(body)
        if len(bodies) > 1:
            self.stats.several_bodies += 1
        return MarkerFrame(stamp, from_optical(joints), body, tuple(sorted(bodies)))
