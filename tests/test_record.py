"""``hatp record``: a video -> a skeleton stream file that the recogniser's commands read.

The recording itself needs the pose environment (``make pose-env``); those tests skip without
it. Bad input is refused (one line, exit 2) before the pose environment is looked for.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hatp.recognition.layouts import MEDIAPIPE33
from hatp.recognition.stream import load_recording

ROOT = Path(__file__).resolve().parents[1]
POSE_PYTHON = ROOT / ".venv-pose" / "bin" / "python"
ASTRONAUT = ROOT / "tests" / "data" / "astronaut.jpg"

needs_pose_env = pytest.mark.skipif(
    not POSE_PYTHON.exists(), reason=".venv-pose is absent: `make pose-env` builds it"
)


def hatp(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    """``hatp ARGS`` as a process (the pose node is one too), from ``cwd``."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    return subprocess.run(
        [sys.executable, "-m", "hatp", *args],
        capture_output=True,
        text=True,
        timeout=180,
        cwd=cwd,
        env=env,
        check=False,
    )


def make_video(path: Path, frames: int, image: Path | None, fps: float = 20.0) -> None:
    """An MJPG video of ``frames`` frames at ``fps``: ``image`` over and over, or noise."""
    script = (
        "import sys, cv2, numpy as np\n"
        "path, n, image, fps = sys.argv[1], int(sys.argv[2]), sys.argv[3], float(sys.argv[4])\n"
        "rng = np.random.default_rng(0)\n"
        "img = cv2.imread(image) if image else None\n"
        "h, w = img.shape[:2] if img is not None else (240, 320)\n"
        "out = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*'MJPG'), fps, (w, h))\n"
        "for _ in range(n):\n"
        "    out.write(img if img is not None else rng.integers(0, 256, (h, w, 3), np.uint8))\n"
        "out.release()\n"
    )
    subprocess.run(
        [str(POSE_PYTHON), "-c", script, str(path), str(frames), str(image or ""), str(fps)],
        check=True,
        timeout=60,
    )


@needs_pose_env
def test_a_recorded_video_is_a_stream_with_the_videos_clock(tmp_path: Path) -> None:
    video = tmp_path / "astronaut.avi"
    make_video(video, 8, ASTRONAUT)
    out = tmp_path / "streams" / "astronaut.npz"
    done = hatp("record", "--video", str(video), "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "8 frames, 0.35 s, 20 fps" in done.stdout
    assert "8 frames read, 8 published (8 with joints hidden)" in done.stderr
    rec = load_recording(out)
    assert rec.layout == "mediapipe33"
    np.testing.assert_allclose(rec.times, np.arange(8) / 20.0)
    assert rec.joints.shape == (8, MEDIAPIPE33.num_joints, 3)
    # Her wrists are out of the picture: missing (NaN); her shoulders and nose are there.
    for joint in ("l_wrist", "r_wrist"):
        assert np.isnan(rec.joints[:, MEDIAPIPE33.index(joint)]).all()
    for joint in ("nose", "l_shoulder", "r_shoulder"):
        assert np.isfinite(rec.joints[:, MEDIAPIPE33.index(joint)]).all()
    with np.load(out) as z:
        assert float(z["fps"]) == pytest.approx(20.0)

    # A wrong frame rate corrected, a time limit, and every landmark kept.
    short = tmp_path / "short.npz"
    args = ("--fps", "10", "--max-seconds", "0.35", "--min-visibility", "0")
    done = hatp("record", "--video", str(video), "--out", str(short), *args)
    assert done.returncode == 0, done.stderr
    rec = load_recording(short)
    np.testing.assert_allclose(rec.times, [0.0, 0.1, 0.2, 0.3])
    assert np.isfinite(rec.joints).all()

    # The recogniser reads it as it is (retargeted to the shipped model's layout).
    pytest.importorskip("torch", reason="the recogniser needs the [recognition] extra")
    done = hatp("recognise", str(out))
    assert done.returncode == 0, done.stderr


@needs_pose_env
def test_a_video_without_a_person_writes_nothing(tmp_path: Path) -> None:
    video = tmp_path / "noise.avi"
    make_video(video, 5, None)
    out = tmp_path / "noise.npz"
    done = hatp("record", "--video", str(video), "--out", str(out))
    assert done.returncode == 2
    assert "no frame with a person" in done.stderr and "5 without a person" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (("--out", "s.npz"), "give --video FILE or --camera N"),
        (("--video", "v.avi", "--camera", "0", "--out", "s.npz"), "one of them"),
        (("--video", "no-such-video.mp4", "--out", "s.npz"), "no such video file"),
        (("--video", "{video}", "--out", "s.csv"), "must end in .npz"),
        (("--camera", "0", "--fps", "30", "--out", "s.npz"), "--fps is for a video"),
        (("--video", "{video}", "--min-visibility", "2", "--out", "s.npz"), "--min-visibility"),
        (("--video", "{video}", "--min-key-joints", "7", "--out", "s.npz"), "--min-key-joints"),
        (("--video", "{video}", "--out", "s.npz"), "run `make pose-env` first"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, args: tuple[str, ...], words: str
) -> None:
    video = tmp_path / "v.avi"
    video.write_bytes(b"not looked at")
    # From a folder without .venv-pose, so that the last case finds none.
    done = hatp("record", *(a.format(video=video) for a in args), cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert words in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "s.npz").exists()
