"""The pose node: a camera or a video file -> 3D skeletons (MediaPipe Pose) on the cell bus.

MediaPipe 0.10.21 needs ``numpy<2`` and ``protobuf<5``, which the main environment cannot have
(OR-Tools >= 9.10 needs protobuf 5 or later), so the node runs from its own environment,
``.venv-pose`` (``make pose-env``)::

    .venv-pose/bin/python -m hatp.nodes.pose --source video.mp4 --connect tcp/127.0.0.1:7447 \\
        --cell draping [--camera cam0] [--max-frames N] [--print]

It uses MediaPipe's legacy Pose solution with ``model_complexity=1``, the one landmark model the
wheel ships (``pose_landmark_full.tflite``): the lite and heavy models would be downloaded on first
use, so the node refuses them rather than touch the network.

Every frame with a person becomes a :class:`~hatp.transport.messages.SkeletonFrame` on
``hatp/<cell>/skeleton/<camera>``: MediaPipe's 33 *world* landmarks (metres, origin between the
hips) in the ``mediapipe33`` layout's order. The node also sends its heartbeat on
``hatp/<cell>/heartbeat/pose``.

Axes. MediaPipe's world frame is the camera's: x to the image's right, y down, z away from the
camera. The node turns it half a turn about the optical axis, ``(x, y, z) -> (-x, -y, z)``: y
points up, z still points away from the camera, and the frame stays right-handed. Flipping y alone
would mirror the skeleton (a left arm on the side where a right arm belongs), which the recogniser
could not undo; the half turn gives the convention of the synthetic training puppet and of the
Kinect (camera looking along +z, y up, a person facing the camera has its left side at -x).

Visibility. MediaPipe estimates every landmark, occluded or out-of-frame ones too, with a
visibility in [0, 1]. A landmark less visible than ``min_visibility`` is published as missing
(``null`` on the wire, NaN once the recogniser has it), the rest of the frame as seen: the
recogniser classifies a window from the joints it has (per-joint coverage), and was trained with
body parts hidden (occlusion augmentation), so one occluded wrist costs that wrist, not the frame.
A frame is dropped whole only when it has no person, or when fewer than ``min_key_joints`` of the
key joints (shoulders, elbows, wrists: the joints the draping gestures are made with) are seen:
with less than half of them (default 3 of 6) no arm gesture can be told apart. The hips are
never hidden: MediaPipe's world frame has its origin between them, so their estimates hold
whatever their visibility, and they give the body centre that preprocessing subtracts (the
``coco19`` pelvis of the shipped model is their mean); a person behind a table loses the knees
down, as occlusion augmentation hides them. The node counts
frames read, published, published with some joints hidden, without a person and dropped, logs
the counts when it ends, and each dropped frame at debug level (``-v``).

Time stamps: a video file's frames are stamped ``index / fps`` (the video's own clock, so a file
gives the same stream however fast it is processed); a camera's are stamped ``time.time()``.

Only this module's :func:`run_pose` and :func:`main` need OpenCV and MediaPipe, and they import
them when called: the conversion (:func:`landmarks_to_joints`, :func:`hidden_joints`,
:func:`convert_frame`) works, and is tested, in the main environment.
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

from hatp.recognition.layouts import MEDIAPIPE33
from hatp.transport.messages import SkeletonFrame, encode

log = logging.getLogger("hatp.nodes.pose")

LAYOUT = MEDIAPIPE33.name
"""The layout the node publishes."""

MEDIAPIPE_LANDMARKS: tuple[str, ...] = (
    "NOSE",
    "LEFT_EYE_INNER",
    "LEFT_EYE",
    "LEFT_EYE_OUTER",
    "RIGHT_EYE_INNER",
    "RIGHT_EYE",
    "RIGHT_EYE_OUTER",
    "LEFT_EAR",
    "RIGHT_EAR",
    "MOUTH_LEFT",
    "MOUTH_RIGHT",
    "LEFT_SHOULDER",
    "RIGHT_SHOULDER",
    "LEFT_ELBOW",
    "RIGHT_ELBOW",
    "LEFT_WRIST",
    "RIGHT_WRIST",
    "LEFT_PINKY",
    "RIGHT_PINKY",
    "LEFT_INDEX",
    "RIGHT_INDEX",
    "LEFT_THUMB",
    "RIGHT_THUMB",
    "LEFT_HIP",
    "RIGHT_HIP",
    "LEFT_KNEE",
    "RIGHT_KNEE",
    "LEFT_ANKLE",
    "RIGHT_ANKLE",
    "LEFT_HEEL",
    "RIGHT_HEEL",
    "LEFT_FOOT_INDEX",
    "RIGHT_FOOT_INDEX",
)
"""MediaPipe's ``PoseLandmark`` names in its output order (checked against MediaPipe at run
time, so a release that reorders them fails loudly instead of publishing swapped joints)."""

KEY_JOINTS: tuple[str, ...] = (
    "l_shoulder",
    "r_shoulder",
    "l_elbow",
    "r_elbow",
    "l_wrist",
    "r_wrist",
)
"""Joints (layout names) that decide whether a frame says anything about an arm gesture."""

DEFAULT_MIN_VISIBILITY = 0.5
"""MediaPipe's own threshold for drawing a landmark as visible."""

