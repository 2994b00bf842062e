"""Skeletons from ROS 2: body-tracking MarkerArrays published by a test rclpy node are recognised
by the shipped model (k4abt32 retargeted to its coco19) and drive a replan of the central node;
malformed markers are dropped. Real rclpy, the nodes as processes, inside scripts/loopback-only.
"""

from __future__ import annotations

import asyncio
import os
import re
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("torch", reason="gesture recognition needs the [recognition] extra")
pytest.importorskip("zenoh", reason="the recogniser node's bus needs the [distributed] extra")

from hatp.cli.nodes import free_endpoint
from hatp.nodes.process import stop_process
from hatp.recognition.stream import Recording
from hatp.transport.ros2 import RosNode, import_interface
from tests.conftest import EXAMPLES, until
from tests.skeleton_markers import EPOCH, Rows, k4abt_recording, marker_rows, stamp_of

pytestmark = pytest.mark.ros2

DRAPING = EXAMPLES / "draping"
TOPIC = "/hatp_test/body_tracking_data"
SPEED = 2.0
"""Frames are published this much faster than they were recorded (their stamps keep the
recorded clock: the recogniser goes by the stamps)."""
HATP = (sys.executable, "-m", "hatp.cli")
FIRST_GESTURE_FRAMES = 200
"""The stream's first 6.6 s: the Detection gesture (1.9-4.3 s) and some standing after it."""


def rclpy_array(rows: Rows, seconds: float, action: int = 0) -> Any:
    """An rclpy MarkerArray of the driver's markers ``rows``, stamped ``seconds``."""
    marker_array = import_interface("visualization_msgs/msg/MarkerArray")
    marker = import_interface("visualization_msgs/msg/Marker")
    sec, nanosec = stamp_of(seconds)
    out = marker_array()
    for marker_id, x, y, z in rows:
        m = marker()
        m.header.frame_id = "depth_camera_link"
        m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
        m.id, m.type, m.action = marker_id, marker.SPHERE, action
        m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z
        m.pose.orientation.w = 1.0
        out.markers.append(m)
    return out


def publish(
    ros: RosNode,
    recording: Recording,
    noisy: bool = False,
    read: Callable[[], int] | None = None,
    speed: float = SPEED,
) -> int:
    """Publish ``recording`` on TOPIC as the Azure Kinect driver would (once a subscriber is
    there), SPEED times faster; ``noisy``: with malformed markers and a second, farther body;
    ``read``: how many arrays the receiver has read (then at most half its queue is in flight:
    on a loaded machine a starved receiver's queue would overflow, and the test is about what
    it recognises, not about the machine); ``speed``: how much faster than recorded. Returns the
    malformed markers sent."""
    # Reliable, 100 deep like the subscription: a sample not acknowledged yet stays to be resent.
    marker_array = import_interface("visualization_msgs/msg/MarkerArray")
    pub = ros.node.create_publisher(marker_array, TOPIC, 100)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0:
        assert time.monotonic() < deadline, "the recogniser never subscribed"
        time.sleep(0.05)
    malformed = 0
    start = time.monotonic()
    for k, (t, joints) in enumerate(recording.frames()):
        rows = marker_rows(joints, body=1)
        if noisy and k % 10 == 0:
            far = joints.copy()
            far[:, 2] += 2.0
            rows += marker_rows(far, body=2)
            rows += [(1 * 100 + 55, 0.0, 0.0, 1.0), (1 * 100 + 7, 0.0, float("inf"), 1.0)]
            malformed += 2
        pub.publish(rclpy_array(rows, EPOCH + t))
        if read is not None:
            assert until(lambda k=k: k + 1 - read() <= 50, 30), "the receiver stopped reading"
        ahead = start + t / speed - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)
    return malformed


