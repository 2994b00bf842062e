"""Run a cell end to end: planner, central node, simulated cell, scripted commands, journal."""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from hatp.common import DEFAULT_CREW, Crew
from hatp.execution.central import DEFAULT_MAX_REPLANS, CentralNode, RunResult
from hatp.execution.clock import run_simulated
from hatp.execution.commands import (
    DEFAULT_COMMAND_BURST,
    DEFAULT_COMMAND_RATE,
    DEFAULT_INTERRUPT_INTERVAL,
    OperatorCommand,
    Scenario,
)
from hatp.execution.events import Event, EventKind
from hatp.execution.executor import Executor
from hatp.execution.journal import open_journal
from hatp.execution.recovery import DEFAULT_MAX_RETRIES
from hatp.execution.sim import Faults, SimulatedCell
from hatp.model.cell import Cell
from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan
from hatp.planning.replan import Planner
from hatp.planning.service import PlanService
from hatp.planning.solvers.base import SolveOptions, Solver


@dataclass
class RunConfig:
    """How to run a cell.

    Attributes:
        solver: The planning engine.
        objective: What plans minimise.
        time_limit: Planning budget per plan (seconds).
        threads: Solver worker threads (None: the solver's default).
        seed: Seed of the simulated cell.
        faults: Fault injection.
        scenario: Scripted commands and faults.
        gestures: Timestamped gestures from a recogniser (``(time, label)``), e.g. from a
            recorded skeleton stream.
        realtime: Run on the wall clock instead of simulated time.
        speed: Real-time factor with ``realtime``.
        journal: SQLite journal file (None: in memory).
        resume: Resume the run recorded in ``journal``.
        deadlines: Node role -> seconds of silence before the robot lane stops (heartbeats).
        plan: A plan to execute first instead of a first plan from the planner (``hatp run
            --plan``); validated against the cell before anything runs. A resumed run replans
            from its journal instead.
        max_retries: Retry budget of each task: tries after it failed, every agent counted
            (default 4); past it a safe stop names the task.
        max_replans: Replan budget of the run (default 100); past it a safe stop.
        command_rate: Commands per second accepted from each source (default 2).
        command_burst: Commands a source may send at once (default 5).
        interrupt_interval: Seconds between two interruptions of the robot by operator
            requests (default 5).
        coalesce_requests: Merge a request repeated while pending into the first (default on).
    """

    solver: Solver
    objective: Objective = field(default_factory=lambda: Objective(ObjectiveKind.LEXICOGRAPHIC))
    time_limit: float = 2.0
    threads: int | None = None
    seed: int = 0
    faults: Faults = field(default_factory=Faults)
    scenario: Scenario = field(default_factory=Scenario)
    gestures: tuple[tuple[float, str], ...] = ()
    realtime: bool = False
    speed: float = 1.0
    journal: Path | None = None
    resume: bool = False
    deadlines: Mapping[str, float] = field(default_factory=dict)
    plan: Plan | None = None
    max_retries: int = DEFAULT_MAX_RETRIES
    max_replans: int = DEFAULT_MAX_REPLANS
    command_rate: float = DEFAULT_COMMAND_RATE
    command_burst: int = DEFAULT_COMMAND_BURST
    interrupt_interval: float = DEFAULT_INTERRUPT_INTERVAL
    coalesce_requests: bool = True


def local_planner(cell: Cell, config: RunConfig) -> Planner:
    """The in-process planner of ``config`` (its solver, objective and time limit)."""
    options = SolveOptions(config.objective, config.time_limit, threads=config.threads)
    return Planner(cell, config.solver, options)


