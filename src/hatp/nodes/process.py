"""A node as a process: its bus on Zenoh (or the ROS graph), its work on an asyncio loop, until
SIGTERM or Ctrl-C.

One signal, one stop: whoever ends a node sends it one SIGTERM and waits; the node closes its
bus and exits 0. A second signal while it closes is ignored, not fatal (see :func:`run_process`).
"""

from __future__ import annotations

import asyncio
import signal
import subprocess
import time
from collections.abc import Awaitable, Callable, Sequence
from types import FrameType
from typing import TYPE_CHECKING, Any, TypeVar

from hatp.transport.bus import Bus

if TYPE_CHECKING:
    from hatp.transport.ros2_bus import Ros2BusConfig
    from hatp.transport.zenoh_bus import ZenohConfig

T = TypeVar("T")

NodeMain = Callable[[Bus, asyncio.Event], Awaitable[T]]
"""A node's work: runs on ``bus`` until it is done or the event (stop) is set."""

STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)
"""The signals that stop a node."""


def stop_processes(procs: Sequence[subprocess.Popen[Any]], timeout: float = 10.0) -> None:
    """End node processes: one SIGTERM each, all at once (they close their buses together),
    then wait; SIGKILL only for those not gone within ``timeout`` seconds."""
    for proc in procs:
        if proc.poll() is None:
            proc.terminate()
    deadline = time.monotonic() + timeout
    for proc in procs:
        try:
            proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def stop_process(proc: subprocess.Popen[Any], timeout: float = 10.0) -> None:
    """End one node process (:func:`stop_processes`)."""
    stop_processes([proc], timeout)


class _Stop:
    """The stop of one node process, whatever signal asks for it and whenever it comes: before
    the loop runs (remembered), while it runs (the stop event), and after (already stopping:
    ignored, where the default action would kill the node while it closes its bus)."""

    def __init__(self) -> None:
        self.requested = False
        self.event: asyncio.Event | None = None

    def on_signal(self, _signum: int, _frame: FrameType | None) -> None:
        self.requested = True

    def request(self) -> None:
        self.requested = True
        if self.event is not None:
            self.event.set()


def run_process(main: NodeMain[T], config: ZenohConfig | Ros2BusConfig) -> T:
    """Open a Zenoh bus (``config``: endpoints, credentials), or a ROS 2 one, and run ``main``
    on it until it returns; SIGTERM and SIGINT set its
    stop event, so the node closes its bus cleanly when ``hatp up`` (or a test) ends it. Call
    it once, from the main thread of a node process: the process ignores both signals after
    it (it is ending)."""
    from hatp.transport.zenoh_bus import ZenohBus, ZenohConfig

    stop = _Stop()
    for sig in STOP_SIGNALS:
        signal.signal(sig, stop.on_signal)

    async def body(bus: Bus) -> T:
        stop.event = asyncio.Event()
        if stop.requested:
            stop.event.set()
        loop = asyncio.get_running_loop()
        for sig in STOP_SIGNALS:
            # The loop's own handler wakes it at once, whichever thread the signal lands on.
            loop.add_signal_handler(sig, stop.request)
        try:
            return await main(bus, stop.event)
        finally:
            for sig in STOP_SIGNALS:
                # Removing the loop's handler resets the signal to its default (a kill):
                # the node's own handler takes over again until the bus is closed.
                loop.remove_signal_handler(sig)
                signal.signal(sig, stop.on_signal)

    try:
        with ZenohBus(config) if isinstance(config, ZenohConfig) else config.open() as bus:
            return asyncio.run(body(bus))
    finally:
        # The node is on its way out: a late signal must not turn its exit code 0 into -15.
        # Ignored, not handled: Python's finalization restores the default action (a kill) of
        # a signal with a handler, but leaves an ignored one ignored.
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
