"""Smoke runs of the planning-side and cell benchmarks on tiny settings: the figures they report
are consistent with what they measure."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hatp.bench.cell import cell_benchmark
from hatp.bench.common import write_results
from hatp.bench.table3 import PAPER, table3
from hatp.bench.variation import vary
from hatp.model.cell import load_cell
from hatp.planning.problem import Mode
from tests.conftest import EXAMPLES


def test_variation_changes_costs_within_the_spread_and_is_seeded() -> None:
    cell = load_cell(EXAMPLES / "draping")
    a, b, c = vary(cell, 1), vary(cell, 1), vary(cell, 2)
    t = "draping(ply1)"
    base = cell.tasks[t].costs[Mode.HUMAN].duration
    assert a.tasks[t].costs == b.tasks[t].costs
    assert a.tasks[t].costs != c.tasks[t].costs
    assert 0.8 * base <= a.tasks[t].costs[Mode.HUMAN].duration <= 1.2 * base
    assert cell.tasks[t].costs[Mode.HUMAN].duration == base  # the original is untouched


def test_table3_rows_are_valid_optimal_and_written(tmp_path: Path) -> None:
    cell = load_cell(EXAMPLES / "draping")
    data, md = table3(cell, "exact", trials=2, repeats=1)
    assert [r["trial"] for r in data["trials"]] == [1, 2]
    assert all(r["valid"] and r["optimal"] and r["replans"] >= 3 for r in data["trials"])
    assert data["paper"] == PAPER
    path = write_results(tmp_path, "t3", data, md)
    stored = json.loads(path.read_text())
    assert stored["machine"]["cores"] and stored["summary"]["valid"] == "2/2"
    assert "| paper (Table III) |" in (tmp_path / "t3.md").read_text()


def test_cell_benchmark_counts_what_happened() -> None:
    cell = load_cell(EXAMPLES / "draping")
    data, md = cell_benchmark(cell, "greedy", trials=2, fault_trials=4, manual_runs=1)
    f = data["faults"]
    assert f["trials"] == 4
    assert f["reached_goal"] + f["safe_stop"] == pytest.approx(1.0)
    assert f["unmet_precondition_dispatches"] == 0 and f["journal_events_lost"] == 0
    # Both fault regimes take turns; every run ends in the goal or a safe stop with a reason.
    assert [r["trials"] for r in f["regimes"].values()] == [2, 2]
    assert f["goal_or_safe_stop_with_reason"] == 1.0 and f["ended_otherwise"] == 0
    assert f["runs_past_budget"] == 0 and f["invalid_plans"] == 0
    assert "rates up to 1.0" in md and "runs past the budget" in md
    m = data["manual"]
    # The robot takes work off the operator: less effort than doing it all by hand.
    assert m["hrc"]["human_effort"] < m["manual"]["human_effort"]
    assert m["ratio"]["human_effort"] == pytest.approx(
        m["hrc"]["human_effort"] / m["manual"]["human_effort"]
    )
    assert "HRC against the manual process" in md


def test_peers_compare_on_the_same_problem() -> None:
    pytest.importorskip("up_fast_downward", reason="peer planners ([peers] extra) not installed")
    pytest.importorskip("up_tamer", reason="peer planners ([peers] extra) not installed")
    from hatp.bench.peers import peers_benchmark

    data, _ = peers_benchmark(load_cell(EXAMPLES / "draping"), quick=True)
    rows = {r["planner"]: r for r in data["rows"]}
    hatp = rows["hatp auto (makespan)"]
    assert hatp["status"] == "optimal"
    # A proven-optimal makespan is no worse than any peer's valid schedule.
    for name in ("fast-downward", "tamer"):
        if "makespan_s" in rows[name]:
            assert hatp["makespan_s"] <= rows[name]["makespan_s"] + 1e-6