def test_markers_on_a_topic_are_recognised_like_the_recorded_stream() -> None:
    from hatp.nodes.recogniser import RecogniserNode, run_recogniser
    from hatp.recognition.model import DRAPING_MODEL, GestureModel
    from hatp.recognition.stream import StreamingRecogniser, load_recording
    from hatp.transport.inproc import InProcBus
    from hatp.transport.keys import CellKeys
    from tests.skeleton_markers import STREAM

    model = GestureModel.load(DRAPING_MODEL)
    coco = load_recording(STREAM)
    n = FIRST_GESTURE_FRAMES
    offline = [
        e.label
        for e in StreamingRecogniser(model).run(zip(coco.times[:n], coco.joints[:n], strict=True))
    ]
    assert offline == ["Detection"]
    heard: list[str] = []
    with InProcBus() as bus:
        keys = CellKeys("draping")
        node = RecogniserNode(model, bus, keys)
        bus.subscribe(keys.gesture, lambda _k, m: heard.append(m.label))  # type: ignore[attr-defined]

        async def main() -> None:
            stop = asyncio.Event()
            task = asyncio.ensure_future(run_recogniser(node, stop, ros2_topic=TOPIC))
            with RosNode("hatp_test_tracker") as ros:

                def read() -> int:
                    reader = node.markers.get(TOPIC)
                    return 0 if reader is None else reader.stats.messages

                await asyncio.to_thread(publish, ros, k4abt_recording(n), read=read)
                # The last frames reach the node's loop after the last publish.
                for _ in range(100):
                    if node.markers[TOPIC].stats.messages == n:
                        break
                    await asyncio.sleep(0.05)
            stop.set()
            await task

        asyncio.run(main())
    stats = node.markers[TOPIC].stats
    assert stats.messages == n and stats.frames == n and stats.dropped_markers == 0
    assert heard == offline and node.frames == n


def lines_of(proc: subprocess.Popen[str]) -> tuple[list[str], threading.Event]:
    """The lines ``proc`` prints, as they come."""
    lines: list[str] = []
    closed = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
        closed.set()

    threading.Thread(target=read, daemon=True).start()
    return lines, closed


def hatp(*args: str) -> subprocess.Popen[str]:
    cmd = [*HATP, *args]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env
    )


def test_a_marker_stream_drives_a_replan_through_the_recogniser_node() -> None:
    endpoint = free_endpoint()
    central = hatp(
        "node", "central", str(DRAPING), "--listen", endpoint, "--wait-for", "recogniser"
    )
    recogniser = hatp(
        "node", "recogniser", str(DRAPING), "--connect", endpoint, "--ros2-topic", TOPIC
    )
    try:
        events, _ = lines_of(central)
        report, closed = lines_of(recogniser)
        # The central node plans once the recogniser beats.
        assert until(lambda: any(" plan " in f" {e} " for e in events), 60), "".join(events)
        with RosNode("hatp_test_tracker") as ros:
            # At the recorded rate, as a driver publishes: the node is another process, so
            # there is no read count to pace on, and at twice the rate a node starved by the
            # rest of the suite fell more than its queue behind (2 gestures from 166 arrays
            # read, and once no command in 20 s, in clean-clone runs of the suite).
            malformed = publish(
                ros, k4abt_recording(FIRST_GESTURE_FRAMES), noisy=True, speed=1.0
            )

        def replanned() -> bool:
            command = next(
                (k for k, e in enumerate(events) if "gesture=Detection" in e and "command" in e),
                None,
            )
            return command is not None and any(
                e.split()[1:2] == ["plan"] for e in events[command + 1 :]
            )

        assert until(replanned, 30), "".join(events) + "".join(report)
    finally:
        stop_process(recogniser)
        stop_process(central)
    assert closed.wait(10), "".join(report)
    # The report is one line, which the console wraps at 80 columns off a terminal.
    summary = " ".join("".join(report).split())
    assert recogniser.returncode == 0, summary
    assert "1 gestures" in summary, summary
    # Stopped once it has replanned, the node may not have read every array published, but all
    # up to the gesture's (frame 101), among them the noisy 0, 10, ..., 100; every one it read
    # with a second body also had two malformed markers.
    counts = re.search(
        r"(\d+) frames with several bodies: the nearest the camera taken \(body 1\); "
        r"(\d+) malformed markers dropped",
        summary,
    )
    assert counts is not None, summary
    several, dropped = map(int, counts.groups())
    assert several >= 11 and dropped == 2 * several <= malformed, summary


