"""Cells with several robots or operators: the Table III protocol (:mod:`hatp.bench.table3`) on
the paper's draping cell and on its variants with other crews, side by side.

Each cell gets the same trials (durations and efforts varied per trial, first plan, replans at
the same shares of the plan with the same requests where the cell has inspections), so the
rows differ only in the crew: the default one operator and one robot, one operator with two
robots (``examples/draping-two-robots``), two operators with one robot
(``examples/kitting-two-operators``, a different process: its own row, not a comparison).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from hatp.bench.common import markdown_table
from hatp.bench.table3 import table3
from hatp.model.cell import load_cell
from hatp.planning.objective import ObjectiveKind

CELLS = ("examples/draping", "examples/draping-two-robots", "examples/kitting-two-operators")
"""The cells compared, relative to the repository root."""

OBJECTIVES = (
    ObjectiveKind.EFFORT,
    ObjectiveKind.LEXICOGRAPHIC,
    ObjectiveKind.MAKESPAN,
    ObjectiveKind.WEIGHTED,
)
"""Each cell's objectives: Eq. 1 effort (the paper's), lexicographic (hatp's default), the
makespan, and effort + makespan (weights 1 and 1 per second)."""


def crews_benchmark(
    cells: Sequence[Path | str] = CELLS,
    solver: str = "auto",
    trials: int = 10,
    repeats: int = 3,
    objectives: Sequence[ObjectiveKind] = OBJECTIVES,
    progress: Callable[[], None] | None = None,
) -> tuple[dict[str, Any], str]:
    """Run the protocol on each cell for each objective (:data:`OBJECTIVES`); returns the
    JSON-ready data and a markdown table."""
    rows: list[dict[str, Any]] = []
    for path, objective in itertools.product(cells, objectives):
        cell = load_cell(Path(path))
        data, _ = table3(cell, solver, trials, repeats, objective, progress=progress)
        s = data["summary"]
        crew = cell.crew
        rows.append(
            {
                "cell": Path(path).name,
                "objective": objective.value,
                "agents": {a.value: crew.kind(a).value for a in crew},
                "tasks": len(cell.tasks),
                "first_plan_ms": s["first_plan_ms"],
                "replan_ms": s["replan_ms"],
                "first_solve_ms": s["first_solve_ms"],
                "replan_solve_ms": s["replan_solve_ms"],
                "valid": s["valid"],
                "proven_optimal": s["proven_optimal"],
                "replans_per_trial": [t["replans"] for t in data["trials"]],
            }
        )
    out = {
        "protocol": {
            "trials": trials,
            "repeats": repeats,
            "solver": solver,
            "what": "Table III protocol per cell (hatp.bench.table3): *_ms planning + "
            "validation, *_solve_ms the solver alone; median [min, max] over trials; a trial "
            "is proven when its first plan and every replan are",
        },
        "cells": rows,
    }

    def span(t: dict[str, float]) -> str:
        return f"{t['median']:.2f} [{t['min']:.2f}, {t['max']:.2f}]"

    table = markdown_table(
        [
            "cell",
            "agents",
            "tasks",
            "objective",
            "first plan (ms)",
            "replan (ms)",
            "valid",
            "proven",
        ],
        [
            [
                r["cell"],
                ", ".join(f"{a} ({k})" for a, k in r["agents"].items()),
                r["tasks"],
                r["objective"],
                span(r["first_plan_ms"]),
                span(r["replan_ms"]),
                r["valid"],
                r["proven_optimal"],
            ]
            for r in rows
        ],
    )
    md = (
        f"## Cells with several robots or operators (Table III protocol, {trials} trials, "
        f"solver {solver})\n\nCommand: `OMP_NUM_THREADS=1 hatp bench planning --only crews` "
        "(first plan and replans as the central node waits for them: planning + validation; "
        "median [min, max] over trials). Times of the varied trials are off CP-SAT's 1 ms grid, "
        "so there the exact search (beside CP-SAT) is what proves a timed objective.\n\n"
        f"{table}\n"
    )
    return out, md
