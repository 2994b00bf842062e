"""``hatp plan``: plan a cell, print the plan, its cost terms and proof status."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.table import Table

from hatp.cli.common import CellDir, ThreadsOpt, console, err_console, output
from hatp.planning.objective import ObjectiveKind
from hatp.planning.solvers.base import DEFAULT_THREADS

if TYPE_CHECKING:
    from hatp.planning.problem import SchedulingProblem
    from hatp.planning.solvers.base import Progress, ProgressCallback, SolveOptions

PROGRESS_AFTER_S = 1.0
"""A search shows its progress (best, bound, gap) once it has run this long, then at most once
per this many seconds: short solves stay quiet."""


def progress_printer() -> ProgressCallback:
    """A :attr:`SolveOptions.progress` callback printing each improvement, on stderr, after the
    first :data:`PROGRESS_AFTER_S` seconds and at most once per that interval."""
    t0 = time.perf_counter()
    last = [0.0]

    def report(p: Progress) -> None:
        now = time.perf_counter() - t0
        if now - last[0] < PROGRESS_AFTER_S:
            return
        last[0] = now
        err_console.print(
            f"  {now:6.1f} s  {p.phase}: best {p.best:.6g}, bound {p.bound:.6g}, gap {p.gap:.2%}",
            highlight=False,
        )

    return report


def plan(
    cell: CellDir,
    objective: Annotated[
        ObjectiveKind, typer.Option(help="What to minimise.")
    ] = ObjectiveKind.LEXICOGRAPHIC,
    solver: Annotated[
        str, typer.Option(help="Solver name (auto, exact, cpsat, greedy, enumerate).")
    ] = "auto",
    time_limit: Annotated[float, typer.Option(help="Seconds.")] = 10.0,
    max_tasks: Annotated[
        int | None,
        typer.Option(help="Size above which an exhaustive solver (enumerate) refuses."),
    ] = None,
    json: Annotated[Path | None, typer.Option("--json", help="Write the plan as JSON.")] = None,
    gantt: Annotated[Path | None, typer.Option(help="Write a Gantt chart (.png or .svg).")] = None,
    pareto: Annotated[
        bool, typer.Option(help="List the Pareto front of effort against makespan.")
    ] = False,
    effort_weight: Annotated[float, typer.Option(help="a of the weighted objective.")] = 1.0,
    makespan_weight: Annotated[float, typer.Option(help="b of the weighted objective.")] = 1.0,
    threads: ThreadsOpt = DEFAULT_THREADS,
    progress: Annotated[
        bool, typer.Option(help="Show a long search's best, bound and gap as it improves.")
    ] = True,
) -> None:
    """Plan a cell: the plan as a table, cost terms, proof status; JSON and Gantt on request."""
    from hatp.errors import PlanningError
    from hatp.model.cell import load_cell
    from hatp.planning.dag import PlanDAG
    from hatp.planning.objective import Objective
    from hatp.planning.solvers.base import SolveOptions
    from hatp.planning.solvers.registry import get_solver
    from hatp.planning.validate import validate_plan

    loaded = load_cell(cell)
    problem = PlanDAG(loaded).problem()
    options = SolveOptions(
        objective=Objective(objective, effort_weight, makespan_weight),
        time_limit=time_limit,
        max_tasks=max_tasks,
        threads=threads,
        progress=progress_printer() if progress else None,
    )
    if pareto:
        _pareto(problem, options)
        return
    engine = get_solver(solver)
    t0 = time.perf_counter()
    result = engine.solve(problem, options)
    result = result.with_timing(result.solver or solver, time.perf_counter() - t0)
    violations = validate_plan(loaded, result)
    if violations:
        raise PlanningError(
            f"solver {solver} returned an invalid plan: " + "; ".join(map(str, violations[:5]))
        )
    t = Table(title=f"Plan for {loaded.name} ({len(result.tasks)} tasks)", title_justify="left")
    for col in ("start (s)", "end (s)", "task", "agents"):
        t.add_column(col, justify="right" if "(s)" in col else "left")
    for e in result.tasks:
        t.add_row(f"{e.start:.1f}", f"{e.end:.1f}", e.task, e.mode.value)
    console.print(t)
    assert result.terms is not None
    terms = result.terms
    gap = "" if result.gap is None else f", gap {result.gap:.2%}"
    console.print(
        f"objective {objective.value}: cost {result.cost:.3f} | effort (Eq. 1) {terms.effort:.2f} "
        f"= human {terms.human_effort:.2f} + joint {terms.joint_effort:.2f} - robot "
        f"{terms.robot_effort:.2f} + robot transitions {terms.robot_transitions:.2f} | makespan "
        f"{terms.makespan:.1f}s | human busy {terms.human_time:.1f}s"
    )
    console.print(
        f"solver {result.solver}: [bold]{result.status.value}[/bold]{gap} in "
        f"{result.solve_time * 1e3:.2f} ms; plan validated"
    )
    if json is not None:
        result.to_json(output(json))
        console.print(f"plan written to {json}")
    if gantt is not None:
        from hatp.planning.gantt import draw_gantt

        draw_gantt(
            [("plan", result)],
            output(gantt),
            title=f"{loaded.name}: {objective.value}, {result.status.value}",
            crew=loaded.crew,
        )
        console.print(f"Gantt chart written to {gantt}")


def _pareto(problem: SchedulingProblem, options: SolveOptions) -> None:
    from hatp.planning.pareto import pareto_front

    front = pareto_front(problem, options)
    proven = all(p.info.get("pareto") == "proven" for p in front)
    # the front between the two ends is searched for two agents only
    crew = len(problem.crew) > 2
    why = f"{len(problem.crew)} agents" if crew else f"budget {options.time_limit:g} s"
    kind = "proven front" if proven else f"partial front ({why})"
    t = Table(title=f"Pareto front of effort against makespan: {kind}, {len(front)} plans")
    for col in ("#", "effort (Eq. 1)", "makespan (s)", "human effort", "human time (s)"):
        t.add_column(col, justify="right")
    for k, p in enumerate(front, 1):
        assert p.terms is not None
        t.add_row(
            str(k),
            f"{p.terms.effort:.2f}",
            f"{p.terms.makespan:.1f}",
            f"{p.terms.human_effort:.2f}",
            f"{p.terms.human_time:.1f}",
        )
    console.print(t)
    if proven:
        console.print("proven front: every Pareto-optimal trade-off, none listed is dominated")
    elif crew:
        console.print(
            f"[yellow]partial front ({why})[/yellow]: the front between the two ends is searched "
            "for crews of two agents only; the least-effort and the shortest plans are listed, "
            "but plans between them are not searched"
        )
    else:
        console.print(
            f"[yellow]partial front ({why})[/yellow]: the budget ran "
            "out before the front was proven; each point is a valid plan, none dominates another "
            "listed, but a plan not found may dominate some (raise --time-limit)"
        )
