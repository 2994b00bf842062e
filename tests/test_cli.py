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


# --- a first run that works and explains itself ---------------------------------------------

KITTING = EXAMPLES / "kitting"


def _ok(args: list[str]) -> str:
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    return result.output


def _one_line_error(args: list[str], *words: str) -> str:
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1, result.output
    assert "Traceback" not in result.output
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def test_every_output_file_gets_its_folder(tmp_path: Path) -> None:
    plan, png = tmp_path / "a" / "plan.json", tmp_path / "b" / "c" / "plan.png"
    _ok(["plan", str(KITTING), "--solver", "greedy", "--json", str(plan), "--gantt", str(png)])
    assert plan.exists() and png.exists()
    dot = tmp_path / "d" / "dag.dot"
    _ok(["show", str(KITTING), "--dot", str(dot)])
    pddl = tmp_path / "e" / "pddl"
    _ok(["export-pddl", str(KITTING), "--out", str(pddl)])
    journal, run_png = tmp_path / "f" / "run.sqlite", tmp_path / "g" / "run.png"
    _ok(["run", str(KITTING), "--journal", str(journal), "--gantt", str(run_png)])
    assert dot.exists() and (pddl / "domain.pddl").exists()
    assert journal.exists() and run_png.exists()


def test_plan_minimises_the_lexicographic_objective_by_default() -> None:
    out = _ok(["plan", str(KITTING), "--solver", "exact"])
    assert "objective lexicographic" in out


def test_max_tasks_is_an_option_the_enumerate_error_names() -> None:
    args = ["plan", str(KITTING), "--solver", "enumerate"]
    _one_line_error([*args, "--max-tasks", "4"], "above its limit of 4", "--max-tasks")
    assert "optimal" in _ok([*args, "--max-tasks", "8"])


def _event_lines(output: str) -> list[str]:
    # Event lines start with the cell time: "   12.50s dispatch ...".
    return [ln for ln in output.splitlines() if ln[:10].strip().endswith("s") and "." in ln[:10]]


def test_run_prints_every_event_off_a_terminal_and_journal_show_the_same(tmp_path: Path) -> None:
    journal = tmp_path / "run.sqlite"
    out = _ok(["run", str(KITTING), "--journal", str(journal), "--gantt", str(tmp_path / "g.png")])
    lines = _event_lines(out)
    from hatp.execution.journal import Journal

    store = Journal(journal)
    events = store.events()
    store.close()
    assert len(lines) == len(events) > 10
    kinds = [ln.split()[1] for ln in lines]
    assert kinds[0] == "plan" and kinds[-1] == "goal" and "dispatch" in kinds
    first = next(e for e in events if e.kind.value == "dispatch")
    assert first.task is not None
    after_task = lines[events.index(first)].split(first.task, 1)[1].split()
    assert after_task[0] == first.data["mode"]  # the agent, right after the task
    shown = _ok(["journal", "show", str(journal)])
    assert _event_lines(shown) == lines
    assert f"{len(events)} events" in shown


def test_journal_show_of_a_bad_file_is_one_line(tmp_path: Path) -> None:
    _one_line_error(["journal", "show", str(tmp_path / "none.sqlite")], "none.sqlite", "no such")
    text = tmp_path / "notes.sqlite"
    text.write_text("not a database\n" * 100)
    _one_line_error(["journal", "show", str(text)], "notes.sqlite", "not a hatp journal")
    assert text.read_text() == "not a database\n" * 100  # read only


def test_run_takes_a_plan_file(tmp_path: Path) -> None:
    _one_line_error(
        ["run", str(KITTING), "--plan", str(tmp_path / "none.json")], "none.json", "cannot read"
    )
    plan = tmp_path / "plan.json"
    _ok(["plan", str(KITTING), "--solver", "exact", "--json", str(plan)])
    out = _ok(["run", str(KITTING), "--plan", str(plan), "--gantt", str(tmp_path / "g.png")])
    assert "goal reached" in out
    assert "given (--plan), validated" in out


def test_scenario_files_are_checked_against_the_cell(tmp_path: Path) -> None:
    draping = str(EXAMPLES / "draping")
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(
        "commands:\n  - {gesture: DrapeNext, when: 'start:draping(ply1)', delay: 1}\n"
        "  - {gesture: DrapeNext, when: 'start:draping(ply9)', delay: 1}\n"
    )
    _one_line_error(
        ["run", draping, "--commands", str(scenario)],
        f"{scenario}:3",
        "commands[1].when",
        "unknown task 'draping(ply9)'",
    )
    process = KITTING / "process.yaml"
    _one_line_error(
        ["run", str(KITTING), "--commands", str(process)], "process.yaml", "not a scenario"
    )
    command = tmp_path / "kitting.yaml"
    command.write_text("commands:\n  - {gesture: Detection, at: 5}\n")
    _one_line_error(
        ["run", str(KITTING), "--commands", str(command)], "kitting.yaml:1", "no gestures.yaml"
    )
    _one_line_error(
        ["run", str(KITTING), "--random-commands", "3"], "--random-commands", "no gestures"
    )


def test_the_shipped_scenario_still_loads() -> None:
    from hatp.execution.config import RunOptions
    from hatp.model.cell import load_cell

    cell = load_cell(EXAMPLES / "draping")
    config = RunOptions(commands=EXAMPLES / "draping" / "scenario.yaml").config(cell)
    assert len(config.scenario.commands) == 3 and len(config.scenario.faults) == 2


def test_missing_peer_planners_say_not_installed() -> None:
    import importlib.util

    import pytest

    if importlib.util.find_spec("up_fast_downward") is not None:
        pytest.skip("the [peers] extra is installed")
    from hatp.bench.peers import peers_benchmark
    from hatp.model.cell import load_cell

    data, md = peers_benchmark(load_cell(EXAMPLES / "draping"), quick=True)
    if "skipped" in data:  # not even unified-planning
        assert "not installed" in data["skipped"]
        return
    peers = [r for r in data["rows"] if not r["planner"].startswith("hatp")]
    assert peers and all(r["status"].startswith("not installed") for r in peers), peers
    assert "crashed" not in md


def test_help_and_the_command_modules_load_no_heavy_library() -> None:
    # Beyond what `import hatp` itself loads (the package's own business).
    code = (
        "import sys, hatp; base = set(sys.modules)\n"
        "from typer.testing import CliRunner\n"
        "from hatp.cli import app\n"
        "for args in (['--help'], ['node', '--help'], ['node', 'ros2', '--help'],\n"
        "             ['node', 'fake-robot', '--help'], ['import-bag', '--help'],\n"
        "             ['bench', '--help']):\n"
        "    assert CliRunner().invoke(app, args).exit_code == 0\n"
        "heavy = ('ortools', 'torch', 'zenoh', 'fastapi', 'uvicorn', 'rclpy', 'rosbags')\n"
        "print([m for m in heavy if m in sys.modules and m not in base])\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_node_roles_take_only_their_own_options() -> None:
    draping = str(EXAMPLES / "draping")
    _one_line_error(["node", "planner", draping, "--faults", "grasp=0.1"], "No such option")
    _one_line_error(["node", "sim-cell", draping, "--solver", "exact"], "No such option")
    _one_line_error(["node", "recogniser", draping, "--watch", "cell=1"], "No such option")
