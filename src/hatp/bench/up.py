"""Repeated ``hatp up`` runs: does the distributed cell reach its goal with no node silent?

Issue 14 saw 2 of 3 ``hatp up`` runs stop the robot lane for 60-250 s because the recogniser node,
whose inference then took every core, missed its heartbeat deadline. This benchmark runs the whole
distributed cell (sim-cell, planner, recogniser and pose node as processes, the central node in
this one) a number of times on the recorded skeleton stream and counts, per run, the node-silent
events, whether the goal was reached, the gestures that became commands, and the wall time.

The runner is passed in (the CLI's ``run_up``), so this layer imports nothing from the CLI.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hatp.bench.common import markdown_table, write_results
from hatp.execution.central import RunResult
from hatp.execution.events import EventKind


def one_run(run: Callable[[], RunResult]) -> dict[str, Any]:
    """One ``hatp up`` run's figures."""
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    result = run()
    wall = time.perf_counter() - t0
    silent = [e for e in result.events if e.kind is EventKind.NODE_SILENT]
    commands = [e for e in result.events if e.kind is EventKind.COMMAND]
    return {
        "reached_goal": result.reached_goal,
        "reason": result.reason,
        "makespan_s": round(result.makespan, 1),
        "wall_s": round(wall, 1),
        "node_silent": len(silent),
        "silent_nodes": sorted({str(e.data.get("node")) for e in silent}),
        "commands": len(commands),
        "plans": len(result.planned_by),
        "plans_by_planner_node": result.planned_by.count("planner node"),
        "load_before": round(load, 2),
    }


def bench_up(
    run: Callable[[], RunResult],
    runs: int,
    out_dir: Path,
    describe: str,
    progress: Callable[[int, dict[str, Any]], None] | None = None,
) -> tuple[Path, str]:
    """Run ``run`` ``runs`` times; write ``up.{json,md}``; returns the JSON path and markdown.

    Args:
        run: One whole ``hatp up`` run (its nodes started and stopped inside).
        runs: How many.
        out_dir: Results folder.
        describe: The command line the runs stand for (for the report).
        progress: Called after each run with its number and figures.
    """
    rows: list[dict[str, Any]] = []
    for k in range(1, runs + 1):
        rows.append(one_run(run))
        if progress is not None:
            progress(k, rows[-1])
    silent_runs = sum(1 for r in rows if r["node_silent"])
    goal_runs = sum(1 for r in rows if r["reached_goal"])
    data = {
        "command": describe,
        "runs": rows,
        "runs_with_node_silent": silent_runs,
        "runs_reaching_goal": goal_runs,
        "target": "no node-silent stop in 10 runs",
        "meets_target": silent_runs == 0 and runs >= 10,
    }
    table = markdown_table(
        [
            "run",
            "goal",
            "node-silent",
            "silent nodes",
            "commands",
            "plans (node)",
            "makespan s",
            "wall s",
            "load before",
        ],
        [
            [
                k,
                "yes" if r["reached_goal"] else f"no: {r['reason']}",
                r["node_silent"],
                ", ".join(r["silent_nodes"]) or "-",
                r["commands"],
                f"{r['plans']} ({r['plans_by_planner_node']})",
                r["makespan_s"],
                r["wall_s"],
                r["load_before"],
            ]
            for k, r in enumerate(rows, 1)
        ],
    )
    verdict = "met" if data["meets_target"] else "missed"
    md = "\n".join(
        [
            "# `hatp up` runs: the distributed cell on the recorded stream",
            "",
            f"Command: `{describe}`, {runs} runs in a row (load = 1-minute load average before "
            "each run; the machine's other work ran beside it).",
            "",
            table,
            "",
            f"Runs with a node-silent stop: {silent_runs}/{runs}; goal reached: "
            f"{goal_runs}/{runs}. Target (no node-silent stop in 10 runs): {verdict}.",
        ]
    )
    return write_results(out_dir, "up", data, md), md
