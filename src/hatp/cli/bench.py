"""``hatp bench``: planning, cell, transport and recognition benchmarks (JSON results with
machine info plus a markdown table)."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from hatp.cli.common import ThreadsOpt, console
from hatp.planning.solvers.base import DEFAULT_THREADS

ResultsDir = Annotated[Path, typer.Option(help="Results folder.")]
DrapingCell = Annotated[Path, typer.Option(help="The cell.")]
Quick = Annotated[bool, typer.Option(help="A few small runs (smoke test).")]


def _progress(console: Console) -> Progress:
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
    )


def transport(
    cell: DrapingCell = Path("examples/draping"),
    out: ResultsDir = Path("benchmarks/results"),
    samples: Annotated[int, typer.Option(help="Gestures timed per transport.")] = 100,
    solver: Annotated[
        list[str] | None, typer.Option(help="Solver of the replans (repeat; default auto, greedy).")
    ] = None,
    zenoh: Annotated[bool, typer.Option(help="Also over Zenoh, two processes.")] = True,
    ros2: Annotated[
        bool | None,
        typer.Option(
            help="Also over ROS 2, two processes, a goal's round trip, and a primitive's "
            "through the ROS 2 executor to the fake robot where the cell has a ros2.yaml "
            "(default: inside scripts/loopback-only only: DDS multicasts discovery).",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Gesture -> new plan latency in-process, over Zenoh and over ROS 2; messages/s the
    central node takes; a ROS 2 goal's round trip, and a bound primitive's through the ROS 2
    executor to the fake robot."""
    from hatp.bench.transport import bench_transport

    bench_transport(console, cell, out, samples, solver or ["auto", "greedy"], zenoh, ros2)


def _hrc_sizes(sizes: str, limits: list[str]) -> tuple[tuple[int, ...], dict[int, float]]:
    """``--sizes`` and ``--time-limit SIZE=SECONDS`` read, or one line naming the option."""
    from hatp.errors import Issue, ModelError

    try:
        size_list = tuple(int(s) for s in sizes.split(",") if s.strip())
        if not size_list or any(s not in (20, 50, 100) for s in size_list):
            raise ValueError
    except ValueError:
        raise ModelError(
            Issue(f"expected sizes among 20, 50, 100, got {sizes!r:.60}", field="--sizes")
        ) from None
    out: dict[int, float] = {}
    for item in limits:
        size, _, seconds = item.partition("=")
        try:
            out[int(size)] = float(seconds)
            if not 0 < out[int(size)] <= 3600:
                raise ValueError
        except ValueError:
            raise ModelError(
                Issue(
                    f"expected SIZE=SECONDS (0 < SECONDS <= 3600), got {item!r:.60}",
                    field="--time-limit",
                )
            ) from None
    return size_list, out


PLANNING_PARTS = ("table3", "crews", "scaling", "hrc_alb", "otto", "peers")
"""The parts of ``hatp bench planning``, in the order they run."""
PLANNING_RESULTS = (
    "planning_table3",
    "planning_table3_lexicographic",
    "planning_crews",
    "planning_scaling",
    "planning_hrc_alb",
    "planning_otto",
    "planning_peers",
)
"""Their results files (``.json``, ``.md``), in the order ``planning.md`` gathers them."""


