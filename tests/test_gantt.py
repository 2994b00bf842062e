"""The Gantt charts: what a run did is drawn as marks, in the one colour scheme, with a legend of
exactly what is drawn (asserted on matplotlib's artists, not on pixels)."""

from __future__ import annotations

from pathlib import Path

import pytest
from matplotlib.collections import PathCollection
from matplotlib.colors import to_hex
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from hatp.colours import MARK_STYLES, MODE_COLOURS, Mark, scheme_json
from hatp.execution.central import RunResult
from hatp.execution.commands import load_scenario
from hatp.execution.events import Event, EventKind
from hatp.execution.runner import RunConfig, run_cell
from hatp.execution.timeline import mark_of, run_chart
from hatp.model.cell import load_cell
from hatp.planning.gantt import draw_gantt, gantt_figure
from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.problem import Mode
from hatp.planning.solvers.registry import get_solver

DRAPING = Path(__file__).resolve().parents[1] / "examples" / "draping"


@pytest.fixture(scope="module")
def scenario_run() -> RunResult:
    """The run of ``make run``: an interrupted robot task, a detection and a grasp failure,
    three commands and three replans."""
    cell = load_cell(DRAPING)
    scenario = load_scenario(DRAPING / "scenario.yaml", set(cell.gestures))
    config = RunConfig(
        get_solver("auto"), Objective(ObjectiveKind.LEXICOGRAPHIC), scenario=scenario
    )
    return run_cell(cell, config)


def marks_drawn(fig: Figure) -> dict[str, int]:
    """Points per mark collection (each is labelled with its mark's value)."""
    (ax,) = fig.axes
    return {
        str(c.get_label()): len(c.get_offsets())
        for c in ax.collections
        if isinstance(c, PathCollection)
    }


def legend_labels(fig: Figure) -> list[str]:
    (legend,) = fig.legends
    return [t.get_text() for t in legend.get_texts()]


def test_the_run_gantt_draws_a_mark_per_command_replan_and_failure(
    scenario_run: RunResult,
) -> None:
    result = scenario_run
    assert result.reached_goal and result.first_plan is not None
    chart = run_chart(result.events)
    fig = gantt_figure([("planned", result.first_plan)], run=("executed", chart))
    assert result.count(EventKind.COMMAND) == 3
    assert result.count(EventKind.FAILURE) == 3
    assert marks_drawn(fig) == {
        "failure": 3,
        "failed": 1,
        "interrupted": 1,
        "command": 3,
        "replan": len(result.planning_ms) - 1,
    }
    assert legend_labels(fig) == [
        "human",
        "robot",
        "both",
        "step failed",
        "failed attempt",
        "interrupted attempt",
        "operator command",
        "replan",
    ]
    # The commands are written beside their marks, by gesture.
    texts = {t.get_text() for t in fig.axes[0].texts}
    assert {"DrapeNext", "Inspection", "TakePicture", "transport(ply4) failed"} <= texts


def test_failed_and_interrupted_attempts_are_hatched_bars_in_their_agents_colour(
    scenario_run: RunResult,
) -> None:
    chart = run_chart(scenario_run.events)
    failed = [a for a in chart.attempts if a.outcome is Mark.FAILED]
    interrupted = [a for a in chart.attempts if a.outcome is Mark.INTERRUPTED]
    assert [(a.task, a.mode) for a in failed] == [("transport(ply4)", Mode.ROBOT)]
    assert [(a.task, a.mode) for a in interrupted] == [("transport(ply3)", Mode.ROBOT)]
    # Each attempt is a bar of its own: ply 4's transport failed, then was done jointly.
    assert [a.mode for a in chart.attempts if a.task == "transport(ply4)"] == [
        Mode.ROBOT,
        Mode.BOTH,
    ]
    fig = gantt_figure([], run=("executed", chart))
    bars = [p for p in fig.axes[0].patches if isinstance(p, Rectangle)]
    for mark in (Mark.FAILED, Mark.INTERRUPTED):
        (bar,) = [b for b in bars if b.get_gid() == mark.value]
        assert bar.get_hatch() == MARK_STYLES[mark].hatch
        assert to_hex(bar.get_facecolor()) == MODE_COLOURS[Mode.ROBOT]
        assert to_hex(bar.get_edgecolor()) == MARK_STYLES[mark].colour
    done = {to_hex(b.get_facecolor()) for b in bars if b.get_gid() is None}
    assert done == set(MODE_COLOURS.values())


