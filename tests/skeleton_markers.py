"""Test helpers: ``k4abt32`` skeletons made from the shipped coco19 stream, and the markers the
Azure Kinect ROS driver would publish for them (rows any message library can be built from)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hatp.recognition.layouts import COCO19, K4ABT32
from hatp.recognition.retarget import to_optical
from hatp.recognition.stream import Recording, load_recording
from tests.conftest import EXAMPLES

STREAM = EXAMPLES / "draping" / "skeletons" / "synthetic_stream.npz"
EPOCH = 1_765_800_000.0
"""Where the test recordings' stamps start: the epoch clock a camera driver stamps with."""

Rows = list[tuple[int, float, float, float]]
"""One marker per row: (id, x, y, z) in the optical frame."""


def _unit(v: NDArray[np.float32]) -> NDArray[np.float32]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def k4abt_from_coco19(coco: NDArray[np.float32]) -> NDArray[np.float32]:
    """``(T, 19, 3)`` coco19 joints -> ``(T, 32, 3)`` k4abt32 ones: the 19 joints both have as
    they are, the others placed where a body tracker puts them (spine between pelvis and neck,
    hands along the forearm, feet ahead of the ankles, head between the ears)."""
    out = np.full((len(coco), K4ABT32.num_joints, 3), np.nan, dtype=np.float32)
    for name in COCO19.joints:
        out[:, K4ABT32.index(name)] = coco[:, COCO19.index(name)]

    def j(name: str) -> NDArray[np.float32]:
        return coco[:, COCO19.index(name)]

    def put(name: str, value: NDArray[np.floating]) -> None:
        out[:, K4ABT32.index(name)] = value

    pelvis, neck = j("pelvis"), j("neck")
    put("spine_navel", pelvis + (neck - pelvis) / 3)
    put("spine_chest", pelvis + 2 * (neck - pelvis) / 3)
    put("head", (j("l_ear") + j("r_ear")) / 2)
    for side in "lr":
        wrist, elbow = j(f"{side}_wrist"), j(f"{side}_elbow")
        forearm = _unit(wrist - elbow)
        put(f"{side}_clavicle", (neck + j(f"{side}_shoulder")) / 2)
        put(f"{side}_hand", wrist + 0.08 * forearm)
        put(f"{side}_hand_tip", wrist + 0.16 * forearm)
        put(f"{side}_thumb", wrist + 0.06 * forearm + np.array([0.0, 0.03, 0.0]))
        put(f"{side}_foot", j(f"{side}_ankle") + np.array([0.0, -0.05, -0.12]))
    return out


def k4abt_recording(frames: int | None = None) -> Recording:
    """The shipped stream (its first ``frames``) as k4abt32, hatp's axes, seconds from 0."""
    rec = load_recording(STREAM)
    n = frames or len(rec.times)
    return Recording(
        rec.times[:n] - rec.times[0], k4abt_from_coco19(rec.joints[:n]), "k4abt32", rec.segments
    )


def marker_rows(joints: NDArray[np.float32], body: int) -> Rows:
    """The driver's markers of one body: ``id = body x 100 + joint``, metres, optical frame;
    a missing joint sends no marker."""
    optical = to_optical(joints)
    return [
        (body * 100 + k, float(x), float(y), float(z))
        for k, (x, y, z) in enumerate(optical)
        if np.isfinite(optical[k]).all()
    ]


def stamp_of(seconds: float) -> tuple[int, int]:
    """(sec, nanosec) of a stamp."""
    sec = int(np.floor(seconds))
    return sec, round((seconds - sec) * 1e9) % 1_000_000_000


def rosbags_array(typestore: Any, rows: Rows, seconds: float, action: int = 0) -> Any:
    """A rosbags ``visualization_msgs/msg/MarkerArray`` of ``rows`` stamped ``seconds``."""
    t = typestore.types
    sec, nanosec = stamp_of(seconds)
    header = t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
        frame_id="depth_camera_link",
    )
    color = t["std_msgs/msg/ColorRGBA"](r=0.0, g=1.0, b=0.0, a=1.0)
    markers = []
    for marker_id, x, y, z in rows:
        pose = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=x, y=y, z=z),
            orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        )
        markers.append(
            t["visualization_msgs/msg/Marker"](
                header=header,
                ns="",
                id=marker_id,
                type=2,
                action=action,
                pose=pose,
                scale=t["geometry_msgs/msg/Vector3"](x=0.05, y=0.05, z=0.05),
                color=color,
                lifetime=t["builtin_interfaces/msg/Duration"](sec=0, nanosec=250_000_000),
                frame_locked=False,
                points=[],
                colors=[],
                texture_resource="",
                texture=t["sensor_msgs/msg/CompressedImage"](
                    header=header, format="", data=np.zeros(0, dtype=np.uint8)
                ),
                uv_coordinates=[],
                text="",
                mesh_resource="",
                mesh_file=t["visualization_msgs/msg/MeshFile"](
                    filename="", data=np.zeros(0, dtype=np.uint8)
                ),
                mesh_use_embedded_materials=False,
            )
        )
    return t["visualization_msgs/msg/MarkerArray"](markers=markers)


def driver_arrays(
    recording: Recording, make: Callable[[Rows, float], Any], body: int = 1
) -> Iterator[tuple[float, Any]]:
    """(stamp, MarkerArray) of every frame of a k4abt32 recording, stamped from :data:`EPOCH`."""
    for t, joints in recording.frames():
        yield EPOCH + t, make(marker_rows(joints, body), EPOCH + t)
