"""``hatp bench up``'s figures: node-silent stops and goals counted from real runs' events."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from hatp.bench.up import bench_up
from hatp.execution.commands import load_scenario
from hatp.execution.events import Event, EventKind
from hatp.execution.runner import RunConfig, run_cell
from hatp.model.cell import load_cell
from hatp.planning.solvers.greedy import GreedySolver

DRAPING = Path(__file__).resolve().parents[1] / "examples/draping"


def test_runs_are_counted_from_their_events(tmp_path: Path) -> None:
    cell = load_cell(DRAPING)
    scenario = load_scenario(DRAPING / "scenario.yaml", set(cell.gestures))
    clean = run_cell(cell, RunConfig(GreedySolver(), scenario=scenario))
    assert clean.reached_goal
    silence = Event(1.0, EventKind.NODE_SILENT, None, {"node": "recogniser", "silent_s": 2.1})
    silent = replace(clean, events=(*clean.events, silence))
    results = iter([clean, silent, clean])
    seen: list[int] = []

    path, md = bench_up(
        lambda: next(results), 3, tmp_path, "hatp up test", lambda k, _: seen.append(k)
    )

    data = json.loads(path.read_text())
    assert seen == [1, 2, 3]
    assert [r["node_silent"] for r in data["runs"]] == [0, 1, 0]
    assert data["runs"][1]["silent_nodes"] == ["recogniser"]
    assert data["runs_with_node_silent"] == 1
    assert data["runs_reaching_goal"] == 3
    # the scenario's four gestures are commands of the run
    assert data["runs"][0]["commands"] == sum(e.kind is EventKind.COMMAND for e in clean.events) > 0
    assert data["meets_target"] is False  # a silent run, and fewer than 10 runs
    assert "1/3" in md and (tmp_path / "up.md").read_text().startswith("# `hatp up` runs")
