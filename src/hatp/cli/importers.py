"""``hatp import hrc-alb|csv FILE OUT_DIR``: a scheduling-only cell from a task table."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from hatp.cli.common import console

CsvFile = Annotated[
    Path, typer.Argument(exists=True, dir_okay=False, readable=True, help="The CSV file.")
]
OutDir = Annotated[Path, typer.Argument(help="The cell folder to write (process.yaml).")]


def _write_and_check(table_source: str, path: Path, out: Path) -> None:
    from hatp.model.cell import load_cell
    from hatp.model.importers import import_hrc_alb, read_task_csv, write_cell

    table = import_hrc_alb(path) if table_source == "hrc-alb" else read_task_csv(path)
    written = write_cell(table, out)
    cell = load_cell(out)  # what was written must load: a bug here, not the user's
    console.print(
        f"[green]OK[/green] {written}: {len(cell.tasks)} tasks, {len(cell.precedence)} "
        f"precedence pairs, {len(cell.transitions)} transitions (no PDDL: scheduling only)"
    )


def hrc_alb(path: CsvFile, out: OutDir) -> None:
    """Import an HRC line-balancing CSV (the hrc_alb benchmark format) as a cell of one human
    and one robot: human, robot and collaboration times become the agents human, robot, both."""
    _write_and_check("hrc-alb", path, out)


def csv(path: CsvFile, out: OutDir) -> None:
    """Import a generic task CSV: columns task, <agent>_duration and <agent>_effort for agents
    human, robot, both (empty: not allowed), predecessors (separated by spaces or ';')."""
    _write_and_check("csv", path, out)