async def run_node(
    cell: Cell,
    config: RunConfig,
    listener: Callable[[Event], None] | None = None,
    on_node: Callable[[CentralNode], None] | None = None,
    executor: Executor | None = None,
    plans: Callable[[Planner], PlanService] | None = None,
) -> RunResult:
    """Execute ``cell`` under ``config`` in the running event loop.

    Args:
        cell: The cell.
        config: How to run it.
        listener: Called with every event.
        on_node: Called with the central node before it starts (to connect it to a bus, a
            dashboard, a recogniser: anything that calls ``node.command``).
        executor: Runs the primitives (default: the simulated cell of ``config``; another
            executor, e.g. a cell node over the bus, brings its own faults).
        plans: Makes the plan service from the local planner (default: plan with the local
            planner; the planner node over the bus, which falls back to the local one).

    Raises:
        InvalidPlanError: ``config.plan`` does not validate against the cell (nothing ran).
        ModelError: the journal cannot take this run (see :func:`check_journal`; nothing ran).
        JournalFinished: resuming a journal whose run has ended (nothing ran).
    """
    planner = local_planner(cell, config)
    if config.plan is not None:
        planner.check(config.plan)
    if executor is None:
        executor = simulated_cell(config, cell.crew)
    journal, point = (
        open_journal(config.journal, cell.path.resolve().name, config.resume)
        if config.journal is not None
        else (None, None)
    )
    try:
        loop = asyncio.get_running_loop()
        scale = 1.0 / config.speed if config.realtime else 1.0
        fired: set[int] = set()

        def on_event(event: Event) -> None:
            if listener is not None:
                listener(event)
            for k, entry in enumerate(config.scenario.commands):
                if k in fired or entry.on is None:
                    continue
                kind, _, task = entry.on.partition(":")
                hit = (kind == "start" and event.kind is EventKind.DISPATCH) or (
                    kind == "done" and event.kind is EventKind.TASK_DONE
                )
                if hit and event.task == task:
                    fired.add(k)
                    loop.call_later(
                        entry.delay * scale, node.command, OperatorCommand(entry.gesture)
                    )

        node = CentralNode(
            cell,
            planner,
            executor,
            journal=journal,
            listener=on_event,
            resume=point,
            time_scale=config.speed if config.realtime else 1.0,
            deadlines=config.deadlines,
            plans=None if plans is None else plans(planner),
            given_plan=config.plan,
            max_retries=config.max_retries,
            max_replans=config.max_replans,
            command_rate=config.command_rate,
            command_burst=config.command_burst,
            interrupt_interval=config.interrupt_interval,
            coalesce_requests=config.coalesce_requests,
        )
        offset = point.time if point is not None else 0.0
        for entry in config.scenario.commands:
            if entry.at is not None and entry.at >= offset:
                loop.call_later(
                    (entry.at - offset) * scale, node.command, OperatorCommand(entry.gesture)
                )
        for at, label in config.gestures:
            if at >= offset:
                loop.call_later((at - offset) * scale, node.command, OperatorCommand(label))
        if on_node is not None:
            on_node(node)
        return await node.run()
    finally:
        if journal is not None:
            journal.close()


def simulated_cell(config: RunConfig, crew: Crew = DEFAULT_CREW) -> SimulatedCell:
    """The simulated cell of ``config`` with ``crew``'s agents: its faults, the scenario's
    scripted faults, its seed and, on the wall clock, its speed."""
    faults = Faults(
        config.faults.grasp,
        config.faults.detect,
        config.faults.human_slow,
        config.faults.timeout,
        config.faults.spread,
        config.faults.scripted + config.scenario.faults,
    )
    return SimulatedCell(faults, config.seed, config.speed if config.realtime else 1.0, crew)


def run_cell(
    cell: Cell,
    config: RunConfig,
    listener: Callable[[Event], None] | None = None,
    on_node: Callable[[CentralNode], None] | None = None,
) -> RunResult:
    """Execute ``cell`` until the goal or a safe stop: on simulated time, or on the wall clock
    with ``config.realtime``."""
    coro = run_node(cell, config, listener, on_node)
    return asyncio.run(coro) if config.realtime else run_simulated(coro)
