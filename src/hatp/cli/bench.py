"""``hatp bench planning`` and ``hatp bench cell``."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from hatp.bench.common import write_results
from hatp.model.cell import load_cell
from hatp.planning.objective import ObjectiveKind


def _progress(console: Console) -> Progress:
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
    )


def bench_planning(
    console: Console, cell_dir: Path, out: Path, quick: bool, solver: str, peers: bool
) -> None:
    """Table III on the draping cell, solver scaling, real instances, peers."""
    from hatp.bench import planning_scaling
    from hatp.bench.table3 import table3

    cell = load_cell(cell_dir)
    parts: list[str] = []
    with _progress(console) as progress:
        trials = 3 if quick else 20
        # Eq. (1) effort is the paper's objective; lexicographic (effort, then makespan) is ours.
        for objective, name in (
            (ObjectiveKind.EFFORT, "planning_table3"),
            (ObjectiveKind.LEXICOGRAPHIC, "planning_table3_lexicographic"),
        ):
            task = progress.add_task(f"Table III ({objective.value})", total=trials)
            data, md = table3(
                cell,
                solver,
                trials=trials,
                repeats=2 if quick else 5,
                objective=objective,
                progress=partial(progress.advance, task),
            )
            write_results(out, name, data, md)
            parts.append(md)
        for name, fn in (
            ("planning_scaling", planning_scaling.scaling_benchmark),
            ("planning_hrc_alb", planning_scaling.hrc_alb_benchmark),
            ("planning_otto", planning_scaling.otto_benchmark),
        ):
            data, md = fn(quick=quick, progress=progress)
            write_results(out, name, data, md)
            parts.append(md)
    if peers:
        from hatp.bench.peers import peers_benchmark

        data, md = peers_benchmark(cell, quick=quick)
        write_results(out, "planning_peers", data, md)
        parts.append(md)
    (out / "planning.md").write_text("\n\n".join(parts))
    console.print(f"results in {out}/ (planning_*.json, planning.md)")
    console.print("\n\n".join(parts), markup=False, highlight=False)


def bench_cell(
    console: Console,
    cell_dir: Path,
    out: Path,
    quick: bool,
    solver: str,
    trials: int,
    fault_trials: int,
) -> None:
    """The central node on the simulated cell."""
    from hatp.bench.cell import cell_benchmark

    cell = load_cell(cell_dir)
    with _progress(console) as progress:

        def tick(name: str, total: int) -> Callable[[], None]:
            task = progress.add_task(name, total=total)
            return lambda: progress.advance(task)

        data, md = cell_benchmark(
            cell,
            solver,
            trials=3 if quick else trials,
            fault_trials=20 if quick else fault_trials,
            manual_runs=2 if quick else 10,
            progress=tick,
        )
    write_results(out, "cell", data, md)
    console.print(f"results in {out}/cell.json and cell.md")
    console.print(md, markup=False, highlight=False)
