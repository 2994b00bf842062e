"""Table III of the reference paper, on the draping cell: first-plan time and mean replan time
over 20 trials, every plan validated, side by side with the paper's figures.

Each trial varies the durations and efforts (:mod:`hatp.bench.variation`), plans, then replans at
several points of the process (after a quarter, half and three quarters of the tasks) with an
operator request: a TakePicture of the ply just inspected, and an Inspection of the ply being
draped moved to the front.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

from hatp.bench.common import markdown_table, span, summarize
from hatp.bench.variation import SPREAD, vary
from hatp.errors import PlanningError
from hatp.model.cell import Cell
from hatp.model.refs import ActionRef
from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan
from hatp.planning.replan import ExecutionSnapshot, Planner, Request
from hatp.planning.solvers.base import SolveOptions
from hatp.planning.solvers.registry import get_solver

PAPER = {"first_plan_ms": 3.065, "replan_ms": 4.7215, "valid": "19/20", "plies": 5}
"""Table III of the reference paper (11th-gen Core i7 laptop)."""

POINTS = (0.25, 0.5, 0.75)
"""Where replans happen, as shares of the tasks finished."""


def _requests(cell: Cell, plan: Plan, done: list[str]) -> list[Request | None]:
    """The operator's requests at a replan point: a picture of the last inspected ply and
    the last pending inspection (the draping cell's); a cell without inspections replans
    without a request (None), as after a failure."""
    out: list[Request | None] = []
    inspected = [t for t in done if t.startswith("inspection(")]
    if inspected:
        out.append(Request(ActionRef("take-picture", (inspected[-1][len("inspection(") : -1],))))
    pending = [
        e.task for e in plan.tasks if e.task.startswith("inspection(") and e.task not in done
    ]
    if pending:
        out.append(Request(ActionRef("inspection", (pending[-1][len("inspection(") : -1],))))
    has_inspections = any(t.startswith("inspection(") for t in cell.tasks)
    return out if out or has_inspections else [None]


def table3(
    cell: Cell,
    solver: str = "auto",
    trials: int = 20,
    repeats: int = 5,
    objective: ObjectiveKind = ObjectiveKind.LEXICOGRAPHIC,
    time_limit: float = 10.0,
    progress: Callable[[], None] | None = None,
) -> tuple[dict[str, Any], str]:
    """Run the protocol; returns the JSON-ready data and a markdown table."""
    rows = []
    for trial in range(1, trials + 1):
        varied = vary(cell, trial)
        planner = Planner(
            varied, get_solver(solver), SolveOptions(Objective(objective), time_limit)
        )
        valid = True
        firsts: list[float] = []
        first_solve: list[float] = []
        plan = None
        for _ in range(repeats):
            t0 = time.perf_counter()
            try:
                plan = planner.plan()
            except PlanningError:
                valid = False
                break
            firsts.append(time.perf_counter() - t0)
            first_solve.append(plan.solve_time)
        replans: list[float] = []
        replan_solve: list[float] = []
        statuses = [] if plan is None else [plan.status.value]
        if plan is not None:
            for share in POINTS:
                k = int(len(plan.tasks) * share)
                done = [e.task for e in plan.tasks[:k]]
                state = varied.init
                for name in done:
                    a = varied.tasks[name].action
                    state = state.apply(a.add, a.delete)
                now = max(e.end for e in plan.tasks[:k])
                for req in _requests(varied, plan, done):
                    asked = () if req is None else (req,)
                    snapshot = ExecutionSnapshot(state, tuple(done), requested=asked, now=now)
                    samples: list[float] = []
                    solve_samples: list[float] = []
                    for _ in range(repeats):
                        t0 = time.perf_counter()
                        try:
                            new = planner.replan(snapshot)
                        except PlanningError:
                            valid = False
                            break
                        samples.append(time.perf_counter() - t0)
                        solve_samples.append(new.solve_time)
                        statuses.append(new.status.value)
                    if samples:
                        replans.append(statistics.median(samples))
                        replan_solve.append(statistics.median(solve_samples))
        first = summarize(firsts).median * 1e3 if firsts else float("nan")
        rows.append(
            {
                "trial": trial,
                "first_plan_ms": first,
                "replan_ms": statistics.mean(replans) * 1e3 if replans else float("nan"),
                "first_solve_ms": summarize(first_solve).median * 1e3
                if first_solve
                else float("nan"),
                "replan_solve_ms": statistics.mean(replan_solve) * 1e3
                if replan_solve
                else float("nan"),
                "replans": len(replans),
                "valid": valid,
                "optimal": all(s == "optimal" for s in statuses),
            }
        )
        if progress is not None:
            progress()
    firsts_all = [r["first_plan_ms"] for r in rows]
    replans_all = [r["replan_ms"] for r in rows]
    data: dict[str, Any] = {
        "protocol": {
            "trials": trials,
            "plies": len([o for o, t in cell.objects.items() if t == "ply"]),
            "tasks": len(cell.tasks),
            "variation": f"durations and efforts x U[{1 - SPREAD:.1f}, {1 + SPREAD:.1f}] per task",
            "replan_points": list(POINTS),
            "requests": "take-picture(last inspected ply), inspection(last pending ply); "
            "none in a cell without inspections",
            "solver": solver,
            "objective": objective.value,
            "timing": f"median of {repeats} runs per plan; *_ms: planning + validation (what the "
            "central node waits for), *_solve_ms: the solver alone",
        },
        "trials": rows,
        "summary": {
            "first_plan_ms": summarize(firsts_all).as_dict(1.0),
            "replan_ms": summarize(replans_all).as_dict(1.0),
            "first_solve_ms": summarize([r["first_solve_ms"] for r in rows]).as_dict(1.0),
            "replan_solve_ms": summarize([r["replan_solve_ms"] for r in rows]).as_dict(1.0),
            "valid": f"{sum(r['valid'] for r in rows)}/{len(rows)}",
            "proven_optimal": f"{sum(r['optimal'] for r in rows)}/{len(rows)}",
        },
        "paper": PAPER,
    }
    table = markdown_table(
        ["trial", "first plan (ms)", "replan (ms)", "valid", "optimal"],
        [
            [
                r["trial"],
                r["first_plan_ms"],
                r["replan_ms"],
                "yes" if r["valid"] else "NO",
                "yes" if r["optimal"] else "no",
            ]
            for r in rows
        ],
    )
    s = data["summary"]
    side = markdown_table(
        ["", "first plan (ms)", "replan (ms)", "valid plans", "proven optimal"],
        [
            ["paper (Table III)", PAPER["first_plan_ms"], PAPER["replan_ms"], PAPER["valid"], "-"],
            [
                "hatp: plan + validation, median [min, max]",
                span(s["first_plan_ms"]),
                span(s["replan_ms"]),
                s["valid"],
                s["proven_optimal"],
            ],
            [
                "hatp: solver alone",
                span(s["first_solve_ms"]),
                span(s["replan_solve_ms"]),
                "",
                "",
            ],
        ],
    )
    md = (
        f"## Table III on the draping cell ({data['protocol']['plies']} plies, "
        f"{len(cell.tasks)} tasks, solver {solver}, objective {objective.value})\n\n"
        f"{side}\n\n{table}\n"
    )
    return data, md
