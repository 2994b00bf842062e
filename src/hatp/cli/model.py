"""CLI commands on cells: ``hatp show``, ``hatp validate``, ``hatp plan``."""

from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from hatp.errors import Issue, ModelError, PlanningError
from hatp.model.actions import Cost
from hatp.model.cell import Cell, load_cell
from hatp.planning.dag import PlanDAG
from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan
from hatp.planning.problem import Mode
from hatp.planning.validate import validate_plan

CellDir = Annotated[
    Path, typer.Argument(help="Cell directory (domain.pddl, actions.yaml, process.yaml).")
]


def _modes_text(costs: Mapping[Mode, Cost]) -> str:
    return ", ".join(f"{m.value} {c.duration:g}s/{c.effort:g}" for m, c in costs.items())


def show(console: Console, cell_dir: Path, dot: Path | None) -> None:
    """Print a cell's actions, composites, tasks and precedence as tables."""
    cell = load_cell(cell_dir)
    t = Table(title=f"Primitives ({cell.domain.name})", title_justify="left")
    for col in ("name", "parameters", "agents: duration/effort", "recovery", "executor"):
        t.add_column(col)
    for p in cell.library.primitives.values():
        t.add_row(
            p.name,
            " ".join(f"{x.name}-{x.type}" for x in p.parameters),
            _modes_text(p.costs),
            "; ".join(r.name for r in p.recovery) or "-",
            p.executor.name,
        )
    console.print(t)
    t = Table(title="Composites", title_justify="left")
    for col in ("name", "steps", "agents: duration/effort", "recovery"):
        t.add_column(col)
    for c in cell.library.composites.values():
        t.add_row(
            c.name,
            " -> ".join(str(s.ref) for s in c.steps),
            _modes_text(c.costs),
            "; ".join(r.name for r in c.recovery) or "-",
        )
    console.print(t)
    dag = PlanDAG(cell)
    t = Table(title=f"Tasks of {cell.name}", title_justify="left")
    for col in ("task", "kind", "agents: duration/effort", "after"):
        t.add_column(col)
    for name, task in cell.tasks.items():
        preds = sorted(dag.graph.predecessors(name))
        t.add_row(
            name,
            "composite" if task.action.composite else "primitive",
            _modes_text(task.costs),
            ", ".join(preds) or "-",
        )
    console.print(t)
    t = Table(title="Precedence (process and derived)", title_justify="left")
    for col in ("before", "after", "why"):
        t.add_column(col)
    for arc in dag.arcs:
        t.add_row(arc.before, arc.after, arc.reason)
    console.print(t)
    if cell.gestures:
        t = Table(title="Gestures", title_justify="left")
        for col in ("gesture", "command", "action", "bind"):
            t.add_column(col)
        for g in cell.gestures.values():
            t.add_row(g.gesture, g.kind.value, g.action or "-", g.bind.value if g.action else "-")
        console.print(t)
    if dot is not None:
        write_dot(cell, dag, dot)
        console.print(f"precedence DAG written to {dot}")


def write_dot(cell: Cell, dag: PlanDAG, path: Path) -> None:
    """Write the plan DAG in Graphviz dot (process arcs solid, derived arcs dashed)."""
    lines = [f'digraph "{cell.name}" {{', "  rankdir=LR;", "  node [shape=box];"]
    for name, task in cell.tasks.items():
        modes = "/".join(m.value for m in task.modes)
        lines.append(f'  "{name}" [label="{name}\\n{modes}"];')
    for arc in dag.arcs:
        style = "solid" if arc.reason == "process" else "dashed"
        lines.append(f'  "{arc.before}" -> "{arc.after}" [style={style}, tooltip="{arc.reason}"];')
    lines.append("}")
    path.write_text("\n".join(lines) + "\n")


def validate(console: Console, cell_dir: Path, plan_path: Path | None, durations: bool) -> int:
    """Validate a cell (and a plan); returns the exit code."""
    cell = load_cell(cell_dir)
    if plan_path is None:
        console.print(
            f"[green]OK[/green] {cell_dir}: {len(cell.library.primitives)} primitives, "
            f"{len(cell.library.composites)} composites, {len(cell.tasks)} tasks, "
            f"{len(cell.precedence)} precedence pairs, {len(cell.gestures)} gestures; "
            "the goal is reachable"
        )
        return 0
    plan = Plan.from_json(plan_path)
    violations = validate_plan(cell, plan, check_durations=durations)
    if not violations:
        console.print(f"[green]OK[/green] {plan_path}: valid plan of {len(plan.tasks)} tasks")
        return 0
    raise ModelError([Issue(str(v), plan_path) for v in violations])


def plan(
    console: Console,
    cell_dir: Path,
    objective: ObjectiveKind,
    solver: str,
    time_limit: float,
    json_path: Path | None,
    gantt: Path | None,
    pareto: bool,
    effort_weight: float,
    makespan_weight: float,
) -> None:
    """Plan a cell and print the plan, its cost terms and proof status."""
    from hatp.planning.solvers.base import SolveOptions
    from hatp.planning.solvers.registry import get_solver

    cell = load_cell(cell_dir)
    problem = PlanDAG(cell).problem()
    options = SolveOptions(
        objective=Objective(objective, effort_weight, makespan_weight), time_limit=time_limit
    )
    if pareto:
        from hatp.planning.pareto import pareto_front

        front = pareto_front(problem, options)
        t = Table(title=f"Pareto front of effort against makespan ({len(front)} plans)")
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
        return
    engine = get_solver(solver)
    t0 = time.perf_counter()
    result = engine.solve(problem, options)
    result = result.with_timing(result.solver or solver, time.perf_counter() - t0)
    violations = validate_plan(cell, result)
    if violations:
        raise PlanningError(
            f"solver {solver} returned an invalid plan: " + "; ".join(map(str, violations[:5]))
        )
    t = Table(title=f"Plan for {cell.name} ({len(result.tasks)} tasks)", title_justify="left")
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
        f"{terms.robot_effort:.2f} | makespan {terms.makespan:.1f}s | human busy "
        f"{terms.human_time:.1f}s"
    )
    console.print(
        f"solver {result.solver}: [bold]{result.status.value}[/bold]{gap} in "
        f"{result.solve_time * 1e3:.2f} ms; plan validated"
    )
    if json_path is not None:
        result.to_json(json_path)
        console.print(f"plan written to {json_path}")
    if gantt is not None:
        from hatp.planning.gantt import draw_gantt

        draw_gantt(
            [("plan", result)],
            gantt,
            title=f"{cell.name}: {objective.value}, {result.status.value}",
        )
        console.print(f"Gantt chart written to {gantt}")
