"""The K4ABT layout, MarkerArray -> frames, and ``hatp import-bag`` over bags written here with
rosbags (no ROS 2 needed: rosbags is pure Python)."""

from __future__ import annotations

import shutil
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

pytest.importorskip("rosbags", reason="rosbags is not installed (the [ros2] extra)")
pytest.importorskip("torch", reason="the stream format needs the [recognition] extra")

from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from hatp.cli import app
from hatp.recognition.layouts import COCO19, K4ABT32, KINECT_V1
from hatp.recognition.markers import MarkerReader
from hatp.recognition.retarget import from_optical, retarget, retarget_map, to_optical
from hatp.recognition.stream import Recording, load_recording
from tests.skeleton_markers import (
    EPOCH,
    STREAM,
    Rows,
    driver_arrays,
    k4abt_recording,
    marker_rows,
    rosbags_array,
)

TS = get_typestore(Stores.ROS2_JAZZY)
ARRAY = "visualization_msgs/msg/MarkerArray"
TOPIC = "/body_tracking_data"
runner = CliRunner()


def array(rows: Rows, seconds: float = EPOCH, action: int = 0) -> Any:
    return rosbags_array(TS, rows, seconds, action)


def write_bag(
    path: Path,
    recording: Recording,
    storage: StoragePlugin = StoragePlugin.SQLITE3,
    compression: CompressionMode = CompressionMode.NONE,
    extra: dict[str, list[tuple[float, Any]]] | None = None,
) -> Path:
    """A bag with the driver's markers of ``recording`` on TOPIC (and ``extra`` topics)."""
    writer = Writer(path, version=9, storage_plugin=storage)
    writer.set_compression(compression, CompressionFormat.ZSTD)
    with writer:
        topics = {TOPIC: list(driver_arrays(recording, array)), **(extra or {})}
        for topic, messages in topics.items():
            msgtype = messages[0][1].__msgtype__
            conn = writer.add_connection(topic, msgtype, typestore=TS)
            for seconds, message in messages:
                writer.write(conn, int(seconds * 1e9), TS.serialize_cdr(message, msgtype))
    return path


# --- the layout and the axes ------------------------------------------------------------------


def test_k4abt_layout_is_the_sdks_joint_table() -> None:
    assert K4ABT32.num_joints == 32 and len(K4ABT32.bones) == 31
    # k4abt_joint_id_t: the marker id's joint part indexes this order.
    assert [K4ABT32.joints[k] for k in (0, 3, 8, 10, 17, 26, 27, 31)] == [
        "pelvis", "neck", "l_hand", "l_thumb", "r_thumb", "head", "nose", "r_ear"
    ]  # fmt: skip
    parent = {K4ABT32.joints[v]: K4ABT32.joints[p] for v, p in enumerate(K4ABT32.parents())}
    assert parent["l_thumb"] == "l_wrist" and parent["l_hand_tip"] == "l_hand"
    assert parent["r_clavicle"] == "spine_chest" and parent["r_ear"] == "head"
    assert parent["neck"] == "spine_chest" and parent["l_hip"] == "pelvis"


def test_k4abt_retargets_by_name_to_the_models_layout_and_to_kinect() -> None:
    rec = k4abt_recording(30)
    coco = retarget(rec.joints, retarget_map(K4ABT32, COCO19))
    original = load_recording(STREAM).joints[:30]
    np.testing.assert_array_equal(coco, original)
    assert retarget(rec.joints, retarget_map(K4ABT32, KINECT_V1)).shape == (30, 20, 3)


def test_the_optical_frame_turns_y_up_without_mirroring() -> None:
    # A person facing the camera, in the optical frame: head up (y < 0), left hand on the
    # image's right (x > 0), 2 m away.
    head, left = np.array([0.0, -0.7, 2.0]), np.array([0.4, 0.0, 2.0])
    h, lh = from_optical(np.stack([head, left]))
    assert h[1] > 0 and h[2] == pytest.approx(2.0)
    # hatp's convention (the synthetic puppet, the Kinect): the left side at -x.
    assert lh[0] < 0
    # A half turn, not a flip: the frame stays right-handed, and it is its own inverse.
    basis = from_optical(np.eye(3))
    assert np.linalg.det(basis) == pytest.approx(1.0)
    points = np.float32([head, left])
    np.testing.assert_array_equal(to_optical(from_optical(points)), points)


# --- MarkerArray -> frames ---------------------------------------------------------------------


