"""The ``hatp`` command."""

from __future__ import annotations

import sys
from collections.abc import Callable
from functools import wraps
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console

from hatp.errors import ModelError, PlanningError
from hatp.planning.objective import ObjectiveKind

app = typer.Typer(
    name="hatp",
    help="Dynamic human-aware task planner for human-robot collaboration.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Benchmarks: JSON results with machine info plus a markdown table.")
app.add_typer(bench_app, name="bench")

DASHBOARD_PORT = 8765
"""Where the dashboard listens (127.0.0.1) unless told otherwise."""

console = Console()
err_console = Console(stderr=True)

F = TypeVar("F", bound=Callable[..., Any])


def user_errors(fn: F) -> F:
    """Print user errors one line each, no traceback, and exit with code 2."""

    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except ModelError as exc:
            for issue in exc.issues:
                err_console.print(f"[red]error:[/red] {issue}", highlight=False, soft_wrap=True)
            raise typer.Exit(2) from None
        except PlanningError as exc:
            err_console.print(f"[red]error:[/red] {exc}", highlight=False, soft_wrap=True)
            raise typer.Exit(2) from None

    return wrapper  # type: ignore[return-value]


@app.command("show")
@user_errors
def show_cmd(
    cell: Annotated[Path, typer.Argument(help="Cell directory.")],
    dot: Annotated[
        Path | None, typer.Option(help="Write the precedence DAG in Graphviz dot.")
    ] = None,
) -> None:
    """Show a cell: actions, composites, tasks and precedence as tables."""
    from hatp.cli_model import show

    show(console, cell, dot)


@app.command("validate")
@user_errors
def validate_cmd(
    cell: Annotated[Path, typer.Argument(help="Cell directory.")],
    plan: Annotated[
        Path | None, typer.Option(help="A plan JSON file to validate against the cell.")
    ] = None,
    durations: Annotated[bool, typer.Option(help="Require the model's durations.")] = True,
) -> None:
    """Check a cell's files (and a plan): every error found, one line each."""
    from hatp.cli_model import validate

    validate(console, cell, plan, durations)


@app.command("plan")
@user_errors
def plan_cmd(
    cell: Annotated[Path, typer.Argument(help="Cell directory.")],
    objective: Annotated[
        ObjectiveKind, typer.Option(help="What to minimise.")
    ] = ObjectiveKind.EFFORT,
    solver: Annotated[
        str, typer.Option(help="Solver name (auto, exact, cpsat, greedy, enumerate).")
    ] = "auto",
    time_limit: Annotated[float, typer.Option(help="Seconds.")] = 10.0,
    json: Annotated[Path | None, typer.Option("--json", help="Write the plan as JSON.")] = None,
    gantt: Annotated[Path | None, typer.Option(help="Write a Gantt chart (.png or .svg).")] = None,
    pareto: Annotated[
        bool, typer.Option(help="List the Pareto front of effort against makespan.")
    ] = False,
    effort_weight: Annotated[float, typer.Option(help="a of the weighted objective.")] = 1.0,
    makespan_weight: Annotated[float, typer.Option(help="b of the weighted objective.")] = 1.0,
) -> None:
    """Plan a cell: the plan as a table, cost terms, proof status; JSON and Gantt on request."""
    from hatp.cli_model import plan as run_plan

    run_plan(
        console,
        cell,
        objective,
        solver,
        time_limit,
        json,
        gantt,
        pareto,
        effort_weight,
        makespan_weight,
    )