DEFAULT_MIN_KEY_JOINTS = 3
"""Fewest key joints a published frame has seen: half of them (one whole arm, or both shoulders
and an elbow); below that a frame is dropped."""

ALWAYS_SEEN: tuple[str, ...] = ("l_hip", "r_hip")
"""Joints published whatever their visibility: the world frame's origin is between them."""

Joint = tuple[float, float, float] | tuple[None, None, None]
"""A published joint: metres, or three ``None`` where the camera did not see it."""

DEFAULT_FPS = 30.0
"""Assumed when a video file does not say its frame rate."""

# The wheel ships only the full model; MediaPipe downloads the other two on first use.
_MODEL_FILES = {
    0: "pose_landmark_lite.tflite",
    1: "pose_landmark_full.tflite",
    2: "pose_landmark_heavy.tflite",
}


def layout_joint_name(landmark: str) -> str:
    """The ``mediapipe33`` joint name of a MediaPipe landmark name (``LEFT_WRIST`` -> ``l_wrist``,
    ``MOUTH_LEFT`` -> ``mouth_l``)."""
    name = landmark.lower()
    for side in ("left", "right"):
        if name.startswith(side + "_"):
            return side[0] + name[len(side) :]
        if name.endswith("_" + side):
            return name[: -len(side)] + side[0]
    return name


def _landmark_order() -> tuple[int, ...]:
    # By name rather than by position: the layout's order is its own, and a renamed or reordered
    # joint must fail here, at import, not produce a mirrored skeleton.
    index = {layout_joint_name(n): k for k, n in enumerate(MEDIAPIPE_LANDMARKS)}
    missing = [j for j in MEDIAPIPE33.joints if j not in index]
    if missing or len(index) != MEDIAPIPE33.num_joints:
        raise RuntimeError(f"MediaPipe landmarks do not give layout {LAYOUT}: {missing}")
    return tuple(index[j] for j in MEDIAPIPE33.joints)


LANDMARK_OF_JOINT: tuple[int, ...] = _landmark_order()
"""For each joint of the ``mediapipe33`` layout, the index of its MediaPipe landmark."""


@dataclass
class PoseCounts:
    """What became of the frames of a source.

    Attributes:
        read: Frames read.
        published: Frames published (``partial`` of them with some joints hidden).
        partial: Published frames with at least one joint missing.
        nobody: Frames without a person.
        dropped: Frames with a person but fewer key joints seen than the node needs.
    """

    read: int = 0
    published: int = 0
    partial: int = 0
    nobody: int = 0
    dropped: int = 0

    def __str__(self) -> str:
        return (
            f"{self.read} frames read, {self.published} published ({self.partial} with joints "
            f"hidden), {self.nobody} without a person, {self.dropped} dropped (too few key "
            "joints seen)"
        )


