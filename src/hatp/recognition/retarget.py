"""Retargeting between skeleton layouts: a pose estimator's joints into the layout a gesture
model was trained on (MediaPipe's 33 landmarks into the 19 keypoints of the shipped model).

A target joint is taken by name from the source layout where it has one; the joints some
estimators lack are the mean of others (a neck between the shoulders, a pelvis between the
hips). Whatever cannot be made either way is an error naming the joints.

Axes. hatp's skeletons have the layout's ``vertical`` axis (y for every built-in layout) pointing
up, with the camera looking along +z: a person facing the camera has their left side at -x (the
synthetic training puppet, the Kinect v1, the pose node's MediaPipe frames). Depth cameras and
their ROS drivers give points in the camera's *optical* frame instead: x to the image's right,
y down, z away from the camera (the Azure Kinect Body Tracking SDK, and the Azure Kinect ROS
driver's ``body_tracking_data`` markers in ``depth_camera_link``). :func:`from_optical` turns
such points half a turn about the optical axis, ``(x, y, z) -> (-x, -y, z)``: y points up, z
still away from the camera, and the frame stays right-handed. Flipping y alone would mirror the
body (a left arm where the right belongs), which no retargeting could undo. The half turn is its
own inverse (:func:`to_optical` is the same map, named for the reader).
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from hatp.errors import Issue, ModelError
from hatp.recognition.layouts import Layout, get_layout

if TYPE_CHECKING:
    from hatp.recognition.stream import Recording

DERIVED: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "neck": ("l_shoulder", "r_shoulder"),
        "shoulder_centre": ("l_shoulder", "r_shoulder"),
        "pelvis": ("l_hip", "r_hip"),
        "hip_centre": ("l_hip", "r_hip"),
        "spine": ("l_shoulder", "r_shoulder", "l_hip", "r_hip"),
        "head": ("l_ear", "r_ear"),
        "l_hand": ("l_index", "l_pinky"),
        "r_hand": ("r_index", "r_pinky"),
        "l_foot": ("l_foot_index",),
        "r_foot": ("r_foot_index",),
        "l_hand_tip": ("l_index",),
        "r_hand_tip": ("r_index",),
    }
)
"""Joint -> the source joints whose mean stands in for it, where the source lacks it."""


def retarget_map(source: Layout, target: Layout) -> tuple[tuple[int, ...], ...]:
    """For each joint of ``target``, the indices in ``source`` whose mean gives it.

    Raises:
        ModelError: some target joints can be neither found nor derived (named).
    """
    out: list[tuple[int, ...]] = []
    missing: list[str] = []
    for joint in target.joints:
        if joint in source.joints:
            out.append((source.index(joint),))
        elif joint in DERIVED and all(j in source.joints for j in DERIVED[joint]):
            out.append(tuple(source.index(j) for j in DERIVED[joint]))
        else:
            missing.append(joint)
    if missing:
        raise ModelError(
            Issue(
                f"layout {source.name!r} cannot give {target.name!r}'s " + ", ".join(missing),
                field="layout",
            )
        )
    return tuple(out)


def retarget(
    joints: NDArray[np.floating], mapping: tuple[tuple[int, ...], ...]
) -> NDArray[np.float32]:
    """Joints ``(..., V_source, 3)`` -> ``(..., V_target, 3)`` by :func:`retarget_map`'s rows
    (a missing source joint, NaN, makes the joints derived from it missing too)."""
    return np.stack([joints[..., list(rows), :].mean(axis=-2) for rows in mapping], axis=-2).astype(
        np.float32
    )


def from_optical(points: NDArray[np.floating]) -> NDArray[np.float32]:
    """Points ``(..., 3)`` in a camera's optical frame (y down) -> hatp's axes (y up), by the
    half turn about the optical axis of the module docstring."""
    out = np.asarray(points, dtype=np.float32).copy()
    out[..., :2] *= -1.0
    return out


to_optical = from_optical
"""hatp's axes -> a camera's optical frame: the same half turn (it is its own inverse)."""


def retarget_recording(recording: Recording, target: Layout) -> Recording:
    """A recorded stream in ``target``'s layout (the same recording when it already is).

    Raises:
        ModelError: the recording's layout is unknown or cannot give ``target``'s joints.
    """
    # Here, not at the top: the rest of this module works without torch (stream.py needs it).
    from hatp.recognition.stream import Recording

    if recording.layout == target.name:
        return recording
    source = get_layout(recording.layout)
    joints = reorient(retarget(recording.joints, retarget_map(source, target)), source, target)
    return Recording(recording.times, joints, target.name, recording.segments)


def reorient(points: NDArray[np.float32], source: Layout, target: Layout) -> NDArray[np.float32]:
    """Points retargeted from ``source`` turned into ``target``'s orientation: half a turn where
    one's vertical axis points down and the other's up (:meth:`Layout.upright`)."""
    return target.upright(source.upright(points))
