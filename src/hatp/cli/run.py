"""``hatp run``: the simulated cell end to end, with a live view (or a line per event) and a
summary."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from hatp.cli.common import (
    CellDir,
    CoalesceOpt,
    CommandRateOpt,
    GanttOpt,
    LiveOpt,
    LogOpt,
    MaxReplansOpt,
    MaxRetriesOpt,
    ThreadsOpt,
    console,
    err_console,
)
from hatp.execution.central import DEFAULT_MAX_REPLANS
from hatp.execution.commands import DEFAULT_COMMAND_RATE
from hatp.execution.recovery import DEFAULT_MAX_RETRIES
from hatp.planning.objective import ObjectiveKind
from hatp.planning.solvers.base import DEFAULT_THREADS


def real_time_factor(value: float) -> float:
    """A ``--speed`` option's check (a typer callback, also for ``hatp up`` and the nodes):
    the wall clock is divided by it, so 0, a negative number, NaN and infinity are refused."""
    # Short messages: the usage error line carries the command and the option before them.
    if not math.isfinite(value):
        raise typer.BadParameter(f"{value}: not a finite number")
    if value <= 0:
        raise typer.BadParameter(f"{value} is not above 0")
    return value


def run(
    cell: CellDir,
    seed: Annotated[int, typer.Option(help="Seed of the simulated cell.")] = 0,
    faults: Annotated[
        str, typer.Option(help="Fault rates, e.g. grasp=0.1,detect=0.2,human_slow=1.3,timeout=0.01")
    ] = "",
    commands: Annotated[
        Path | None, typer.Option(help="Scenario file: scripted gestures and faults.")
    ] = None,
    random_commands: Annotated[
        int, typer.Option(help="Add N operator gestures at random times (seeded by --seed).")
    ] = 0,
    plan: Annotated[
        Path | None,
        typer.Option(help="Execute this plan (JSON, checked against the cell) before replanning."),
    ] = None,
    realtime: Annotated[bool, typer.Option(help="Run on the wall clock (a demo).")] = False,
    speed: Annotated[
        float, typer.Option(help="Real-time factor with --realtime.", callback=real_time_factor)
    ] = 1.0,
    journal: Annotated[Path | None, typer.Option(help="SQLite journal file.")] = None,
    resume: Annotated[bool, typer.Option(help="Resume the run recorded in --journal.")] = False,
    solver: Annotated[str, typer.Option(help="Solver name.")] = "auto",
    objective: Annotated[
        ObjectiveKind, typer.Option(help="What plans minimise.")
    ] = ObjectiveKind.LEXICOGRAPHIC,
    time_limit: Annotated[float, typer.Option(help="Planning budget per plan, seconds.")] = 2.0,
    threads: ThreadsOpt = DEFAULT_THREADS,
    max_retries: MaxRetriesOpt = DEFAULT_MAX_RETRIES,
    max_replans: MaxReplansOpt = DEFAULT_MAX_REPLANS,
    command_rate: CommandRateOpt = DEFAULT_COMMAND_RATE,
    coalesce: CoalesceOpt = True,
    gantt: GanttOpt = Path("out/run-gantt.png"),
    live: LiveOpt = True,
    log: LogOpt = False,
    skeletons: Annotated[
        Path | None,
        typer.Option(help="A recorded skeleton stream (.npz): its gestures drive the cell."),
    ] = None,
    model: Annotated[
        Path | None, typer.Option(help="Gesture model for --skeletons (default: the shipped one).")
    ] = None,
    dashboard: Annotated[
        bool,
        typer.Option(help="Serve the web dashboard on 127.0.0.1:8765 (web extra) until Ctrl-C."),
    ] = False,
    allow_host: Annotated[
        list[str] | None,
        typer.Option(help="A name the dashboard answers to besides 127.0.0.1, localhost, [::1]."),
    ] = None,
    ros2: Annotated[
        Path | None,
        typer.Option(
            "--ros2",
            help="ROS 2 bindings file: robot primitives run as its actions and services (ros2 "
            "extra; on the wall clock, as --realtime).",
        ),
    ] = None,
) -> None:
    """Execute a cell on the simulated cell (or a robot over ROS 2): live view, summary, Gantt
    of planned vs executed."""
    from hatp.cli.view import showing, summary
    from hatp.errors import Issue, ModelError
    from hatp.execution.config import RunOptions
    from hatp.execution.journal import JournalFinished, check_journal
    from hatp.execution.runner import run_cell
    from hatp.model.cell import load_cell

    if journal is not None:
        # Checked before anything starts (the dashboard too); the run checks it again as it
        # opens it.
        try:
            check_journal(journal, cell.resolve().name, resume)
        except JournalFinished as done:
            console.print(f"{done}: nothing to resume", highlight=False, soft_wrap=True)
            return

    options = RunOptions(
        seed=seed,
        faults=faults,
        commands=commands,
        random_commands=random_commands,
        # ROS 2 servers answer on the wall clock: simulated time would jump past them.
        realtime=realtime or ros2 is not None,
        speed=speed,
        journal=journal,
        resume=resume,
        solver=solver,
        objective=objective,
        time_limit=time_limit,
        threads=threads,
        plan=plan,
        max_retries=max_retries,
        max_replans=max_replans,
        command_rate=command_rate,
        coalesce_requests=coalesce,
    )
    if dashboard:
        from hatp.web.serve import run_with_dashboard

        if skeletons is not None:
            raise ModelError(
                Issue("--dashboard does not take --skeletons: use the dashboard's buttons")
            )
        if ros2 is not None:
            raise ModelError(Issue("--dashboard does not take --ros2 yet", field="--ros2"))
        result = run_with_dashboard(
            console,
            cell,
            options,
            # the dashboard loads the cell itself; its crew names the Gantt's lanes
            report=lambda r: summary(console, r, gantt, load_cell(cell).crew),
            allowed_hosts=allow_host or [],
        )
    else:
        loaded = load_cell(cell)
        gestures: tuple[tuple[float, str], ...] = ()
        if skeletons is not None:
            gestures = gestures_from_skeletons(skeletons, model, set(loaded.gestures))
            console.print(
                f"{len(gestures)} gestures recognised in {skeletons}: "
                + ", ".join(f"{label}@{t:.1f}s" for t, label in gestures)
            )
        config = options.config(loaded, gestures)
        if ros2 is not None:
            from hatp.execution.ros2 import run_over_ros2
            from hatp.transport.ros2 import RosUnavailable

            bindings = ros2
            try:
                result = showing(
                    console,
                    live,
                    log,
                    lambda listener: run_over_ros2(
                        loaded,
                        config,
                        bindings,
                        listener,
                        on_absent=lambda names: console.print(
                            f"not available: {', '.join(names)}", highlight=False
                        ),
                    ),
                    loaded.crew.agents,
                )
            except RosUnavailable as exc:
                raise ModelError(Issue(str(exc), field="--ros2")) from None
        else:
            result = showing(
                console,
                live,
                log,
                lambda listener: run_cell(loaded, config, listener),
                loaded.crew.agents,
            )
        summary(console, result, gantt, loaded.crew)
    if not result.reached_goal:
        raise typer.Exit(1)


def gestures_from_skeletons(
    path: Path, model_path: Path | None, known: set[str]
) -> tuple[tuple[float, str], ...]:
    """Recognise the gestures of a recorded skeleton stream: ``(time, label)`` for every event
    whose label the cell's ``gestures.yaml`` knows (the stream's clock is the cell's)."""
    from hatp.recognition.model import DRAPING_MODEL, GestureModel, torch_threads
    from hatp.recognition.retarget import retarget_recording
    from hatp.recognition.stream import StreamingRecogniser, load_recording
    from hatp.recognition.tuning import rule_line

    gesture_model = GestureModel.load(model_path or DRAPING_MODEL)
    # A stream in another layout than the model's is retargeted to it.
    recording = retarget_recording(load_recording(path), gesture_model.layout)
    recogniser = StreamingRecogniser(gesture_model)
    line = rule_line(gesture_model, recogniser.config)
    if line is not None:
        err_console.print(line, highlight=False, soft_wrap=True)
    # One thread, as in the recogniser node: more made inference slower on a small machine.
    with torch_threads(1):
        events = list(recogniser.run(recording.frames()))
    problem = recogniser.problem()
    if problem is not None:
        err_console.print(
            f"[yellow]warning:[/yellow] {path}: no gesture recognised: {problem}",
            highlight=False,
            soft_wrap=True,
        )
    return tuple((e.time, e.label) for e in events if e.label in known)
