"""``hatp node planner``: planning as a request/reply service on ``hatp/<cell>/planner``.

A client sends a :class:`~hatp.transport.messages.PlanRequest` (no state: a first plan; a state
and the tasks done: a replan, with an optional requested action first) and gets the plan in
hatp's plan format, validated, with its planning time, or the reason there is none. The service
keeps one :class:`~hatp.planning.replan.Planner`, so the grounded model and the DAG are built
once, at start.
"""

from __future__ import annotations

import asyncio
import threading
import time

from hatp.errors import ModelError, PlanningError
from hatp.model.cell import Cell
from hatp.model.refs import parse_ref
from hatp.model.state import WorldState
from hatp.planning.plan import Plan
from hatp.planning.replan import Planner, Request
from hatp.transport.bus import Bus, TransportError
from hatp.transport.heartbeat import beating
from hatp.transport.keys import CellKeys
from hatp.transport.messages import Message, PlanReply, PlanRequest

ROLE = "planner"
"""The heartbeat name of the planner node."""


class PlannerService:
    """Answers plan requests with one planner (requests are served one at a time).

    Args:
        cell: The cell.
        planner: The planner (its solver and options).
    """

    def __init__(self, cell: Cell, planner: Planner) -> None:
        self.cell = cell
        self.planner = planner
        self.served = 0
        # Zenoh may answer queries on several threads; the planner keeps per-call state.
        self._lock = threading.Lock()

    def __call__(self, message: Message) -> Message:
        """The reply to ``message`` (a malformed request gets a reply saying why)."""
        if not isinstance(message, PlanRequest):
            return PlanReply(None, error=f"expected a plan-request, got {message.TYPE}")
        with self._lock:
            t0 = time.perf_counter()
            try:
                plan = self._plan(message)
            except (ModelError, PlanningError, ValueError) as exc:
                return PlanReply(None, (time.perf_counter() - t0) * 1e3, str(exc))
            ms = (time.perf_counter() - t0) * 1e3
            self.served += 1
        return PlanReply(plan.to_dict(), ms)

    def _plan(self, message: PlanRequest) -> Plan:
        requested = None
        if message.requested is not None:
            ref = parse_ref(message.requested)
            if ref is None:
                raise ValueError(f"requested: {message.requested!r} is not an action instance")
            requested = Request(ref)
        if message.atoms is None and not message.done and requested is None:
            return self.planner.plan()
        state = self.cell.init if message.atoms is None else WorldState(frozenset(message.atoms))
        unknown = sorted(set(message.done) - set(self.cell.tasks))
        if unknown:
            raise ValueError(f"done: unknown task(s) {', '.join(unknown)}")
        return self.planner.replan(state, message.done, now=message.now, requested=requested)


async def run_planner(
    service: PlannerService, bus: Bus, keys: CellKeys, stop: asyncio.Event
) -> int:
    """Serve plan requests on ``keys.planner`` until ``stop`` is set; returns the plans served."""
    sub = bus.serve(keys.planner, service)
    try:
        async with beating(bus, keys, ROLE):
            await stop.wait()
    finally:
        sub.close()
    return service.served


def request_plan(bus: Bus, keys: CellKeys, request: PlanRequest, timeout: float = 5.0) -> Plan:
    """Ask the planner node for a plan.

    Raises:
        TransportError: no planner answered, or it answered that there is no plan.
    """
    reply = bus.request(keys.planner, request, timeout)
    if not isinstance(reply, PlanReply):
        raise TransportError(f"the planner answered with a {reply.TYPE}")
    if reply.plan is None:
        raise TransportError(f"the planner has no plan: {reply.error}")
    return Plan.from_dict(reply.plan, source=keys.planner)
