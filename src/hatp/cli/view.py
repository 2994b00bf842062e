"""What a run shows on the terminal: the live view, one line per event, the summary. Shared by
``hatp run`` and ``hatp up``; imported inside their commands (it loads the execution part)."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path

from rich.console import Console, Group
from rich.live import Live
from rich.panel import Panel
from rich.table import Table

from hatp.cli.common import output
from hatp.common import Crew
from hatp.execution.central import RunResult
from hatp.execution.eventlog import format_event
from hatp.execution.events import Event, EventKind
from hatp.planning.problem import Agent, Mode

_STYLE = {
    EventKind.PLAN: "bold cyan",
    EventKind.FAILURE: "red",
    EventKind.TASK_FAILED: "bold red",
    EventKind.PRECONDITION: "yellow",
    EventKind.RECOVERY: "magenta",
    EventKind.COMMAND: "bold green",
    EventKind.INTERRUPTED: "yellow",
    EventKind.GOAL: "bold green",
    EventKind.SAFE_STOP: "bold red",
}


class LiveView:
    """The lanes (one per agent of ``agents``), current actions, recent events and replans."""

    def __init__(self, agents: Sequence[Agent] = (Agent.HUMAN, Agent.ROBOT)) -> None:
        self.agents = tuple(agents)
        self.current: dict[Agent, str] = {}
        self.recent: deque[Event] = deque(maxlen=14)
        self.replans: list[float] = []
        self.time = 0.0

    def update(self, event: Event) -> None:
        """Take one event into the view."""
        self.time = event.time
        if event.kind is EventKind.DISPATCH and event.task:
            for a in Mode(str(event.data.get("mode", "robot"))).agents:
                self.current[a] = event.task
        elif event.kind in (EventKind.TASK_DONE, EventKind.INTERRUPTED, EventKind.TASK_FAILED):
            for a in [a for a, task in self.current.items() if task == event.task]:
                self.current.pop(a)
        if event.kind is EventKind.PLAN:
            self.replans.append(float(event.data.get("planning_ms", 0.0)))
        if event.kind not in (EventKind.STEP, EventKind.SENSOR):
            self.recent.append(event)

    def render(self) -> Group:
        """The current picture."""
        lanes = Table(title=f"t = {self.time:.1f} s", title_justify="left", expand=True)
        lanes.add_column("lane")
        lanes.add_column("current action")
        for a in [*self.agents, *sorted(set(self.current) - set(self.agents))]:
            lanes.add_row(a.value, self.current.get(a, "-"))
        log = "\n".join(
            f"[{_STYLE.get(e.kind, '')}]{e.describe()}[/]" if e.kind in _STYLE else e.describe()
            for e in self.recent
        )
        plans = ", ".join(f"{ms:.2f}" for ms in self.replans[-8:])
        return Group(lanes, Panel(log or "-", title="events"), f"plans (ms): {plans}\n")


def event_lines(console: Console) -> Callable[[Event], None]:
    """A listener that prints every event as one line (:func:`format_event`)."""

    def listener(event: Event) -> None:
        console.print(format_event(event), markup=False, highlight=False, soft_wrap=True)

    return listener


def showing(
    console: Console,
    live: bool,
    log: bool,
    run: Callable[[Callable[[Event], None]], RunResult],
    agents: Sequence[Agent] = (Agent.HUMAN, Agent.ROBOT),
) -> RunResult:
    """``run(listener)`` shown as asked: every event as a line with ``log`` or off a terminal
    (a pipe, a CI log), else the live view on a terminal with ``live``, else nothing until the
    summary."""
    if log or not console.is_terminal:
        return run(event_lines(console))
    if not live:
        return run(lambda _event: None)
    view = LiveView(agents)
    with Live(view.render(), console=console, refresh_per_second=8, transient=False) as screen:

        def listener(event: Event) -> None:
            view.update(event)
            screen.update(view.render())

        return run(listener)


def summary(
    console: Console, result: RunResult, gantt: Path | None, crew: Crew | None = None
) -> None:
    """Print the end-of-run summary and draw planned against executed (one lane per agent of
    ``crew``, the cell's)."""
    t = Table(title="Summary", title_justify="left")
    t.add_column("figure")
    t.add_column("value", justify="right")
    ms = result.planning_ms
    t.add_row("outcome", "goal reached" if result.reached_goal else f"safe stop: {result.reason}")
    t.add_row("makespan (s)", f"{result.makespan:.1f}")
    t.add_row("human effort (done work)", f"{result.human_effort:.2f}")
    t.add_row("plans (first + replans)", f"1 + {max(0, len(ms) - 1)}")
    t.add_row("recoveries", str(result.count(EventKind.RECOVERY)))
    t.add_row(
        "failures", str(result.count(EventKind.FAILURE) + result.count(EventKind.PRECONDITION))
    )
    t.add_row("operator commands", str(result.count(EventKind.COMMAND)))
    held = (result.coalesced_commands, result.rate_limited_commands, result.skipped_interruptions)
    if any(held):
        t.add_row(
            "commands merged / rate-limited / robot not re-stopped", " / ".join(map(str, held))
        )
    if result.planned_by[:1] == ["given"]:
        t.add_row("first plan", "given (--plan), validated")
    elif ms:
        t.add_row("first plan (ms)", f"{ms[0]:.2f}")
    if len(ms) > 1:
        rest = sorted(ms[1:])
        t.add_row("replan median (ms)", f"{rest[len(rest) // 2]:.2f}")
    t.add_row("dispatches with unmet preconditions", str(result.unmet_dispatches))
    console.print(t)
    if gantt is not None and result.first_plan is not None:
        from hatp.execution.timeline import run_chart
        from hatp.planning.gantt import draw_gantt

        draw_gantt(
            [("planned", result.first_plan)],
            output(gantt),
            title="first plan against execution",
            run=("executed", run_chart(result.events)),
            crew=crew,
        )
        console.print(f"Gantt chart (planned against executed): {gantt}")
