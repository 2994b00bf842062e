"""The central node on the bus: it publishes every event (:mod:`hatp.transport.bridge`), takes
gestures, operator commands and heartbeats from the bus besides the scripted scenario, executes
on a simulated cell in its own process or on a cell node over the bus, and plans with its own
planner or through the planner node (falling back to its own when the node does not answer)."""

from __future__ import annotations

import asyncio
import dataclasses
from collections.abc import Callable, Collection
from typing import TYPE_CHECKING, Any

from hatp.execution.central import CentralNode, RunResult
from hatp.execution.clock import run_simulated
from hatp.execution.events import Event
from hatp.execution.runner import RunConfig, run_node
from hatp.model.cell import Cell
from hatp.nodes.planner import BusPlanService
from hatp.planning.replan import Planner
from hatp.transport.bridge import EventPublisher, attach_commands, attach_heartbeats
from hatp.transport.bus import Bus
from hatp.transport.executor import BusExecutor
from hatp.transport.heartbeat import wait_for_nodes
from hatp.transport.keys import CellKeys

if TYPE_CHECKING:
    from hatp.transport.zenoh_bus import ZenohConfig

PLANNER_SILENCE = 3.0
"""Seconds without a heartbeat of the planner node (4 a second) after which the central node
stops asking it: a loaded 2-core machine can delay a few beats, a node that is gone sends none."""


async def run_central(
    cell: Cell,
    config: RunConfig,
    bus: Bus,
    keys: CellKeys,
    listener: Callable[[Event], None] | None = None,
    *,
    remote_cell: bool = False,
    wait_for: Collection[str] = (),
    wait_timeout: float = 60.0,
    planner_node: bool = False,
    plan_deadline: float | None = None,
) -> RunResult:
    """Run the central node connected to ``bus``, in the running loop.

    Args:
        cell: The cell.
        config: Solver, faults, scenario, journal, real time (as for ``run_cell``).
        bus: Where events go and gestures and commands come from.
        keys: The cell's keys.
        listener: Also called with every event, after it is published.
        remote_cell: Execute on the cell node over the bus (``hatp node sim-cell``) instead of
            a simulated cell in this process (whose faults ``config`` gives).
        wait_for: Nodes whose first heartbeat the run waits for (the cell node, the
            recogniser), so that no request is sent before they listen.
        wait_timeout: Seconds to wait for them.
        planner_node: Plan through the planner node (``hatp node planner``) instead of in this
            process.
        plan_deadline: Seconds the planner node has to answer a plan request (default: twice
            the planning budget plus 2 s); past it the central node plans locally.

    Raises:
        TimeoutError: a node in ``wait_for`` sent no heartbeat in time (named).
    """
    loop = asyncio.get_running_loop()
    subs: list[Any] = []
    if wait_for:
        await wait_for_nodes(bus, keys, set(wait_for), wait_timeout)
    executor = BusExecutor(bus, keys, crew=cell.crew) if remote_cell else None
    deadline = plan_deadline if plan_deadline is not None else 2 * config.time_limit + 2.0

    services: list[BusPlanService] = []

    def bus_plans(planner: Planner) -> BusPlanService:
        # A silent planner node is gone: plans come from the local planner at once (not after
        # a deadline on every plan) until it beats again.
        services.append(BusPlanService(bus, keys, planner, deadline, silence=PLANNER_SILENCE))
        return services[-1]

    def connect(node: CentralNode) -> None:
        subs.extend(attach_commands(bus, keys, loop, node.command))
        subs.append(attach_heartbeats(bus, keys, loop, node.heartbeat))

    try:
        return await run_node(
            cell,
            config,
            EventPublisher(bus, keys, listener),
            connect,
            executor=executor,
            plans=bus_plans if planner_node else None,
        )
    finally:
        for sub in subs:
            sub.close()
        for service in services:
            service.close()
        if executor is not None:
            executor.close()


def run_on_bus(
    cell: Cell,
    config: RunConfig,
    bus: Bus,
    keys: CellKeys,
    listener: Callable[[Event], None] | None = None,
    *,
    remote_cell: bool = False,
    wait_for: Collection[str] = (),
    planner_node: bool = False,
) -> RunResult:
    """:func:`run_central` on its own loop: the wall clock with ``config.realtime``, else
    simulated time (where commands from other threads land at whatever cell time it has
    reached)."""
    coro = run_central(
        cell,
        config,
        bus,
        keys,
        listener,
        remote_cell=remote_cell,
        wait_for=wait_for,
        planner_node=planner_node,
    )
    return asyncio.run(coro) if config.realtime else run_simulated(coro)


def serve_node(
    cell: Cell,
    config: RunConfig,
    bus_config: ZenohConfig,
    listener: Callable[[Event], None] | None = None,
    *,
    remote_cell: bool = False,
    wait_for: Collection[str] = (),
    planner_node: bool = False,
) -> RunResult:
    """``hatp node central``: the central node as a process on Zenoh (``bus_config``: endpoints,
    credentials), on the wall clock."""
    from hatp.transport.zenoh_bus import ZenohBus

    keys = CellKeys(cell.path.name)
    with ZenohBus(bus_config) as bus:
        return run_on_bus(
            cell,
            dataclasses.replace(config, realtime=True),
            bus,
            keys,
            listener,
            remote_cell=remote_cell,
            wait_for=wait_for,
            planner_node=planner_node,
        )