@app.command("export-pddl")
@user_errors
def export_pddl_cmd(
    cell: Annotated[Path, typer.Argument(help="Cell directory.")],
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("out/pddl"),
) -> None:
    """Write the cell as PDDL: primitive level (domain + problem) and task level (classical with
    action costs, temporal with durative actions) for other planners."""
    import shutil

    from hatp.model.cell import load_cell
    from hatp.planning.dag import PlanDAG
    from hatp.planning.export import problem_pddl, task_level_pddl

    loaded = load_cell(cell)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(loaded.path / "domain.pddl", out / "domain.pddl")
    (out / "problem.pddl").write_text(problem_pddl(loaded))
    problem = PlanDAG(loaded).problem()
    for temporal, stem in ((False, "tasks"), (True, "tasks-temporal")):
        d, p = task_level_pddl(problem, temporal=temporal)
        (out / f"{stem}-domain.pddl").write_text(d)
        (out / f"{stem}-problem.pddl").write_text(p)
    console.print(f"PDDL written to {out}/ (domain, problem, tasks-*, tasks-temporal-*)")


@app.command("run")
@user_errors
def run_cmd(
    cell: Annotated[Path, typer.Argument(help="Cell directory.")],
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
    realtime: Annotated[bool, typer.Option(help="Run on the wall clock (a demo).")] = False,
    speed: Annotated[float, typer.Option(help="Real-time factor with --realtime.")] = 1.0,
    journal: Annotated[Path | None, typer.Option(help="SQLite journal file.")] = None,
    resume: Annotated[bool, typer.Option(help="Resume the run recorded in --journal.")] = False,
    solver: Annotated[str, typer.Option(help="Solver name.")] = "auto",
    objective: Annotated[
        ObjectiveKind, typer.Option(help="What plans minimise.")
    ] = ObjectiveKind.LEXICOGRAPHIC,
    time_limit: Annotated[float, typer.Option(help="Planning budget per plan, seconds.")] = 2.0,
    gantt: Annotated[
        Path | None, typer.Option(help="Gantt picture of planned against executed.")
    ] = Path("out/run-gantt.png"),
    live: Annotated[bool, typer.Option(help="Live terminal view.")] = True,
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
) -> None:
    """Execute a cell on the simulated cell: live view, summary, Gantt of planned vs executed."""
    from hatp.cli_run import RunOptions, run

    if resume and journal is None:
        raise ModelError("--resume needs --journal FILE")
    options = RunOptions(
        seed=seed,
        faults=faults,
        commands=commands,
        random_commands=random_commands,
        realtime=realtime,
        speed=speed,
        journal=journal,
        resume=resume,
        solver=solver,
        objective=objective,
        time_limit=time_limit,
    )
    if dashboard:
        from hatp.web.serve import run_with_dashboard

        if skeletons is not None:
            raise ModelError("--dashboard does not take --skeletons: use the dashboard's buttons")
        result = run_with_dashboard(console, cell, options, gantt=gantt)
    else:
        result = run(
            console, cell, options, gantt=gantt, live=live, skeletons=skeletons, model=model
        )
    if not result.reached_goal:
        raise typer.Exit(1)