def planning(
    cell: Annotated[Path, typer.Option(help="The draping cell for Table III.")] = Path(
        "examples/draping"
    ),
    out: ResultsDir = Path("benchmarks/results"),
    quick: Quick = False,
    solver: Annotated[str, typer.Option(help="Solver for Table III.")] = "auto",
    peers: Annotated[
        bool, typer.Option(help="Also run unified-planning peers ([peers] extra).")
    ] = True,
    threads: ThreadsOpt = DEFAULT_THREADS,
    sizes: Annotated[
        str, typer.Option(help="hrc_alb instance sizes, comma-separated (20, 50, 100).")
    ] = "20,50",
    time_limit: Annotated[
        list[str] | None,
        typer.Option(
            "--time-limit",
            help="hrc_alb budget per solve as SIZE=SECONDS (repeatable; default 20=1, 50=10, "
            "100=10).",
        ),
    ] = None,
    instances: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="hrc_alb task sets per size (default: all 100 of n=20, 10 of n=50, 20 of n=100).",
        ),
    ] = None,
    only: Annotated[
        str,
        typer.Option(
            help="Comma-separated parts to run (default: all): "
            + ", ".join(PLANNING_PARTS)
            + "; planning.md gathers every part's results in the folder."
        ),
    ] = "",
) -> None:
    """Table III, cells with several robots or operators, solver scaling, hrc_alb and Otto
    instances, peer planners."""
    from hatp.bench import planning_scaling
    from hatp.bench.common import write_results
    from hatp.bench.crews import CELLS, OBJECTIVES, crews_benchmark
    from hatp.bench.table3 import table3
    from hatp.errors import Issue, ModelError
    from hatp.model.cell import load_cell
    from hatp.planning.objective import ObjectiveKind

    chosen = [p.strip() for p in only.split(",") if p.strip()] or list(PLANNING_PARTS)
    unknown = [p for p in chosen if p not in PLANNING_PARTS]
    if unknown:
        raise ModelError(
            Issue(f"unknown part {unknown[0]!r} ({', '.join(PLANNING_PARTS)})", field="--only")
        )
    size_list, limits = _hrc_sizes(sizes, time_limit or [])
    loaded = load_cell(cell)
    parts: list[str] = []
    with _progress(console) as progress:
        trials = 3 if quick else 20
        # Eq. (1) effort is the paper's objective; lexicographic (effort, then makespan) is ours.
        for objective, name in (
            (ObjectiveKind.EFFORT, "planning_table3"),
            (ObjectiveKind.LEXICOGRAPHIC, "planning_table3_lexicographic"),
        ):
            if "table3" not in chosen:
                break
            task = progress.add_task(f"Table III ({objective.value})", total=trials)
            data, md = table3(
                loaded,
                solver,
                trials=trials,
                repeats=2 if quick else 5,
                objective=objective,
                progress=partial(progress.advance, task),
            )
            write_results(out, name, data, md)
            parts.append(md)
        if "crews" in chosen:
            crew_trials = 2 if quick else 10
            parts_total = len(CELLS) * len(OBJECTIVES) * crew_trials
            task = progress.add_task("several robots or operators", total=parts_total)
            data, md = crews_benchmark(
                trials=crew_trials,
                repeats=1 if quick else 3,
                progress=partial(progress.advance, task),
            )
            write_results(out, "planning_crews", data, md)
            parts.append(md)
        for name, fn in (
            ("planning_scaling", planning_scaling.scaling_benchmark),
            ("planning_hrc_alb", planning_scaling.hrc_alb_benchmark),
            ("planning_otto", planning_scaling.otto_benchmark),
        ):
            if name.removeprefix("planning_") not in chosen:
                continue
            if fn is planning_scaling.hrc_alb_benchmark:
                data, md = planning_scaling.hrc_alb_benchmark(
                    quick=quick,
                    progress=progress,
                    sizes=size_list,
                    max_instances=instances,
                    time_limits=limits,
                    threads=threads,
                )
            else:
                data, md = fn(quick=quick, progress=progress, threads=threads)
            write_results(out, name, data, md)
            parts.append(md)
    if peers and "peers" in chosen:
        from hatp.bench.peers import peers_benchmark

        data, md = peers_benchmark(loaded, quick=quick)
        write_results(out, "planning_peers", data, md)
        parts.append(md)
    # planning.md: every part's results in the folder, those of earlier runs of other parts too
    files = [out / f"{name}.md" for name in PLANNING_RESULTS]
    (out / "planning.md").write_text("\n\n".join(f.read_text() for f in files if f.is_file()))
    console.print(f"results in {out}/ (planning_*.json, planning.md)")
    console.print("\n\n".join(parts), markup=False, highlight=False)


