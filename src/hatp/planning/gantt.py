"""Gantt charts of plans and runs: one lane for the human, one for the robot (joint tasks on
both); a run adds its attempts, what went wrong in them, and an operator and a planner row.

The colours and shapes are :mod:`hatp.colours`'s, the dashboard's too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hatp.colours import MARK_STYLES, Mark, Row, Symbol, mode_colour
from hatp.common import DEFAULT_CREW, Agent, Crew
from hatp.planning.plan import Plan
from hatp.planning.problem import Mode

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

_MARKERS = {
    Symbol.CROSS: "X",
    Symbol.BAR: "|",
    Symbol.OCTAGON: "8",
    Symbol.TRIANGLE: "v",
    Symbol.DIAMOND: "D",
    Symbol.SQUARE: "s",
}


@dataclass(frozen=True)
class Attempt:
    """One executed attempt at a task.

    Attributes:
        task: Task name.
        mode: Who executed it.
        start: Start time, seconds.
        end: End time, seconds (the run's end for one still running then).
        outcome: ``Mark.FAILED`` or ``Mark.INTERRUPTED``; ``None`` when it finished (or was
            running when the run ended).
    """

    task: str
    mode: Mode
    start: float
    end: float
    outcome: Mark | None = None


@dataclass(frozen=True)
class Marker:
    """A moment of a run drawn as a mark.

    Attributes:
        time: Seconds.
        mark: What happened.
        text: A short note written beside it (a gesture, a reason); ``""`` for none.
        mode: For a mark in an attempt (a step failed, an attempt ended): the attempt's mode,
            whose lanes it is drawn on; ``None`` for the operator and planner rows.
    """

    time: float
    mark: Mark
    text: str = ""
    mode: Mode | None = None


@dataclass(frozen=True)
class RunChart:
    """What a run did, as drawn.

    Attributes:
        attempts: Every attempt, in start order.
        markers: Every mark, in time order (an attempt that failed or was interrupted has one
            at its end).
        stops: ``(start, end, robots)`` of each time robots stood stopped: the robots a stop
            named, () for every robot of the crew.
    """

    attempts: tuple[Attempt, ...]
    markers: tuple[Marker, ...]
    stops: tuple[tuple[float, float, tuple[Agent, ...]], ...] = ()


def gantt_figure(
    plans: Sequence[tuple[str, Plan]],
    title: str = "",
    label_tasks: bool = True,
    run: tuple[str, RunChart] | None = None,
    crew: Crew | None = None,
) -> Figure:
    """The chart of ``plans`` (and of ``run``) as a matplotlib figure (no pyplot state).

    Args:
        plans: ``(label, plan)`` pairs; each gets one lane per agent.
        title: Figure title.
        label_tasks: Write task names on the bars.
        run: ``(label, chart)`` of a run, drawn below the plans: its lanes, then the operator
            and planner rows; a stop is shaded on every robot's lane.
        crew: The cell's agents: their lanes in declared order, even a lane with no task
            (default: the paper's human and robot); an agent outside it gets a lane after them.

    Returns:
        The figure; every mark kind is one scatter collection whose label is the mark's value,
        and the legend lists exactly what is drawn.
    """
    from matplotlib.figure import Figure
    from matplotlib.legend_handler import HandlerTuple
    from matplotlib.patches import Patch

    # One lane per agent: the crew's in its order, else each that works, by name
    crew = crew or DEFAULT_CREW
    working = {a for _, plan in plans for a in plan.agents}
    working |= {a for attempt in (run[1].attempts if run else ()) for a in attempt.mode.agents}
    agents = [*crew.agents, *sorted(working - set(crew.agents))]
    # A planned task is drawn as an attempt that went as planned.
    rows: list[tuple[str, Sequence[Attempt]]] = [
        (
            f"{label} {agent.value}",
            [Attempt(t.task, t.mode, t.start, t.end) for t in plan.lane(agent)],
        )
        for label, plan in plans
        for agent in agents
    ]
    if run is not None:
        label, chart = run
        for agent in agents:
            lane = [a for a in chart.attempts if agent in a.mode.agents]
            rows.append((f"{label} {agent.value}", lane))
        rows += [(Row.OPERATOR.value, []), (Row.PLANNER.value, [])]
    y_of = {name: len(rows) - 1 - k for k, (name, _) in enumerate(rows)}
    fig = Figure(figsize=(14, 1.6 + 0.6 * len(rows)), layout="constrained")
    ax = fig.add_subplot()
    modes: set[Mode] = set()
    for name, bars in rows:
        for bar in bars:
            modes.add(bar.mode)
            _draw_bar(ax, y_of[name], bar, label_tasks, crew)
    drawn: list[Mark] = []
    if run is not None:
        label, chart = run
        spans = [
            (s, e, robot)
            for s, e, named in chart.stops
            for robot in named or crew.robots
            if f"{label} {robot.value}" in y_of
        ]
        for start, end, robot in spans:
            ax.barh(
                y_of[f"{label} {robot.value}"],
                end - start,
                left=start,
                height=0.9,
                color=MARK_STYLES[Mark.STOP].colour,
                alpha=0.15,
                lw=0,
                gid="stop-span",
            )
        drawn = _draw_markers(ax, chart.markers, label, y_of)
    ax.set_yticks([y_of[name] for name, _ in rows], [name for name, _ in rows])
    ax.set_ylim(-0.7, len(rows) - 0.3)
    ax.set_xlabel("time [s]")
    ax.set_title(title)
    ax.grid(axis="x", alpha=0.3)
    entries: list[tuple[Any, str]] = [
        (Patch(color=mode_colour(m, crew)), m.value) for m in sorted(modes, key=crew.team_order)
    ]
    for mark in drawn:
        s = MARK_STYLES[mark]
        symbol = _symbol(mark)
        if s.hatch:
            hatched = Patch(facecolor="white", edgecolor=s.colour, hatch=s.hatch, lw=1.2)
            entries.append(((hatched, symbol), s.label))
        elif mark is Mark.STOP and run is not None and run[1].stops:
            entries.append(((Patch(color=s.colour, alpha=0.15), symbol), s.label))
        else:
            entries.append((symbol, s.label))
    if entries:
        fig.legend(
            [h for h, _ in entries],
            [text for _, text in entries],
            loc="outside lower center",
            ncol=len(entries),
            fontsize=8,
            frameon=False,
            handler_map={tuple: HandlerTuple(ndivide=None)},
        )
    return fig


def _symbol(mark: Mark) -> Line2D:
    """The legend's sample of ``mark``, drawn as :func:`_draw_markers` draws it."""
    from matplotlib.lines import Line2D

    s = MARK_STYLES[mark]
    return Line2D(
        [],
        [],
        ls="",
        marker=_MARKERS[s.symbol],
        color=s.colour,
        markeredgecolor=s.colour if s.symbol is Symbol.BAR else "white",
        markeredgewidth=2.5 if s.symbol is Symbol.BAR else 0.6,
        markersize=9,
        label=s.label,
    )


def _draw_bar(ax: Axes, y: float, bar: Attempt, label_tasks: bool, crew: Crew) -> None:
    colour = mode_colour(bar.mode, crew)
    style = MARK_STYLES[bar.outcome] if bar.outcome is not None else None
    ax.barh(
        y,
        bar.end - bar.start,
        left=bar.start,
        height=0.6,
        color=colour,
        alpha=0.55 if style is not None else 1.0,
        hatch=style.hatch if style is not None else None,
        edgecolor=style.colour if style is not None else "k",
        lw=1.2 if style is not None else 0.5,
        gid=bar.outcome.value if bar.outcome is not None else None,
    )
    if label_tasks and bar.end > bar.start:
        ax.text(
            (bar.start + bar.end) / 2,
            y,
            bar.task,
            ha="center",
            va="center",
            fontsize=6,
            rotation=90 if bar.end - bar.start < 30 else 0,
            clip_on=True,
        )


def _draw_markers(
    ax: Axes, markers: Sequence[Marker], label: str, y_of: dict[str, int]
) -> list[Mark]:
    """Draw each mark kind as one collection, with the marks' notes; returns the kinds drawn,
    in legend order."""

    def places(m: Marker) -> list[float]:
        if m.mode is None:
            return [float(y_of[MARK_STYLES[m.mark].row.value])]
        # On the top edge of the attempt's bar, clear of the task's name.
        return [y_of[f"{label} {a.value}"] + 0.3 for a in m.mode.agents]

    drawn = []
    for mark in Mark:
        points = [(m.time, y) for m in markers if m.mark is mark for y in places(m)]
        if not points:
            continue
        drawn.append(mark)
        s = MARK_STYLES[mark]
        bar = s.symbol is Symbol.BAR
        ax.scatter(
            [t for t, _ in points],
            [y for _, y in points],
            marker=_MARKERS[s.symbol],
            s=160 if bar else 70,
            c=s.colour,
            edgecolors=None if bar else "white",
            linewidths=3 if bar else 0.6,
            zorder=5,
            label=mark.value,
        )
    last: dict[float, tuple[str, bool]] = {}
    for m in (m for m in markers if m.text):
        y = places(m)[0]
        # A note repeating the one before it on its row (a retried grasp) is left out; on the
        # operator and planner rows the notes go above and below in turn, so close ones do not
        # overwrite each other (on a lane, below is the task's name).
        before, was_up = last.get(y, ("", False))
        if m.text == before:
            continue
        was_up = was_up and m.mode is None
        last[y] = (m.text, not was_up)
        ax.annotate(
            m.text,
            (m.time, y),
            xytext=(5, -11 if was_up else 4),
            textcoords="offset points",
            fontsize=6.5,
            color=MARK_STYLES[m.mark].colour,
            clip_on=True,
        )
    return drawn


def draw_gantt(
    plans: Sequence[tuple[str, Plan]],
    path: Path | str,
    title: str = "",
    label_tasks: bool = True,
    run: tuple[str, RunChart] | None = None,
    crew: Crew | None = None,
) -> Path:
    """Draw plans (and a run) as lanes (see :func:`gantt_figure`); writes PNG or SVG.

    Args:
        plans: ``(label, plan)`` pairs; each gets one lane per agent.
        path: Output file; the suffix picks the format; its folder is created.
        title: Figure title.
        label_tasks: Write task names on the bars.
        run: ``(label, chart)`` of a run, drawn below the plans.
        crew: The cell's agents (see :func:`gantt_figure`).
    """
    fig = gantt_figure(plans, title, label_tasks, run, crew)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    return out
