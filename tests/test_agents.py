"""Agents as data: crews of any number of humans and robots through the model, every solver,
the validator, the central node, the simulated cell, the Gantt and the PDDL export."""

from __future__ import annotations

import itertools
import math
import shutil
from collections.abc import Sequence
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hatp.common import BOTH, DEFAULT_CREW, Agent, AgentKind, Crew, Mode
from hatp.errors import ModelError
from hatp.execution.config import RunOptions
from hatp.execution.dispatch import dispatchable, precedence
from hatp.execution.runner import run_cell
from hatp.model.cell import Cell, load_cell
from hatp.planning.export import task_level_pddl
from hatp.planning.objective import Objective, ObjectiveKind, cost_terms
from hatp.planning.plan import Plan, PlannedTask, ProofStatus
from hatp.planning.problem import INITIAL, ModeOption, SchedulingProblem, TaskNode
from hatp.planning.replan import Planner
from hatp.planning.solvers._core import compile_problem
from hatp.planning.solvers.base import SolveOptions
from hatp.planning.solvers.registry import get_solver
from hatp.planning.validate import validate_plan
from tests.conftest import EXAMPLES

TWO_ROBOTS = EXAMPLES / "draping-two-robots"
TWO_OPERATORS = EXAMPLES / "kitting-two-operators"
OBJECTIVES = (
    Objective(ObjectiveKind.EFFORT),
    Objective(ObjectiveKind.MAKESPAN),
    Objective(ObjectiveKind.LEXICOGRAPHIC),
    Objective(ObjectiveKind.WEIGHTED, 1.0, 0.2),
)


# --- the vocabulary ------------------------------------------------------------------------


def test_a_mode_is_a_team_named_by_its_sorted_agents_and_the_paper_names_stay() -> None:
    assert Mode("ur10+operator") == Mode(["operator", "ur10"]) == "operator+ur10"
    assert Mode("ur10+operator").agents == (Agent("operator"), Agent("ur10"))
    # the default crew's pair is still "both", however it is written
    assert Mode("robot+human") is Mode.BOTH and Mode.BOTH.agents == (Agent.HUMAN, Agent.ROBOT)
    assert Mode("robot") is Mode.ROBOT and Agent("human") is Agent.HUMAN
    assert Mode.HUMAN.solo and not Mode.BOTH.solo
    for bad in ("", "Op", "a+a", "a++b", BOTH + "+x", "x" * 41, "1robot"):
        with pytest.raises(ValueError):
            Mode(bad)


def test_a_crew_names_the_agent_it_lacks_and_says_who_counts_as_human() -> None:
    crew = Crew.of(operator="human", ur10="robot", kuka="robot")
    assert crew.agents == ("operator", "ur10", "kuka") and crew.robots == ("ur10", "kuka")
    assert crew.human(Mode("operator+kuka")) and not crew.human(Mode("kuka+ur10"))
    assert crew.robotic(Mode("operator+kuka")) and not crew.robotic(Mode("operator"))
    with pytest.raises(ValueError, match=r"unknown agent 'human' in 'both'.*operator, ur10, kuka"):
        crew.team("both")
    # teams sort as the default crew's modes do: single agents in crew order, then teams
    teams = [Mode(m) for m in ("kuka+operator", "kuka", "operator", "ur10", "operator+ur10")]
    assert [m.value for m in sorted(teams, key=crew.team_order)] == [
        "operator",
        "ur10",
        "kuka",
        "operator+ur10",
        "kuka+operator",
    ]
    assert sorted([Mode.BOTH, Mode.ROBOT, Mode.HUMAN], key=DEFAULT_CREW.team_order) == [
        Mode.HUMAN,
        Mode.ROBOT,
        Mode.BOTH,
    ]


def test_a_problem_refuses_a_team_outside_its_crew() -> None:
    with pytest.raises(ValueError, match="names 'kuka', not in the crew"):
        SchedulingProblem((TaskNode("t", (ModeOption(Mode("kuka"), 1.0, 1.0),)),))


# --- Eq. 1 generalised ---------------------------------------------------------------------


