"""The one colour scheme of every picture of a plan or a run: the matplotlib Gantt charts and
the dashboard (which gets it from ``GET /api/info``, so the page holds no second copy).

Who does a task is told by the bar's colour; what happened to it, and around it, by a mark: a
shape in a colour no agent has, with a legend label.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from hatp.common import DEFAULT_CREW, AgentKind, Crew, Mode

MODE_COLOURS: dict[Mode, str] = {
    Mode.HUMAN: "#4c78a8",
    Mode.ROBOT: "#f58518",
    Mode.BOTH: "#54a24b",
}
"""The bar colour of each mode of the default crew (blue human, orange robot, green both)."""

HUMAN_SHADES = ("#4c78a8", "#9ecae9", "#2f4b7c", "#6b9bd1")
"""Bars of one human alone in other crews: blues, the crew's first human first."""
ROBOT_SHADES = ("#f58518", "#ffbf79", "#b35806", "#e3a857")
"""Bars of one robot alone: oranges, the crew's first robot first."""
TEAM_SHADES = ("#54a24b", "#b279a2", "#88d27a", "#d6a5c9", "#9d755d", "#2e7d32")
"""Bars of teams: greens and purples; a human with a robot by the robot's place in the crew."""


def mode_colour(mode: Mode, crew: Crew = DEFAULT_CREW) -> str:
    """The bar colour of ``mode`` in ``crew``: the default crew's own; else one agent alone in
    a shade of its kind (blue human, orange robot) by its place among that kind, and a team in
    a green or purple (the same in every picture and run of the cell)."""
    if mode in MODE_COLOURS and crew == DEFAULT_CREW:
        return MODE_COLOURS[mode]
    agents = mode.agents
    known = all(a in crew for a in agents)
    if known and mode.solo:
        (agent,) = agents
        kind = crew.kind(agent)
        same = [a for a in crew if crew.kind(a) is kind]
        shades = HUMAN_SHADES if kind is AgentKind.HUMAN else ROBOT_SHADES
        return shades[same.index(agent) % len(shades)]
    robots = [a for a in agents if known and crew.kind(a) is AgentKind.ROBOT]
    if known and len(robots) == 1 and crew.human(mode):
        return TEAM_SHADES[crew.robots.index(robots[0]) % len(TEAM_SHADES)]
    return TEAM_SHADES[zlib.crc32(mode.value.encode()) % len(TEAM_SHADES)]


class Mark(StrEnum):
    """Something a run did that a bar alone does not show."""

    FAILURE = "failure"
    """A step failed (executor result, timeout or unmet precondition); a recovery may follow."""
    FAILED = "failed"
    """An attempt at a task ended failed after its recoveries; a replan follows."""
    INTERRUPTED = "interrupted"
    """An attempt was stopped by an operator command or a stop; its done steps are kept."""
    STOP = "stop"
    """The robot lane stopped (operator stop or a silent node) until it resumed."""
    COMMAND = "command"
    """An operator command arrived (a gesture or a dashboard button)."""
    REPLAN = "replan"
    """A new plan was made during the run (after a failure or a command)."""
    FALLBACK = "fallback"
    """The planner service did not answer in time; the central node planned locally."""


class Symbol(StrEnum):
    """The shapes a mark is drawn with, by both renderers."""

    CROSS = "cross"
    """An X: something failed."""
    BAR = "bar"
    """A vertical bar: an attempt was cut short."""
    OCTAGON = "octagon"
    """A stop sign."""
    TRIANGLE = "triangle"
    """A triangle pointing down: something came in from outside (the operator)."""
    DIAMOND = "diamond"
    """A diamond: the planner decided."""
    SQUARE = "square"
    """A square: the planner decided, the second way."""


class Row(StrEnum):
    """Where a mark is drawn."""

    LANE = "lane"
    """On the executed lanes of the attempt it belongs to."""
    OPERATOR = "operator"
    """On the operator's row (commands, stops)."""
    PLANNER = "planner"
    """On the planner's row (replans, fallbacks)."""


@dataclass(frozen=True)
class MarkStyle:
    """How a mark is drawn.

    Attributes:
        label: The legend's text.
        colour: Its colour (hex ``#rrggbb``).
        symbol: Its shape.
        row: Where it is drawn.
        hatch: For a mark that ends an attempt: the attempt bar's hatching (matplotlib's
            notation; the dashboard draws it as stripes); ``""`` for none.
    """

    label: str
    colour: str
    symbol: Symbol
    row: Row
    hatch: str = ""


MARK_STYLES: dict[Mark, MarkStyle] = {
    Mark.FAILURE: MarkStyle("step failed", "#e45756", Symbol.CROSS, Row.LANE),
    Mark.FAILED: MarkStyle("failed attempt", "#b71c1c", Symbol.CROSS, Row.LANE, "xx"),
    Mark.INTERRUPTED: MarkStyle("interrupted attempt", "#6d4c41", Symbol.BAR, Row.LANE, "//"),
    Mark.STOP: MarkStyle("robot stopped", "#c62828", Symbol.OCTAGON, Row.OPERATOR),
    Mark.COMMAND: MarkStyle("operator command", "#8e44ad", Symbol.TRIANGLE, Row.OPERATOR),
    Mark.REPLAN: MarkStyle("replan", "#00838f", Symbol.DIAMOND, Row.PLANNER),
    Mark.FALLBACK: MarkStyle("local fallback plan", "#546e7a", Symbol.SQUARE, Row.PLANNER),
}
"""Every mark's style; the colours are apart from the modes' and from each other's."""

NOW_COLOUR = "#c62828"
"""The dashboard's line at the current time."""


def scheme_json(crew: Crew = DEFAULT_CREW, modes: Iterable[Mode] = ()) -> dict[str, Any]:
    """The scheme as the dashboard reads it: ``modes`` (mode -> colour: the default crew's
    three, or each agent of ``crew`` alone and each of ``modes``), ``marks`` (mark -> label,
    colour, symbol, row, hatch, in legend order) and ``now``."""
    if crew == DEFAULT_CREW:
        colours = {mode.value: colour for mode, colour in MODE_COLOURS.items()}
    else:
        teams = dict.fromkeys([*(Mode([a]) for a in crew), *modes])
        colours = {m.value: mode_colour(m, crew) for m in sorted(teams, key=crew.team_order)}
    return {
        "modes": colours,
        "marks": {
            mark.value: {
                "label": s.label,
                "colour": s.colour,
                "symbol": s.symbol.value,
                "row": s.row.value,
                "hatch": s.hatch,
            }
            for mark, s in MARK_STYLES.items()
        },
        "now": NOW_COLOUR,
    }
