"""A run's events as the pictures show them: attempts with their outcome, and marks.

The run Gantt (:func:`hatp.planning.gantt.draw_gantt`) draws :func:`run_chart`; the dashboard
gets :func:`mark_of` with each event, so both read an event the same way.
"""

from __future__ import annotations

from collections.abc import Sequence

from hatp.colours import MARK_STYLES, Mark, Row
from hatp.execution.events import Event, EventKind
from hatp.planning.gantt import Attempt, Marker, RunChart
from hatp.planning.problem import Agent, Mode

_MARKS = {
    EventKind.FAILURE: Mark.FAILURE,
    EventKind.PRECONDITION: Mark.FAILURE,
    EventKind.TASK_FAILED: Mark.FAILED,
    EventKind.INTERRUPTED: Mark.INTERRUPTED,
    EventKind.STOP: Mark.STOP,
    EventKind.COMMAND: Mark.COMMAND,
    EventKind.PLANNER_FALLBACK: Mark.FALLBACK,
}


def mark_of(event: Event) -> Mark | None:
    """The mark ``event`` is drawn as; ``None`` for one that only moves bars (or the first
    plan)."""
    if event.kind is EventKind.PLAN:
        return Mark.REPLAN if event.data.get("replan") else None
    return _MARKS.get(event.kind)


def _note(event: Event) -> str:
    """What is written beside a mark: a command's gesture, otherwise the event's reason."""
    if event.kind is EventKind.COMMAND:
        return str(event.data.get("gesture", ""))
    if event.kind is EventKind.PRECONDITION:
        return "precondition unmet"
    return str(event.data.get("reason", ""))


def _robots(event: Event) -> tuple[Agent, ...]:
    """The robots a stop or resume names (``agents``), () for every robot."""
    names = event.data.get("agents") or ()
    return tuple(Agent(a) for a in names if isinstance(a, str))


def run_chart(events: Sequence[Event]) -> RunChart:
    """Fold a run's events (in order) into its attempts, marks and robot stops.

    A dispatch opens an attempt; ``task-done``, ``interrupted`` or ``task-failed`` closes it.
    A mark of the lanes (a step failed, an attempt failed or was interrupted) is drawn on the
    lanes of the attempt it happened in; commands, stops and replans on their rows. An attempt
    or a stop still open at the end is closed at the last event's time.
    """
    open_: dict[str, tuple[Mode, float]] = {}
    attempts: list[Attempt] = []
    markers: list[Marker] = []
    stops: list[tuple[float, float, tuple[Agent, ...]]] = []
    # since when each stop stands: keyed by the robots it names (() for every robot)
    stopped: dict[tuple[Agent, ...], float] = {}
    end = max((e.time for e in events), default=0.0)
    for e in events:
        mark = mark_of(e)
        if mark is not None and MARK_STYLES[mark].row is not Row.LANE:
            markers.append(Marker(e.time, mark, _note(e)))
        elif mark is not None and e.task in open_:
            markers.append(Marker(e.time, mark, _note(e), open_[e.task][0]))
        if e.kind is EventKind.DISPATCH and e.task is not None:
            open_[e.task] = (Mode(e.data["mode"]), e.time)
        elif e.kind in (EventKind.TASK_DONE, EventKind.INTERRUPTED, EventKind.TASK_FAILED):
            if e.task in open_:
                mode, start = open_.pop(e.task)
                attempts.append(Attempt(e.task, mode, start, e.time, mark))
        elif e.kind is EventKind.STOP:
            stopped.setdefault(_robots(e), e.time)
        elif e.kind is EventKind.RESUME:
            # a resume of every robot ends every stop; one naming robots, theirs
            named = _robots(e)
            for key in [k for k in stopped if not named or k == named]:
                stops.append((stopped.pop(key), e.time, key))
    attempts += [Attempt(task, mode, start, end) for task, (mode, start) in open_.items()]
    stops += [(since, end, key) for key, since in stopped.items()]
    attempts.sort(key=lambda a: a.start)
    return RunChart(tuple(attempts), tuple(markers), tuple(stops))