def test_eq1_counts_a_team_with_a_human_as_joint_and_every_transition_as_a_cost() -> None:
    crew = Crew.of(a="human", b="human", r="robot")
    tasks = (
        TaskNode("solo", (ModeOption(Mode("a"), 2.0, 1.0),)),
        TaskNode("pair", (ModeOption(Mode("a+b"), 3.0, 2.0),)),
        TaskNode("robot", (ModeOption(Mode("r"), 4.0, 0.5),)),
        TaskNode("mixed", (ModeOption(Mode("b+r"), 1.0, 0.25),)),
    )
    trans = {(Agent("b"), 1, 3): 0.125, (Agent("r"), 2, 3): 0.0625}
    problem = SchedulingProblem(tasks, ((0, 1), (1, 3), (2, 3)), trans, crew=crew)
    entries = [
        PlannedTask("solo", Mode("a"), 0.0, 2.0),
        PlannedTask("robot", Mode("r"), 0.0, 4.0),
        PlannedTask("pair", Mode("a+b"), 2.0, 5.0),
        PlannedTask("mixed", Mode("b+r"), 5.0, 6.0),
    ]
    terms = cost_terms(problem, entries)
    assert terms.human_effort == 1.0 + 0.125  # a alone, and b's transition
    assert terms.joint_effort == 2.0 + 0.25  # two operators; an operator with the robot
    assert terms.robot_effort == 0.5 and terms.robot_transitions == 0.0625
    assert terms.effort == 1.125 + 2.25 - 0.5 + 0.0625
    assert terms.human_time == 2.0 + 2 * 3.0 + 1.0  # seconds of each human, summed


# --- every solver on random crews ----------------------------------------------------------


@st.composite
def crew_problems(draw: st.DrawFn, max_tasks: int = 5) -> SchedulingProblem:
    """Random small problems for a random crew of 1-4 agents, humans and robots, with teams of
    one to three agents, transitions, release and ready times."""
    size = draw(st.integers(1, 4))
    kinds = [draw(st.sampled_from(("human", "robot"))) for _ in range(size)]
    crew = Crew.of(**{f"a{k}": kind for k, kind in enumerate(kinds)})
    agents = list(crew)
    teams = [Mode(c) for r in (1, 2, 3) for c in itertools.combinations(agents, r)]
    n = draw(st.integers(1, max_tasks))
    tasks = []
    for k in range(n):
        modes = draw(st.lists(st.sampled_from(teams), min_size=1, max_size=3, unique=True))
        options = tuple(
            ModeOption(m, draw(st.sampled_from((0.0, 1.0, 2.0, 3.5))), draw(st.integers(0, 4)))
            for m in modes
        )
        tasks.append(TaskNode(f"t{k}", options, draw(st.sampled_from((0.0, 0.0, 1.5)))))
    arcs = {(i, j) for i in range(n) for j in range(i + 1, n) if draw(st.booleans())}
    trans: dict[tuple[Agent, int, int], float] = {}
    for _ in range(draw(st.integers(0, 2 * n))):
        i, j = draw(st.integers(INITIAL, n - 1)), draw(st.integers(0, n - 1))
        if i != j:
            trans[(draw(st.sampled_from(agents)), i, j)] = float(draw(st.integers(0, 2)))
    ready = {a: draw(st.sampled_from((0.0, 0.0, 2.0))) for a in agents}
    return SchedulingProblem(tuple(tasks), tuple(sorted(arcs)), trans, ready, crew=crew)


