"""The run configuration from what a user asked for: the options of ``hatp run``, ``hatp node``
and ``hatp up`` (scenario file, random commands, faults, solver, objective, journal, a given
plan) made into one :class:`~hatp.execution.runner.RunConfig`, checked against the cell."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from hatp.errors import Issue, ModelError
from hatp.execution.central import DEFAULT_MAX_REPLANS
from hatp.execution.commands import (
    DEFAULT_COMMAND_RATE,
    Scenario,
    load_scenario,
    random_scenario,
)
from hatp.execution.recovery import DEFAULT_MAX_RETRIES
from hatp.execution.runner import RunConfig
from hatp.execution.sim import Faults
from hatp.model.cell import Cell
from hatp.model.gestures import CommandKind
from hatp.model.refs import parse_ref
from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan
from hatp.planning.solvers.registry import get_solver


def _is_task(cell: Cell, name: str) -> bool:
    """A task of the process, or one a gesture can insert (its action on the cell's objects)."""
    if name in cell.tasks:
        return True
    ref = parse_ref(name)
    inserted = {g.action for g in cell.gestures.values() if g.action is not None}
    if ref is None or ref.action not in inserted:
        return False
    try:
        cell.ground(ref)
    except ModelError:
        return False
    return True


@dataclass(frozen=True)
class RunOptions:
    """What a run was asked for (a command line, parsed; nothing loaded yet).

    Attributes:
        seed: Seed of the simulated cell and of the random commands.
        faults: Fault rates, ``grasp=0.1,detect=0.2,...``.
        commands: Scenario file: scripted gestures and faults.
        random_commands: Gestures added at random times (seeded by ``seed``).
        realtime: Run on the wall clock.
        speed: Real-time factor with ``realtime``.
        journal: SQLite journal file.
        resume: Resume the run recorded in ``journal``.
        solver: Solver name.
        objective: What plans minimise.
        time_limit: Planning budget per plan (seconds).
        threads: Solver worker threads (None: the solver's default).
        plan: A plan file to execute first instead of planning from scratch.
        deadlines: Node role -> seconds of silence before the robot lane stops.
        max_retries: Retry budget of each task (every agent counted).
        max_replans: Replan budget of the run.
        command_rate: Commands per second accepted from each source (``inf``: no limit).
        coalesce_requests: Merge a request repeated while pending into the first.
    """

    seed: int = 0
    faults: str = ""
    commands: Path | None = None
    random_commands: int = 0
    realtime: bool = False
    speed: float = 1.0
    journal: Path | None = None
    resume: bool = False
    solver: str = "auto"
    objective: ObjectiveKind = ObjectiveKind.LEXICOGRAPHIC
    time_limit: float = 2.0
    threads: int | None = None
    plan: Path | None = None
    deadlines: Mapping[str, float] = field(default_factory=dict)
    max_retries: int = DEFAULT_MAX_RETRIES
    max_replans: int = DEFAULT_MAX_REPLANS
    command_rate: float = DEFAULT_COMMAND_RATE
    coalesce_requests: bool = True

    def config(self, cell: Cell, gestures: tuple[tuple[float, str], ...] = ()) -> RunConfig:
        """The run configuration for ``cell``: the scenario file (checked against the cell's
        tasks and gestures) plus seeded random commands, and the given plan.

        Raises:
            ModelError: a bad option or file, named with its field.
        """
        for name, value in (
            ("--max-retries", self.max_retries),
            ("--max-replans", self.max_replans),
        ):
            if value < 0:
                raise ModelError(Issue(f"must be >= 0, not {value}", field=name))
        if not self.command_rate > 0:
            raise ModelError(
                Issue(
                    f"must be above 0 (inf: no limit), not {self.command_rate}",
                    field="--command-rate",
                )
            )
        if self.resume and self.journal is None:
            raise ModelError(Issue("--resume needs --journal FILE", field="--resume"))
        scenario = Scenario()
        if self.commands is not None:
            scenario = load_scenario(self.commands, set(cell.gestures), partial(_is_task, cell))
        if self.random_commands:
            labels = [g for g, c in cell.gestures.items() if c.kind is not CommandKind.IGNORE]
            if not labels:
                raise ModelError(
                    Issue(
                        f"cell {cell.name} has no gestures (gestures.yaml) to draw commands from",
                        cell.path,
                        field="--random-commands",
                    )
                )
            extra = random_scenario(self.seed, labels, self.random_commands)
            scenario = Scenario(scenario.commands + extra.commands, scenario.faults)
        return RunConfig(
            solver=get_solver(self.solver),
            objective=Objective(self.objective),
            time_limit=self.time_limit,
            threads=self.threads,
            seed=self.seed,
            faults=Faults.parse(self.faults),
            scenario=scenario,
            gestures=gestures,
            realtime=self.realtime,
            speed=self.speed,
            journal=self.journal,
            resume=self.resume,
            deadlines=self.deadlines,
            plan=Plan.from_json(self.plan) if self.plan is not None else None,
            max_retries=self.max_retries,
            max_replans=self.max_replans,
            command_rate=self.command_rate,
            coalesce_requests=self.coalesce_requests,
        )
