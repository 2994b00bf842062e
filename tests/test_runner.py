"""Running a cell: a given plan (``RunConfig.plan``, ``hatp run --plan``) is executed first, and
a plan that does not fit the cell is refused before anything runs."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from hatp.execution.events import EventKind
from hatp.execution.runner import RunConfig, run_cell
from hatp.execution.sim import Faults
from hatp.model.cell import Cell, load_cell
from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan
from hatp.planning.replan import InvalidPlanError, Planner
from hatp.planning.solvers.base import SolveOptions
from hatp.planning.solvers.exact import ExactSolver
from tests.conftest import EXAMPLES


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell(EXAMPLES / "draping")


def test_a_plan_read_from_its_file_is_the_first_plan_of_the_run(cell: Cell, tmp_path: Path) -> None:
    # The effort plan, not the lexicographic one the run would make itself.
    effort = SolveOptions(Objective(ObjectiveKind.EFFORT), 10.0)
    written = Planner(cell, ExactSolver(), effort).plan()
    own = Planner(cell, ExactSolver()).plan()
    assert written.tasks != own.tasks
    path = tmp_path / "plan.json"
    written.to_json(path)
    config = RunConfig(ExactSolver(), faults=Faults(spread=0.0), plan=Plan.from_json(path))
    result = run_cell(cell, config)
    assert result.reached_goal
    assert result.first_plan is not None and result.first_plan.tasks == written.tasks
    assert result.planned_by == ["given"]
    first = next(e for e in result.events if e.kind is EventKind.PLAN)
    assert first.data["planner"] == "given" and first.data["reason"] == "first plan"
    # With exact durations the run is that plan.
    assert result.makespan == pytest.approx(written.makespan)


def test_a_plan_that_does_not_fit_the_cell_is_refused_before_anything_runs(
    cell: Cell, tmp_path: Path
) -> None:
    plan = Planner(cell, ExactSolver()).plan()
    missing = replace(plan, tasks=plan.tasks[1:])
    squeezed = replace(plan, tasks=tuple(replace(e, end=e.start) for e in plan.tasks))
    journal = tmp_path / "run.sqlite"
    for bad in (missing, squeezed):
        with pytest.raises(InvalidPlanError, match="invalid plan"):
            run_cell(cell, RunConfig(ExactSolver(), plan=bad, journal=journal))
    # Refused before the journal was opened.
    assert not journal.exists()
