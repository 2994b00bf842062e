"""Heartbeats: a watched node that goes silent stops the robot lane safely, with the reason;
the lane goes on when the node is heard again. Also over the in-process bus."""

from __future__ import annotations

import asyncio
import itertools

import pytest

from hatp.execution.central import CentralNode, RunResult
from hatp.execution.clock import run_simulated
from hatp.execution.events import EventKind
from hatp.execution.sim import Faults, SimulatedCell
from hatp.model.cell import load_cell
from hatp.planning.replan import Planner
from hatp.planning.solvers.exact import ExactSolver
from tests.conftest import EXAMPLES

SILENT_FROM, BACK_AT, DEADLINE = 60.0, 200.0, 5.0


async def _beating(beat: object, until: float, back: float, end: float) -> None:
    loop = asyncio.get_running_loop()
    while loop.time() < end:
        t = loop.time()
        if t < until or t >= back:
            beat("cell")  # type: ignore[operator]
        await asyncio.sleep(1.0)


def _run(via_bus: bool) -> RunResult:
    cell = load_cell(EXAMPLES / "draping")
    node = CentralNode(
        cell,
        Planner(cell, ExactSolver()),
        SimulatedCell(Faults(spread=0.0)),
        deadlines={"cell": DEADLINE},
    )

    async def main() -> RunResult:
        beat = node.heartbeat
        if via_bus:
            from hatp.transport.bridge import attach_heartbeats
            from hatp.transport.inproc import InProcBus
            from hatp.transport.keys import CellKeys
            from hatp.transport.messages import Heartbeat

            bus, keys = InProcBus(), CellKeys("draping")
            attach_heartbeats(bus, keys, asyncio.get_running_loop(), node.heartbeat)

            seq = itertools.count()

            def beat(name: str) -> None:
                bus.publish(keys.heartbeat(name), Heartbeat(name, 0.0, next(seq), "run-1"))

        beats = asyncio.ensure_future(_beating(beat, SILENT_FROM, BACK_AT, 2000.0))
        try:
            return await node.run()
        finally:
            beats.cancel()

    return run_simulated(main())


@pytest.mark.parametrize("via_bus", [False, True])
def test_silent_node_stops_the_robot_lane_until_it_is_back(via_bus: bool) -> None:
    result = _run(via_bus)
    assert result.reached_goal
    silent = next(e for e in result.events if e.kind is EventKind.NODE_SILENT)
    stop = next(e for e in result.events if e.kind is EventKind.STOP)
    alive = next(e for e in result.events if e.kind is EventKind.NODE_ALIVE)
    resume = next(e for e in result.events if e.kind is EventKind.RESUME)
    assert silent.data["node"] == "cell" and "cell silent" in stop.data["reason"]
    # Noticed within a quarter deadline after the deadline passed.
    assert (
        SILENT_FROM + DEADLINE - 1.0 <= silent.time <= SILENT_FROM + DEADLINE + DEADLINE / 4 + 1.0
    )
    assert alive.time == pytest.approx(BACK_AT, abs=1.0) and resume.time == pytest.approx(
        alive.time
    )
    robot_starts = [
        e.time
        for e in result.events
        if e.kind is EventKind.DISPATCH and e.data["mode"] in ("robot", "both")
    ]
    assert not any(stop.time < t < resume.time for t in robot_starts)
    assert any(t >= resume.time for t in robot_starts)
