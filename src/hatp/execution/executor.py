"""The executor interface: how the central node drives robots, people and sensors.

An executor runs one primitive at a time per request: :meth:`Executor.start` returns a handle,
:meth:`Executor.result` waits for the outcome, :meth:`Executor.cancel` stops it,
:meth:`Executor.status` polls it. The simulated cell (:mod:`hatp.execution.sim`) implements it;
a real robot plugs in the same way. A ROS 2 adapter, in outline::

    class Ros2ActionExecutor(Executor):
        # One rclpy ActionClient per executor binding name (e.g. "motion" -> /move_group).
        async def start(self, request):
            goal = self._goal_for(request.primitive, request.binding.params)
            handle = await self._client(request.binding.name).send_goal_async(goal)
            self._handles[id] = handle; return id
        async def result(self, handle_id):
            res = await self._handles[handle_id].get_result_async()
            return ExecutionResult(ExecutionStatus.SUCCEEDED if res.status == 4 else ...)
        async def cancel(self, handle_id):
            await self._handles[handle_id].cancel_goal_async()

Sensor events (a ply detected, a grasp lost) come back in :attr:`ExecutionResult.sensors` or
through the central node's :meth:`~hatp.execution.central.CentralNode.sensor` entry point.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from enum import StrEnum

from hatp.model.actions import ExecutorBinding
from hatp.model.cell import GroundPrimitive
from hatp.model.conditions import Atom
from hatp.planning.problem import Mode


class ExecutionStatus(StrEnum):
    """Where an execution request stands."""

    RUNNING = "running"
    """Dispatched, not finished."""
    SUCCEEDED = "succeeded"
    """Finished; the primitive's effects hold."""
    FAILED = "failed"
    """Finished without its effects (e.g. grasp failed, ply not found)."""
    CANCELLED = "cancelled"
    """Stopped on request; no effects."""


@dataclass(frozen=True)
class SensorEvent:
    """A change of the world seen by a sensor (``ply detected``, ``grasp lost``)."""

    name: str
    add: frozenset[Atom] = frozenset()
    delete: frozenset[Atom] = frozenset()


@dataclass(frozen=True)
class ExecutionRequest:
    """What to execute.

    Attributes:
        task: The task the primitive belongs to.
        primitive: The ground primitive.
        mode: Who executes it.
        binding: The executor binding from ``actions.yaml``.
        nominal: The model's duration (seconds).
        spread: The cell file's coefficient of variation of the duration, if it gives one.
    """

    task: str
    primitive: GroundPrimitive
    mode: Mode
    binding: ExecutorBinding
    nominal: float
    spread: float | None = None


@dataclass(frozen=True)
class ExecutionResult:
    """How an execution ended."""

    status: ExecutionStatus
    message: str = ""
    sensors: tuple[SensorEvent, ...] = field(default_factory=tuple)


class Executor(ABC):
    """Runs primitives for the central node."""

    @abstractmethod
    async def start(self, request: ExecutionRequest) -> int:
        """Dispatch ``request``; returns a handle."""

    @abstractmethod
    async def result(self, handle: int) -> ExecutionResult:
        """Wait for the outcome of ``handle``."""

    @abstractmethod
    async def cancel(self, handle: int) -> None:
        """Stop ``handle`` (no effects are applied)."""

    @abstractmethod
    def status(self, handle: int) -> ExecutionStatus:
        """Poll ``handle``."""

    def finish(self, handle: int) -> bool:
        """The operator says the human action of ``handle`` is done (DrapeNext); returns
        whether it was running. Executors without human actions ignore it."""
        return False
