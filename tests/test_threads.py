"""``--threads`` reaches the solvers; a long CP-SAT search reports its progress."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from hatp.bench.instances import layered_instance
from hatp.cli import app
from hatp.execution.config import RunOptions
from hatp.execution.runner import local_planner
from hatp.model.cell import load_cell
from hatp.planning.facade import solve
from hatp.planning.solvers.base import Progress
from tests.conftest import EXAMPLES

runner = CliRunner()


def test_cpsat_reports_each_plan_with_its_bound_and_uses_the_threads_asked() -> None:
    reports: list[Progress] = []
    problem = layered_instance(40, seed=3)
    plan = solve(problem, "cpsat", "makespan", time_limit=5, threads=2, progress=reports.append)
    assert plan.info["workers"] == 2
    assert reports, "no progress reported"
    assert {r.phase for r in reports} == {"makespan"}
    assert all(r.best >= r.bound - 1e-6 and r.gap >= 0 for r in reports)
    bests = [r.best for r in reports]
    assert bests == sorted(bests, reverse=True)  # each report is an improvement
    assert plan.terms is not None
    assert abs(bests[-1] - plan.terms.makespan) < 1e-6


def test_lexicographic_progress_names_both_phases() -> None:
    reports: list[Progress] = []
    solve(layered_instance(30, seed=1), "cpsat", time_limit=5, progress=reports.append)
    phases = [r.phase for r in reports]
    assert phases[0] == "effort" and phases[-1] == "makespan", phases
    assert phases == sorted(phases)  # all effort reports before the makespan phase


def test_auto_gives_its_cpsat_phase_the_threads_asked() -> None:
    # 60 tasks, more than 20 000 order ideals: the exact search only probes, CP-SAT follows
    problem = layered_instance(60, seed=5)
    for threads in (1, 3):
        plan = solve(problem, "auto", "makespan", time_limit=1.0, threads=threads)
        assert plan.info["auto"] == ["exact", "cpsat"], plan.info
        assert plan.info["workers"] == threads


def test_plan_command_passes_threads(tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    result = runner.invoke(
        app,
        [
            "plan",
            str(EXAMPLES / "draping"),
            "--solver",
            "cpsat",
            "--threads",
            "3",
            "--json",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    assert json.loads(out.read_text())["info"]["workers"] == 3
    refused = runner.invoke(app, ["plan", str(EXAMPLES / "draping"), "--threads", "0"])
    assert refused.exit_code == 2 and "--threads" in refused.output


def test_run_options_carry_threads_to_the_planner() -> None:
    cell = load_cell(EXAMPLES / "kitting")
    config = RunOptions(threads=3).config(cell)
    assert local_planner(cell, config).options.threads == 3
    assert local_planner(cell, RunOptions().config(cell)).options.threads is None


def test_hatp_up_gives_its_threads_to_the_planner_node_and_the_local_planner() -> None:
    from hatp.cli.nodes import UpOptions, _up_config, node_command

    cell = load_cell(EXAMPLES / "draping")
    options = UpOptions(threads=3)
    cmd = node_command("planner", cell.path, "tcp/127.0.0.1:7447", options)
    assert cmd[cmd.index("--threads") + 1] == "3"
    assert "--threads" not in node_command("sim-cell", cell.path, "tcp/127.0.0.1:7447", options)
    assert _up_config(cell, options, ["sim-cell", "planner"]).threads == 3
    # The planner node takes the option it is given.
    result = runner.invoke(app, ["node", "planner", str(EXAMPLES / "draping"), "--threads", "0"])
    assert result.exit_code == 2 and "--threads" in result.output


def test_hatp_up_gives_its_stream_options_to_the_recogniser_node() -> None:
    from hatp.cli.nodes import UpOptions, node_command
    from hatp.cli.recognition import StreamOptions

    cell = EXAMPLES / "draping"
    stream = StreamOptions(
        window=3.0,
        threshold=0.8,
        rearm_drop=0.1,
        repeat=1.6,
        smoothing=5,
        refractory=0.6,
        margin=0.1,
    )
    options = UpOptions(stream=stream)
    cmd = node_command("recogniser", cell, "tcp/127.0.0.1:7447", options)
    assert cmd[cmd.index("--window") + 1] == "3.0"
    assert cmd[cmd.index("--rearm-drop") + 1] == "0.1"
    assert cmd[cmd.index("--repeat") + 1] == "1.6"
    assert cmd[cmd.index("--threshold") + 1] == "0.8"
    # What the recogniser node is given, it takes (its options parse).
    default = node_command("recogniser", cell, "tcp/127.0.0.1:7447", UpOptions())
    # Nothing given: the node takes the model's rule or the defaults itself.
    assert not {"--window", "--hop", "--threshold"} & set(default)
    from typer.main import get_command

    recogniser = get_command(app).commands["node"].commands["recogniser"]  # type: ignore[attr-defined]
    ctx = recogniser.make_context("recogniser", cmd[cmd.index("recogniser") + 1 :])
    assert ctx.params["window"] == 3.0 and ctx.params["threshold"] == 0.8
    assert ctx.params["rearm_drop"] == 0.1 and ctx.params["repeat"] == 1.6
    assert ctx.params["smoothing"] == 5 and ctx.params["refractory"] == 0.6
    assert ctx.params["margin"] == 0.1 and ctx.params["release"] is None