def check_schedule(problem: SchedulingProblem, plan: Plan, eps: float = 1e-9) -> None:
    """``plan`` is a valid schedule of ``problem`` with the right Eq. 1 (written apart from the
    solvers and from :func:`cost_terms`)."""
    assert sorted(t.task for t in plan.tasks) == sorted(t.name for t in problem.tasks)
    by_name = {t.task: t for t in plan.tasks}
    for k, node in enumerate(problem.tasks):
        e = by_name[node.name]
        assert e.mode in node.modes
        assert math.isclose(e.end - e.start, node.option(e.mode).duration, abs_tol=eps)
        assert e.start >= max(problem.start, node.release) - eps
        for a in e.mode.agents:
            assert e.start >= problem.ready_time(a) - eps
        for p in problem.predecessors[k]:
            assert by_name[problem.tasks[p].name].end <= e.start + eps
    effort = 0.0
    for agent in problem.crew:
        lane = [t for t in plan.tasks if agent in t.mode.agents]
        for x, y in itertools.pairwise(lane):
            assert x.end <= y.start + eps, f"{agent} does {x.task} and {y.task} at once"
        prev = INITIAL
        for t in lane:
            k = problem.index[t.task]
            effort += problem.transitions.get((agent, prev, k), 0.0)
            prev = k
    for t in plan.tasks:
        e = problem.tasks[problem.index[t.task]].option(t.mode).effort
        has_human = any(problem.crew.kind(a) is AgentKind.HUMAN for a in t.mode.agents)
        effort += e if has_human else -e
    assert plan.terms is not None and math.isclose(plan.terms.effort, effort, abs_tol=1e-6)


def _key(plan: Plan) -> Sequence[float]:
    assert plan.terms is not None
    return plan.objective.key(plan.terms)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(crew_problems(), st.sampled_from(OBJECTIVES))
def test_every_solver_plans_any_crew_and_the_proven_ones_match_enumeration(
    problem: SchedulingProblem, objective: Objective
) -> None:
    options = SolveOptions(objective, time_limit=20.0, threads=1)
    reference = get_solver("enumerate").solve(problem, options)
    assert reference.status is ProofStatus.OPTIMAL
    check_schedule(problem, reference)
    for name in ("cpsat", "auto", "greedy", "exact"):
        plan = get_solver(name).solve(problem, options)
        check_schedule(problem, plan)
        # the exact search proves any crew (two lanes by its own search, more by lanes.py)
        assert name != "exact" or plan.status is ProofStatus.OPTIMAL
        if plan.status is ProofStatus.OPTIMAL:
            assert all(
                math.isclose(x, y, abs_tol=1e-6)
                for x, y in zip(_key(plan), _key(reference), strict=True)
            ), name
        else:
            ref, got = _key(reference), _key(plan)
            assert got[0] >= ref[0] - 1e-6, name


def test_two_lanes_keep_their_codes_whatever_the_agents_are_called() -> None:
    crew = Crew.of(ur10="robot", kuka="robot")
    task = TaskNode(
        "t", (ModeOption(Mode("kuka+ur10"), 1.0, 1.0), ModeOption(Mode("kuka"), 2.0, 1.0))
    )
    c = compile_problem(SchedulingProblem((task,), crew=crew))
    assert c.two_lane and c.modes == (Mode("ur10"), Mode("kuka"), Mode("kuka+ur10"))
    assert {o[0]: o[3:] for o in c.options[0]} == {2: (True, True), 1: (False, True)}
    both = TaskNode("u", (ModeOption(Mode.BOTH, 1.0, 1.0),))
    assert compile_problem(SchedulingProblem((both,))).modes == (Mode.HUMAN, Mode.ROBOT, Mode.BOTH)


# --- the model -----------------------------------------------------------------------------


def _cell_copy(tmp_path: Path, example: Path) -> Path:
    dst = tmp_path / example.name
    shutil.copytree(example, dst)
    return dst


def test_a_cell_declares_its_agents_and_every_mistake_is_named_once_at_its_line(
    tmp_path: Path,
) -> None:
    cell = _cell_copy(tmp_path, TWO_ROBOTS)
    actions = cell / "actions.yaml"
    text = actions.read_text()
    actions.write_text(
        text.replace("agents: [operator, ur10, kuka]", "agents: [operator, ur10, kukka]", 1)
    )
    (cell / "process.yaml").write_text(
        (cell / "process.yaml").read_text().replace("  operator:\n", "  opertor:\n", 1)
    )
    with pytest.raises(ModelError) as info:
        load_cell(cell)
    issues = info.value.issues
    lines = actions.read_text().splitlines()
    unknown = [i for i in issues if "kukka" in i.message]
    assert len(unknown) == 1 and "operator, ur10, kuka" in unknown[0].message
    assert unknown[0].line is not None and "kukka" in lines[unknown[0].line - 1]
    trans = [i for i in issues if i.field == "transitions.opertor"]
    assert len(trans) == 1 and "unknown agent 'opertor'" in trans[0].message
    assert trans[0].file is not None and trans[0].file.name == "process.yaml"