def cell(
    cell: DrapingCell = Path("examples/draping"),
    out: ResultsDir = Path("benchmarks/results"),
    quick: Quick = False,
    solver: Annotated[str, typer.Option(help="Solver name.")] = "auto",
    trials: Annotated[int, typer.Option(help="Table III protocol trials.")] = 20,
    fault_trials: Annotated[int, typer.Option(help="Randomised trials with faults.")] = 1000,
) -> None:
    """The central node on the simulated cell: Table III protocol, fault trials, manual vs HRC."""
    from hatp.bench.cell import cell_benchmark
    from hatp.bench.common import write_results
    from hatp.model.cell import load_cell

    loaded = load_cell(cell)
    with _progress(console) as progress:

        def tick(name: str, total: int) -> Callable[[], None]:
            task = progress.add_task(name, total=total)
            return lambda: progress.advance(task)

        data, md = cell_benchmark(
            loaded,
            solver,
            trials=3 if quick else trials,
            fault_trials=20 if quick else fault_trials,
            manual_runs=2 if quick else 10,
            progress=tick,
        )
    write_results(out, "cell", data, md)
    console.print(f"results in {out}/cell.json and cell.md")


def _time_limits(text: str | None) -> tuple[float | None, dict[str, float]]:
    """``--time-limit 180,synthetic=60``: the default seconds and the per-dataset ones (exit 2
    on anything else)."""
    default: float | None = None
    per: dict[str, float] = {}
    for item in (text or "").split(","):
        name, _, value = item.strip().rpartition("=")
        if not value:
            continue
        try:
            seconds = float(value)
        except ValueError:
            seconds = -1.0
        if not seconds > 0:
            console.print(f"[red]--time-limit {text!r}: {item!r} is not seconds > 0[/red]")
            raise typer.Exit(2)
        if name:
            per[name.strip()] = seconds
        else:
            default = seconds
    return default, per