def body(offset_z: float = 0.0, body_id: int = 1) -> Rows:
    joints = k4abt_recording(1).joints[0].copy()
    joints[:, 2] += offset_z
    return marker_rows(joints, body_id)


def test_a_driver_array_gives_its_frame_in_hatps_axes_at_its_stamp() -> None:
    rec = k4abt_recording(1)
    reader = MarkerReader()
    frame = reader.read(array(marker_rows(rec.joints[0], 3), EPOCH + 0.5))
    assert frame is not None and frame.body == 3 and frame.bodies == (3,)
    assert frame.time == pytest.approx(EPOCH + 0.5)
    np.testing.assert_allclose(frame.joints, rec.joints[0], atol=1e-6)
    assert reader.read(array([])) is None
    assert reader.stats.frames == 1 and reader.stats.empty == 1


def test_malformed_markers_are_dropped_and_counted() -> None:
    good = body()
    joint = {row[0] % 100: row for row in good}
    bad: Rows = [
        (1 * 100 + 40, 0.0, 0.0, 1.0),  # joint 40: no K4ABT joint
        (-5, 0.0, 0.0, 1.0),  # a negative id
        (1 * 100 + 7, float("nan"), 0.0, 1.0),  # NaN (joint 7 is also given, valid, below)
        (1 * 100 + 8, 0.0, 0.0, 2500.0),  # millimetres
        joint[5],  # joint 5 twice
    ]
    reader = MarkerReader()
    message = array(good + bad)
    # A DELETE marker carries no position, and a marker without a pose is no marker.
    message.markers.append(array([joint[9]], action=2).markers[0])
    message.markers.append(SimpleNamespace(id=109, action=0, header=message.markers[0].header))
    frame = reader.read(message)
    assert frame is not None
    assert reader.stats.dropped_markers == 7
    np.testing.assert_allclose(frame.joints, k4abt_recording(1).joints[0], atol=1e-6)
    # Something that is no MarkerArray at all gives no frame.
    assert reader.read(SimpleNamespace()) is None and reader.stats.dropped_markers == 8


def test_several_bodies_give_the_one_nearest_the_camera_and_it_stays() -> None:
    reader = MarkerReader()
    near, far = body(0.0, body_id=2), body(1.5, body_id=7)
    frame = reader.read(array(far + near))
    assert frame is not None and frame.body == 2 and frame.bodies == (2, 7)
    # Another body a little nearer does not take over (no stream that jumps between two people)
    frame = reader.read(array(near + body(-0.1, body_id=9)))
    assert frame is not None and frame.body == 2
    # ... one clearly nearer does.
    frame = reader.read(array(near + body(-1.0, body_id=9)))
    assert frame is not None and frame.body == 9
    assert reader.stats.several_bodies == 3
    assert "nearest the camera taken (body 2, 9)" in reader.stats.describe()


def test_a_stray_marker_is_no_body_and_a_zero_stamp_takes_the_fallback() -> None:
    reader = MarkerReader()
    stray: Rows = [(500, 0.0, 0.0, 0.3)]  # body 5, one joint, right in front of the camera
    frame = reader.read(array(body() + stray, seconds=0.0), fallback=12.5)
    assert frame is not None and frame.body == 1 and frame.time == 12.5
    assert reader.stats.dropped_bodies == 1


# --- hatp import-bag ---------------------------------------------------------------------------


def imported(bag: Path, out: Path, *args: str) -> tuple[Recording, str]:
    result = runner.invoke(
        app, ["import-bag", str(bag), "--topic", TOPIC, "--out", str(out), *args]
    )
    assert result.exit_code == 0, result.output
    return load_recording(out), result.output


