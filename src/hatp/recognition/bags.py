"""Recorded ROS 2 bags of body-tracking markers -> hatp's recorded stream format (``.npz``).

Read without ROS by ``rosbags`` (the ``[ros2]`` extra), which takes:

- a bag folder (``metadata.yaml`` beside its ``.db3`` or ``.mcap`` files), its zstd
  compression too (per file or per message: rosbags decompresses);
- a single ``.db3`` (sqlite3) or ``.mcap`` file;
- a single file-compressed ``.db3.zstd`` (or ``.mcap.zstd``) without its folder: rosbags reads
  no such file alone, so it is decompressed here into a temporary file first, with the zstd
  module rosbags itself depends on (``backports.zstd``, ``compression.zstd`` from Python 3.14).

Messages are deserialised with the definitions stored in the bag where it has them (MCAP, and
sqlite3 bags from ROS 2 Iron on), else with ROS 2 Jazzy's (whose MarkerArray is Humble's too).
One topic of ``visualization_msgs/msg/MarkerArray`` becomes one stream
(:mod:`hatp.recognition.markers`: one person, the nearest the camera), its times the markers'
header stamps (a zero stamp: the bag's log time) less the first frame's, since hatp's recorded
streams run on the cell's clock from zero. A frame whose stamp is not after the previous one's is
dropped (a stream does not go back in time). The stream's layout is ``k4abt32``, or any layout
it can be retargeted into (the shipped model's ``coco19``).
"""

from __future__ import annotations

import contextlib
import shutil
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hatp.errors import Issue, ModelError
from hatp.recognition.layouts import K4ABT32, get_layout
from hatp.recognition.markers import MARKER_ARRAY, MarkerReader, MarkerStats
from hatp.recognition.retarget import retarget_recording
from hatp.recognition.stream import MAX_STREAM_FRAMES, Recording


@dataclass(frozen=True)
class BagStream:
    """The frames of one bag topic.

    Attributes:
        times: Seconds from the first frame.
        joints: ``(F, 32, 3)`` ``k4abt32`` joints, hatp's axes (y up), NaN = missing.
        origin: The first frame's stamp (seconds, the recording's clock: usually the epoch).
        stats: What the marker reader saw.
        undecodable: Messages that could not be deserialised (dropped).
        out_of_order: Frames dropped for a stamp not after the previous one's.
        first_error: What the first undecodable message said.
    """

    times: np.ndarray[Any, np.dtype[np.float64]]
    joints: np.ndarray[Any, np.dtype[np.float32]]
    origin: float
    stats: MarkerStats
    undecodable: int
    out_of_order: int
    first_error: str = ""


def _zstd() -> Any:
    # rosbags' own choice of zstd module (its dependency), so nothing else is installed.
    try:
        from compression import zstd  # type: ignore[import-not-found,unused-ignore]
    except ImportError:
        from backports import zstd  # type: ignore[import-not-found,no-redef,unused-ignore]
    return zstd


@contextlib.contextmanager
def _readable(path: Path) -> Iterator[Path]:
    """What rosbags opens for ``path``: itself, or a decompressed copy of a lone ``.zstd``."""
    if not path.name.endswith(".zstd") or path.is_dir():
        yield path
        return
    inner = path.name.removesuffix(".zstd")
    if not inner.endswith((".db3", ".mcap")):
        raise ModelError(
            Issue("a .zstd bag file must be a compressed .db3 or .mcap", file=path, field="BAG")
        )
    zstd = _zstd()
    with tempfile.TemporaryDirectory(prefix="hatp-bag-") as tmp:
        out = Path(tmp) / inner
        try:
            with path.open("rb") as raw, zstd.open(raw, "rb") as src, out.open("wb") as dst:
                shutil.copyfileobj(src, dst, 2**20)
        except (OSError, zstd.ZstdError) as exc:
            raise ModelError(
                Issue(f"cannot decompress the bag: {exc}", file=path, field="BAG")
            ) from None
        yield out