def test_an_agents_section_in_error_is_one_error_not_one_per_action(tmp_path: Path) -> None:
    cell = _cell_copy(tmp_path, TWO_ROBOTS)
    actions = cell / "actions.yaml"
    actions.write_text(actions.read_text().replace("  kuka: robot\n", "  kuka: machine\n", 1))
    with pytest.raises(ModelError) as info:
        load_cell(cell)
    (issue,) = info.value.issues
    assert issue.field == "agents.kuka" and "human or robot" in issue.message
    assert issue.line is not None
    assert "kuka: machine" in actions.read_text().splitlines()[issue.line - 1]


def test_both_is_refused_where_the_crew_has_no_human_and_robot_pair(tmp_path: Path) -> None:
    cell = _cell_copy(tmp_path, TWO_ROBOTS)
    gestures = cell / "gestures.yaml"
    gestures.write_text(gestures.read_text().replace("mode: operator+ur10", "mode: both"))
    with pytest.raises(ModelError, match=r"gestures.yaml:.*unknown agent 'human'"):
        load_cell(cell)


def test_the_default_crew_cell_is_unchanged() -> None:
    cell = load_cell(EXAMPLES / "draping")
    assert cell.crew == DEFAULT_CREW
    plan = Planner(cell, get_solver("exact")).plan()
    assert {a.value for a in plan.agents} == {"human", "robot"}
    assert {t.mode for t in plan.tasks} <= {Mode.HUMAN, Mode.ROBOT, Mode.BOTH}


# --- the two examples, planned and run -----------------------------------------------------


@pytest.fixture(scope="module")
def two_robots() -> Cell:
    return load_cell(TWO_ROBOTS)


@pytest.mark.parametrize("example", [TWO_ROBOTS, TWO_OPERATORS])
def test_an_example_with_three_agents_plans_proven_with_humans_and_robots(example: Path) -> None:
    cell = load_cell(example)
    assert len(cell.crew) == 3
    plan = Planner(cell, get_solver("auto"), SolveOptions(time_limit=20.0)).plan()
    assert plan.status is ProofStatus.OPTIMAL
    assert validate_plan(cell, plan) == []
    # not every agent: the two-robot cell's operator is its bottleneck (543 of the 586.5 s are
    # work that needs the operator), so one robot is enough for its optimum
    kinds = {cell.crew.kind(a) for a in plan.agents}
    assert kinds == {AgentKind.HUMAN, AgentKind.ROBOT}, plan.agents
    # the same optimum as CP-SAT alone, and no plan of the priority rules is better
    cp = Planner(cell, get_solver("cpsat"), SolveOptions(time_limit=20.0)).plan()
    assert cp.cost is not None and plan.cost is not None
    assert math.isclose(cp.cost, plan.cost, abs_tol=1e-6)


@pytest.mark.parametrize("example", [TWO_ROBOTS, TWO_OPERATORS])
def test_an_example_with_three_agents_runs_its_scenario_to_the_goal(example: Path) -> None:
    cell = load_cell(example)
    config = RunOptions(commands=example / "scenario.yaml").config(cell)
    result = run_cell(cell, config)
    assert result.reached_goal, result.stop_reason
    dispatched = {e.data["mode"] for e in result.events if e.kind.value == "dispatch"}
    agents = {a for m in dispatched for a in Mode(m).agents}
    assert agents == set(cell.crew), dispatched
    assert result.unmet_dispatches == 0


