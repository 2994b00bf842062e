"""Smoke test of the planning benchmarks: the quick variants run and report valid plans."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hatp.bench import planning_scaling as bench
from hatp.bench.instances import (
    derive_hrc_alb,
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


def _otto_graph(path: Path, times: list[int], arcs: list[tuple[int, int]]) -> Path:
    """A small Otto ``.alb`` file (tasks numbered from 1)."""
    lines = ["<number of tasks>", str(len(times)), "", "<task times>"]
    lines += [f"{k + 1} {t}" for k, t in enumerate(times)]
    lines += ["", "<precedence relations>"] + [f"{a},{b}" for a, b in arcs] + ["", "<end>"]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def test_derived_hrc_alb_files_follow_the_published_rules(tmp_path: Path) -> None:
    times = [10 + 7 * k for k in range(20)]
    arcs = [(1, 2), (1, 3), (2, 4), (3, 4), (4, 5), (6, 7)]
    graph = _otto_graph(tmp_path / "instance_n=20_141.alb", times, arcs)
    files = derive_hrc_alb(graph, tmp_path / "a")
    assert [f.name for f in files] == [
        "instance_n=20_141_RF0.2_derived-s0.csv",
        "instance_n=20_141_RF0.4_derived-s0.csv",
    ]
    otto = load_otto(graph)
    sets = []
    for f, rf in zip(files, (0.2, 0.4), strict=True):
        problem = load_hrc_alb(f)  # the published files' reader
        assert problem.precedence == otto.precedence
        robot, joint = set(), set()
        for t, h in zip(problem.tasks, times, strict=True):
            assert t.option(Mode.HUMAN).duration == h
            if Mode.ROBOT in t.modes:
                robot.add(t.name)
                assert t.option(Mode.ROBOT).duration == 2 * h
            if Mode.BOTH in t.modes:
                joint.add(t.name)
                assert t.option(Mode.BOTH).duration == int(0.7 * h)
        assert len(robot) == len(joint) == round(rf * 20)
        sets.append((robot, joint))
    # the RF 0.2 sets are subsets of the RF 0.4 ones, as in the published files
    assert sets[0][0] <= sets[1][0] and sets[0][1] <= sets[1][1]
    # deterministic in the seed
    again = derive_hrc_alb(graph, tmp_path / "b")
    assert [f.read_text() for f in again] == [f.read_text() for f in files]
    other = derive_hrc_alb(graph, tmp_path / "c", seed=1)
    assert [f.read_text() for f in other] != [f.read_text() for f in files]


def test_a_size_without_published_files_is_derived_from_its_otto_graphs(tmp_path: Path) -> None:
    (tmp_path / "hrc_alb" / "instances").mkdir(parents=True)
    (tmp_path / "hrc_alb" / "human_only_salbp2_reference.csv").write_text(
        "hrc_instance,otto_base_instance,stations_m\n"
        "instance_n=20_7_RF0.2_R0_S5,instance_n=20_7,5\n"
        "instance_n=20_3_RF0.2_R0_S5,instance_n=20_3,5\n"
        "instance_n=50_9_RF0.2_R0_S13,instance_n=50_9,13\n"
    )
    for base in (3, 7):
        _otto_graph(
            tmp_path / "salbp_otto2013" / "small_n=20" / f"instance_n=20_{base}.alb",
            [5 + base + k for k in range(20)],
            [(k, k + 1) for k in range(1, 20, 2)],
        )
    data, markdown = bench.hrc_alb_benchmark(
        root=tmp_path, sizes=(20,), max_instances=3, time_limits={20: 0.2}, solvers=("greedy",)
    )
    assert data["config"]["derived_sizes"] == [20] and data["config"]["missing_sizes"] == []
    # base ids in numeric order, both RF values of each
    assert sorted({r["instance"] for r in data["runs"]}) == [
        "instance_n=20_3_RF0.2_derived-s0",
        "instance_n=20_3_RF0.4_derived-s0",
        "instance_n=20_7_RF0.2_derived-s0",
    ]
    assert all(r["valid"] for r in data["runs"]) and len(data["runs"]) == 6
    assert "derived from the Otto n=20 graphs" in markdown and "not the published ones" in markdown
    # a size with base ids but no graphs is still said not run
    data, markdown = bench.hrc_alb_benchmark(root=tmp_path, sizes=(50,), solvers=("greedy",))
    assert data["config"]["missing_sizes"] == [50] and "not run" in markdown
