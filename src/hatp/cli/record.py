"""``hatp record``: a video file or a camera -> a recorded skeleton stream (``.npz``).

The pose estimation is the pose node's (:mod:`hatp.nodes.pose`, MediaPipe in ``.venv-pose``):
``hatp record`` runs it with ``--print`` and writes the frames it prints as the stream file that
``hatp recognise``, ``hatp evaluate --streams`` and ``hatp train --streams`` read
(:func:`hatp.recognition.stream.load_recording`): ``times`` (seconds), ``joints`` (F, 33, 3,
NaN for a joint the camera did not see), ``layout`` (``mediapipe33``) and ``fps``.

Times: a video's frames are stamped with the video's clock, frame index / frame rate (the file's,
or ``--fps`` where the file says none or a wrong one), so labels read off a video player fit;
a camera's with its clock, from the first frame recorded. Frames without a person, or with too
few joints seen, are not in the stream: the recogniser treats the time as a gap.
"""

from __future__ import annotations

import math
import signal
import subprocess
import threading
import time
from collections import deque
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from numpy.typing import NDArray

from hatp.cli.common import err_console, output
from hatp.errors import Issue, ModelError
from hatp.nodes.pose import DEFAULT_MIN_KEY_JOINTS, DEFAULT_MIN_VISIBILITY, KEY_JOINTS
from hatp.recognition.layouts import MEDIAPIPE33

FloatArray = NDArray[np.float32]

PROGRESS_EVERY_S = 5.0
"""Seconds of wall time between two progress lines."""


def record(
    out: Annotated[Path, typer.Option(help="The stream file to write (.npz).")],
    video: Annotated[Path | None, typer.Option(help="A video file to read.")] = None,
    camera: Annotated[int | None, typer.Option(help="A camera index to record from.")] = None,
    fps: Annotated[
        float | None,
        typer.Option(help="The video's frame rate, where the file says none or a wrong one."),
    ] = None,
    min_visibility: Annotated[
        float, typer.Option(help="A landmark less visible than this is missing (0..1).")
    ] = DEFAULT_MIN_VISIBILITY,
    min_key_joints: Annotated[
        int,
        typer.Option(help="Drop a frame with fewer of the shoulders, elbows and wrists seen."),
    ] = DEFAULT_MIN_KEY_JOINTS,
    max_seconds: Annotated[
        float | None,
        typer.Option(help="Stop after this many seconds (of the video, or of recording)."),
    ] = None,
) -> None:
    """Record a skeleton stream from a video file or a camera (MediaPipe, .venv-pose)."""
    from hatp.cli.nodes import POSE_ENV

    if (video is None) == (camera is None):
        raise ModelError(Issue("give --video FILE or --camera N (one of them)", field="--video"))
    if out.suffix != ".npz":
        raise ModelError(Issue("the stream file must end in .npz", file=out, field="--out"))
    if video is not None and not video.is_file():
        raise ModelError(Issue("no such video file", file=video, field="--video"))
    if camera is not None and fps is not None:
        raise ModelError(
            Issue("a camera's frames are stamped with its clock: --fps is for a video", "--fps")
        )
    for name, value, low, high in (
        ("--fps", fps, 1e-3, 10_000.0),
        ("--min-visibility", min_visibility, 0.0, 1.0),
        ("--max-seconds", max_seconds, 1e-3, math.inf),
        ("--min-key-joints", min_key_joints, 0, len(KEY_JOINTS)),
    ):
        if value is not None and not low <= value <= high:
            raise ModelError(Issue(f"must be in [{low:g}, {high:g}], not {value:g}", field=name))
    python = POSE_ENV / "bin" / "python"
    if not python.exists():
        raise ModelError(
            Issue(f"no pose environment at {POSE_ENV}: run `make pose-env` first", field="pose")
        )
    source = str(video) if video is not None else str(camera)
    cmd = [str(python), "-m", "hatp.nodes.pose", "--source", source, "--print"]
    cmd += ["--min-visibility", str(min_visibility), "--min-key-joints", str(min_key_joints)]
    times, joints, rate, summary = _run(cmd, live=camera is not None, fps=fps, limit=max_seconds)
    if not times:
        raise ModelError(Issue(f"no frame with a person to record ({summary})", file=video))
    stream = np.asarray(times, dtype=np.float64)
    if camera is not None:
        stream -= stream[0]
    arrays: dict[str, NDArray[np.generic]] = {
        "times": stream,
        "joints": np.stack(joints).astype(np.float32),
        "layout": np.array(MEDIAPIPE33.name, dtype=np.str_),
    }
    if math.isfinite(rate):  # one frame has no rate
        arrays["fps"] = np.array(rate, dtype=np.float64)
    np.savez_compressed(output(out), **arrays)  # type: ignore[arg-type]
    err_console.print(f"record: {summary}", highlight=False, soft_wrap=True)
    print(f"{len(times)} frames, {stream[-1] - stream[0]:.2f} s, {rate:.3g} fps -> {out}")


def _run(
    cmd: list[str], live: bool, fps: float | None, limit: float | None
) -> tuple[list[float], list[FloatArray], float, str]:
    """Run the pose node and collect its frames: times, joints, the frame rate and the node's
    summary of what it read.

    Raises:
        ModelError: the node failed (its error line).
    """
    from hatp.transport.messages import SkeletonFrame, decode

    node = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert node.stdout is not None and node.stderr is not None
    # MediaPipe's start-up chatter and the node's log: kept for the summary and an error line.
    errors: deque[str] = deque(maxlen=200)
    reader = threading.Thread(target=errors.extend, args=(node.stderr,), daemon=True)
    reader.start()
    times: list[float] = []
    joints: list[FloatArray] = []
    indices: list[int] = []
    stopped = False
    shown = time.monotonic()
    try:
        for line in node.stdout:
            frame = decode(line.encode())
            if not isinstance(frame, SkeletonFrame):
                continue
            t = frame.frame / fps if fps is not None else frame.time
            start = times[0] if live and times else 0.0
            if limit is not None and t - start > limit:
                node.send_signal(signal.SIGTERM)  # the node ends after its current frame
                stopped = True
                break
            times.append(t)
            indices.append(frame.frame)
            joints.append(np.asarray(frame.joints, dtype=np.float32))
            if time.monotonic() - shown > PROGRESS_EVERY_S:
                shown = time.monotonic()
                err_console.print(
                    f"record: {len(times)} frames, {t - start:.1f} s", highlight=False
                )
    except KeyboardInterrupt:
        # Ctrl-C reached the node too (one process group): keep what came before it.
        stopped = True
    finally:
        node.stdout.close()
        code = node.wait()
        reader.join(timeout=5)
    lines = [e.strip() for e in errors if e.strip()]
    if code != 0 and not stopped:
        said = next((e for e in reversed(lines) if e.startswith("error: ")), "")
        last = lines[-1] if lines else "no message"
        raise ModelError(
            Issue(said.removeprefix("error: ") or f"the pose node failed (exit {code}): {last}")
        )
    summary = next((e.split(": ", 1)[-1] for e in reversed(lines) if "frames read" in e), "")
    return times, joints, _rate(times, indices, fps), summary


def _rate(times: list[float], indices: list[int], fps: float | None) -> float:
    """The frame rate: ``fps`` where given, else frames read per second between the first and
    the last frame recorded (dropped frames count: they were read)."""
    if fps is not None:
        return fps
    if len(times) < 2 or times[-1] <= times[0]:
        return math.nan
    return (indices[-1] - indices[0]) / (times[-1] - times[0])
