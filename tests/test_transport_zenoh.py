"""The Zenoh bus between two processes on loopback (127.0.0.1 only, no multicast)."""

from __future__ import annotations

import socket
import subprocess
import sys
import textwrap
import threading
import time

import pytest

pytest.importorskip("zenoh", reason="eclipse-zenoh is not installed (the [distributed] extra)")

from hatp.transport import CellKeys, TransportError
from hatp.transport.messages import (
    Command,
    GestureEvent,
    Message,
    PlanReply,
    PlanRequest,
)
from hatp.transport.zenoh_bus import ZenohBus, ZenohConfig

# The other process: answers planner requests and turns every gesture into a command, until it
# has seen a "stop" gesture (or 30 s, whatever comes first).
PEER = textwrap.dedent(
    """
    import sys, threading
    from hatp.transport import CellKeys
    from hatp.transport.messages import Command, GestureEvent, PlanReply
    from hatp.transport.zenoh_bus import ZenohBus, ZenohConfig

    keys = CellKeys("rt")
    done = threading.Event()
    bus = ZenohBus(ZenohConfig(listen=(), connect=(sys.argv[1],)))

    def on_gesture(key, m):
        if isinstance(m, GestureEvent):
            if m.label == "stop":
                done.set()
            else:
                bus.publish(keys.command, Command(m.label, "peer"))

    bus.subscribe(keys.gesture, on_gesture)
    bus.serve(keys.planner, lambda m: PlanReply(None, 1.5, "peer saw " + type(m).__name__))
    print("ready", flush=True)
    done.wait(30)
    bus.close()
    """
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_round_trip_between_two_processes_on_loopback() -> None:
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    keys = CellKeys("rt")
    bus = ZenohBus(ZenohConfig(listen=(endpoint,)))
    got: list[Message] = []
    arrived = threading.Event()

    def on_command(_key: str, m: Message) -> None:
        got.append(m)
        arrived.set()

    bus.subscribe(keys.command, on_command)
    peer = subprocess.Popen(
        [sys.executable, "-c", PEER, endpoint], stdout=subprocess.PIPE, text=True
    )
    try:
        assert peer.stdout is not None
        assert peer.stdout.readline().strip() == "ready"
        # The peer's subscriber may take a moment to be known here: resend until it answers.
        deadline = time.monotonic() + 10
        while not arrived.is_set() and time.monotonic() < deadline:
            bus.publish_raw(keys.gesture, b"{not a message")  # must not kill the peer
            bus.publish(keys.gesture, GestureEvent(1.0, "Inspection", 0.9))
            arrived.wait(0.2)
        assert got and got[0] == Command("Inspection", "peer")
        reply = bus.request(keys.planner, PlanRequest(), timeout=5.0)
        assert reply == PlanReply(None, 1.5, "peer saw PlanRequest")
        assert bus.peers()
        bus.publish(keys.gesture, GestureEvent(2.0, "stop"))
        assert peer.wait(10) == 0
        with pytest.raises(TransportError):
            bus.request(keys.planner, PlanRequest(), timeout=0.5)
    finally:
        if peer.poll() is None:
            peer.kill()
        bus.close()


def test_defaults_stay_on_loopback_without_multicast() -> None:
    cfg = ZenohConfig()
    assert all("127.0.0.1" in e for e in cfg.listen)
    assert not cfg.multicast_scouting and not cfg.connect