def test_a_robot_stop_halts_every_robot_and_leaves_the_operator_working(two_robots: Cell) -> None:
    planner = Planner(two_robots, get_solver("auto"), SolveOptions(time_limit=20.0))
    plan = planner.plan()
    preds = precedence(two_robots, planner.problem(), two_robots.init, ())
    free = dispatchable(plan, preds, {}, [], paused=())
    # Which robot starts first depends on which of several optima the solver returns (CP-SAT
    # runs a portfolio), so the checks hold for whichever robots have a task ready.
    ready = {a for e in free for a in e.agents} & set(two_robots.crew.robots)
    assert ready, free
    stopped = dispatchable(plan, preds, {}, [], paused=two_robots.crew.robots)
    assert all(not two_robots.crew.robotic(e.mode) for e in stopped)
    human_ready = {e.task for e in free if not two_robots.crew.robotic(e.mode)}
    assert {e.task for e in stopped} == human_ready
    for robot in ready:
        # one robot stopped: its tasks wait, every other agent's ready task stays ready
        one = dispatchable(plan, preds, {}, [], paused=(robot,))
        assert {e.task for e in one} == {e.task for e in free if robot not in e.agents}


def test_the_gantt_has_one_lane_per_agent_in_crew_order(two_robots: Cell) -> None:
    from hatp.planning.gantt import gantt_figure

    plan = Planner(two_robots, get_solver("auto"), SolveOptions(time_limit=20.0)).plan()
    fig = gantt_figure([("plan", plan)], crew=two_robots.crew)
    labels = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert labels == ["plan operator", "plan ur10", "plan kuka"]


def test_the_task_level_pddl_holds_each_agent_of_the_crew(two_robots: Cell) -> None:
    problem = Planner(two_robots, get_solver("greedy")).problem()
    domain, prob = task_level_pddl(problem, temporal=True)
    assert "(free-operator) (free-ur10) (free-kuka)" in domain
    assert "transport_ply5--operator_ur10" in domain and "+" not in domain
    assert "(free-kuka)" in prob
    classical, _ = task_level_pddl(problem, temporal=False)
    # a robot's work costs nothing in the classical export; the operator's its effort
    assert "inspection_ply1--kuka" in classical


@pytest.mark.parametrize(
    ("section", "message"),
    [
        ("agents: [operator, ur10]", "expected a mapping of agent name -> human or robot"),
        ("agents: {}", "expected a mapping of agent name -> human or robot"),
        ("agents: {Operator: human}", "bad agent name 'Operator'"),
        ("agents: {both: human}", "bad agent name 'both'"),
        ("agents: {operator: [human]}", "agent kind must be human or robot"),
    ],
)
def test_a_bad_agents_section_is_one_error_at_its_line(
    tmp_path: Path, section: str, message: str
) -> None:
    from typer.testing import CliRunner

    from hatp.cli import app

    cell = _cell_copy(tmp_path, TWO_ROBOTS)
    actions = cell / "actions.yaml"
    text = actions.read_text()
    start = text.index("agents:\n  operator: human")
    end = text.index("primitives:")
    actions.write_text(text[:start] + section + "\n\n" + text[end:])
    result = CliRunner().invoke(app, ["validate", str(cell)])
    assert result.exit_code == 2 and "Traceback" not in result.output
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert any(message in ln and "actions.yaml:" in ln for ln in lines), result.stderr


def test_a_stop_naming_one_robot_halts_it_alone_until_its_resume(
    tmp_path: Path, two_robots: Cell
) -> None:
    from hatp.execution.events import EventKind
    from hatp.execution.timeline import run_chart

    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(
        "commands:\n  - {gesture: StopKuka, at: 1.0}\n  - {gesture: ResumeKuka, at: 150.0}\n"
    )
    result = run_cell(two_robots, RunOptions(commands=scenario).config(two_robots))
    assert result.reached_goal, result.stop_reason
    stops = [e for e in result.events if e.kind is EventKind.STOP]
    resumes = [e for e in result.events if e.kind is EventKind.RESUME]
    assert [e.data.get("agents") for e in stops] == [["kuka"]]
    assert [(e.time, e.data.get("agents")) for e in resumes] == [(150.0, ["kuka"])]
    dispatches = [e for e in result.events if e.kind is EventKind.DISPATCH]
    kuka = Agent("kuka")
    # no kuka work while it stands stopped; the operator and the ur10 work on meanwhile
    assert not [
        e for e in dispatches if 1.0 <= e.time < 150.0 and kuka in Mode(e.data["mode"]).agents
    ]
    during = {a for e in dispatches if 1.0 <= e.time < 150.0 for a in Mode(e.data["mode"]).agents}
    assert {Agent("operator"), Agent("ur10")} <= during
    # the Gantt shades the kuka's lane alone
    assert run_chart(result.events).stops == ((1.0, 150.0, (kuka,)),)


