"""The in-process bus: key matching, publish/subscribe, request/reply, malformed messages, and the
central node on the bus."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from hatp.execution.commands import load_scenario
from hatp.execution.events import Event, EventKind
from hatp.execution.runner import RunConfig, run_cell
from hatp.model.cell import load_cell
from hatp.model.refs import ActionRef
from hatp.model.state import WorldState
from hatp.nodes.central import run_on_bus
from hatp.planning.plan import Plan, PlannedTask
from hatp.planning.problem import Mode
from hatp.planning.snapshot import ExecutionSnapshot, Request
from hatp.planning.solvers.registry import get_solver
from hatp.transport import CellKeys, InProcBus, MessageError, TransportError, decode, encode
from hatp.transport.keys import key_matches
from hatp.transport.messages import (
    MESSAGE_TYPES,
    ActionStatus,
    Command,
    Dispatch,
    ExecControl,
    ExecRequest,
    ExecResult,
    GestureEvent,
    Heartbeat,
    JournalEvent,
    Message,
    PlanEntry,
    PlanMessage,
    PlanReply,
    PlanRequest,
    SensorReading,
    SkeletonFrame,
    WorldChange,
)

DRAPING = Path(__file__).resolve().parents[1] / "examples" / "draping"

SAMPLES: list[Message] = [
    SkeletonFrame(1.5, "cam0", "mediapipe33", ((0.0, 1.0, 2.0), (0.5, 0.5, 0.5)), 7),
    GestureEvent(2.0, "Inspection", 0.9, "recogniser"),
    Command("DrapeNext", "dashboard"),
    PlanMessage(0.0, False, "first plan", 12.5, "optimal", 3.0, (PlanEntry("t1", "robot", 0, 4),)),
    Dispatch(1.0, "transport(ply1)", "robot", 0),
    ActionStatus(2.0, "transport(ply1)", "task-done", {"mode": "robot"}),
    WorldChange(3.0, "move(ply1)", ("at(ply1, mould)",), (), (("at", "ply1", "mould"),)),
    JournalEvent(4, 5.0, "plan", None, {"replan": True}),
    Heartbeat("cell", 12.0, 3),
    PlanRequest(
        ExecutionSnapshot(
            WorldState.of([("ply-at", "ply1", "table")]),
            ("transport(ply1)",),
            requested=(Request(ActionRef("inspection", ("ply1",))),),
            now=3.0,
        ),
        "effort",
        2.0,
    ),
    PlanReply(Plan((PlannedTask("transport(ply1)", Mode.ROBOT, 0.0, 4.0),)), 1.0, ""),
    ExecRequest("run1", 3, "transport(ply1)", "move(ply1, home, table)", "robot", "motion", 4.5),
    ExecControl("run1", 3, "cancel"),
    ExecResult(
        "run1",
        3,
        "failed",
        "grasp failed",
        (SensorReading("grasp lost: ply1", (), (("holding", "ply1"),)),),
    ),
]


def test_every_message_type_round_trips() -> None:
    assert {type(m) for m in SAMPLES} == set(MESSAGE_TYPES.values())
    for message in SAMPLES:
        assert decode(encode(message)) == message


@pytest.mark.parametrize(
    "payload",
    [
        b"not json",
        b"\xff\xfe",
        b"[1, 2]",
        b'{"type": "no-such-type", "body": {}}',
        b'{"type": "gesture", "body": {"time": 1.0}}',
        b'{"type": "gesture", "body": {"time": "soon", "label": "x"}}',
        b'{"type": "gesture", "body": {"time": 1, "label": "x", "extra": 1}}',
        b'{"type": "gesture", "body": {"time": true, "label": "x"}}',
        b'{"type": "plan", "body": {"time": 0, "replan": false, "reason": "", "planning_ms": 0,'
        b' "status": "", "cost": null, "tasks": [{"task": "t"}]}}',
    ],
)
def test_malformed_payloads_are_refused(payload: bytes) -> None:
    with pytest.raises(MessageError):
        decode(payload)


def test_key_expressions() -> None:
    keys = CellKeys("draping")
    assert keys.gesture == "hatp/draping/gesture"
    assert keys.heartbeat("cell") == "hatp/draping/heartbeat/cell"
    assert key_matches(keys.all, keys.plan)
    assert key_matches("hatp/*/heartbeat/*", "hatp/kitting/heartbeat/cell")
    assert key_matches("hatp/draping/**", "hatp/draping/skeleton/cam0")
    assert key_matches("hatp/**/cam0", "hatp/draping/skeleton/cam0")
    assert key_matches("hatp/draping/**", "hatp/draping")
    assert not key_matches("hatp/draping/*", "hatp/draping/skeleton/cam0")
    assert not key_matches("hatp/draping/plan", "hatp/draping/plans")
    assert not key_matches(keys.all, "hatp/kitting/plan")
    with pytest.raises(ValueError):
        CellKeys("bad/name")


def test_publish_subscribe_by_key_expression() -> None:
    bus = InProcBus()
    keys = CellKeys("c")
    everything: list[tuple[str, Message]] = []
    gestures: list[Message] = []
    bus.subscribe(keys.all, lambda k, m: everything.append((k, m)))
    sub = bus.subscribe(keys.gesture, lambda _k, m: gestures.append(m))
    g = GestureEvent(1.0, "Inspection")
    bus.publish(keys.gesture, g)
    bus.publish(keys.command, Command("DrapeNext"))
    bus.publish("hatp/other/gesture", g)
    assert everything == [(keys.gesture, g), (keys.command, Command("DrapeNext"))]
    assert gestures == [g]
    sub.close()
    bus.publish(keys.gesture, g)
    assert gestures == [g]
    assert len(everything) == 3
    bus.close()
    bus.publish(keys.gesture, g)
    assert len(everything) == 3


def test_malformed_messages_and_failing_handlers_are_dropped(
    caplog: pytest.LogCaptureFixture,
) -> None:
    bus = InProcBus()
    got: list[Message] = []

    def broken(_key: str, _message: Message) -> None:
        raise RuntimeError("handler bug")

    bus.subscribe("hatp/c/**", broken)
    bus.subscribe("hatp/c/**", lambda _k, m: got.append(m))
    with caplog.at_level(logging.WARNING, logger="hatp.transport"):
        bus.publish_raw("hatp/c/gesture", b"{garbage")
        bus.publish_raw("hatp/c/gesture", b'{"type": "telepathy", "body": {}}')
        bus.publish("hatp/c/gesture", GestureEvent(1.0, "Inspection"))
        bus.publish_raw("hatp/c/command", b'{"type": "telepathy", "body": {}}')
    assert got == [GestureEvent(1.0, "Inspection")]
    text = caplog.text
    assert "malformed" in text and "telepathy" in text and "handler failed" in text
    # Logged once per kind (here: per key), every drop counted.
    assert text.count("malformed message on hatp/c/gesture") == 1
    assert bus.drops.counts == {
        "a malformed message on hatp/c/gesture": 2,
        "a malformed message on hatp/c/command": 1,
    }


def test_request_reply() -> None:
    bus = InProcBus()
    keys = CellKeys("c")
    with pytest.raises(TransportError):
        bus.request(keys.planner, PlanRequest())
    service = bus.serve(keys.planner, lambda m: PlanReply(None, 0.0, f"got {type(m).__name__}"))
    with pytest.raises(TransportError):
        bus.serve(keys.planner, lambda m: m)
    assert bus.request(keys.planner, PlanRequest()) == PlanReply(None, 0.0, "got PlanRequest")
    service.close()
    with pytest.raises(TransportError):
        bus.request(keys.planner, PlanRequest())

    def failing(_m: Message) -> Message:
        raise RuntimeError("planner bug")

    bus.serve(keys.planner, failing)
    with pytest.raises(TransportError, match="failed"):
        bus.request(keys.planner, PlanRequest())


def test_the_scenario_on_the_bus_matches_the_plain_run() -> None:
    cell = load_cell(DRAPING)
    scenario = load_scenario(DRAPING / "scenario.yaml", set(cell.gestures))
    plain = run_cell(cell, RunConfig(get_solver("auto"), scenario=scenario))
    bus = InProcBus()
    keys = CellKeys("draping")
    seen: list[Event] = []
    plans: list[PlanMessage] = []

    def on_event(_key: str, m: Message) -> None:
        assert isinstance(m, JournalEvent)
        seen.append(m.to_event())

    bus.subscribe(keys.event, on_event)
    bus.subscribe(keys.plan, lambda _k, m: plans.append(m) if isinstance(m, PlanMessage) else None)
    on_bus = run_on_bus(cell, RunConfig(get_solver("auto"), scenario=scenario), bus, keys)
    assert on_bus.reached_goal
    assert [(e.kind, e.task) for e in on_bus.events] == [(e.kind, e.task) for e in plain.events]
    assert [(e.kind, e.task, e.data) for e in seen] == [
        (e.kind, e.task, e.data) for e in on_bus.events
    ]
    assert len(plans) == on_bus.count(EventKind.PLAN)


def test_commands_from_the_bus_reach_the_node() -> None:
    cell = load_cell(DRAPING)
    bus = InProcBus()
    keys = CellKeys("draping")

    def on_event(event: Event) -> None:
        # An operator button pressed as soon as the first ply is being transported.
        if event.kind is EventKind.DISPATCH and event.task == "transport(ply1)":
            bus.publish(keys.command, Command("Detection", "test"))

    result = run_on_bus(cell, RunConfig(get_solver("greedy")), bus, keys, on_event)
    commands = [e for e in result.events if e.kind is EventKind.COMMAND]
    assert [e.data["gesture"] for e in commands][:1] == ["Detection"]
    assert any(e.kind is EventKind.PLAN and "Detection" in e.data["reason"] for e in result.events)
