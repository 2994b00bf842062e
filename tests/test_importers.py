"""Cells without PDDL and the importers that write them (``hatp import hrc-alb|csv``)."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from hatp.bench.instances import hrc_alb_files, load_hrc_alb, shared_dir
from hatp.cli import app
from hatp.common import Mode
from hatp.errors import ModelError
from hatp.model.cell import load_cell
from hatp.model.importers import read_task_csv, table_of, write_cell
from hatp.planning.dag import PlanDAG
from hatp.planning.facade import solve
from hatp.planning.validate import validate_plan
from tests.conftest import EXAMPLES

runner = CliRunner()
HRC_ALB = shared_dir() / "hrc_alb" / "instances"
needs_hrc_alb = pytest.mark.skipif(
    not HRC_ALB.is_dir(), reason=f"the hrc_alb instances are not in {HRC_ALB}"
)


@pytest.mark.parametrize("example", ["draping", "kitting"])
def test_pddl_cell_written_without_pddl_gives_the_same_problem_and_plans(
    example: str, tmp_path: Path
) -> None:
    cell = load_cell(EXAMPLES / example)
    problem = PlanDAG(cell).problem()
    write_cell(table_of(problem), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["process.yaml"]
    again = load_cell(tmp_path)
    assert not again.domain.pddl and cell.domain.pddl
    twin = PlanDAG(again).problem()
    assert twin.tasks == problem.tasks
    assert twin.precedence == problem.precedence
    assert dict(twin.transitions) == dict(problem.transitions)
    for solver in ("exact", "greedy", "cpsat"):
        first, second = solve(problem, solver), solve(twin, solver)
        assert first.tasks == second.tasks, solver
        assert first.cost == second.cost and first.status == second.status
        assert validate_plan(again, second) == []


def _process(tmp_path: Path, text: str) -> Path:
    (tmp_path / "process.yaml").write_text(text)
    return tmp_path


def test_scheduling_only_cell_loads_and_plans(tmp_path: Path) -> None:
    _process(
        tmp_path,
        "name: frame\n"
        "tasks:\n"
        "  - {task: weld, duration: {human: 40, robot: 25}, effort: {human: 6, robot: 1}}\n"
        "  - {task: lift, agents: [both], duration: {both: 10}, effort: {both: 3}}\n"
        "precedence:\n  - [weld, lift]\n",
    )
    cell = load_cell(tmp_path)
    assert list(cell.tasks) == ["weld()", "lift()"]
    assert cell.tasks["weld()"].costs[Mode.ROBOT].duration == 25
    plan = solve(PlanDAG(cell).problem(), "exact", "makespan")
    assert [(e.task, e.mode) for e in plan.tasks] == [("weld()", Mode.ROBOT), ("lift()", Mode.BOTH)]
    assert plan.terms is not None and plan.terms.makespan == 35


def test_scheduling_only_errors_in_one_round_each_at_its_line(tmp_path: Path) -> None:
    _process(
        tmp_path,
        "objects:\n  part: [p1]\n"
        "goal:\n  - done(p1)\n"
        "tasks:\n"
        "  - weld\n"
        "  - {task: lift, duration: {human: 10, robot: 12}, effort: {human: 3}}\n"
        "  - {task: bolt, agents: [human], duration: {human: 5, robot: 4}, effort: {human: 1}}\n"
        "precedence:\n  - [weld, glue]\n",
    )
    with pytest.raises(ModelError) as err:
        load_cell(tmp_path)
    found = {(i.line, i.message.split(" (")[0]) for i in err.value.issues}
    refused = (
        "a cell without domain.pddl has no objects or predicates: its tasks are ordered by "
        "precedence alone"
    )
    assert (2, refused) in found and (4, refused) in found
    assert any(line == 6 and "weld() needs its agents" in m for line, m in found)
    assert (7, "task lift() needs effort for robot") in found
    assert any(line == 8 and "'robot' is not allowed" in m for line, m in found)
    assert any(line == 10 and "unknown task 'glue()'" in m for line, m in found)
    assert len(err.value.issues) == 6, err.value.issues


def test_actions_yaml_without_domain_is_still_an_error(tmp_path: Path) -> None:
    (tmp_path / "actions.yaml").write_text("primitives: {}\n")
    _process(tmp_path, "tasks:\n  - {task: a, duration: {human: 1}, effort: {human: 1}}\n")
    with pytest.raises(ModelError, match=r"missing domain\.pddl"):
        load_cell(tmp_path)


def test_generic_csv_imports_plans_and_validates(tmp_path: Path) -> None:
    table = tmp_path / "tasks.csv"
    table.write_text(
        "# a frame\n"
        "task,human_duration,human_effort,robot_duration,robot_effort,both_duration,both_effort,"
        "predecessors\n"
        "fetch,6,3,11,0.5,,,\n"
        "transport,9,4,16,0.5,7,2,fetch\n"
        '17,30,7,,,,,"fetch, transport"\n'
    )
    out = tmp_path / "cell"
    result = runner.invoke(app, ["import", "csv", str(table), str(out)])
    assert result.exit_code == 0, result.output
    cell = load_cell(out)
    assert list(cell.tasks) == ["fetch()", "transport()", "t17()"]
    assert set(cell.tasks["transport()"].costs) == {Mode.HUMAN, Mode.ROBOT, Mode.BOTH}
    assert set(cell.precedence) == {
        ("fetch()", "transport()"),
        ("fetch()", "t17()"),
        ("transport()", "t17()"),
    }
    assert runner.invoke(app, ["validate", str(out)]).exit_code == 0
    planned = runner.invoke(app, ["plan", str(out), "--solver", "exact"])
    assert planned.exit_code == 0, planned.output
    assert "optimal" in planned.output
    again = runner.invoke(app, ["import", "csv", str(table), str(out)])
    assert again.exit_code == 2 and "refusing to overwrite" in again.output


def test_generic_csv_errors_name_line_and_column(tmp_path: Path) -> None:
    table = tmp_path / "tasks.csv"
    table.write_text(
        "task,human_duration,human_effort,robot_duration\n"
        "a,5,1,\n"
        "b,5,,\n"
        "a,1,1,\n"
        "c,x,1,3\n"
        "d,2,1,,e\n"
    )
    with pytest.raises(ModelError) as err:
        read_task_csv(table)
    found = {(i.line, i.field) for i in err.value.issues}
    assert found == {
        (3, "human_effort"),
        (4, "task"),
        (5, "human_duration"),
        (5, "robot_effort"),
    }, err.value.issues
    table.write_text("name,human_time\na,1\n")
    with pytest.raises(ModelError) as err:
        read_task_csv(table)
    assert [i.line for i in err.value.issues] == [1, 1, 1, 1]


@needs_hrc_alb
def test_hrc_alb_import_matches_the_benchmark_reader(tmp_path: Path) -> None:
    source = hrc_alb_files(20)[0]
    result = runner.invoke(app, ["import", "hrc-alb", str(source), str(tmp_path)])
    assert result.exit_code == 0, result.output
    cell = load_cell(tmp_path)
    problem = load_hrc_alb(source)
    twin = PlanDAG(cell).problem()
    assert [t.options for t in twin.tasks] == [t.options for t in problem.tasks]
    assert [t.name for t in twin.tasks] == [f"t{t.name}()" for t in problem.tasks]
    assert set(twin.precedence) == set(problem.precedence)
    assert runner.invoke(app, ["validate", str(tmp_path)]).exit_code == 0
    planned = runner.invoke(
        app, ["plan", str(tmp_path), "--objective", "makespan", "--solver", "exact"]
    )
    assert planned.exit_code == 0 and "optimal" in planned.output, planned.output


def test_hrc_alb_import_of_another_file_says_which(tmp_path: Path) -> None:
    result = runner.invoke(
        app, ["import", "hrc-alb", str(EXAMPLES / "draping" / "process.yaml"), str(tmp_path)]
    )
    assert result.exit_code == 2
    assert "process.yaml" in result.output and "not an HRC line-balancing CSV" in result.output