class PoseError(RuntimeError):
    """The node cannot run: the source does not open, or the model would need a download."""


def hidden_joints(
    landmarks: Sequence[Sequence[float]], min_visibility: float = DEFAULT_MIN_VISIBILITY
) -> tuple[str, ...]:
    """The joints (layout names, in the layout's order) whose visibility is below
    ``min_visibility``, but for :data:`ALWAYS_SEEN`.

    Args:
        landmarks: 33 ``(x, y, z[, visibility])`` in MediaPipe's order; a landmark without a
            visibility, or with a NaN one, counts as seen.
        min_visibility: Threshold in [0, 1]; 0 hides nothing.

    Raises:
        ValueError: not 33 landmarks.
    """
    _check_count(landmarks)
    out: list[str] = []
    for joint, k in zip(MEDIAPIPE33.joints, LANDMARK_OF_JOINT, strict=True):
        lm = landmarks[k]
        # NaN compares false, so an unknown visibility is treated as seen, like a missing one.
        if len(lm) > 3 and lm[3] < min_visibility and joint not in ALWAYS_SEEN:
            out.append(joint)
    return tuple(out)


def landmarks_to_joints(
    landmarks: Sequence[Sequence[float]], hidden: Collection[str] = ()
) -> tuple[Joint, ...]:
    """MediaPipe world landmarks -> the joints of a ``mediapipe33`` skeleton frame.

    Args:
        landmarks: 33 ``(x, y, z[, visibility])`` in MediaPipe's order (metres, y down).
        hidden: Layout joint names to publish as missing (:func:`hidden_joints`).

    Returns:
        One ``(x, y, z)`` per joint in the layout's order, as ``(-x, -y, z)``: y up, still
        right-handed (see the module docstring); ``(None, None, None)`` for a hidden joint.

    Raises:
        ValueError: not 33 landmarks, a landmark with fewer than 3 coordinates, or an unknown
            joint in ``hidden``.
    """
    _check_count(landmarks)
    unknown = set(hidden) - set(MEDIAPIPE33.joints)
    if unknown:
        raise ValueError(f"layout {LAYOUT} has no joints {sorted(unknown)}")
    joints: list[Joint] = []
    for joint, k in zip(MEDIAPIPE33.joints, LANDMARK_OF_JOINT, strict=True):
        lm = landmarks[k]
        if len(lm) < 3:
            raise ValueError(f"landmark {MEDIAPIPE_LANDMARKS[k]} has {len(lm)} coordinates")
        if joint in hidden:
            joints.append((None, None, None))
        else:
            # A half turn about z, not a flip of y alone: a flip would mirror the body.
            joints.append((-float(lm[0]), -float(lm[1]), float(lm[2])))
    return tuple(joints)


def _check_count(landmarks: Sequence[Sequence[float]]) -> None:
    if len(landmarks) != len(MEDIAPIPE_LANDMARKS):
        raise ValueError(f"expected {len(MEDIAPIPE_LANDMARKS)} landmarks, got {len(landmarks)}")


def missing_key_joints(
    landmarks: Sequence[Sequence[float]],
    min_visibility: float = DEFAULT_MIN_VISIBILITY,
    key_joints: Sequence[str] = KEY_JOINTS,
) -> tuple[str, ...]:
    """The key joints whose visibility is below ``min_visibility``, in ``key_joints``' order.

    Args:
        landmarks: 33 ``(x, y, z[, visibility])`` in MediaPipe's order; a landmark without a
            visibility counts as seen.
        min_visibility: Threshold in [0, 1]; 0 hides nothing.
        key_joints: Layout joint names.

    Raises:
        ValueError: a key joint the layout does not have.
    """
    unknown = [j for j in key_joints if j not in MEDIAPIPE33.joints]
    if unknown:
        raise ValueError(f"layout {LAYOUT} has no key joints {unknown}")
    hidden = set(hidden_joints(landmarks, min_visibility))
    return tuple(j for j in key_joints if j in hidden)


