"""The pose node: MediaPipe landmarks -> ``mediapipe33`` skeleton frames.

The conversion is tested here in the main environment (no MediaPipe). The node itself runs in
``.venv-pose`` (``make pose-env``); those tests skip when it is absent. They run the node without
a network where ``unshare -n`` works, so a model download would fail them.

``tests/data/astronaut.jpg`` is the "astronaut" picture of scikit-image's data (Eileen Collins,
NASA, public domain), scaled to 256 px: an upper body, wrists out of the frame.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from hatp.nodes.pose import (
    DEFAULT_MIN_KEY_JOINTS,
    KEY_JOINTS,
    LANDMARK_OF_JOINT,
    MEDIAPIPE_LANDMARKS,
    convert_frame,
    hidden_joints,
    landmarks_to_joints,
    layout_joint_name,
    missing_key_joints,
)
from hatp.recognition.layouts import MEDIAPIPE33
from hatp.transport.messages import SkeletonFrame, decode, encode

ROOT = Path(__file__).resolve().parents[1]
POSE_PYTHON = ROOT / ".venv-pose" / "bin" / "python"
ASTRONAUT = ROOT / "tests" / "data" / "astronaut.jpg"

Landmarks = list[tuple[float, float, float, float]]


def person_facing_camera() -> Landmarks:
    """MediaPipe world landmarks of someone standing in front of the camera, arms down.

    MediaPipe's axes: x to the image's right, y down, z away from the camera, origin between the
    hips. Facing the camera, the person's left side is on the image's right (+x) and the nose is
    nearer the camera than the shoulders (-z).
    """
    base = {
        "nose": (0.0, -0.62, -0.10),
        "shoulder": (0.18, -0.45, 0.0),
        "elbow": (0.22, -0.20, 0.0),
        "wrist": (0.24, 0.05, -0.02),
        "hip": (0.10, 0.0, 0.0),
        "knee": (0.11, 0.42, 0.0),
        "ankle": (0.11, 0.82, 0.02),
    }
    out: Landmarks = []
    for name in MEDIAPIPE_LANDMARKS:
        joint = layout_joint_name(name)
        side = joint.split("_", 1)[0]
        part = joint.split("_", 1)[-1]
        x, y, z = base.get(part, base["nose"])
        sign = 1.0 if side == "l" else -1.0 if side == "r" else 0.0
        out.append((sign * abs(x), y, z, 0.99))
    return out


def handedness(
    joints: Sequence[Sequence[float]], index: dict[str, int], up: int = 1
) -> tuple[float, float]:
    """(triple product up x forward . left, left-right offset along x) of one frame.

    An anatomically true skeleton in a right-handed frame has a positive triple product; a
    mirrored one a negative one.
    """
    p = {k: np.asarray(joints[i], dtype=float) for k, i in index.items()}
    shoulders = (p["l_shoulder"] + p["r_shoulder"]) / 2
    hips = (p["l_hip"] + p["r_hip"]) / 2
    left = p["l_shoulder"] - p["r_shoulder"]
    upward = shoulders - hips
    forward = p["nose"] - shoulders
    forward -= upward * (forward @ upward) / (upward @ upward)
    return float(np.cross(upward, forward) @ left), float(left[0])


NAMES = ("nose", "l_shoulder", "r_shoulder", "l_hip", "r_hip")


def test_landmark_names_map_onto_the_layout() -> None:
    assert layout_joint_name("LEFT_WRIST") == "l_wrist"
    assert layout_joint_name("MOUTH_RIGHT") == "mouth_r"
    assert layout_joint_name("RIGHT_FOOT_INDEX") == "r_foot_index"
    assert len(LANDMARK_OF_JOINT) == MEDIAPIPE33.num_joints == 33
    assert sorted(LANDMARK_OF_JOINT) == list(range(33))
    # MediaPipe's LEFT_WRIST is its landmark 15; the layout's l_wrist must be fed from it.
    assert LANDMARK_OF_JOINT[MEDIAPIPE33.index("l_wrist")] == 15
    assert LANDMARK_OF_JOINT[MEDIAPIPE33.index("r_hip")] == 24


def test_joints_are_in_layout_order_with_y_up() -> None:
    landmarks = [(0.01 * k, 0.1 + 0.02 * k, -0.03 * k, 0.5) for k in range(33)]
    joints = landmarks_to_joints(landmarks)
    assert len(joints) == MEDIAPIPE33.num_joints
    assert all(len(j) == 3 and all(isinstance(c, float) for c in j) for j in joints)
    x, y, z, _ = landmarks[15]
    assert joints[MEDIAPIPE33.index("l_wrist")] == pytest.approx((-x, -y, z))
    person = landmarks_to_joints(person_facing_camera())
    nose, hip = MEDIAPIPE33.index("nose"), MEDIAPIPE33.index("l_hip")
    assert person[nose][1] > person[hip][1] + 0.5  # the head above the hips


def test_conversion_is_a_rotation_matching_the_training_convention() -> None:
    from hatp.recognition.layouts import COCO19
    from hatp.recognition.synthetic import Subject, synthetic_performance

    rng = np.random.default_rng(3)
    rec = synthetic_performance(["Detection"], Subject.sample(100, rng), rng)
    frame = rec.joints[len(rec.joints) // 2]
    synth = handedness(frame, {n: COCO19.index(n) for n in NAMES})
    ours = handedness(
        landmarks_to_joints(person_facing_camera()), {n: MEDIAPIPE33.index(n) for n in NAMES}
    )
    # Same chirality as the puppet the shipped model learnt from (flipping y alone mirrors it),
    # and the same side of the x axis for the left shoulder of someone facing the camera.
    assert synth[0] > 0 and ours[0] > 0
    assert np.sign(synth[1]) == np.sign(ours[1]) == -1


def test_bad_landmarks_are_refused() -> None:
    with pytest.raises(ValueError, match="33 landmarks"):
        landmarks_to_joints([(0.0, 0.0, 0.0, 1.0)] * 32)
    broken: list[tuple[float, ...]] = [(0.0, 0.0, 0.0, 1.0)] * 33
    broken[7] = (0.0, 0.0)
    with pytest.raises(ValueError, match="LEFT_EAR"):
        landmarks_to_joints(broken)


def test_an_unseen_landmark_is_missing_not_the_frame() -> None:
    landmarks = person_facing_camera()
    assert hidden_joints(landmarks) == ()
    # An ankle out of the frame and an occluded wrist: those two joints go missing, nothing else.
    for name, vis in (("LEFT_ANKLE", 0.01), ("RIGHT_WRIST", 0.37)):
        k = MEDIAPIPE_LANDMARKS.index(name)
        landmarks[k] = (*landmarks[k][:3], vis)
    assert hidden_joints(landmarks) == ("r_wrist", "l_ankle")  # the layout's order
    assert hidden_joints(landmarks, min_visibility=0.1) == ("l_ankle",)
    assert hidden_joints(landmarks, min_visibility=0.0) == ()
    assert hidden_joints([lm[:3] for lm in landmarks]) == ()  # no visibility: seen
    joints, hidden = convert_frame(landmarks)
    assert joints is not None and hidden == ("r_wrist", "l_ankle")
    wrist, ankle = MEDIAPIPE33.index("r_wrist"), MEDIAPIPE33.index("l_ankle")
    assert joints[wrist] == joints[ankle] == (None, None, None)
    assert sum(j == (None, None, None) for j in joints) == 2
    x, y, z, _ = landmarks[MEDIAPIPE_LANDMARKS.index("LEFT_WRIST")]
    assert joints[MEDIAPIPE33.index("l_wrist")] == pytest.approx((-x, -y, z))
    assert missing_key_joints(landmarks) == ("r_wrist",)
    assert set(KEY_JOINTS) <= set(MEDIAPIPE33.joints)
    # The hips hold the world frame's origin (and the body centre): never hidden.
    k = MEDIAPIPE_LANDMARKS.index("LEFT_HIP")
    landmarks[k] = (*landmarks[k][:3], 0.05)
    assert hidden_joints(landmarks) == ("r_wrist", "l_ankle")


def test_a_frame_is_dropped_only_when_too_few_key_joints_are_seen() -> None:
    landmarks = person_facing_camera()
    # The whole right arm and the left wrist hidden: 2 of the 6 key joints seen.
    for name in ("RIGHT_SHOULDER", "RIGHT_ELBOW", "RIGHT_WRIST", "LEFT_WRIST"):
        k = MEDIAPIPE_LANDMARKS.index(name)
        landmarks[k] = (*landmarks[k][:3], 0.2)
    assert DEFAULT_MIN_KEY_JOINTS == 3
    joints, hidden = convert_frame(landmarks)
    assert joints is None and len(hidden) == 4
    kept, _ = convert_frame(landmarks, min_key_joints=2)
    assert kept is not None and kept[MEDIAPIPE33.index("l_elbow")][0] is not None
    everything, none_hidden = convert_frame(landmarks, min_visibility=0.0)
    assert everything is not None and none_hidden == ()
    left = ("l_shoulder", "l_elbow")
    assert convert_frame(landmarks, key_joints=left, min_key_joints=2)[0] is not None
    with pytest.raises(ValueError, match="l_hand"):
        convert_frame(landmarks, key_joints=("l_hand",))
    with pytest.raises(ValueError, match="min_key_joints"):
        convert_frame(landmarks, min_key_joints=7)
    with pytest.raises(ValueError, match="no joints"):
        landmarks_to_joints(landmarks, hidden=("l_hand",))


def test_a_frame_with_hidden_joints_reaches_the_recogniser_as_nan() -> None:
    landmarks = person_facing_camera()
    k = MEDIAPIPE_LANDMARKS.index("RIGHT_WRIST")
    landmarks[k] = (*landmarks[k][:3], 0.1)
    joints, _ = convert_frame(landmarks)
    assert joints is not None
    back = decode(encode(SkeletonFrame(0.5, "cam0", "mediapipe33", joints, 3)))
    assert isinstance(back, SkeletonFrame)
    # What the recogniser node does with a frame: None on the wire -> NaN, the rest as sent.
    array = np.asarray(back.joints, dtype=np.float32)
    assert np.isnan(array[MEDIAPIPE33.index("r_wrist")]).all()
    assert np.isfinite(np.delete(array, MEDIAPIPE33.index("r_wrist"), axis=0)).all()


def test_a_converted_frame_survives_the_wire_and_feeds_the_recogniser() -> None:
    torch = pytest.importorskip("torch", reason="the recogniser needs the [recognition] extra")
    del torch
    from hatp.errors import ModelError
    from hatp.recognition.model import DRAPING_MODEL, GestureModel
    from hatp.recognition.retarget import retarget, retarget_map
    from hatp.recognition.stream import StreamingRecogniser

    frame = SkeletonFrame(
        1.25, "cam0", "mediapipe33", landmarks_to_joints(person_facing_camera()), 37
    )
    back = decode(encode(frame))
    assert back == frame
    assert isinstance(back, SkeletonFrame)
    joints = np.asarray(back.joints)
    assert joints.shape == (MEDIAPIPE33.num_joints, 3)

    model = GestureModel.load(DRAPING_MODEL)
    recogniser = StreamingRecogniser(model)
    with pytest.raises(ModelError):  # the shipped model's layout is not MediaPipe's as such
        recogniser.push(back.time, joints)
    mapped = retarget(joints, retarget_map(MEDIAPIPE33, model.layout))
    assert mapped.shape == (model.layout.num_joints, 3) and np.isfinite(mapped).all()
    assert recogniser.push(back.time, mapped) == []


# --- the node itself, in its own environment -------------------------------------------------

needs_pose_env = pytest.mark.skipif(
    not POSE_PYTHON.exists(), reason=".venv-pose is absent: `make pose-env` builds it"
)


def offline() -> list[str]:
    """A command prefix that takes the network away (``unshare -n``), where this machine allows
    it; empty otherwise."""
    unshare = shutil.which("unshare")
    if unshare is None:
        return []
    ok = subprocess.run([unshare, "-n", "true"], capture_output=True, check=False).returncode == 0
    return [unshare, "-n"] if ok else []


def make_video(path: Path, frames: int, image: Path | None = None) -> None:
    """An MJPG video of ``frames`` frames: noise, or ``image`` over and over (pose env's cv2)."""
    script = (
        "import sys, cv2, numpy as np\n"
        "path, n, image = sys.argv[1], int(sys.argv[2]), sys.argv[3]\n"
        "rng = np.random.default_rng(0)\n"
        "img = cv2.imread(image) if image else None\n"
        "h, w = img.shape[:2] if img is not None else (240, 320)\n"
        "out = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*'MJPG'), 20.0, (w, h))\n"
        "for _ in range(n):\n"
        "    out.write(img if img is not None else rng.integers(0, 256, (h, w, 3), np.uint8))\n"
        "out.release()\n"
    )
    subprocess.run(
        [str(POSE_PYTHON), "-c", script, str(path), str(frames), str(image or "")],
        check=True,
        timeout=60,
    )


def run_node(*args: str, network: bool = False) -> subprocess.CompletedProcess[str]:
    """The node's command line in the pose environment, offline unless ``network``."""
    return subprocess.run(
        [*([] if network else offline()), str(POSE_PYTHON), "-m", "hatp.nodes.pose", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
        check=False,
    )


@needs_pose_env
def test_node_reads_a_video_without_a_person(tmp_path: Path) -> None:
    video = tmp_path / "synthetic.avi"
    make_video(video, 15)
    done = run_node("--source", str(video), "--print", "--max-frames", "10")
    assert done.returncode == 0, done.stderr
    assert done.stdout == ""
    assert "10 frames read, 0 published (0 with joints hidden), 10 without a person" in done.stderr


@needs_pose_env
def test_node_publishes_the_person_of_a_real_picture(tmp_path: Path) -> None:
    video = tmp_path / "astronaut.avi"
    make_video(video, 6, ASTRONAUT)
    # Her wrists and her left elbow are out of the picture: by default they are missing from
    # every frame, and the frames are published (both shoulders and an elbow are seen) ...
    partial = run_node("--source", str(video), "--print")
    assert partial.returncode == 0, partial.stderr
    assert "6 frames read, 6 published (6 with joints hidden), 0 without a person" in partial.stderr
    seen = [decode(line) for line in partial.stdout.splitlines()]
    assert len(seen) == 6 and all(isinstance(f, SkeletonFrame) for f in seen)
    first = seen[0]
    assert isinstance(first, SkeletonFrame)
    for joint in ("l_wrist", "r_wrist", "l_elbow"):
        assert first.joints[MEDIAPIPE33.index(joint)] == (None, None, None)
    for joint in ("nose", "l_shoulder", "r_shoulder", "r_elbow", "l_hip", "r_hip"):
        assert None not in first.joints[MEDIAPIPE33.index(joint)]
    assert first.joints[MEDIAPIPE33.index("l_knee")] == (None, None, None)
    # ... with four key joints required, none is ...
    dropped = run_node("--source", str(video), "--print", "--min-key-joints", "4")
    assert dropped.returncode == 0, dropped.stderr
    assert dropped.stdout == ""
    assert "6 frames read, 0 published (0 with joints hidden), 0 without a person, 6 dropped" in (
        dropped.stderr
    )
    # ... and with no threshold, every frame is a whole skeleton stamped with the video's clock.
    kept = run_node("--source", str(video), "--print", "--min-visibility", "0")
    assert kept.returncode == 0, kept.stderr
    frames = [decode(line) for line in kept.stdout.splitlines()]
    assert len(frames) == 6
    assert all(isinstance(f, SkeletonFrame) for f in frames)
    last = frames[-1]
    assert isinstance(last, SkeletonFrame)
    assert (last.layout, last.camera, last.frame) == ("mediapipe33", "cam0", 5)
    assert last.time == pytest.approx(5 / 20.0)
    assert len(last.joints) == MEDIAPIPE33.num_joints
    tri, left_x = handedness(last.joints, {n: MEDIAPIPE33.index(n) for n in NAMES})
    nose, hip = MEDIAPIPE33.index("nose"), MEDIAPIPE33.index("l_hip")
    assert last.joints[nose][1] > last.joints[hip][1] + 0.3
    assert tri > 0 and left_x < 0
    json.loads(kept.stdout.splitlines()[0])  # plain JSON, one message a line


@needs_pose_env
def test_node_refuses_a_missing_file() -> None:
    done = run_node("--source", "no-such-video.mp4", "--print")
    assert done.returncode == 2
    assert "no video file" in done.stderr


@needs_pose_env
def test_node_refuses_more_key_joints_than_there_are(tmp_path: Path) -> None:
    video = tmp_path / "synthetic.avi"
    make_video(video, 2)
    done = run_node("--source", str(video), "--print", "--min-key-joints", "7")
    assert done.returncode == 2
    assert "error: min_key_joints must be 0..6, not 7" in done.stderr
    assert done.stdout == ""


def test_module_imports_without_mediapipe() -> None:
    # The main environment has neither; importing the node must not need them.
    code = "import sys, hatp.nodes.pose; print('cv2' in sys.modules, 'mediapipe' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


@needs_pose_env
def test_node_publishes_frames_and_heartbeats_over_zenoh(tmp_path: Path) -> None:
    pytest.importorskip("zenoh", reason="eclipse-zenoh is not installed (the [distributed] extra)")
    import socket

    from hatp.transport import CellKeys
    from hatp.transport.messages import Heartbeat, Message
    from hatp.transport.zenoh_bus import ZenohBus, ZenohConfig

    video = tmp_path / "astronaut.avi"
    make_video(video, 10, ASTRONAUT)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    keys = CellKeys("pose-test")
    got: list[tuple[str, Message]] = []
    with ZenohBus(ZenohConfig(listen=(endpoint,))) as bus:
        bus.subscribe(keys.all, lambda key, message: got.append((key, message)))
        # --realtime spreads the 10 frames over half a second, so heartbeats go out meanwhile.
        done = run_node(
            *("--source", str(video), "--connect", endpoint, "--cell", "pose-test"),
            *("--camera", "side", "--min-visibility", "0", "--realtime"),
            network=True,  # a namespace without a network has no loopback to this bus either
        )
    assert done.returncode == 0, done.stderr
    frames = [m for k, m in got if k == keys.skeleton("side") and isinstance(m, SkeletonFrame)]
    beats = [m for k, m in got if k == keys.heartbeat("pose") and isinstance(m, Heartbeat)]
    assert [f.frame for f in frames] == list(range(10))
    assert all(f.camera == "side" and len(f.joints) == 33 for f in frames)
    assert beats and beats[0].node == "pose" and beats[0].seq == 0


@pytest.mark.skipif(
    importlib.util.find_spec("mediapipe") is not None, reason="MediaPipe is installed here"
)
def test_node_outside_its_environment_says_where_to_run_it() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "hatp.nodes.pose", "--source", "video.mp4", "--print"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2
    assert "make pose-env" in done.stderr
    assert "Traceback" not in done.stderr
