"""Pareto front of effort against makespan: exact on random small instances."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

from hypothesis import given, settings
from typer.testing import CliRunner

from hatp.bench.instances import draping_instance
from hatp.cli import app
from hatp.planning.objective import Objective, ObjectiveKind, cost_terms
from hatp.planning.pareto import pareto_front
from hatp.planning.plan import ProofStatus, decode
from hatp.planning.problem import SchedulingProblem
from hatp.planning.solvers.base import SolveOptions
from hatp.planning.solvers.enumerate import EnumerateSolver
from tests.conftest import edit
from tests.test_solvers import check_plan, problems

runner = CliRunner()


def _brute_force_front(problem: SchedulingProblem) -> list[tuple[float, float]]:
    """Non-dominated (effort, makespan) over every topological order and mode assignment."""
    points = set()
    n = len(problem)
    for order in itertools.permutations(range(n)):
        pos = {k: i for i, k in enumerate(order)}
        if any(pos[i] > pos[j] for i, j in problem.precedence):
            continue
        for modes in itertools.product(*(problem.tasks[k].modes for k in order)):
            terms = cost_terms(problem, decode(problem, order, modes))
            points.add((terms.effort, terms.makespan))
    front = []
    for eff, mk in sorted(points):
        if not front or mk < front[-1][1] - 1e-9:
            if front and math.isclose(front[-1][0], eff):
                front.pop()
            front.append((eff, mk))
    return front


@settings(max_examples=60, deadline=None)
@given(problems(max_tasks=6, max_leaves=3_000))
def test_front_is_the_brute_force_front(problem: SchedulingProblem) -> None:
    front = pareto_front(problem, SolveOptions(time_limit=30.0))
    points = []
    for plan in front:
        check_plan(problem, plan)
        assert plan.terms is not None and plan.info["pareto"] == "proven"
        points.append((plan.terms.effort, plan.terms.makespan))
    assert points == sorted(points)
    for a, b in itertools.combinations(points, 2):
        assert not (a[0] <= b[0] and a[1] <= b[1]), "mutually non-dominated"
        assert not (b[0] <= a[0] and b[1] <= a[1]), "mutually non-dominated"
    expected = _brute_force_front(problem)
    assert len(points) == len(expected)
    for got, want in zip(points, expected, strict=True):
        assert math.isclose(got[0], want[0], abs_tol=1e-6)
        assert math.isclose(got[1], want[1], abs_tol=1e-6)
    # the extremes are the effort optimum and the makespan optimum
    for kind, index, axis in ((ObjectiveKind.EFFORT, 0, 0), (ObjectiveKind.MAKESPAN, -1, 1)):
        best = EnumerateSolver().solve(problem, SolveOptions(objective=Objective(kind)))
        assert best.terms is not None
        assert math.isclose(points[index][axis], (best.terms.effort, best.terms.makespan)[axis])


def test_front_of_a_draping_cell_trades_effort_for_time() -> None:
    front = pareto_front(draping_instance(2), SolveOptions(time_limit=30.0))
    assert len(front) >= 3
    efforts = [p.terms.effort for p in front if p.terms]
    makespans = [p.terms.makespan for p in front if p.terms]
    assert efforts == sorted(efforts) and makespans == sorted(makespans, reverse=True)
    statuses = [p.status for p in front]
    assert statuses[0] is ProofStatus.OPTIMAL  # the least-effort end, proven
    assert statuses.count(ProofStatus.OPTIMAL) == 1


def test_front_out_of_time_is_partial_but_valid() -> None:
    problem = draping_instance(6)
    front = pareto_front(problem, SolveOptions(time_limit=0.3))
    assert front and all(p.info["pareto"] == "partial" for p in front)
    for plan in front:
        check_plan(problem, plan)
    points = [(p.terms.effort, p.terms.makespan) for p in front if p.terms]
    for a, b in itertools.permutations(points, 2):
        assert not (a[0] <= b[0] and a[1] <= b[1]), "a listed point dominates another"


def test_cli_says_whether_the_front_is_proven_or_partial(draping_copy: Path) -> None:
    proven = runner.invoke(app, ["plan", str(draping_copy), "--pareto", "--time-limit", "60"])
    assert proven.exit_code == 0, proven.output
    assert "proven front" in proven.output and "partial" not in proven.output
    edit(
        draping_copy / "process.yaml",
        "ply: [ply1, ply2, ply3, ply4, ply5]",
        "ply: [ply1, ply2, ply3, ply4, ply5, ply6, ply7, ply8]",
    )
    partial = runner.invoke(app, ["plan", str(draping_copy), "--pareto", "--time-limit", "0.05"])
    assert partial.exit_code == 0, partial.output
    assert "partial front (budget 0.05 s)" in partial.output
    assert "proven front" not in partial.output
