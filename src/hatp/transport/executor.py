"""The executor interface over the bus: the central node drives a cell node in another process.

:class:`BusExecutor` is an :class:`~hatp.execution.executor.Executor` that sends every primitive
as an :class:`~hatp.transport.messages.ExecRequest` and waits for the matching
:class:`~hatp.transport.messages.ExecResult`; :class:`ExecutorService` is the other end, running
the requests on any local executor (the simulated cell, a robot driver). Requests carry the
central node's run id, so the results of an earlier run never land in a new one, and results
name their sender: the central node takes them from the cell node only, and only with sensor
readings that change what the primitive being executed may change (a reading that says a ply
lying on the table is draped is a forgery, or a broken sensor, and refused). Every refusal is
counted in the bus's drops and logged once per kind.
"""

from __future__ import annotations

import asyncio
import logging
import uuid
from collections.abc import Coroutine
from dataclasses import dataclass
from typing import Any

from hatp.common import DEFAULT_CREW, Crew
from hatp.execution.executor import (
    ExecutionRequest,
    ExecutionResult,
    ExecutionStatus,
    Executor,
    SensorEvent,
)
from hatp.model.actions import ExecutorBinding
from hatp.model.cell import Cell
from hatp.model.conditions import atom_str
from hatp.model.refs import parse_ref
from hatp.transport.bus import Bus, Subscription, on_loop
from hatp.transport.keys import CellKeys
from hatp.transport.messages import (
    ExecControl,
    ExecRequest,
    ExecResult,
    Message,
    SensorReading,
)

log = logging.getLogger("hatp.transport")

CANCEL = "cancel"
""":class:`ExecControl` op: stop the execution, no effects."""
FINISH = "finish"
""":class:`ExecControl` op: the operator says the human action is done now."""
SENDER = "cell"
"""The role whose results the central node takes (the cell node's heartbeat name)."""


@dataclass
class _Pending:
    request: ExecutionRequest
    outcome: asyncio.Future[ExecutionResult]


class BusExecutor(Executor):
    """Runs primitives on a cell node reached over ``bus``.

    Args:
        bus: The cell bus.
        keys: The cell's keys.
        run: This run's id (default: a fresh random one).
        crew: The cell's agents (whose actions an operator can end: a team with a human).
    """

    def __init__(
        self, bus: Bus, keys: CellKeys, run: str | None = None, crew: Crew = DEFAULT_CREW
    ) -> None:
        self.crew = crew
        self.bus = bus
        self.keys = keys
        self.run = run or uuid.uuid4().hex[:12]
        self._pending: dict[int, _Pending] = {}
        self._next = 1
        self._sub: Subscription | None = None

    def _listen(self) -> None:
        # Subscribed on first use, from inside the loop the results must be handed to.
        if self._sub is None:
            loop = asyncio.get_running_loop()
            self._sub = self.bus.subscribe(self.keys.exec_result, on_loop(loop, self._on_result))

    def _on_result(self, key: str, message: Message) -> None:
        if not isinstance(message, ExecResult):
            self.bus.drops.other_kind(key, message)
            return
        drops = self.bus.drops
        if message.run != self.run:
            drops.drop(f"a result of another run on {key}", f"run {message.run!r}")
            return
        if message.sender != SENDER:
            drops.drop(f"a result not from the {SENDER} node on {key}", repr(message.sender))
            return
        pending = self._pending.get(message.handle)
        if pending is None or pending.outcome.done():
            return
        try:
            status = ExecutionStatus(message.status)
        except ValueError:
            drops.drop(f"a result with an unknown status on {key}", repr(message.status))
            return
        sensors = tuple(
            SensorEvent(s.name, frozenset(s.add), frozenset(s.delete)) for s in message.sensors
        )
        primitive = pending.request.primitive
        may_change = primitive.add | primitive.delete
        for reading in sensors:
            beyond = (reading.add | reading.delete) - may_change
            if beyond:
                atoms = ", ".join(atom_str(a) for a in sorted(beyond))
                drops.drop(
                    f"a result whose reading contradicts the plan on {key}",
                    f"{reading.name!r} during {primitive.name} changes {atoms}",
                )
                return
        pending.outcome.set_result(ExecutionResult(status, message.message, sensors))

    async def start(self, request: ExecutionRequest) -> int:
        """Send ``request`` to the cell node."""
        self._listen()
        handle = self._next
        self._next += 1
        future: asyncio.Future[ExecutionResult] = asyncio.get_running_loop().create_future()
        self._pending[handle] = _Pending(request, future)
        self.bus.publish(
            self.keys.exec_request,
            ExecRequest(
                self.run,
                handle,
                request.task,
                request.primitive.name,
                request.mode.value,
                request.binding.name,
                request.nominal,
                dict(request.binding.params),
                request.spread,
            ),
        )
        return handle

    async def result(self, handle: int) -> ExecutionResult:
        """Wait for the cell node's result (the caller's timeout catches a silent node)."""
        return await asyncio.shield(self._pending[handle].outcome)

    async def cancel(self, handle: int) -> None:
        """Cancel on the cell node; the execution counts as cancelled at once."""
        pending = self._pending[handle]
        if not pending.outcome.done():
            self.bus.publish(self.keys.exec_control, ExecControl(self.run, handle, CANCEL))
            pending.outcome.set_result(ExecutionResult(ExecutionStatus.CANCELLED, "cancelled"))

    def status(self, handle: int) -> ExecutionStatus:
        """Running until the cell node's result arrived."""
        outcome = self._pending[handle].outcome
        return outcome.result().status if outcome.done() else ExecutionStatus.RUNNING

    def finish(self, handle: int) -> bool:
        """Tell the cell node that the operator finished the human action of ``handle``."""
        pending = self._pending.get(handle)
        if pending is None or pending.outcome.done() or not self.crew.human(pending.request.mode):
            return False
        self.bus.publish(self.keys.exec_control, ExecControl(self.run, handle, FINISH))
        return True

    def close(self) -> None:
        """Stop listening for results."""
        if self._sub is not None:
            self._sub.close()
            self._sub = None


