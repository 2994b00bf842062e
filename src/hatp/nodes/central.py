"""The central node on the bus: it publishes every event (:mod:`hatp.transport.bridge`) and takes
gestures and operator commands from the bus, besides the scripted scenario."""

from __future__ import annotations

import asyncio
import dataclasses
from collections.abc import Callable
from typing import Any

from hatp.execution.central import CentralNode, RunResult
from hatp.execution.clock import run_simulated
from hatp.execution.events import Event
from hatp.execution.runner import RunConfig, run_node
from hatp.model.cell import Cell
from hatp.transport.bridge import EventPublisher, attach_commands, attach_heartbeats
from hatp.transport.bus import Bus
from hatp.transport.keys import CellKeys


async def run_central(
    cell: Cell,
    config: RunConfig,
    bus: Bus,
    keys: CellKeys,
    listener: Callable[[Event], None] | None = None,
) -> RunResult:
    """Run the central node on the simulated cell, connected to ``bus``, in the running loop.

    Args:
        cell: The cell.
        config: Solver, faults, scenario, journal, real time (as for ``run_cell``).
        bus: Where events go and gestures and commands come from.
        keys: The cell's keys.
        listener: Also called with every event, after it is published.
    """
    loop = asyncio.get_running_loop()
    subs: list[Any] = []

    def connect(node: CentralNode) -> None:
        subs.extend(attach_commands(bus, keys, loop, node.command))
        subs.append(attach_heartbeats(bus, keys, loop, node.heartbeat))

    try:
        return await run_node(cell, config, EventPublisher(bus, keys, listener), connect)
    finally:
        for sub in subs:
            sub.close()


def run_on_bus(
    cell: Cell,
    config: RunConfig,
    bus: Bus,
    keys: CellKeys,
    listener: Callable[[Event], None] | None = None,
) -> RunResult:
    """:func:`run_central` on its own loop: the wall clock with ``config.realtime``, else
    simulated time (where commands from other threads land at whatever cell time it has
    reached)."""
    coro = run_central(cell, config, bus, keys, listener)
    return asyncio.run(coro) if config.realtime else run_simulated(coro)


def serve_node(
    cell: Cell,
    config: RunConfig,
    listen: tuple[str, ...],
    connect: tuple[str, ...],
    listener: Callable[[Event], None] | None = None,
) -> RunResult:
    """``hatp node central``: the central node as a process on Zenoh, on the wall clock."""
    from hatp.transport.zenoh_bus import ZenohBus, ZenohConfig

    keys = CellKeys(cell.path.name)
    with ZenohBus(ZenohConfig(listen=listen, connect=connect)) as bus:
        return run_on_bus(cell, dataclasses.replace(config, realtime=True), bus, keys, listener)