def read_bag(
    path: Path | str,
    topic: str,
    progress: Callable[[int, int], None] | None = None,
    every: int = 9_000,
) -> BagStream:
    """The frames of ``topic`` in the bag at ``path`` (module docstring: what it takes).

    Args:
        path: A bag folder, a ``.db3``, ``.mcap`` or ``.db3.zstd`` file.
        topic: A ``visualization_msgs/msg/MarkerArray`` topic.
        progress: Called with (messages done, messages on the topic) every ``every`` messages.
        every: How often ``progress`` is called.

    Raises:
        ModelError: no such bag, not a bag rosbags reads, no such topic (the bag's MarkerArray
            topics named), a topic of another type, no frame at all (file and field named).
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if not path.exists():
        raise ModelError(Issue("no such bag", file=path, field="BAG"))
    with _readable(path) as readable:
        try:
            reader = AnyReader([readable], default_typestore=get_typestore(Stores.ROS2_JAZZY))
            reader.open()
        # Whatever rosbags' parsers hit in a damaged file (OverflowError, struct.error, ...):
        # only rosbags runs in here.
        except Exception as exc:
            why = str(exc) or type(exc).__name__
            raise ModelError(Issue(f"not a bag rosbags can read: {why}", file=path)) from None
        try:
            return _read(reader, path, topic, progress, every)
        finally:
            reader.close()


def _read(
    reader: Any,
    path: Path,
    topic: str,
    progress: Callable[[int, int], None] | None,
    every: int,
) -> BagStream:
    connections = [c for c in reader.connections if c.topic == topic]
    if not connections:
        arrays = sorted({c.topic for c in reader.connections if c.msgtype == MARKER_ARRAY})
        hint = f"its MarkerArray topics: {', '.join(arrays)}" if arrays else "no MarkerArray topic"
        raise ModelError(
            Issue(f"no topic {topic!r} in the bag ({hint})", file=path, field="--topic")
        )
    wrong = {c.msgtype for c in connections} - {MARKER_ARRAY}
    if wrong:
        raise ModelError(
            Issue(
                f"topic {topic!r} is {', '.join(sorted(wrong))}, not {MARKER_ARRAY}",
                file=path,
                field="--topic",
            )
        )
    total = sum(int(c.msgcount) for c in connections)
    if total > MAX_STREAM_FRAMES:
        raise ModelError(
            Issue(
                f"{total} messages on {topic!r}, more than a stream holds ({MAX_STREAM_FRAMES}, "
                "4 h at 30 fps): split the bag (ros2 bag convert)",
                file=path,
                field="--topic",
            )
        )
    markers = MarkerReader()
    times: list[float] = []
    frames: list[np.ndarray[Any, np.dtype[np.float32]]] = []
    undecodable = out_of_order = 0
    first_error = ""
    for k, (connection, logtime, raw) in enumerate(_messages(reader, connections, path), 1):
        if progress is not None and k % every == 0:
            progress(k, total)
        try:
            message = reader.deserialize(raw, connection.msgtype)
        # Whatever rosbags' deserialiser hits in a malformed message (struct.error, ...).
        except Exception as exc:
            undecodable += 1
            first_error = first_error or f"message {k}: {exc}"
            continue
        frame = markers.read(message, fallback=logtime * 1e-9)
        if frame is None:
            continue
        if times and frame.time <= times[-1]:
            out_of_order += 1
            continue
        times.append(frame.time)
        frames.append(frame.joints)
    if not frames:
        why = f"; {undecodable} messages could not be read ({first_error})" if undecodable else ""
        raise ModelError(
            Issue(
                f"no skeleton frame on {topic!r} ({markers.stats.describe()}{why})",
                file=path,
                field="--topic",
            )
        )
    stamps = np.array(times, dtype=np.float64)
    return BagStream(
        times=stamps - stamps[0],
        joints=np.stack(frames).astype(np.float32),
        origin=float(stamps[0]),
        stats=markers.stats,
        undecodable=undecodable,
        out_of_order=out_of_order,
        first_error=first_error,
    )


def _messages(reader: Any, connections: list[Any], path: Path) -> Iterator[tuple[Any, int, bytes]]:
    """``reader``'s messages on ``connections``; a damaged file is a :class:`ModelError`."""
    messages = iter(reader.messages(connections))
    done = 0
    while True:
        try:
            item = next(messages)
        except StopIteration:
            return
        # Whatever rosbags' parsers hit in a damaged file: only rosbags runs in here.
        except Exception as exc:
            raise ModelError(
                Issue(
                    f"the bag is damaged after message {done}: {type(exc).__name__}: {exc}",
                    file=path,
                )
            ) from None
        done += 1
        yield item


def bag_recording(stream: BagStream, layout: str = K4ABT32.name) -> Recording:
    """The stream as a :class:`~hatp.recognition.stream.Recording` in ``layout``.

    Raises:
        ModelError: ``layout`` unknown, or not one ``k4abt32`` can give.
    """
    recording = Recording(stream.times, stream.joints, K4ABT32.name)
    return retarget_recording(recording, get_layout(layout))
