"""``hatp node planner``: planning as a request/reply service on ``hatp/<cell>/planner``, and the
central node's client of it.

A client sends a :class:`~hatp.transport.messages.PlanRequest` carrying an
:class:`~hatp.planning.snapshot.ExecutionSnapshot` (none: a first plan) and gets the plan in
hatp's plan format, validated, with its planning time, or the reason there is none. The service
keeps one :class:`~hatp.planning.replan.Planner`, so the grounded model and the DAG are built
once, at start. :class:`BusPlanService` is the central node's side: a
:class:`~hatp.planning.service.PlanService` whose plans come from the planner node.
"""

from __future__ import annotations

import asyncio
import dataclasses
import threading
import time

from hatp.errors import ModelError, PlanningError
from hatp.planning.objective import ObjectiveKind
from hatp.planning.plan import Plan
from hatp.planning.replan import InvalidPlanError, Planner
from hatp.planning.service import LocalPlanService, PlanServiceUnavailable
from hatp.planning.snapshot import ExecutionSnapshot
from hatp.planning.solvers.base import SolveOptions
from hatp.transport.bus import Bus, Subscription, TransportError
from hatp.transport.heartbeat import HeartbeatCheck, beating
from hatp.transport.keys import CellKeys
from hatp.transport.messages import Message, PlanErrorKind, PlanReply, PlanRequest

ROLE = "planner"
"""The heartbeat name of the planner node."""


class PlannerService:
    """Answers plan requests with one planner (requests are served one at a time).

    Args:
        planner: The planner (its cell, solver and options).
    """

    def __init__(self, planner: Planner) -> None:
        self.planner = planner
        self.served = 0
        """Plans sent (replies with a plan)."""
        self._local = LocalPlanService(planner)
        # Zenoh may answer queries on several threads; the planner keeps per-call state.
        self._lock = threading.Lock()

    def __call__(self, message: Message) -> Message:
        """The reply to ``message`` (a request without a plan gets a reply saying why)."""
        if not isinstance(message, PlanRequest):
            return PlanReply(
                None,
                error=f"expected a plan-request, got {message.TYPE}",
                kind=PlanErrorKind.BAD_REQUEST.value,
            )
        with self._lock:
            t0 = time.perf_counter()
            try:
                plan = self._local.replan(message.snapshot, self._options(message))
            except InvalidPlanError as exc:
                return self._error(t0, exc, PlanErrorKind.INVALID_PLAN)
            except (ModelError, PlanningError) as exc:
                return self._error(t0, exc, PlanErrorKind.NO_PLAN)
            except ValueError as exc:
                return self._error(t0, exc, PlanErrorKind.BAD_REQUEST)
            ms = (time.perf_counter() - t0) * 1e3
            self.served += 1
        return PlanReply(plan, ms)

    def _options(self, message: PlanRequest) -> SolveOptions | None:
        if message.objective is None and message.time_limit is None:
            return None
        options = self.planner.options
        if message.objective is not None:
            kind = ObjectiveKind(message.objective)
            options = dataclasses.replace(
                options, objective=dataclasses.replace(options.objective, kind=kind)
            )
        if message.time_limit is not None:
            options = dataclasses.replace(options, time_limit=message.time_limit)
        return options

    @staticmethod
    def _error(t0: float, exc: Exception, kind: PlanErrorKind) -> PlanReply:
        return PlanReply(None, (time.perf_counter() - t0) * 1e3, str(exc), kind.value)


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


class BusPlanService:
    """Plans from the planner node over the bus, each checked here as the local planner checks
    its own.

    Args:
        bus: The cell's bus.
        keys: The cell's keys.
        checker: A planner of the same cell: it validates every plan the node sends against the
            snapshot it was asked for (it never solves).
        deadline: Seconds the node has to answer (the planning time included); a later answer
            counts as none.
        silence: Seconds without a heartbeat of the planner node after which it counts as
            gone: a request is then not sent at all (the local planner answers at once instead
            of after a deadline on every plan) until its heartbeats come back. ``None``: no
            heartbeat watch. A node never heard is asked all the same (its first heartbeat may
            still be on its way).
    """

    name = "planner node"

    def __init__(
        self,
        bus: Bus,
        keys: CellKeys,
        checker: Planner,
        deadline: float,
        silence: float | None = None,
    ) -> None:
        self.bus = bus
        self.keys = keys
        self.checker = checker
        self.deadline = deadline
        self.silence = silence
        # Written by the bus's thread, read by the central node's: one float, no lock needed.
        self._last_beat: float | None = None
        self._beats: Subscription | None = None
        self._check = HeartbeatCheck(bus.drops)
        if silence is not None:
            self._beats = bus.subscribe(keys.heartbeat(ROLE), self._on_beat)

    def _on_beat(self, key: str, message: Message) -> None:
        if self._check.node_of(key, message) == ROLE:
            self._last_beat = time.monotonic()

    def close(self) -> None:
        """Stop watching the planner node's heartbeats (it is then always asked)."""
        if self._beats is not None:
            self._beats.close()
            self._beats = None
        self.silence = None

    def replan(
        self, snapshot: ExecutionSnapshot | None, options: SolveOptions | None = None
    ) -> Plan:
        """See :meth:`hatp.planning.service.PlanService.replan`.

        Raises:
            PlanServiceUnavailable: no planner node answered within the deadline, or its reply
                was not a plan reply.
            InvalidPlanError: its plan does not validate (there or here).
            PlanningError: it found no plan.
        """
        request = PlanRequest(
            snapshot,
            None if options is None else options.objective.kind.value,
            None if options is None else options.time_limit,
        )
        if self.silence is not None and self._last_beat is not None:
            quiet = time.monotonic() - self._last_beat
            if quiet > self.silence:
                raise PlanServiceUnavailable(
                    f"the planner node is silent (no heartbeat for {quiet:.1f} s)"
                )
        t0 = time.perf_counter()
        try:
            reply = self.bus.request(self.keys.planner, request, self.deadline)
        except TransportError as exc:
            raise PlanServiceUnavailable(f"the planner node did not answer: {exc}") from None
        elapsed = time.perf_counter() - t0
        if elapsed > self.deadline:
            # A transport that cannot time out (the in-process bus) still keeps the deadline.
            raise PlanServiceUnavailable(
                f"the planner node answered after {elapsed:.2f} s (deadline {self.deadline:g} s)"
            )
        if not isinstance(reply, PlanReply):
            raise PlanServiceUnavailable(f"the planner node answered with a {reply.TYPE}")
        if reply.plan is None:
            if reply.kind == PlanErrorKind.INVALID_PLAN:
                raise InvalidPlanError([], reply.error)
            if reply.kind == PlanErrorKind.NO_PLAN:
                raise PlanningError(reply.error)
            raise PlanServiceUnavailable(f"the planner node refused the request: {reply.error}")
        self.checker.check(reply.plan, snapshot)
        return reply.plan
