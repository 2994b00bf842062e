"""``hatp node sim-cell``: the simulated cell's executors and sensors as a node of their own,
serving the central node's execution requests over the bus and sending heartbeats as ``cell``."""

from __future__ import annotations

import asyncio

from hatp.execution.sim import SimulatedCell
from hatp.model.cell import Cell
from hatp.transport.bus import Bus
from hatp.transport.executor import ExecutorService
from hatp.transport.heartbeat import PERIOD, beating
from hatp.transport.keys import CellKeys

ROLE = "cell"
"""The heartbeat name of the cell node (what ``--watch cell=SECONDS`` watches)."""


async def run_sim_cell(
    cell: Cell,
    sim: SimulatedCell,
    bus: Bus,
    keys: CellKeys,
    stop: asyncio.Event,
    period: float = PERIOD,
) -> int:
    """Serve execution requests with ``sim`` until ``stop`` is set; returns how many were served.

    Args:
        cell: The cell (primitives are grounded by name).
        sim: The simulated cell (its faults, seed and speed).
        bus: The cell bus.
        keys: The cell's keys.
        stop: Set to end the node.
        period: Seconds between heartbeats.
    """
    service = ExecutorService(cell, sim, bus, keys)
    service.start()
    try:
        async with beating(bus, keys, ROLE, period):
            await stop.wait()
    finally:
        service.close()
    return service.served
