"""Plan validation: accepts good plans, catches each violation kind, agrees with
unified-planning's sequential validator, and on random processes validates exactly the orders
that respect precedence and preconditions."""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hatp.model.cell import Cell, load_cell
from hatp.planning.dag import PlanDAG
from hatp.planning.plan import Plan, PlannedTask, decode
from hatp.planning.problem import Mode
from hatp.planning.validate import ViolationKind, validate_plan
from tests.conftest import EXAMPLES


@pytest.fixture(scope="module")
def draping() -> Cell:
    return load_cell(EXAMPLES / "draping")


@pytest.fixture(scope="module")
def kitting() -> Cell:
    return load_cell(EXAMPLES / "kitting")


def _plan(cell: Cell, order: list[str], modes: dict[str, Mode] | None = None) -> Plan:
    problem = PlanDAG(cell).problem()
    idx = problem.index
    chosen = [(modes or {}).get(n, problem.tasks[idx[n]].options[0].mode) for n in order]
    return Plan(tuple(decode(problem, [idx[n] for n in order], chosen)))


def _sequential(cell: Cell, order: list[str]) -> Plan:
    """Each task (first allowed mode) starts when the previous one ends; any order."""
    t0, out = 0.0, []
    for n in order:
        mode = cell.tasks[n].modes[0]
        d = cell.tasks[n].costs[mode].duration
        out.append(PlannedTask(n, mode, t0, t0 + d))
        t0 += d
    return Plan(tuple(out))


def _topo(cell: Cell) -> list[str]:
    problem = PlanDAG(cell).problem()
    return [problem.tasks[k].name for k in problem.topological_order()]


def _kinds(cell: Cell, plan: Plan, **kw: object) -> set[ViolationKind]:
    return {v.kind for v in validate_plan(cell, plan, **kw)}  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["draping", "kitting"])
def test_topological_plans_with_any_modes_validate(name: str) -> None:
    cell = load_cell(EXAMPLES / name)
    rng = random.Random(3)
    for _ in range(10):
        modes = {n: rng.choice(t.modes) for n, t in cell.tasks.items()}
        assert validate_plan(cell, _plan(cell, _topo(cell), modes)) == []


def test_missing_duplicate_and_unknown_tasks(draping: Cell) -> None:
    plan = _plan(draping, _topo(draping))
    dropped = Plan(plan.tasks[:-1])
    assert ViolationKind.MISSING_TASK in _kinds(draping, dropped)
    dup = Plan((*plan.tasks, plan.tasks[-1]))
    assert ViolationKind.DUPLICATE_TASK in _kinds(draping, dup)
    last = plan.tasks[-1]
    bogus = Plan((*plan.tasks, PlannedTask("polish(ply1)", Mode.HUMAN, last.end, last.end + 1)))
    assert ViolationKind.UNKNOWN_TASK in _kinds(draping, bogus)


def test_mode_and_duration(draping: Cell) -> None:
    plan = _plan(draping, _topo(draping))
    robot_drapes = Plan(
        tuple(replace(t, mode=Mode.ROBOT) if t.task == "draping(ply1)" else t for t in plan.tasks)
    )
    assert ViolationKind.MODE in _kinds(draping, robot_drapes)
    slow = Plan(
        tuple(replace(t, end=t.end + 5) if t.task == plan.tasks[-1].task else t for t in plan.tasks)
    )
    assert _kinds(draping, slow) == {ViolationKind.DURATION}
    assert validate_plan(draping, slow, check_durations=False) == []


def test_precedence_in_time(draping: Cell) -> None:
    order = _topo(draping)
    # transport(ply3) needs nothing from inspection(ply1) symbolically: only the process says so.
    order.remove("transport(ply3)")
    order.insert(0, "transport(ply3)")
    violations = validate_plan(draping, _sequential(draping, order))
    assert {v.kind for v in violations} == {ViolationKind.PRECEDENCE}
    assert all(v.task == "transport(ply3)" for v in violations)


def test_agent_overlap(draping: Cell) -> None:
    plan = _plan(draping, _topo(draping), {n: Mode.HUMAN for n in draping.tasks})
    human = plan.lane(plan.tasks[0].agents[0])
    a, b = human[0], human[1]
    shifted = Plan(
        tuple(
            replace(t, start=t.start - 1, end=t.end - 1) if t.task == b.task else t
            for t in plan.tasks
        )
    )
    kinds = _kinds(draping, shifted)
    assert ViolationKind.AGENT_OVERLAP in kinds
    assert a.task != b.task


def test_precondition_names_the_fact(draping: Cell) -> None:
    order = _topo(draping)
    order.remove("draping(ply1)")
    order.insert(0, "draping(ply1)")
    violations = [
        v
        for v in validate_plan(draping, _sequential(draping, order))
        if v.kind is ViolationKind.PRECONDITION
    ]
    assert violations and violations[0].task == "draping(ply1)"
    assert violations[0].fact == "ply-at(ply1, mould)"
    assert violations[0].time == 0.0


def test_interference_of_overlapping_tasks(draping: Cell) -> None:
    plan = _plan(draping, _topo(draping), {"transport(ply1)": Mode.ROBOT})
    tr = plan.entry("transport(ply1)")
    # Robot steps: move 7 s, detect 2 s, grasp 1.5 s (9-10.5 s), ... An inserted human gripper
    # reset during the grasp deletes the `gripped(ply1)` that the grasp adds.
    reset = PlannedTask("gripper-reset(ply1)", Mode.HUMAN, tr.start + 9.5, tr.start + 10)
    violations = validate_plan(draping, Plan((*plan.tasks, reset)), check_durations=False)
    assert any(
        v.kind is ViolationKind.INTERFERENCE and v.fact == "gripped(ply1)" for v in violations
    )


