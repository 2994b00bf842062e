"""Smoke test of the planning benchmarks: the quick variants run and report valid plans."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hatp.bench import planning_scaling as bench
from hatp.bench.instances import (
    draping_instance,
    hrc_alb_files,
    layered_instance,
    load_hrc_alb,
    load_otto,
    otto_files,
    shared_dir,
)
from hatp.planning.problem import Mode
from hatp.planning.solvers.base import SolveOptions
from hatp.planning.solvers.greedy import GreedySolver

SHARED = shared_dir()
needs_shared = pytest.mark.skipif(
    not (SHARED / "hrc_alb").is_dir() or not (SHARED / "salbp_otto2013").is_dir(),
    reason=f"shared benchmark data not found at {SHARED} (set HATP_SHARED)",
)


def test_generated_instances_are_deterministic_and_shaped_like_the_cell() -> None:
    a, b = draping_instance(3, seed=4), draping_instance(3, seed=4)
    assert a == b and len(a) == 15
    assert draping_instance(3, seed=5) != a
    drape = [t for t in a.tasks if t.name.startswith("drape")]
    assert all(t.modes == (Mode.HUMAN,) for t in drape)
    transport = a.tasks[a.index["transport(ply1)"]]
    assert set(transport.modes) == {Mode.HUMAN, Mode.ROBOT, Mode.BOTH}
    # plies are laid in order
    assert (a.index["inspect(ply1)"], a.index["drape(ply2)"]) in a.precedence
    layered = layered_instance(50, width=5, seed=1)
    assert len(layered) == 50 and layered.find_cycle() == []


def test_plan_checker_catches_an_overlap() -> None:
    problem = draping_instance(1)
    plan = GreedySolver().solve(problem, SolveOptions())
    assert bench.plan_problems(problem, plan) == []
    first, second = plan.tasks[0], plan.tasks[1]
    from dataclasses import replace

    broken = replace(plan, tasks=(replace(second, start=first.start), *plan.tasks[2:], first))
    assert bench.plan_problems(problem, broken)


def test_quick_scaling_benchmark() -> None:
    data, markdown = bench.scaling_benchmark(quick=True, time_limit=0.5, enumerate_limit=2.0)
    json.dumps(data)
    assert data["runs"] and all(r["valid"] for r in data["runs"])
    assert {r["solver"] for r in data["runs"]} == set(bench.SOLVERS)
    for r in data["runs"]:
        if r["status"] == "optimal":
            assert r["gap"] == 0.0
    # enumerate and exact agree wherever enumerate finished
    finished = [r for r in data["enumerate"] if r["enumerate"]["status"] == "optimal"]
    assert finished and all(r["same_cost"] for r in finished)
    assert "| instance |" in markdown and "enumerate" in markdown


@needs_shared
def test_loaders_read_the_published_sets() -> None:
    files = hrc_alb_files(20)
    assert len(files) == 100  # 50 base graphs x 2 RF values
    problem = load_hrc_alb(files[0])
    assert len(problem) == 20
    # -1 marks a mode that is not allowed; human mode is always there
    assert all(Mode.HUMAN in t.modes for t in problem.tasks)
    assert any(len(t.modes) > 1 for t in problem.tasks)
    otto = load_otto(otto_files(1000)[0])
    assert len(otto) == 1000 and otto.find_cycle() == []
    t = otto.tasks[0]
    assert t.option(Mode.ROBOT).duration == 2 * t.option(Mode.HUMAN).duration


@needs_shared
def test_quick_hrc_and_otto_benchmarks() -> None:
    data, markdown = bench.hrc_alb_benchmark(quick=True)
    json.dumps(data)
    assert all(r["valid"] for r in data["runs"])
    assert {r["objective"] for r in data["summary"]} == {"makespan", "lexicographic"}
    assert "proven" in markdown
    data, markdown = bench.otto_benchmark(quick=True, time_limit=3.0)
    assert all(r["valid"] and r["tasks"] == 1000 for r in data["runs"])
    assert "valid within budget" in markdown


def test_missing_data_is_reported(tmp_path: Path) -> None:
    for fn in (bench.hrc_alb_benchmark, bench.otto_benchmark):
        data, markdown = fn(quick=True, root=tmp_path)
        assert "not found" in data["skipped"] and "Skipped" in markdown


def test_the_crews_benchmark_plans_every_cell_proven() -> None:
    from hatp.bench.crews import CELLS, crews_benchmark
    from hatp.planning.objective import ObjectiveKind

    root = Path(__file__).resolve().parents[1]
    data, markdown = crews_benchmark(
        [root / c for c in CELLS], trials=1, repeats=1, objectives=(ObjectiveKind.EFFORT,)
    )
    rows = data["cells"]
    assert [r["cell"] for r in rows] == [Path(c).name for c in CELLS]
    assert all(r["valid"] == "1/1" and r["proven_optimal"] == "1/1" for r in rows)
    # a cell without inspections still replans (without a request)
    assert all(r["replans_per_trial"][0] > 0 for r in rows)
    assert rows[1]["agents"] == {"operator": "human", "ur10": "robot", "kuka": "robot"}
    assert "draping-two-robots" in markdown


def test_bench_planning_only_refuses_an_unknown_part_in_one_line() -> None:
    from typer.testing import CliRunner

    from hatp.cli import app

    result = CliRunner().invoke(app, ["bench", "planning", "--only", "table3,crew"])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "unknown part 'crew'" in result.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--sizes", "20,30"], "--sizes: expected sizes among 20, 50, 100"),
        (["--time-limit", "50=fast"], "--time-limit: expected SIZE=SECONDS"),
        (["--time-limit", "50=0"], "--time-limit: expected SIZE=SECONDS"),
    ],
)
def test_bench_planning_hrc_options_are_checked_in_one_line(args: list[str], message: str) -> None:
    from typer.testing import CliRunner

    from hatp.cli import app

    result = CliRunner().invoke(app, ["bench", "planning", "--only", "hrc_alb", *args])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert message in result.stderr


def test_a_size_without_files_is_said_not_run(tmp_path: Path) -> None:
    (tmp_path / "hrc_alb" / "instances").mkdir(parents=True)
    data, markdown = bench.hrc_alb_benchmark(root=tmp_path, sizes=(100,))
    assert data["config"]["missing_sizes"] == [100] and data["runs"] == []
    assert "No instances of size n=100" in markdown and "not run" in markdown
