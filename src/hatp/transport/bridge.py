"""Between the central node and the bus: its events out as typed messages, gestures and operator
commands in."""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from hatp.execution.commands import OperatorCommand
from hatp.execution.events import Event, EventKind
from hatp.transport.bus import Bus, Subscription, on_loop
from hatp.transport.heartbeat import HeartbeatCheck
from hatp.transport.keys import CellKeys
from hatp.transport.messages import (
    ActionStatus,
    Command,
    Dispatch,
    GestureEvent,
    JournalEvent,
    Message,
    PlanEntry,
    PlanMessage,
    WorldChange,
)

_STATUS_KINDS = frozenset(
    {
        EventKind.STEP,
        EventKind.TASK_DONE,
        EventKind.TASK_FAILED,
        EventKind.INTERRUPTED,
        EventKind.FAILURE,
        EventKind.PRECONDITION,
        EventKind.RECOVERY,
    }
)


def event_messages(event: Event, keys: CellKeys) -> list[tuple[str, Message]]:
    """The ``(key, message)`` pairs an event is published as: always the journal event, and the
    typed message of its kind (plan, dispatch, status, world change) where it has one."""
    out: list[tuple[str, Message]] = [(keys.event, JournalEvent.from_event(event))]
    d = event.data
    if event.kind is EventKind.PLAN:
        tasks = tuple(PlanEntry(str(t), str(m), float(s), float(e)) for t, m, s, e in d["tasks"])
        out.append(
            (
                keys.plan,
                PlanMessage(
                    event.time,
                    bool(d.get("replan")),
                    str(d.get("reason", "")),
                    float(d.get("planning_ms", 0.0)),
                    str(d.get("status", "")),
                    None if d.get("cost") is None else float(d["cost"]),
                    tasks,
                ),
            )
        )
    elif event.kind is EventKind.DISPATCH and event.task:
        out.append(
            (
                keys.dispatch,
                Dispatch(
                    event.time, event.task, str(d.get("mode", "")), int(d.get("from_step", 0))
                ),
            )
        )
    elif event.kind in _STATUS_KINDS and event.task:
        out.append((keys.status, ActionStatus(event.time, event.task, event.kind.value, dict(d))))
    if event.kind in (EventKind.STEP, EventKind.SENSOR) and "state" in d:
        source = str(d.get("step") or d.get("name") or "")
        out.append(
            (
                keys.world,
                WorldChange(
                    event.time,
                    source,
                    tuple(d.get("add", ())),
                    tuple(d.get("delete", ())),
                    tuple(tuple(str(x) for x in a) for a in d["state"]),
                ),
            )
        )
    return out


class EventPublisher:
    """A central-node listener that publishes every event on the bus.

    Args:
        bus: Where to publish.
        keys: The cell's keys.
        then: Also called with every event (the scenario triggers, a live view).
    """

    def __init__(
        self, bus: Bus, keys: CellKeys, then: Callable[[Event], None] | None = None
    ) -> None:
        self.bus = bus
        self.keys = keys
        self.then = then

    def __call__(self, event: Event) -> None:
        """Publish ``event``."""
        for key, message in event_messages(event, self.keys):
            self.bus.publish(key, message)
        if self.then is not None:
            self.then(event)


def attach_commands(
    bus: Bus,
    keys: CellKeys,
    loop: asyncio.AbstractEventLoop,
    command: Callable[[OperatorCommand], None],
) -> list[Subscription]:
    """Feed gestures and operator commands from the bus to ``command`` (``CentralNode.command``)
    on ``loop``'s thread, each with its sender as the source whose rate limit it counts against;
    other messages on those keys, and gestures whose confidence is not in [0, 1], are dropped."""

    def on_message(key: str, message: Message) -> None:
        if isinstance(message, GestureEvent) and key == keys.gesture:
            if not 0.0 <= message.confidence <= 1.0:
                bus.drops.drop(f"a gesture out of range on {key}", f"{message.confidence!r}")
                return
            source = message.source or "recogniser"
            command(OperatorCommand(message.label, message.confidence, source))
        elif isinstance(message, Command) and key == keys.command:
            command(OperatorCommand(message.gesture, source=message.source or "operator"))
        else:
            bus.drops.other_kind(key, message)

    handler = on_loop(loop, on_message)
    return [bus.subscribe(keys.gesture, handler), bus.subscribe(keys.command, handler)]


def attach_heartbeats(
    bus: Bus,
    keys: CellKeys,
    loop: asyncio.AbstractEventLoop,
    heartbeat: Callable[[str], None],
) -> Subscription:
    """Feed every node's heartbeats to ``heartbeat`` (``CentralNode.heartbeat``) on ``loop``;
    a heartbeat on another node's key, of a second run of a live node, or played back, is
    dropped (:class:`~hatp.transport.heartbeat.HeartbeatCheck`)."""
    check = HeartbeatCheck(bus.drops)

    def on_message(key: str, message: Message) -> None:
        node = check.node_of(key, message)
        if node is not None:
            heartbeat(node)

    return bus.subscribe(keys.heartbeat("*"), on_loop(loop, on_message))
