"""``hatp show``, ``hatp validate`` and ``hatp export-pddl``: a cell's files, read and checked."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.table import Table

from hatp.cli.common import CellDir, console, output

if TYPE_CHECKING:
    from hatp.model.actions import Cost
    from hatp.model.cell import Cell
    from hatp.planning.dag import PlanDAG
    from hatp.planning.problem import Mode


def _modes_text(costs: Mapping[Mode, Cost]) -> str:
    return ", ".join(f"{m.value} {c.duration:g}s/{c.effort:g}" for m, c in costs.items())


def show(
    cell: CellDir,
    dot: Annotated[
        Path | None, typer.Option(help="Write the precedence DAG in Graphviz dot.")
    ] = None,
) -> None:
    """Show a cell: actions, composites, tasks and precedence as tables."""
    from hatp.model.cell import load_cell
    from hatp.planning.dag import PlanDAG

    loaded = load_cell(cell)
    if loaded.domain.pddl:  # a scheduling-only cell's primitives are its tasks, listed below
        _show_library(loaded)
    dag = PlanDAG(loaded)
    t = Table(title=f"Tasks of {loaded.name}", title_justify="left")
    for col in ("task", "kind", "agents: duration/effort", "after"):
        t.add_column(col)
    for name, task in loaded.tasks.items():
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
    if loaded.gestures:
        t = Table(title="Gestures", title_justify="left")
        for col in ("gesture", "command", "action", "bind"):
            t.add_column(col)
        for g in loaded.gestures.values():
            t.add_row(g.gesture, g.kind.value, g.action or "-", g.bind.value if g.action else "-")
        console.print(t)
    if dot is not None:
        write_dot(loaded, dag, output(dot))
        console.print(f"precedence DAG written to {dot}")


def _show_library(loaded: Cell) -> None:
    t = Table(title=f"Primitives ({loaded.domain.name})", title_justify="left")
    for col in ("name", "parameters", "agents: duration/effort", "recovery", "executor"):
        t.add_column(col)
    for p in loaded.library.primitives.values():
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
    for c in loaded.library.composites.values():
        t.add_row(
            c.name,
            " -> ".join(str(s.ref) for s in c.steps),
            _modes_text(c.costs),
            "; ".join(r.name for r in c.recovery) or "-",
        )
    console.print(t)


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


def validate(
    cell: CellDir,
    plan: Annotated[
        Path | None, typer.Option(help="A plan JSON file to validate against the cell.")
    ] = None,
    durations: Annotated[bool, typer.Option(help="Require the model's durations.")] = True,
) -> None:
    """Check a cell's files (and a plan): every error found, one line each."""
    from hatp.errors import Issue, ModelError
    from hatp.model.cell import load_cell
    from hatp.planning.plan import Plan
    from hatp.planning.validate import validate_plan

    loaded = load_cell(cell)
    if plan is None and not loaded.domain.pddl:
        console.print(
            f"[green]OK[/green] {cell}: scheduling only (no PDDL), {len(loaded.tasks)} tasks, "
            f"{len(loaded.precedence)} precedence pairs, {len(loaded.transitions)} transitions"
        )
        return
    if plan is None:
        console.print(
            f"[green]OK[/green] {cell}: {len(loaded.library.primitives)} primitives, "
            f"{len(loaded.library.composites)} composites, {len(loaded.tasks)} tasks, "
            f"{len(loaded.precedence)} precedence pairs, {len(loaded.gestures)} gestures; "
            "the goal is reachable"
        )
        return
    given = Plan.from_json(plan)
    violations = validate_plan(loaded, given, check_durations=durations)
    if violations:
        raise ModelError([Issue(str(v), plan) for v in violations])
    console.print(f"[green]OK[/green] {plan}: valid plan of {len(given.tasks)} tasks")


def export_pddl(
    cell: CellDir,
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
    levels = "tasks-*, tasks-temporal-*"
    if loaded.domain.pddl:  # a scheduling-only cell has no primitive level
        shutil.copyfile(loaded.path / "domain.pddl", out / "domain.pddl")
        (out / "problem.pddl").write_text(problem_pddl(loaded))
        levels = "domain, problem, " + levels
    problem = PlanDAG(loaded).problem()
    for temporal, stem in ((False, "tasks"), (True, "tasks-temporal")):
        d, p = task_level_pddl(problem, temporal=temporal)
        (out / f"{stem}-domain.pddl").write_text(d)
        (out / f"{stem}-problem.pddl").write_text(p)
    console.print(f"PDDL written to {out}/ ({levels})")
