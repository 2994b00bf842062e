"""The simulated draping cell: agents with stochastic durations, fault injection and sensor
events, all seeded and reproducible."""

from __future__ import annotations

import asyncio
import math
import random
from dataclasses import dataclass, field

from hatp.common import DEFAULT_CREW, Crew
from hatp.errors import Issue, ModelError
from hatp.execution.executor import (
    ExecutionRequest,
    ExecutionResult,
    ExecutionStatus,
    Executor,
    SensorEvent,
)

DEFAULT_SPREAD = 0.1
"""Coefficient of variation of a duration when neither the run nor the cell gives one."""


@dataclass(frozen=True)
class ScriptedFault:
    """Fail a primitive instance (``gripper-activation(ply4)``) the first ``times`` times."""

    primitive: str
    times: int = 1


@dataclass(frozen=True)
class Faults:
    """Random and scripted faults.

    Attributes:
        grasp: Probability that a grasp (``gripper-activation``) fails.
        detect: Probability that a ``piece-detection`` finds nothing.
        human_slow: Mean factor on human durations (1.0: as planned).
        timeout: Probability that an executor never answers (the node's timeout catches it).
        spread: Coefficient of variation of every duration (log-normal); None: each primitive's
            ``spread:`` from ``actions.yaml``, else ``DEFAULT_SPREAD``.
        scripted: Faults on named primitive instances.
    """

    grasp: float = 0.0
    detect: float = 0.0
    human_slow: float = 1.0
    timeout: float = 0.0
    spread: float | None = None
    scripted: tuple[ScriptedFault, ...] = ()

    @classmethod
    def parse(cls, spec: str) -> Faults:
        """``"grasp=0.1,detect=0.2,human_slow=1.3,timeout=0.01,spread=0.1"``.

        Raises:
            ModelError: unknown key or a bad value.
        """
        values: dict[str, float] = {}
        for part in filter(None, (p.strip() for p in spec.split(","))):
            key, _, raw = part.partition("=")
            key = key.strip()
            if key not in {"grasp", "detect", "human_slow", "timeout", "spread"}:
                raise ModelError(
                    Issue(
                        f"unknown fault {key!r} (grasp, detect, human_slow, timeout, spread)",
                        field="--faults",
                    )
                )
            try:
                value = float(raw)
            except ValueError:
                raise ModelError(
                    Issue(f"{key}: {raw!r} is not a number", field="--faults")
                ) from None
            if (
                not math.isfinite(value)
                or value < 0
                or (key in {"grasp", "detect", "timeout"} and value > 1)
            ):
                raise ModelError(Issue(f"{key}: {raw} is out of range", field="--faults"))
            values[key] = value
        return cls(
            grasp=values.get("grasp", 0.0),
            detect=values.get("detect", 0.0),
            human_slow=values.get("human_slow", 1.0),
            timeout=values.get("timeout", 0.0),
            spread=values.get("spread"),
        )


@dataclass
class _Run:
    request: ExecutionRequest
    done: asyncio.Event
    outcome: ExecutionResult | None = None
    task: asyncio.Task[None] | None = None


@dataclass
class SimulatedCell(Executor):
    """Executes every primitive by waiting a sampled duration (simulated or scaled real time).

    Args:
        faults: What goes wrong and how often.
        seed: Seed of every random draw.
        speed: Real-time factor when running on a real clock (2.0: twice as fast).
        crew: The cell's agents: who is slow (a human alone) and whose actions an operator can
            end (a team with a human).
    """

    faults: Faults = field(default_factory=Faults)
    seed: int = 0
    speed: float = 1.0
    crew: Crew = DEFAULT_CREW
    _rng: random.Random = field(init=False)
    _runs: dict[int, _Run] = field(init=False, default_factory=dict)
    _next: int = field(init=False, default=1)
    _scripted_left: dict[str, int] = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)
        self._scripted_left = {f.primitive: f.times for f in self.faults.scripted}

    def _duration(self, request: ExecutionRequest) -> float:
        d = request.nominal
        spread = self.faults.spread
        if spread is None:
            spread = DEFAULT_SPREAD if request.spread is None else request.spread
        if spread > 0 and d > 0:
            sigma = math.sqrt(math.log1p(spread**2))
            d *= math.exp(self._rng.gauss(-sigma * sigma / 2, sigma))
        if request.mode.solo and self.crew.human(request.mode):
            d *= self.faults.human_slow
        return d

    def _outcome(self, request: ExecutionRequest) -> ExecutionResult:
        p = request.primitive
        name = p.name
        scripted = self._scripted_left.get(name, 0) > 0
        if scripted:
            self._scripted_left[name] -= 1
        if p.action == "piece-detection":
            if scripted or self._rng.random() < self.faults.detect:
                return ExecutionResult(
                    ExecutionStatus.FAILED,
                    "ply not found",
                    (SensorEvent(f"ply not found: {p.args[0]}"),),
                )
            return ExecutionResult(
                ExecutionStatus.SUCCEEDED, "", (SensorEvent(f"ply detected: {p.args[0]}"),)
            )
        if p.action == "gripper-activation" and (
            scripted or self._rng.random() < self.faults.grasp
        ):
            return ExecutionResult(
                ExecutionStatus.FAILED, "grasp failed", (SensorEvent(f"grasp lost: {p.args[0]}"),)
            )
        if scripted:
            return ExecutionResult(ExecutionStatus.FAILED, "scripted fault")
        return ExecutionResult(ExecutionStatus.SUCCEEDED)

    async def start(self, request: ExecutionRequest) -> int:
        """Start a simulated execution."""
        handle = self._next
        self._next += 1
        run = _Run(request, asyncio.Event())
        self._runs[handle] = run
        hang = self._rng.random() < self.faults.timeout
        duration = self._duration(request) / self.speed
        outcome = self._outcome(request)

        async def work() -> None:
            if hang:
                await asyncio.Event().wait()  # never answers: the node's timeout must catch it
            await asyncio.sleep(duration)
            run.outcome = outcome
            run.done.set()

        run.task = asyncio.ensure_future(work())
        return handle

    async def result(self, handle: int) -> ExecutionResult:
        """Wait for the simulated outcome."""
        run = self._runs[handle]
        await run.done.wait()
        assert run.outcome is not None
        return run.outcome

    async def cancel(self, handle: int) -> None:
        """Stop a simulated execution."""
        run = self._runs[handle]
        if run.task is not None and not run.task.done():
            run.task.cancel()
        if run.outcome is None:
            run.outcome = ExecutionResult(ExecutionStatus.CANCELLED, "cancelled")
            run.done.set()

    def status(self, handle: int) -> ExecutionStatus:
        """Poll a simulated execution."""
        run = self._runs[handle]
        return ExecutionStatus.RUNNING if run.outcome is None else run.outcome.status

    def finish(self, handle: int) -> bool:
        """End a human action now (the operator's DrapeNext)."""
        run = self._runs.get(handle)
        if run is None or run.outcome is not None or not self.crew.human(run.request.mode):
            return False
        if run.task is not None:
            run.task.cancel()
        run.outcome = ExecutionResult(ExecutionStatus.SUCCEEDED, "done by operator")
        run.done.set()
        return True