class ExecutorService:
    """Serves :class:`BusExecutor` requests with a local executor, on the running loop.

    Args:
        cell: The cell (primitives are grounded from their names).
        executor: Runs the primitives (the simulated cell, a robot driver).
        bus: The cell bus.
        keys: The cell's keys.
    """

    def __init__(self, cell: Cell, executor: Executor, bus: Bus, keys: CellKeys) -> None:
        self.cell = cell
        self.executor = executor
        self.bus = bus
        self.keys = keys
        self.served = 0
        self._local: dict[tuple[str, int], asyncio.Future[int]] = {}
        self._subs: list[Subscription] = []
        self._tasks: set[asyncio.Future[None]] = set()

    def start(self) -> None:
        """Subscribe (call from inside the loop that runs the executor)."""
        loop = asyncio.get_running_loop()
        self._subs = [
            self.bus.subscribe(self.keys.exec_request, on_loop(loop, self._on_request)),
            self.bus.subscribe(self.keys.exec_control, on_loop(loop, self._on_control)),
        ]

    def close(self) -> None:
        """Unsubscribe."""
        for sub in self._subs:
            sub.close()
        self._subs = []

    def _request(self, message: ExecRequest) -> ExecutionRequest:
        ref = parse_ref(message.primitive)
        if ref is None:
            raise ValueError(f"{message.primitive!r} is not an action instance")
        return ExecutionRequest(
            message.task,
            self.cell.ground_primitive(ref),
            self.cell.crew.team(message.mode),  # a team of this cell's agents, or refused
            ExecutorBinding(message.binding, dict(message.params)),
            message.nominal,
            message.spread,
        )

    def _on_request(self, key: str, message: Message) -> None:
        if not isinstance(message, ExecRequest):
            self.bus.drops.other_kind(key, message)
            return
        try:
            request = self._request(message)
        except Exception as exc:  # a request this cell cannot run fails; the node goes on
            log.warning("cannot execute %s: %s", message.primitive, exc)
            failed = ExecutionResult(ExecutionStatus.FAILED, str(exc))
            self._reply(message.run, message.handle, failed)
            return
        # Started in arrival order: the simulated cell draws its random numbers per start.
        handle = asyncio.ensure_future(self.executor.start(request))
        self._local[(message.run, message.handle)] = handle
        self._keep(self._answer(message.run, message.handle, handle))

    def _keep(self, coro: Coroutine[Any, Any, None]) -> None:
        # The loop holds tasks weakly: one not referenced may vanish before it ran.
        task = asyncio.ensure_future(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _answer(self, run: str, handle: int, local: asyncio.Future[int]) -> None:
        result = await self.executor.result(await local)
        self.served += 1
        self._reply(run, handle, result)
        self._local.pop((run, handle), None)

    def _reply(self, run: str, handle: int, result: ExecutionResult) -> None:
        sensors = tuple(
            SensorReading(s.name, tuple(sorted(s.add)), tuple(sorted(s.delete)))
            for s in result.sensors
        )
        self.bus.publish(
            self.keys.exec_result,
            ExecResult(run, handle, result.status.value, result.message, sensors, SENDER),
        )

    def _on_control(self, key: str, message: Message) -> None:
        if not isinstance(message, ExecControl):
            self.bus.drops.other_kind(key, message)
            return
        local = self._local.get((message.run, message.handle))
        if local is None:
            return
        if message.op == CANCEL:
            self._keep(self._cancel(local))
        elif message.op == FINISH:
            if local.done():
                self.executor.finish(local.result())
        else:
            self.bus.drops.drop("an unknown control op", repr(message.op))

    async def _cancel(self, local: asyncio.Future[int]) -> None:
        await self.executor.cancel(await local)