def convert_frame(
    landmarks: Sequence[Sequence[float]],
    min_visibility: float = DEFAULT_MIN_VISIBILITY,
    key_joints: Sequence[str] = KEY_JOINTS,
    min_key_joints: int = DEFAULT_MIN_KEY_JOINTS,
) -> tuple[tuple[Joint, ...] | None, tuple[str, ...]]:
    """One person's landmarks -> the frame to publish, and the joints hidden in it.

    Args:
        landmarks: 33 ``(x, y, z[, visibility])`` in MediaPipe's order.
        min_visibility: A landmark less visible than this is published as missing.
        key_joints: The joints that decide whether the frame is worth publishing.
        min_key_joints: Fewest of ``key_joints`` that must be seen; 0 publishes every frame.

    Returns:
        The joints (:func:`landmarks_to_joints`), ``None`` where fewer than ``min_key_joints``
        key joints are seen (the frame is dropped), and the hidden joints' names.

    Raises:
        ValueError: bad landmarks, an unknown key joint, or ``min_key_joints`` outside
            ``0..len(key_joints)``.
    """
    unseen = missing_key_joints(landmarks, min_visibility, key_joints)
    if not 0 <= min_key_joints <= len(key_joints):
        raise ValueError(f"min_key_joints must be 0..{len(key_joints)}, not {min_key_joints}")
    hidden = hidden_joints(landmarks, min_visibility)
    if len(key_joints) - len(unseen) < min_key_joints:
        return None, hidden
    return landmarks_to_joints(landmarks, hidden), hidden


def _is_live(source: str | int) -> bool:
    # A camera index, a device or a network stream has no frame clock of its own.
    return isinstance(source, int) or "://" in source or source.startswith("/dev/")


def _check_model(mp_root: Path, model_complexity: int) -> None:
    name = _MODEL_FILES.get(model_complexity)
    if name is None:
        raise PoseError(f"model_complexity must be 0, 1 or 2, not {model_complexity}")
    if not (mp_root / "modules" / "pose_landmark" / name).is_file():
        raise PoseError(
            f"model_complexity={model_complexity} needs {name}, which this MediaPipe wheel does "
            "not ship (MediaPipe would download it); use model_complexity=1"
        )


def _check_landmark_names(names: Sequence[str]) -> None:
    if tuple(names) != MEDIAPIPE_LANDMARKS:
        raise PoseError("this MediaPipe orders its pose landmarks differently from hatp's table")