@app.command("serve")
@user_errors
def serve_cmd(
    cell: Annotated[
        Path | None, typer.Argument(help="Cell directory (its gestures are the buttons).")
    ] = None,
    journal: Annotated[
        Path | None, typer.Option(help="Replay this SQLite journal instead of following a run.")
    ] = None,
    connect: Annotated[
        list[str] | None,
        typer.Option(help="Zenoh endpoint of the run to follow (default tcp/127.0.0.1:7447)."),
    ] = None,
    host: Annotated[str, typer.Option(help="Address to bind (loopback by default).")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Port.")] = DASHBOARD_PORT,
) -> None:
    """The web dashboard: replay a journal, or follow a live distributed run (web extra)."""
    from hatp.web.serve import serve

    if cell is None and journal is None:
        raise ModelError("give a CELL directory to follow, or --journal FILE to replay")
    serve(console, cell, journal, connect or [], host, port)


@app.command("node")
@user_errors
def node_cmd(
    role: Annotated[
        str, typer.Argument(help="The node: central, planner, sim-cell, recogniser, pose.")
    ],
    cell: Annotated[Path, typer.Argument(help="Cell directory.")],
    listen: Annotated[list[str] | None, typer.Option(help="Zenoh endpoints to listen on.")] = None,
    connect: Annotated[
        list[str] | None, typer.Option(help="Zenoh endpoints to connect to.")
    ] = None,
    speed: Annotated[float, typer.Option(help="Real-time factor (central and cell agree).")] = 1.0,
    seed: Annotated[int, typer.Option(help="Seed of the simulated cell.")] = 0,
    faults: Annotated[str, typer.Option(help="Fault rates of the simulated cell.")] = "",
    commands: Annotated[
        Path | None, typer.Option(help="Scenario file: commands (central), faults (cell).")
    ] = None,
    solver: Annotated[str, typer.Option(help="Solver (central, planner).")] = "auto",
    objective: Annotated[
        ObjectiveKind, typer.Option(help="What plans minimise (central, planner).")
    ] = ObjectiveKind.LEXICOGRAPHIC,
    time_limit: Annotated[float, typer.Option(help="Planning budget per plan, seconds.")] = 2.0,
    watch: Annotated[
        list[str] | None,
        typer.Option(help="central: NODE=SECONDS, stop the robot lane when NODE is silent."),
    ] = None,
    remote_cell: Annotated[
        bool, typer.Option(help="central: execute on the sim-cell node over the bus.")
    ] = False,
    wait_for: Annotated[
        list[str] | None, typer.Option(help="central: start once NODE sent a heartbeat.")
    ] = None,
    model: Annotated[Path | None, typer.Option(help="recogniser: gesture model.")] = None,
    replay: Annotated[
        Path | None, typer.Option(help="pose: play a recorded skeleton stream (.npz).")
    ] = None,
    source: Annotated[
        str | None, typer.Option(help="pose: video file or camera index (MediaPipe env).")
    ] = None,
    camera: Annotated[str, typer.Option(help="pose: the camera name of its frames.")] = "cam0",
    after_plan: Annotated[
        bool, typer.Option(help="pose: play once the central node made its first plan.")
    ] = False,
) -> None:
    """A node of a distributed cell as a process on Zenoh (distributed extra)."""
    from hatp.cli_nodes import NodeOptions, run_node_process

    opts = NodeOptions(
        tuple(listen or ()),
        tuple(connect or ()),
        speed,
        seed,
        faults,
        commands,
        solver,
        objective,
        time_limit,
        tuple(watch or ()),
        remote_cell,
        tuple(wait_for or ()),
        model,
        replay,
        source,
        camera,
        after_plan,
    )
    code = run_node_process(console, role, cell, opts)
    if code:
        raise typer.Exit(code)


@app.command("up")
@user_errors
def up_cmd(
    cell: Annotated[Path, typer.Argument(help="Cell directory.")],
    commands: Annotated[
        Path | None,
        typer.Option(
            help="Scenario file: scripted gestures and faults (default: the cell's scenario.yaml)."
        ),
    ] = None,
    scenario: Annotated[bool, typer.Option(help="Play the cell's scenario.yaml.")] = True,
    skeletons: Annotated[
        Path | None,
        typer.Option(help="A recorded skeleton stream for a pose node to play (.npz)."),
    ] = None,
    video: Annotated[
        str | None,
        typer.Option(help="A video file or camera index for the MediaPipe pose node."),
    ] = None,
    speed: Annotated[float, typer.Option(help="Real-time factor.")] = 10.0,
    seed: Annotated[int, typer.Option(help="Seed of the simulated cell.")] = 0,
    faults: Annotated[str, typer.Option(help="Fault rates of the simulated cell.")] = "",
    solver: Annotated[str, typer.Option(help="Solver name.")] = "auto",
    recogniser: Annotated[bool, typer.Option(help="Start the recogniser node.")] = True,
    deadline: Annotated[
        float, typer.Option(help="Seconds a cell or recogniser node may stay silent.")
    ] = 2.0,
    dashboard: Annotated[
        bool, typer.Option(help="Serve the dashboard on 127.0.0.1 (web extra) until Ctrl-C.")
    ] = False,
    port: Annotated[int, typer.Option(help="The dashboard's port (0: any free one).")] = (
        DASHBOARD_PORT
    ),
    gantt: Annotated[
        Path | None, typer.Option(help="Gantt picture of planned against executed.")
    ] = Path("out/up-gantt.png"),
    live: Annotated[bool, typer.Option(help="Live terminal view.")] = True,
) -> None:
    """The cell distributed on loopback: sim-cell, planner, recogniser and a pose node (playing
    --skeletons, or MediaPipe on --video) as processes, the central node here with the live
    view."""
    from hatp.cli_nodes import NodeOptions, UpOptions, up

    if commands is None and scenario and (cell / "scenario.yaml").exists():
        commands = cell / "scenario.yaml"
    opts = UpOptions(
        NodeOptions(speed=speed, seed=seed, faults=faults, commands=commands, solver=solver),
        skeletons,
        video,
        recogniser,
        deadline,
        dashboard=port if dashboard else None,
    )
    result = up(console, cell, opts, live, gantt)
    if not result.reached_goal:
        raise typer.Exit(1)


@bench_app.command("transport")
@user_errors
def bench_transport_cmd(
    cell: Annotated[Path, typer.Option(help="The cell.")] = Path("examples/draping"),
    out: Annotated[Path, typer.Option(help="Results folder.")] = Path("benchmarks/results"),
    samples: Annotated[int, typer.Option(help="Gestures timed per transport.")] = 100,
    solver: Annotated[
        list[str] | None, typer.Option(help="Solver of the replans (repeat; default auto, greedy).")
    ] = None,
    zenoh: Annotated[bool, typer.Option(help="Also over Zenoh, two processes.")] = True,
) -> None:
    """Gesture -> new plan latency in-process and over Zenoh; messages/s the central node takes."""
    from hatp.bench.transport import bench_transport

    bench_transport(console, cell, out, samples, solver or ["auto", "greedy"], zenoh)


@bench_app.command("planning")
@user_errors
def bench_planning_cmd(
    cell: Annotated[Path, typer.Option(help="The draping cell for Table III.")] = Path(
        "examples/draping"
    ),
    out: Annotated[Path, typer.Option(help="Results folder.")] = Path("benchmarks/results"),
    quick: Annotated[bool, typer.Option(help="A few small runs (smoke test).")] = False,
    solver: Annotated[str, typer.Option(help="Solver for Table III.")] = "auto",
    peers: Annotated[
        bool, typer.Option(help="Also run unified-planning peers ([peers] extra).")
    ] = True,
) -> None:
    """Table III, solver scaling, hrc_alb and Otto instances, peer planners."""
    from hatp.cli_bench import bench_planning

    bench_planning(console, cell, out, quick, solver, peers)


@bench_app.command("cell")
@user_errors
def bench_cell_cmd(
    cell: Annotated[Path, typer.Option(help="The cell.")] = Path("examples/draping"),
    out: Annotated[Path, typer.Option(help="Results folder.")] = Path("benchmarks/results"),
    quick: Annotated[bool, typer.Option(help="A few small runs (smoke test).")] = False,
    solver: Annotated[str, typer.Option(help="Solver name.")] = "auto",
    trials: Annotated[int, typer.Option(help="Table III protocol trials.")] = 20,
    fault_trials: Annotated[int, typer.Option(help="Randomised trials with faults.")] = 1000,
) -> None:
    """The central node on the simulated cell: Table III protocol, fault trials, manual vs HRC."""
    from hatp.cli_bench import bench_cell

    bench_cell(console, cell, out, quick, solver, trials, fault_trials)


def _register_parts() -> None:
    # Each part adds its own commands; imports stay light so `hatp --help` is fast.
    from hatp.recognition.cli import register as register_recognition

    register_recognition(app, bench_app, user_errors)


_register_parts()


def main() -> None:
    """Entry point of the ``hatp`` script."""
    sys.exit(app())


if __name__ == "__main__":
    main()