def test_goal_must_hold(draping: Cell) -> None:
    plan = _plan(draping, _topo(draping))
    no_notes = Plan(tuple(t for t in plan.tasks if not t.task.startswith("annotation")))
    violations = validate_plan(draping, no_notes)
    goal = [v for v in violations if v.kind is ViolationKind.GOAL]
    assert {v.fact for v in goal} == {f"annotated(ply{k})" for k in range(1, 6)}


# --- cross-check against unified-planning's sequential validator -------------------------------


def _up_validator(cell: Cell, tmp: Path) -> Callable[[list[str]], bool]:
    """unified-planning's verdict on sequential orders of ``cell``'s tasks (the problem is parsed
    once: parsing took half the time of this cross-check)."""
    pytest.importorskip("unified_planning", reason="unified-planning (dev extra) not installed")
    from unified_planning.engines import SequentialPlanValidator
    from unified_planning.io import PDDLReader
    from unified_planning.plans import ActionInstance, SequentialPlan

    from hatp.planning.export import problem_pddl

    pfile = tmp / "problem.pddl"
    pfile.write_text(problem_pddl(cell))
    prob = PDDLReader().parse_problem(str(cell.path / "domain.pddl"), str(pfile))
    objs = {o.name: o for o in prob.all_objects}
    validator = SequentialPlanValidator()

    def valid(order: list[str]) -> bool:
        steps = [
            ActionInstance(prob.action(s.action), [objs[x] for x in s.args])
            for n in order
            for s in cell.tasks[n].action.steps
        ]
        status = str(validator.validate(prob, SequentialPlan(steps)).status)
        return status.endswith("VALID") and not status.endswith("INVALID")

    return valid


@pytest.mark.parametrize("name", ["draping", "kitting"])
def test_agrees_with_unified_planning_on_sequential_plans(name: str, tmp_path: Path) -> None:
    cell = load_cell(EXAMPLES / name)
    rng = random.Random(11)
    orders = [_topo(cell)]
    for _ in range(12):
        o = _topo(cell)
        i, j = sorted(rng.sample(range(len(o)), 2))
        o[i], o[j] = o[j], o[i]
        orders.append(o)
    up_valid = _up_validator(cell, tmp_path)
    verdicts = []
    for order in orders:
        ours = {v.kind for v in validate_plan(cell, _sequential(cell, order))} & {
            ViolationKind.PRECONDITION,
            ViolationKind.GOAL,
        }
        theirs = up_valid(order)
        assert (not ours) == theirs, order
        verdicts.append(theirs)
    assert True in verdicts and False in verdicts  # both outcomes were exercised


# --- property: random processes ------------------------------------------------------------------


@st.composite
def _process(draw: st.DrawFn) -> tuple[int, list[tuple[int, int]], list[int], list[int]]:
    n = draw(st.integers(1, 4))
    arcs = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=4))
    arcs = [(a, b) for a, b in arcs if a < b]  # ply a is inspected before ply b is transported
    tasks = 4 * n
    perm = draw(st.permutations(list(range(tasks))))
    modes = draw(st.lists(st.integers(0, 2), min_size=tasks, max_size=tasks))
    return n, arcs, perm, modes


@settings(max_examples=40, deadline=None)
@given(_process())
def test_random_order_validates_iff_it_respects_precedence_and_preconditions(
    tmp_path_factory: pytest.TempPathFactory,
    spec: tuple[int, list[tuple[int, int]], list[int], list[int]],
) -> None:
    n, arcs, perm, mode_picks = spec
    d = tmp_path_factory.mktemp("cell")
    for f in ("domain.pddl", "actions.yaml"):
        (d / f).write_text((EXAMPLES / "draping" / f).read_text())
    plies = [f"ply{k + 1}" for k in range(n)]
    prec = "\n".join(f"  - [inspection({plies[a]}), transport({plies[b]})]" for a, b in arcs)
    (d / "process.yaml").write_text(
        f"objects: {{ply: [{', '.join(plies)}]}}\n"
        "init:\n  - foreach: {?p: ply}\n"
        '    atoms: ["ply-at(?p, table)", "carrier-at(?p, home)"]\n'
        'goal:\n  - foreach: {?p: ply}\n    atoms: ["annotated(?p)"]\n'
        "tasks:\n  - foreach: {?p: ply}\n"
        '    tasks: ["transport(?p)", "draping(?p)", "inspection(?p)", "annotation(?p)"]\n'
        + (f"precedence:\n{prec}\n" if prec else "")
    )
    cell = load_cell(d)
    names = list(cell.tasks)
    order = [names[k] for k in perm]
    modes = {
        n_: cell.tasks[n_].modes[m % len(cell.tasks[n_].modes)]
        for n_, m in zip(names, mode_picks, strict=True)
    }
    # Independent oracle: the explicit precedence by position, the composite preconditions by
    # sequential simulation at the task level.
    pos = {t: k for k, t in enumerate(order)}
    respects = all(pos[a] < pos[b] for a, b in cell.precedence)
    state = cell.init
    for t in order:
        action = cell.tasks[t].action
        if not state.holds(action.pre):
            respects = False
            break
        state = state.apply(action.add, action.delete)
    respects = respects and state.holds(cell.goal)
    # A sequential plan: each task starts when the previous one ends.
    t0, entries = 0.0, []
    for t in order:
        dur = cell.tasks[t].costs[modes[t]].duration
        entries.append(PlannedTask(t, modes[t], t0, t0 + dur))
        t0 += dur
    assert (validate_plan(cell, Plan(tuple(entries))) == []) == respects
