"""A node as a process: its bus on Zenoh, its work on an asyncio loop, until SIGTERM or Ctrl-C."""

from __future__ import annotations

import asyncio
import contextlib
import signal
import subprocess
from collections.abc import Awaitable, Callable
from typing import Any, TypeVar

from hatp.transport.bus import Bus

T = TypeVar("T")

NodeMain = Callable[[Bus, asyncio.Event], Awaitable[T]]
"""A node's work: runs on ``bus`` until it is done or the event (stop) is set."""


def stop_process(proc: subprocess.Popen[Any], timeout: float = 10.0) -> None:
    """End a node process: SIGTERM (it closes its bus), SIGKILL if it is not gone in time."""
    if proc.poll() is None:
        proc.terminate()
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def run_process(main: NodeMain[T], listen: tuple[str, ...], connect: tuple[str, ...]) -> T:
    """Open a Zenoh bus and run ``main`` on it; SIGTERM and SIGINT set its stop event, so the
    node closes its bus cleanly when ``hatp up`` (or a test) ends it."""
    from hatp.transport.zenoh_bus import ZenohBus, ZenohConfig

    async def body(bus: Bus) -> T:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, stop.set)
        return await main(bus, stop)

    with ZenohBus(ZenohConfig(listen=listen, connect=connect)) as bus:
        return asyncio.run(body(bus))
