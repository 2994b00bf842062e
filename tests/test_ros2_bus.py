"""The ROS 2 bus: hatp's keys as ROS topics (std_msgs/String, hatp's JSON), wildcards over the
known topics and the graph, request/reply over a pair of topics, malformed payloads dropped."""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterator

import pytest

from hatp.transport.bus import TransportError
from hatp.transport.keys import CellKeys
from hatp.transport.messages import Command, GestureEvent, Heartbeat, Message, PlanRequest
from hatp.transport.ros2 import RosNode, import_interface
from hatp.transport.ros2_bus import Ros2Bus, qos_of, topic_of
from tests.conftest import until

pytestmark = pytest.mark.ros2

KEYS = CellKeys("draping")


class Inbox:
    def __init__(self) -> None:
        self.got: list[tuple[str, Message]] = []
        self.lock = threading.Lock()

    def __call__(self, key: str, message: Message) -> None:
        with self.lock:
            self.got.append((key, message))


@pytest.fixture
def buses() -> Iterator[tuple[Ros2Bus, Ros2Bus]]:
    with Ros2Bus(name="hatp_test_a") as a, Ros2Bus(name="hatp_test_b") as b:
        yield a, b


def test_keys_become_valid_ros_topics_and_qos_follows_the_key() -> None:
    assert topic_of("hatp/draping/heartbeat/cell") == "/hatp/draping/heartbeat/cell"
    assert topic_of("hatp/hrc-alb/skeleton/0cam.left") == "/hatp/hrc_alb/skeleton/_0cam_left"
    assert qos_of(KEYS.plan).latched and qos_of(KEYS.plan).depth == 1
    assert not qos_of(KEYS.heartbeat("cell")).reliable
    assert qos_of(KEYS.command).reliable and not qos_of(KEYS.command).latched


def test_a_message_crosses_between_two_nodes_and_a_late_joiner_gets_the_plan(
    buses: tuple[Ros2Bus, Ros2Bus],
) -> None:
    a, b = buses
    inbox = Inbox()
    b.subscribe(KEYS.command, inbox)
    assert until(lambda: a.subscribers(KEYS.command) == 1)
    a.publish(KEYS.command, Command("Inspection", "test"))
    assert until(lambda: bool(inbox.got))
    assert inbox.got == [(KEYS.command, Command("Inspection", "test"))]
    # The plan topic is latched: a subscriber that comes later still gets the last one.
    a.publish(KEYS.plan, Command("x"))
    late = Inbox()
    b.subscribe(KEYS.plan, late)
    assert until(lambda: bool(late.got))


def test_wildcards_cover_the_known_topics_and_the_graphs(
    buses: tuple[Ros2Bus, Ros2Bus],
) -> None:
    a, b = buses
    beats = Inbox()
    everything = Inbox()
    b.subscribe(KEYS.heartbeat("*"), beats)
    b.subscribe(KEYS.all, everything)
    # "sorter" is no known node: its topic is found on the ROS graph.
    for node in ("cell", "sorter"):
        a.publish(KEYS.heartbeat(node), Heartbeat(node, 0.0))
    a.publish(KEYS.gesture, GestureEvent(1.0, "Detection"))
    seen = {
        "beats": lambda: {k for k, _ in beats.got},
        "all": lambda: {k for k, _ in everything.got},
    }

    def heard() -> bool:
        for node in ("cell", "sorter"):
            a.publish(KEYS.heartbeat(node), Heartbeat(node, 0.0))
        a.publish(KEYS.gesture, GestureEvent(1.0, "Detection"))
        want = {KEYS.heartbeat("cell"), KEYS.heartbeat("sorter")}
        return seen["beats"]() == want and seen["all"]() == want | {KEYS.gesture}

    assert until(heard, 10.0)


def test_request_reply_with_a_correlation_id_and_no_service_named(
    buses: tuple[Ros2Bus, Ros2Bus],
) -> None:
    a, b = buses
    with pytest.raises(TransportError, match="no service on hatp/draping/planner"):
        a.request(KEYS.planner, PlanRequest(), timeout=0.3)
    b.serve(KEYS.planner, lambda m: Command("pong", source=type(m).__name__))
    assert a.request(KEYS.planner, PlanRequest(), timeout=5.0) == Command("pong", "PlanRequest")
    # Two clients at once: each gets its own reply.
    c = Ros2Bus(name="hatp_test_c")
    try:
        replies: list[Message] = []
        t = threading.Thread(target=lambda: replies.append(c.request(KEYS.planner, PlanRequest())))
        t.start()
        assert a.request(KEYS.planner, PlanRequest()) == Command("pong", "PlanRequest")
        t.join()
        assert replies == [Command("pong", "PlanRequest")]
    finally:
        c.close()


def test_malformed_payloads_are_logged_once_and_dropped(
    buses: tuple[Ros2Bus, Ros2Bus], caplog: pytest.LogCaptureFixture
) -> None:
    a, b = buses
    inbox = Inbox()
    b.subscribe(KEYS.command, inbox)
    assert until(lambda: a.subscribers(KEYS.command) == 1)
    with caplog.at_level(logging.WARNING, "hatp.transport"):
        for bad in (b"not json", b'{"type": "command", "body": {"gesture": 3}}', b"\xff"):
            a.publish_raw(KEYS.command, bad)
        a.publish(KEYS.command, Command("Inspection"))
        assert until(lambda: bool(inbox.got))
    assert inbox.got == [(KEYS.command, Command("Inspection"))]
    assert b.drops.counts["a malformed message on hatp/draping/command"] == 3
    assert [r.message for r in caplog.records].count(
        next(r.message for r in caplog.records if "malformed" in r.message)
    ) == 1


def test_a_bus_on_a_given_node_leaves_the_node_open() -> None:
    string = import_interface("std_msgs/msg/String")
    with RosNode("hatp_test_shared") as node:
        bus = Ros2Bus(node)
        bus.subscribe(KEYS.all, Inbox())
        bus.publish(KEYS.command, Command("x"))
        bus.close()
        assert not node.closed
        node.node.create_publisher(string, "/hatp/test/after", 10)
        with pytest.raises(TransportError, match="closed"):
            bus.publish(KEYS.command, Command("x"))


def test_the_planner_service_answers_over_ros2_with_a_checked_plan(
    buses: tuple[Ros2Bus, Ros2Bus],
) -> None:
    from hatp.bench.transport import replan_snapshot
    from hatp.model.cell import load_cell
    from hatp.nodes.planner import BusPlanService, PlannerService
    from hatp.planning.replan import Planner
    from hatp.planning.solvers.registry import get_solver
    from tests.conftest import EXAMPLES

    a, b = buses
    cell = load_cell(EXAMPLES / "draping")
    b.serve(KEYS.planner, PlannerService(Planner(cell, get_solver("greedy"))))
    checker = Planner(cell, get_solver("greedy"))
    snapshot = replan_snapshot(cell, checker)
    plan = BusPlanService(a, KEYS, checker, 10.0).replan(snapshot)
    assert {e.task for e in plan.tasks}.isdisjoint(snapshot.done)