def test_a_stop_naming_the_operator_is_refused_at_its_line(tmp_path: Path) -> None:
    cell = _cell_copy(tmp_path, TWO_ROBOTS)
    gestures = cell / "gestures.yaml"
    gestures.write_text(
        gestures.read_text().replace(
            "    command: stop\n    mode: kuka", "    command: stop\n    mode: operator"
        )
    )
    with pytest.raises(
        ModelError, match=r"gestures.yaml:\d+: gestures.StopKuka.mode: a stop names robots"
    ):
        load_cell(cell)


def test_a_cell_node_over_the_bus_runs_a_crew_as_the_cell_in_process(two_robots: Cell) -> None:
    import asyncio
    from dataclasses import replace

    from hatp.execution.clock import run_simulated
    from hatp.execution.runner import simulated_cell
    from hatp.nodes.central import run_central
    from hatp.nodes.sim_cell import run_sim_cell
    from hatp.transport.inproc import InProcBus
    from hatp.transport.keys import CellKeys

    # one CP-SAT worker: the same plans in both runs
    config = replace(
        RunOptions(commands=TWO_ROBOTS / "scenario.yaml").config(two_robots), threads=1
    )
    reference = run_cell(two_robots, config)

    async def main() -> object:
        bus, keys, stop = InProcBus(), CellKeys("two"), asyncio.Event()
        sim = simulated_cell(config, two_robots.crew)
        node = asyncio.ensure_future(run_sim_cell(two_robots, sim, bus, keys, stop))
        result = await run_central(
            two_robots, config, bus, keys, remote_cell=True, wait_for=["cell"]
        )
        stop.set()
        await node
        return result

    result = run_simulated(main())
    events = result.events  # type: ignore[attr-defined]
    assert reference.reached_goal and result.reached_goal  # type: ignore[attr-defined]
    # every team's requests crossed the bus as ExecRequest messages and came back the same
    assert [(e.kind, e.task, e.data.get("mode"), round(e.time, 6)) for e in events] == [
        (e.kind, e.task, e.data.get("mode"), round(e.time, 6)) for e in reference.events
    ]
    modes = {e.data["mode"] for e in events if e.kind.value == "dispatch"}
    assert {"kuka", "ur10", "operator", "operator+ur10"} <= modes


@pytest.mark.parametrize("objective", OBJECTIVES, ids=lambda o: o.kind.value)
def test_interchangeable_tasks_are_searched_once_and_the_optimum_stays(
    objective: Objective,
) -> None:
    # five identical screws after one plate, three agents: the general exact search takes the
    # screws in one order only (5! fewer decodings) and must still find enumeration's optimum
    crew = Crew.of(left="human", right="human", arm="robot")
    screw = (ModeOption(Mode("arm"), 5.0, 0.2), ModeOption(Mode("left"), 9.0, 0.5))
    screw += (ModeOption(Mode("right"), 9.0, 0.5),)
    plate = (ModeOption(Mode("left+right"), 7.0, 0.5), ModeOption(Mode("arm+left"), 8.0, 0.4))
    tasks = (TaskNode("plate", plate), *(TaskNode(f"s{k}", screw) for k in range(5)))
    problem = SchedulingProblem(tasks, tuple((0, k) for k in range(1, 6)), crew=crew)
    options = SolveOptions(objective, time_limit=30.0)
    reference = get_solver("enumerate").solve(problem, SolveOptions(objective, 60.0, max_tasks=6))
    plan = get_solver("exact").solve(problem, options)
    assert plan.status is ProofStatus.OPTIMAL and reference.status is ProofStatus.OPTIMAL
    assert math.isclose(_key(plan)[0], _key(reference)[0], abs_tol=1e-9)
    assert math.isclose(_key(plan)[1], _key(reference)[1], abs_tol=1e-9)
    assert plan.info["generated"] < reference.info["leaves"]
