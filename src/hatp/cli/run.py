"""``hatp run``: the simulated cell end to end, with a live view and a summary."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from pathlib import Path

from rich.console import Console, Group
from rich.live import Live
from rich.panel import Panel
from rich.table import Table

from hatp.execution.central import RunResult
from hatp.execution.commands import Scenario, load_scenario, random_scenario
from hatp.execution.events import Event, EventKind
from hatp.execution.runner import RunConfig, run_cell
from hatp.execution.sim import Faults
from hatp.model.cell import Cell, load_cell
from hatp.model.gestures import CommandKind
from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.problem import Agent
from hatp.planning.solvers.registry import get_solver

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
    """The two lanes, current actions, recent events and replans."""

    def __init__(self) -> None:
        self.current: dict[Agent, str] = {}
        self.recent: deque[Event] = deque(maxlen=14)
        self.replans: list[float] = []
        self.time = 0.0

    def update(self, event: Event) -> None:
        """Take one event into the view."""
        self.time = event.time
        if event.kind is EventKind.DISPATCH and event.task:
            for a in Agent:
                if a.value in event.data.get("mode", "") or event.data.get("mode") == "both":
                    self.current[a] = event.task
        elif event.kind in (EventKind.TASK_DONE, EventKind.INTERRUPTED, EventKind.TASK_FAILED):
            for a in Agent:
                if self.current.get(a) == event.task:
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
        for a in Agent:
            lanes.add_row(a.value, self.current.get(a, "-"))
        log = "\n".join(
            f"[{_STYLE.get(e.kind, '')}]{e.describe()}[/]" if e.kind in _STYLE else e.describe()
            for e in self.recent
        )
        plans = ", ".join(f"{ms:.2f}" for ms in self.replans[-8:])
        return Group(lanes, Panel(log or "-", title="events"), f"plans (ms): {plans}\n")


def summary(console: Console, result: RunResult, gantt: Path | None) -> None:
    """Print the end-of-run summary and draw planned against executed."""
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
    if ms:
        t.add_row("first plan (ms)", f"{ms[0]:.2f}")
    if len(ms) > 1:
        rest = sorted(ms[1:])
        t.add_row("replan median (ms)", f"{rest[len(rest) // 2]:.2f}")
    t.add_row("dispatches with unmet preconditions", str(result.unmet_dispatches))
    console.print(t)
    if gantt is not None and result.first_plan is not None:
        from hatp.planning.gantt import draw_gantt

        draw_gantt(
            [("planned", result.first_plan), ("executed", result.executed)],
            gantt,
            title="first plan against execution",
        )
        console.print(f"Gantt chart (planned against executed): {gantt}")


def gestures_from_skeletons(
    path: Path, model_path: Path | None, known: set[str]
) -> tuple[tuple[float, str], ...]:
    """Recognise the gestures of a recorded skeleton stream: ``(time, label)`` for every event
    whose label the cell's ``gestures.yaml`` knows (the stream's clock is the cell's)."""
    from hatp.recognition.model import DRAPING_MODEL, GestureModel
    from hatp.recognition.stream import StreamingRecogniser, load_recording

    model = GestureModel.load(model_path or DRAPING_MODEL)
    recording = load_recording(path)
    events = StreamingRecogniser(model).run(recording.frames())
    return tuple((e.time, e.label) for e in events if e.label in known)


@dataclass(frozen=True)
class RunOptions:
    """What ``hatp run`` was asked for (the command line, parsed)."""

    seed: int = 0
    faults: str = ""
    commands: Path | None = None
    random_commands: int = 0
    realtime: bool = False
    speed: float = 1.0
    journal: Path | None = None
    resume: bool = False
    solver: str = "auto"
    objective: ObjectiveKind = ObjectiveKind.LEXICOGRAPHIC
    time_limit: float = 2.0

    def config(self, cell: Cell, gestures: tuple[tuple[float, str], ...] = ()) -> RunConfig:
        """The run configuration for ``cell``: scenario file plus seeded random commands."""
        scenario = load_scenario(self.commands, set(cell.gestures)) if self.commands else Scenario()
        if self.random_commands:
            labels = [g for g, c in cell.gestures.items() if c.kind is not CommandKind.IGNORE]
            extra = random_scenario(self.seed, labels, self.random_commands)
            scenario = Scenario(scenario.commands + extra.commands, scenario.faults)
        return RunConfig(
            get_solver(self.solver),
            Objective(self.objective),
            self.time_limit,
            self.seed,
            Faults.parse(self.faults),
            scenario,
            gestures,
            self.realtime,
            self.speed,
            self.journal,
            self.resume,
        )


def run(
    console: Console,
    cell_dir: Path,
    options: RunOptions,
    *,
    gantt: Path | None,
    live: bool,
    skeletons: Path | None = None,
    model: Path | None = None,
) -> RunResult:
    """Run the cell and print the summary; returns the result."""
    cell = load_cell(cell_dir)
    gestures: tuple[tuple[float, str], ...] = ()
    if skeletons is not None:
        gestures = gestures_from_skeletons(skeletons, model, set(cell.gestures))
        console.print(
            f"{len(gestures)} gestures recognised in {skeletons}: "
            + ", ".join(f"{label}@{t:.1f}s" for t, label in gestures)
        )
    config = options.config(cell, gestures)
    view = LiveView()
    if live:
        with Live(view.render(), console=console, refresh_per_second=8, transient=False) as screen:

            def listener(event: Event) -> None:
                view.update(event)
                screen.update(view.render())

            result = run_cell(cell, config, listener)
    else:
        result = run_cell(cell, config, None)
    summary(console, result, gantt)
    return result