@pytest.mark.parametrize(
    ("storage", "compression", "name"),
    [
        (StoragePlugin.SQLITE3, CompressionMode.NONE, "bag.db3"),
        (StoragePlugin.MCAP, CompressionMode.NONE, "bag.mcap"),
        (StoragePlugin.SQLITE3, CompressionMode.FILE, "bag.db3.zstd"),
        (StoragePlugin.MCAP, CompressionMode.MESSAGE, None),
    ],
)
def test_a_bag_round_trips_through_import_bag_to_the_same_frames(
    tmp_path: Path, storage: StoragePlugin, compression: CompressionMode, name: str | None
) -> None:
    rec = k4abt_recording(90)
    folder = write_bag(tmp_path / "bag", rec, storage, compression)
    files = [p for p in folder.iterdir() if p.name != "metadata.yaml"]
    # The folder, and its one storage file alone (a .db3.zstd without its metadata too).
    sources = [folder] + ([shutil.copy(files[0], tmp_path / name)] if name else [])
    for source in sources:
        got, text = imported(Path(source), tmp_path / "out.npz", "--layout", "k4abt32")
        assert got.layout == "k4abt32" and len(got.times) == 90
        np.testing.assert_allclose(got.times, rec.times, atol=1e-6)
        np.testing.assert_allclose(got.joints, rec.joints, atol=1e-6)
        assert f"90 frames, {rec.times[-1]:.1f} s from stamp {EPOCH:.3f} s" in text
    # By default the stream is in the shipped model's layout: the coco19 stream it came from.
    got, text = imported(folder, tmp_path / "coco.npz")
    assert got.layout == "coco19" and "retargeted from k4abt32" in text
    np.testing.assert_allclose(got.joints, load_recording(STREAM).joints[:90], atol=1e-6)


def test_import_bag_says_which_body_it_took_and_shows_progress(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    rec = k4abt_recording(40)
    other = Recording(rec.times, rec.joints + np.float32([0, 0, 2]), "k4abt32")
    two = [
        (s, array(marker_rows(a, 1) + marker_rows(b, 4), s))
        for (s, _), a, b in zip(driver_arrays(rec, array), rec.joints, other.joints, strict=True)
    ]
    folder = write_bag(tmp_path / "bag", rec, extra={"/two_people": two})
    monkeypatch.setattr("hatp.cli.bags.PROGRESS_EVERY", 10)
    out = tmp_path / "out.npz"
    result = runner.invoke(
        app, ["import-bag", str(folder), "--topic", "/two_people", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert "40 frames with several bodies: the nearest the camera taken (body 1)" in result.output
    assert "importing: 30/40 messages (75 %)" in result.output


def test_bad_bags_and_topics_are_one_line_and_exit_2(tmp_path: Path) -> None:
    folder = write_bag(tmp_path / "bag", k4abt_recording(3))
    garbage = tmp_path / "garbage.db3"
    garbage.write_bytes(b"not sqlite at all" * 10)
    image = get_typestore(Stores.ROS2_JAZZY).types["std_msgs/msg/String"](data="x")
    typed = write_bag(tmp_path / "typed", k4abt_recording(3), extra={"/text": [(EPOCH, image)]})
    mcap = next(write_bag(tmp_path / "m", k4abt_recording(90), StoragePlugin.MCAP).glob("*.mcap"))
    damaged = tmp_path / "damaged.mcap"
    data = bytearray(mcap.read_bytes())
    data[len(data) // 3 : len(data) // 2] = b"\xff" * (len(data) // 2 - len(data) // 3)
    damaged.write_bytes(bytes(data))
    cases = [
        (tmp_path / "missing.db3", TOPIC, "no such bag"),
        (damaged, TOPIC, "the bag is damaged after message "),
        (garbage, TOPIC, "not a bag rosbags can read"),
        (tmp_path / "x.txt.zstd", TOPIC, "must be a compressed .db3 or .mcap"),
        (folder, "/nope", f"no topic '/nope' in the bag (its MarkerArray topics: {TOPIC})"),
        (typed, "/text", f"topic '/text' is std_msgs/msg/String, not {ARRAY}"),
    ]
    (tmp_path / "x.txt.zstd").write_bytes(b"")
    for bag, topic, message in cases:
        result = runner.invoke(
            app, ["import-bag", str(bag), "--topic", topic, "--out", str(tmp_path / "o.npz")]
        )
        assert result.exit_code == 2, result.output
        lines = result.output.strip().splitlines()
        assert len(lines) == 1 and message in lines[0], result.output


def test_recognise_and_run_take_a_stream_in_another_layout_retargeted(tmp_path: Path) -> None:
    pytest.importorskip("torch", reason="torch is not installed (the [recognition] extra)")
    k4abt = tmp_path / "k4abt.npz"
    k4abt_recording(len(load_recording(STREAM).times)).save(k4abt)
    assert load_recording(k4abt).layout == "k4abt32"
    as_is, retargeted = (runner.invoke(app, ["recognise", str(p)]) for p in (STREAM, k4abt))
    assert as_is.exit_code == 0 and retargeted.exit_code == 0, retargeted.output
    events = [ln for ln in retargeted.output.splitlines() if " s  " in ln]
    assert events and events == [ln for ln in as_is.output.splitlines() if " s  " in ln]