def run_pose(
    source: str | int,
    publish: Callable[[SkeletonFrame], None],
    camera: str = "cam0",
    max_frames: int | None = None,
    *,
    min_visibility: float = DEFAULT_MIN_VISIBILITY,
    key_joints: Sequence[str] = KEY_JOINTS,
    min_key_joints: int = DEFAULT_MIN_KEY_JOINTS,
    model_complexity: int = 1,
    realtime: bool = False,
    stop: threading.Event | None = None,
) -> PoseCounts:
    """Estimate the 3D pose in every frame of ``source`` and publish the skeletons.

    Args:
        source: A video file, a camera index (``0``), a device (``/dev/video0``) or a stream URL.
        publish: Called with every skeleton frame, in order, on this thread.
        camera: Camera name put in the frames.
        max_frames: Stop after this many frames read (published or not); ``None``: to the end
            of the video, or until ``stop`` for a camera.
        min_visibility: A landmark less visible than this is published as missing.
        key_joints: The joints that decide whether a frame is published (layout names).
        min_key_joints: Fewest key joints seen for a frame to be published
            (:func:`convert_frame`).
        model_complexity: MediaPipe's pose landmark model; only 1 ships in the wheel.
        realtime: Pace a video file at its frame rate (a camera paces itself).
        stop: Set from another thread (a signal handler) to end the loop after the current frame.

    Returns:
        How many frames were read, published, and not.

    Raises:
        PoseError: MediaPipe or OpenCV is not installed, the source does not open, or the model
            is not in the wheel.
        ValueError: an unknown key joint, or ``min_key_joints`` out of range.
    """
    try:
        import cv2
        import mediapipe as mp
    except ImportError as exc:
        raise PoseError(
            f"{exc.name or exc} is not installed here: run the node from .venv-pose (make pose-env)"
        ) from None

    live = _is_live(source)
    if not live and not Path(str(source)).is_file():
        raise PoseError(f"no video file {source!r}")
    _check_model(Path(mp.__file__).parent, model_complexity)
    _check_landmark_names([lm.name for lm in mp.solutions.pose.PoseLandmark])
    # A typo in a key joint, or an impossible count, must fail now, not on the first person.
    convert_frame([(0.0, 0.0, 0.0)] * len(MEDIAPIPE_LANDMARKS), 0.0, key_joints, min_key_joints)

    capture: Any = cv2.VideoCapture(source)
    if not capture.isOpened():
        raise PoseError(f"cannot open {source!r}")
    fps = float(capture.get(cv2.CAP_PROP_FPS))
    if not live and not (math.isfinite(fps) and fps > 0):
        log.warning("%s does not say its frame rate; assuming %g fps", source, DEFAULT_FPS)
        fps = DEFAULT_FPS

    counts = PoseCounts()
    try:
        with mp.solutions.pose.Pose(
            static_image_mode=False,
            model_complexity=model_complexity,
            smooth_landmarks=True,
            enable_segmentation=False,
        ) as pose:
            # After the model has loaded (a second or so), or pacing would start behind.
            started = time.monotonic()
            while (max_frames is None or counts.read < max_frames) and not (stop and stop.is_set()):
                ok, image = capture.read()
                if not ok:
                    break
                index = counts.read
                counts.read += 1
                stamp = time.time() if live else index / fps
                if realtime and not live:
                    delay = started + stamp - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
                rgb.flags.writeable = False  # lets MediaPipe use the buffer without a copy
                result = pose.process(rgb)
                world = result.pose_world_landmarks
                if world is None:
                    counts.nobody += 1
                    log.debug("frame %d: no person", index)
                    continue
                landmarks = [(p.x, p.y, p.z, p.visibility) for p in world.landmark]
                joints, hidden = convert_frame(
                    landmarks, min_visibility, key_joints, min_key_joints
                )
                if joints is None:
                    counts.dropped += 1
                    log.debug("frame %d: too few key joints seen, hidden: %s", index, hidden)
                    continue
                publish(SkeletonFrame(stamp, camera, LAYOUT, joints, index))
                counts.published += 1
                counts.partial += bool(hidden)
    finally:
        capture.release()
    log.info("%s: %s", source, counts)
    return counts


def _parse_source(text: str) -> str | int:
    return int(text) if text.isdigit() else text