def recognition(
    datasets: Annotated[str, typer.Option(help="Comma-separated datasets.")] = (
        "synthetic,natops,msrc12,msr_action3d"
    ),
    out: ResultsDir = Path("benchmarks/results"),
    threads: Annotated[int, typer.Option(help="torch threads for training.")] = 2,
    streams: Annotated[
        bool,
        typer.Option(
            help="Also MSRC-12 continuous detection (recognition_streams.*, trained on one thread)."
        ),
    ] = True,
    tune_streams: Annotated[
        bool,
        typer.Option(
            help="Also choose the MSRC-12 decision rule on the training subjects' streams, "
            "each part classified by a model trained on the others (recognition_stream_tuning.*, "
            "first seed, four models: about 80 minutes on one thread)."
        ),
    ] = False,
    stream_epochs: Annotated[
        int | None, typer.Option(help="Epochs of the detection model (default: its recipe's).")
    ] = None,
    few_shot: Annotated[
        bool,
        typer.Option(
            help="Also few-shot fine-tuning on new MSRC-12 gestures (recognition_fewshot.*, "
            "one thread, about 20 minutes)."
        ),
    ] = True,
    occlusion: Annotated[
        bool,
        typer.Option(
            help="Also accuracy and event F1 with an arm or the legs hidden, trained without "
            "and with occlusion augmentation (recognition_occlusion.*, ~20 min on one thread)."
        ),
    ] = True,
    seeds: Annotated[
        str, typer.Option(help="Comma-separated seeds; every figure is mean ± sd over them.")
    ] = "0,1,2",
    time_limit: Annotated[
        str | None,
        typer.Option(
            help="Seconds each training run may take (default: no limit), then per-dataset "
            "overrides (streams: the detection model): 180,synthetic=60,streams=400."
        ),
    ] = None,
    loso: Annotated[
        bool, typer.Option(help="Also MSRC-12 leave-one-subject-out (30 folds, first seed).")
    ] = True,
    loso_time_limit: Annotated[
        float, typer.Option(help="Seconds each leave-one-subject-out fold may train.", min=1)
    ] = 60.0,
    loso_folds: Annotated[
        int | None,
        typer.Option(help="Leave out only the first this many subjects (default: all).", min=1),
    ] = None,
    loso_jobs: Annotated[
        int,
        typer.Option(
            min=1,
            help="Leave-one-subject-out folds trained at once, each in its own process with "
            "--threads threads (2 on two cores halves the time).",
        ),
    ] = 1,
    loso_resume: Annotated[
        bool,
        typer.Option(
            help="Keep the leave-one-subject-out folds that --out's recognition.json holds "
            "(a run cut short, same seed, time limit and threads); train the rest."
        ),
    ] = False,
    members: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="Networks each per-dataset run trains and averages, as hatp train --members "
            "(default: each recipe's).",
        ),
    ] = None,
) -> None:
    """Train and test on each dataset once per seed; accuracy vs published figures, latency,
    size, time; event F1, latency and false events of the streaming recogniser on MSRC-12's
    streams; Top-1 and event F1 against examples per class when fine-tuning on new gestures;
    accuracy and event F1 with body parts hidden. ``--datasets ''`` leaves out the per-dataset
    table."""
    from hatp.bench.recognition import run_benchmark, run_stream_benchmark, tune_stream_rule
    from hatp.bench.recognition_fewshot import run_fewshot_benchmark
    from hatp.bench.recognition_occlusion import run_occlusion_benchmark

    names = tuple(d.strip() for d in datasets.split(",") if d.strip())
    try:
        seed_list = tuple(int(x) for x in seeds.split(",") if x.strip())
    except ValueError:
        console.print(f"[red]--seeds {seeds!r}: expected integers like 0,1,2[/red]")
        raise typer.Exit(2) from None
    if not seed_list:
        console.print("[red]--seeds: give at least one seed[/red]")
        raise typer.Exit(2)
    limit, per_dataset = _time_limits(time_limit)
    for path in (
        *(
            [
                run_benchmark(
                    names,
                    out,
                    threads,
                    seed_list,
                    limit,
                    loso,
                    loso_time_limit,
                    loso_folds,
                    time_limits=per_dataset,
                    members=members,
                    loso_jobs=loso_jobs,
                    report=console.print,
                    loso_resume=loso_resume,
                )
            ]
            if names
            else []
        ),
        *(
            [tune_stream_rule(out, seed_list[0], per_dataset.get("streams", limit))]
            if tune_streams
            else []
        ),
        *(
            [
                run_stream_benchmark(
                    out, 1, stream_epochs, seed_list, per_dataset.get("streams", limit)
                )
            ]
            if streams
            else []
        ),
        *([run_fewshot_benchmark(out, 1)] if few_shot else []),
        *([run_occlusion_benchmark(out)] if occlusion else []),
    ):
        console.print(f"results -> {path} and {path.with_suffix('.md')}")


def up(
    cell: DrapingCell = Path("examples/draping"),
    skeletons: Annotated[
        Path, typer.Option(help="The recorded skeleton stream the pose node plays.")
    ] = Path("examples/draping/skeletons/synthetic_stream.npz"),
    runs: Annotated[int, typer.Option(min=1, help="How many hatp up runs.")] = 10,
    speed: Annotated[float, typer.Option(help="Real-time factor of every node.")] = 10.0,
    out: ResultsDir = Path("benchmarks/results"),
) -> None:
    """``hatp up`` on the recorded stream, again and again: goal reached, node-silent stops,
    gestures turned into commands, wall time per run (``up.{json,md}``)."""
    from io import StringIO

    from hatp.bench.up import bench_up
    from hatp.cli.nodes import UpOptions, run_up

    options = UpOptions(speed=speed, skeletons=skeletons)
    quiet = Console(file=StringIO(), width=120)
    describe = f"hatp up {cell} --skeletons {skeletons} --no-scenario --speed {speed:g}"

    def tick(k: int, r: dict[str, object]) -> None:
        console.print(
            f"run {k}/{runs}: goal {r['reached_goal']}, node-silent {r['node_silent']}, "
            f"commands {r['commands']}, {r['wall_s']} s",
            highlight=False,
        )

    path, md = bench_up(
        partial(run_up, quiet, cell, options, live=False, log=False, gantt=None),
        runs,
        out,
        describe,
        progress=tick,
    )
    console.print(f"results in {path} and {path.with_suffix('.md')}")

    console.print(md, markup=False, highlight=False, soft_wrap=True)