def test_a_topic_name_ros_refuses_is_one_line_and_exit_2() -> None:
    done = subprocess.run(
        [*HATP, "node", "recogniser", str(DRAPING), "--ros2-topic", "body tracking"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "--ros2-topic" in lines[0] and "no ROS 2 topic name" in lines[0]


def test_hatp_up_hands_its_ros2_topic_to_the_recogniser_and_checks_it_first(
    tmp_path: Path,
) -> None:
    from hatp.cli.nodes import UpOptions, node_command

    options = UpOptions(ros2_topic=TOPIC)
    cmd = node_command("recogniser", DRAPING, "tcp/127.0.0.1:7447", options)
    assert cmd[cmd.index("--ros2-topic") + 1] == TOPIC
    assert "--ros2-topic" not in node_command("planner", DRAPING, "tcp/127.0.0.1:7447", options)
    done = subprocess.run(
        [*HATP, "up", str(DRAPING), "--ros2-topic", "body tracking", "--gantt",
         str(tmp_path / "g.png")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "no ROS 2 topic name" in lines[0], done.stderr
    assert "nodes on" not in done.stdout  # refused before any node started


def test_all_on_the_ros_graph_markers_drive_a_replan_and_the_robot_moves_over_ros2() -> None:
    # A ROS-native cell: a body tracker's markers -> the recogniser (its bus the ROS graph) ->
    # hatp node ros2 -> the robot's actions on the fake robot. No Zenoh anywhere.
    from hatp.transport.keys import CellKeys
    from hatp.transport.messages import Heartbeat, JournalEvent, Message
    from hatp.transport.ros2_bus import Ros2Bus
    from tests.test_ros2_executor import BINDINGS, robot

    keys = CellKeys("draping")
    events: list[JournalEvent] = []
    beats: set[str] = set()

    def on(_key: str, message: Message) -> None:
        if isinstance(message, JournalEvent):
            events.append(message)
        elif isinstance(message, Heartbeat):
            beats.add(message.node)

    with Ros2Bus(name="hatp_test_watcher") as watcher, robot(10.0) as fake:
        watcher.subscribe(keys.event, on)
        watcher.subscribe(keys.heartbeat("*"), on)
        recogniser = hatp(
            "node", "recogniser", str(DRAPING), "--transport", "ros2", "--ros2-topic", TOPIC
        )
        central = None
        try:
            assert until(lambda: "recogniser" in beats, 60), "no recogniser heartbeat"
            central = hatp(
                "node", "ros2", str(DRAPING), "--speed", "10", "--bindings", str(BINDINGS),
                "--watch", "recogniser=5",
            )
            assert until(lambda: any(e.kind == "dispatch" for e in list(events)), 60)
            with RosNode("hatp_test_tracker") as ros:
                publish(ros, k4abt_recording(FIRST_GESTURE_FRAMES))

            def replanned() -> bool:
                seen = list(events)
                command = next(
                    (k for k, e in enumerate(seen)
                     if e.kind == "command" and e.data.get("gesture") == "Detection"),
                    None,
                )
                return command is not None and any(
                    e.kind == "plan" and e.data.get("replan") for e in seen[command + 1 :]
                )

            assert until(replanned, 30), [(e.kind, e.data) for e in events][-20:]
        finally:
            for proc in (central, recogniser):
                if proc is not None:
                    stop_process(proc)
    assert recogniser.returncode == 0 and central is not None and central.returncode == 0
    assert any("fake-robot: accept" in ln for ln in fake.lines), fake.lines