def build_parser() -> argparse.ArgumentParser:
    """The node's command line (argparse: the pose environment has no need of typer)."""
    p = argparse.ArgumentParser(
        prog="python -m hatp.nodes.pose",
        description="Camera or video file -> 3D skeletons (MediaPipe Pose) on the cell bus.",
    )
    p.add_argument("--source", required=True, help="video file, camera index (0), or stream URL")
    p.add_argument("--cell", default="draping", help="cell name: keys hatp/<cell>/... (draping)")
    p.add_argument("--camera", default="cam0", help="camera name in the key and frames (cam0)")
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="Zenoh endpoint to connect to, repeatable (default tcp/127.0.0.1:7447)",
    )
    p.add_argument(
        "--listen", action="append", default=[], metavar="ENDPOINT", help="endpoint to listen on"
    )
    p.add_argument(
        "--auth-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="the cell's user:password file: log in as pose (needed to listen beyond loopback)",
    )
    p.add_argument(
        "--tls-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="the cell's TLS folder (ca.pem, pose.pem, pose.key): every link TLS",
    )
    p.add_argument("--max-frames", type=int, default=None, help="stop after N frames read")
    p.add_argument(
        "--min-visibility",
        type=float,
        default=DEFAULT_MIN_VISIBILITY,
        help="publish a landmark less visible than this as missing (default "
        f"{DEFAULT_MIN_VISIBILITY}; 0: every landmark as seen)",
    )
    p.add_argument(
        "--min-key-joints",
        type=int,
        default=DEFAULT_MIN_KEY_JOINTS,
        help="drop a frame with fewer of the shoulders, elbows and wrists seen (0..6, default "
        f"{DEFAULT_MIN_KEY_JOINTS}; 0: publish every frame with a person)",
    )
    p.add_argument("--realtime", action="store_true", help="pace a video file at its frame rate")
    p.add_argument(
        "--print",
        dest="print_",
        action="store_true",
        help="print one JSON message per frame instead of publishing (no Zenoh)",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="log every dropped frame")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the pose node from the command line.

    Returns:
        0 when the source was read to its end (or the node was stopped), 2 on a usage error, a
        source that does not open, or a bus that cannot be joined.
    """
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO, format="%(asctime)s pose %(levelname)s %(message)s", stream=sys.stderr
    )
    if args.verbose:
        # hatp's loggers only: MediaPipe's imports (matplotlib) are chatty at debug level.
        logging.getLogger("hatp").setLevel(logging.DEBUG)
    stop = threading.Event()

    def on_signal(_sig: int, _frame: FrameType | None) -> None:
        stop.set()

    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, on_signal)

    source = _parse_source(args.source)
    options: dict[str, Any] = {
        "camera": args.camera,
        "max_frames": args.max_frames,
        "min_visibility": args.min_visibility,
        "min_key_joints": args.min_key_joints,
        "realtime": args.realtime,
        "stop": stop,
    }
    try:
        if args.print_:

            def show(frame: SkeletonFrame) -> None:
                print(encode(frame).decode(), flush=True)

            run_pose(source, show, **options)
            return 0
        return _publish(source, args, options)
    except (PoseError, ValueError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _publish(source: str | int, args: argparse.Namespace, options: dict[str, Any]) -> int:
    from hatp.errors import ModelError
    from hatp.transport.bus import TransportError
    from hatp.transport.heartbeat import HeartbeatThread
    from hatp.transport.keys import CellKeys
    from hatp.transport.security import check_listen, load_credentials, load_tls, tls_endpoint
    from hatp.transport.zenoh_bus import DEFAULT_ENDPOINT, ZenohBus, ZenohConfig

    keys = CellKeys(args.cell)
    key = keys.skeleton(args.camera)
    listen, connect = tuple(args.listen), tuple(args.connect or [DEFAULT_ENDPOINT])
    try:
        credentials = None if args.auth_file is None else load_credentials(args.auth_file, "pose")
        tls = None if args.tls_dir is None else load_tls(args.tls_dir, "pose")
        if tls is not None:
            listen = tuple(tls_endpoint(e) for e in listen)
            connect = tuple(tls_endpoint(e) for e in connect)
        check_listen(listen, credentials, tls)
        config = ZenohConfig(listen, connect, credentials=credentials, tls=tls, keys=keys)
        bus = ZenohBus(config)
    except (TransportError, ModelError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        with HeartbeatThread(bus, keys, "pose"):
            run_pose(source, lambda frame: bus.publish(key, frame), **options)
    finally:
        bus.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
