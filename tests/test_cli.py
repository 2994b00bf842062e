"""The ``hatp`` command: user errors are one line each, no traceback, exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from typer.testing import CliRunner

from hatp.cli import app
from tests.conftest import EXAMPLES, edit

runner = CliRunner()


def test_validate_ok() -> None:
    result = runner.invoke(app, ["validate", str(EXAMPLES / "draping")])
    assert result.exit_code == 0, result.output
    assert "OK" in result.output


def test_cycle_exits_2_with_one_line_naming_it(draping_copy: Path) -> None:
    edit(
        draping_copy / "process.yaml",
        "precedence:\n",
        "precedence:\n  - [transport(ply3), inspection(ply1)]\n",
    )
    proc = subprocess.run(
        [sys.executable, "-m", "hatp.cli", "validate", str(draping_copy)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert "precedence cycle" in lines[0] and "transport(ply3)" in lines[0]
    assert "Traceback" not in proc.stderr + proc.stdout


def test_plan_breaking_a_precondition_is_rejected_with_the_fact(tmp_path: Path) -> None:
    # Drape ply1 before anything brought it to the mould.
    plan = {"tasks": [{"task": "draping(ply1)", "agents": ["human"], "start": 0, "end": 90}]}
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan))
    result = runner.invoke(app, ["validate", str(EXAMPLES / "draping"), "--plan", str(path)])
    assert result.exit_code == 2
    assert "needs ply-at(ply1, mould)" in result.output
    assert "transport(ply1) is not in the plan" in result.output


def test_malformed_plan_json_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "plan.json"
    path.write_text('{\n  "tasks": [\n    {"task": "x",\n  ]\n}')
    result = runner.invoke(app, ["validate", str(EXAMPLES / "draping"), "--plan", str(path)])
    assert result.exit_code == 2
    assert "plan.json:4" in result.output and "invalid JSON" in result.output


def test_show_writes_dot(tmp_path: Path) -> None:
    dot = tmp_path / "dag.dot"
    result = runner.invoke(app, ["show", str(EXAMPLES / "kitting"), "--dot", str(dot)])
    assert result.exit_code == 0, result.output
    text = dot.read_text()
    assert '"quality-check(base)" -> "fit-cover(lid, base, tray1)"' in text
    assert text.count("->") == 12


def test_missing_cell_dir_is_a_user_error(tmp_path: Path) -> None:
    result = runner.invoke(app, ["validate", str(tmp_path / "nope")])
    assert result.exit_code == 2
    assert "not a cell directory" in result.output


def test_plan_writes_a_valid_plan_json_and_a_gantt(tmp_path: Path) -> None:
    out, png = tmp_path / "plan.json", tmp_path / "plan.png"
    result = runner.invoke(
        app,
        [
            "plan",
            str(EXAMPLES / "kitting"),
            "--solver",
            "exact",
            "--json",
            str(out),
            "--gantt",
            str(png),
        ],
    )
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert data["status"] == "optimal" and data["cost"] == data["terms"]["effort"]
    assert png.stat().st_size > 1000 and png.read_bytes()[:4] == b"\x89PNG"
    check = runner.invoke(app, ["validate", str(EXAMPLES / "kitting"), "--plan", str(out)])
    assert check.exit_code == 0, check.output


def test_unknown_solver_is_a_user_error() -> None:
    result = runner.invoke(app, ["plan", str(EXAMPLES / "kitting"), "--solver", "magic"])
    assert result.exit_code == 2
    assert "unknown solver 'magic'" in result.output


def test_run_scenario_ends_with_summary_and_gantt(tmp_path: Path) -> None:
    png = tmp_path / "run.png"
    result = runner.invoke(
        app,
        [
            "run",
            str(EXAMPLES / "draping"),
            "--commands",
            str(EXAMPLES / "draping" / "scenario.yaml"),
            "--solver",
            "exact",
            "--no-live",
            "--gantt",
            str(png),
        ],
    )
    assert result.exit_code == 0, result.output
    assert "goal reached" in result.output and str(png) in result.output.replace("\n", "")
    assert png.exists()


def test_bad_faults_spec_is_a_user_error() -> None:
    result = runner.invoke(app, ["run", str(EXAMPLES / "draping"), "--faults", "grasp=2"])
    assert result.exit_code == 2
    assert "grasp: 2 is out of range" in result.output


def test_node_errors_are_one_line_with_exit_2() -> None:
    draping = str(EXAMPLES / "draping")
    for args, words in [
        (["node", "robot-arm", draping], "No such command 'robot-arm'"),
        (["node", "central", draping, "--watch", "cell"], "expected NODE=SECONDS"),
        (["node", "central", draping, "--watch", "cell=-1"], "SECONDS > 0"),
        (["node", "pose", draping], "--source"),
        (["up", draping, "--skeletons", "a.npz", "--video", "b.mp4"], "not both"),
    ]:
        result = runner.invoke(app, args)
        assert result.exit_code == 2, (args, result.output)
        assert words in result.output
        assert "Traceback" not in result.output
        assert len(result.output.strip().splitlines()) == 1, result.output