def robot_task(task: str, t: float) -> Event:
    return Event(t, EventKind.DISPATCH, task, {"mode": "robot", "from_step": 0})


def test_a_stop_is_a_mark_on_the_operator_row_and_a_span_on_the_robot_lane() -> None:
    events = [
        robot_task("transport(ply1)", 0.0),
        Event(5.0, EventKind.COMMAND, None, {"gesture": "Stop", "command": "stop"}),
        Event(5.0, EventKind.INTERRUPTED, "transport(ply1)", {"steps_done": 1}),
        Event(5.0, EventKind.STOP, None, {"reason": "operator"}),
        Event(20.0, EventKind.RESUME, None),
        robot_task("transport(ply1)", 20.0),
        Event(25.0, EventKind.STOP, None, {"reason": "recogniser silent for 2.1 s"}),
        Event(30.0, EventKind.SAFE_STOP, None, {"reason": "robot stopped"}),
    ]
    chart = run_chart(events)
    # The stop still on at the end, and the attempt still running, close at the last event.
    assert chart.stops == ((5.0, 20.0, ()), (25.0, 30.0, ()))
    assert [(a.start, a.end, a.outcome) for a in chart.attempts] == [
        (0.0, 5.0, Mark.INTERRUPTED),
        (20.0, 30.0, None),
    ]
    fig = gantt_figure([], run=("executed", chart))
    assert marks_drawn(fig) == {"interrupted": 1, "stop": 2, "command": 1}
    assert legend_labels(fig) == [
        "robot",
        "interrupted attempt",
        "robot stopped",
        "operator command",
    ]
    spans = [p for p in fig.axes[0].patches if p.get_gid() == "stop-span"]
    assert len(spans) == 2
    texts = {t.get_text() for t in fig.axes[0].texts}
    assert {"operator", "recogniser silent for 2.1 s", "Stop"} <= texts


def test_only_replans_are_marked_not_the_first_plan() -> None:
    first = Event(0.0, EventKind.PLAN, None, {"replan": False, "reason": "first plan"})
    again = Event(9.0, EventKind.PLAN, None, {"replan": True, "reason": "x failed"})
    assert mark_of(first) is None
    assert mark_of(again) is Mark.REPLAN
    assert mark_of(Event(1.0, EventKind.STEP, "x")) is None


def test_a_fallback_to_the_local_planner_is_marked() -> None:
    fallback = Event(
        4.0, EventKind.PLANNER_FALLBACK, None, {"service": "planner node", "reason": "silent"}
    )
    assert mark_of(fallback) is Mark.FALLBACK
    chart = run_chart([fallback])
    assert [(m.mark, m.text) for m in chart.markers] == [(Mark.FALLBACK, "silent")]


def test_a_plan_gantt_has_a_legend_of_its_modes_and_its_folder_is_made(
    scenario_run: RunResult, tmp_path: Path
) -> None:
    assert scenario_run.first_plan is not None
    fig = gantt_figure([("plan", scenario_run.first_plan)])
    assert marks_drawn(fig) == {}
    assert legend_labels(fig) == ["human", "robot", "both"]
    out = draw_gantt([("plan", scenario_run.first_plan)], tmp_path / "new" / "plan.svg")
    assert out.read_text().lstrip().startswith("<?xml")


def test_the_dashboard_gets_the_same_scheme() -> None:
    scheme = scheme_json()
    assert scheme["modes"] == {m.value: c for m, c in MODE_COLOURS.items()}
    assert list(scheme["marks"]) == [m.value for m in Mark]
    assert scheme["marks"]["failed"]["label"] == "failed attempt"
