"""The one colour scheme of every picture of a plan or a run: the matplotlib Gantt charts and
the dashboard (which gets it from ``GET /api/info``, so the page holds no second copy).

Who does a task is told by the bar's colour; what happened to it, and around it, by a mark: a
shape in a colour no agent has, with a legend label.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from hatp.planning.problem import Mode

MODE_COLOURS: dict[Mode, str] = {
    Mode.HUMAN: "#4c78a8",
    Mode.ROBOT: "#f58518",
    Mode.BOTH: "#54a24b",
}
"""The bar colour of each mode (blue human, orange robot, green both)."""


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


def scheme_json() -> dict[str, Any]:
    """The scheme as the dashboard reads it: ``modes`` (mode -> colour), ``marks`` (mark ->
    label, colour, symbol, row, hatch, in legend order) and ``now``."""
    return {
        "modes": {mode.value: colour for mode, colour in MODE_COLOURS.items()},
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
