"""Plans: a schedule with one lane per agent, its cost terms and the solver's proof status.

The JSON format (version 1), read and written by hatp::

    {
      "format": "hatp-plan", "version": 1,
      "objective": {"kind": "effort", "effort_weight": 1.0, "makespan_weight": 1.0},
      "tasks": [{"task": "transport(ply1)", "mode": "robot", "agents": ["robot"],
                 "start": 0.0, "end": 31.0}, ...],
      "cost": -12.0, "terms": {"effort": ..., "human_effort": ..., "makespan": ...},
      "status": "optimal", "bound": -12.0, "gap": 0.0, "solver": "exact", "solve_time": 0.0004
    }

``tasks`` is the only required key: a hand-written plan may give just that. ``mode`` may be left
out when ``agents`` is given (``["human", "robot"]`` = both; a cell declaring agents ``operator``
and ``ur10`` writes ``"mode": "operator+ur10", "agents": ["operator", "ur10"]``). A sequential
plan is the special case where no two tasks overlap.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hatp.errors import Issue, ModelError
from hatp.model.yamlio import read_text
from hatp.planning.objective import CostTerms, Objective, ObjectiveKind
from hatp.planning.problem import Agent, Mode, SchedulingProblem

if TYPE_CHECKING:
    import networkx as nx


class ProofStatus(StrEnum):
    """What the solver proved about a plan."""

    OPTIMAL = "optimal"
    """No plan has a lower cost (gap 0)."""
    FEASIBLE = "feasible"
    """A valid plan with a proven lower bound; ``gap`` says how far from optimal at most."""
    HEURISTIC = "heuristic"
    """A valid plan with no optimality claim."""


@dataclass(frozen=True)
class PlannedTask:
    """One task of a plan.

    Attributes:
        task: Task name.
        mode: Who executes it.
        start: Start time, seconds.
        end: End time, seconds.
    """

    task: str
    mode: Mode
    start: float
    end: float

    @property
    def agents(self) -> tuple[Agent, ...]:
        """The agents the task occupies."""
        return self.mode.agents

    @property
    def duration(self) -> float:
        """``end - start``."""
        return self.end - self.start


@dataclass(frozen=True)
class Plan:
    """A schedule with its cost and proof status.

    Attributes:
        tasks: The planned tasks, ordered by start time (then end time, then as given).
        objective: What was minimised.
        terms: The cost terms (None for a plan read without them).
        status: Proof status.
        bound: Proven lower bound on the cost, when known.
        solver: Name of the solver that produced it.
        solve_time: Wall-clock seconds the solver took.
        info: Solver-specific figures (nodes expanded, ...).
    """

    tasks: tuple[PlannedTask, ...]
    objective: Objective = field(default_factory=Objective)
    terms: CostTerms | None = None
    status: ProofStatus = ProofStatus.HEURISTIC
    bound: float | None = None
    solver: str = ""
    solve_time: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # Stable: tasks with the same start and end (zero-duration ones at one instant) keep the
        # given order, the lane order that :func:`cost_terms` then charges transitions along.
        object.__setattr__(self, "tasks", tuple(sorted(self.tasks, key=lambda t: (t.start, t.end))))

    @property
    def cost(self) -> float | None:
        """The objective's value (for lexicographic: the effort), or None without terms."""
        return None if self.terms is None else self.objective.value(self.terms)

    @property
    def gap(self) -> float | None:
        """Relative gap ``(cost - bound) / max(|cost|, 1e-9)``; 0 when optimal."""
        if self.status is ProofStatus.OPTIMAL:
            return 0.0
        cost = self.cost
        if cost is None or self.bound is None:
            return None
        return max(0.0, (cost - self.bound) / max(abs(cost), 1e-9))

    @property
    def makespan(self) -> float:
        """End of the last task (the plan's start when empty)."""
        return max((t.end for t in self.tasks), default=0.0)

    @property
    def agents(self) -> tuple[Agent, ...]:
        """The agents the plan's tasks occupy, sorted by name."""
        return tuple(sorted({a for t in self.tasks for a in t.agents}))

    def lane(self, agent: Agent) -> list[PlannedTask]:
        """The tasks ``agent`` takes part in, by start time."""
        return [t for t in self.tasks if agent in t.agents]

    def entry(self, task: str) -> PlannedTask:
        """The entry of ``task``; KeyError when absent."""
        for t in self.tasks:
            if t.task == task:
                return t
        raise KeyError(task)

    def with_timing(self, solver: str, solve_time: float) -> Plan:
        """A copy stamped with the solver's name and time."""
        return replace(self, solver=solver, solve_time=solve_time)

    def to_graph(self) -> nx.DiGraph:
        """The plan as a networkx graph: nodes are tasks (mode, start, end); an edge joins
        consecutive tasks of each lane (attribute ``agent``)."""
        import networkx as nx  # deferred: keeps `import hatp` light

        g = nx.DiGraph()
        for t in self.tasks:
            g.add_node(t.task, mode=t.mode.value, start=t.start, end=t.end)
        for agent in self.agents:
            lane = self.lane(agent)
            for a, b in itertools.pairwise(lane):
                g.add_edge(a.task, b.task, agent=agent.value)
        return g

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready dictionary of the documented format."""
        return {
            "format": "hatp-plan",
            "version": 1,
            "objective": {
                "kind": self.objective.kind.value,
                "effort_weight": self.objective.effort_weight,
                "makespan_weight": self.objective.makespan_weight,
            },
            "tasks": [
                {
                    "task": t.task,
                    "mode": t.mode.value,
                    "agents": [a.value for a in t.agents],
                    "start": t.start,
                    "end": t.end,
                }
                for t in self.tasks
            ],
            "cost": self.cost,
            "terms": None if self.terms is None else self.terms.as_dict(),
            "status": self.status.value,
            "bound": self.bound,
            "gap": self.gap,
            "solver": self.solver,
            "solve_time": self.solve_time,
            "info": self.info,
        }

    def to_json(self, path: Path | str | None = None) -> str:
        """Serialise; writes to ``path`` when given and returns the text."""
        text = json.dumps(self.to_dict(), indent=2)
        if path is not None:
            Path(path).write_text(text + "\n")
        return text

    @classmethod
    def from_dict(cls, data: Any, source: str = "<plan>") -> Plan:
        """Parse the documented format; every problem is a :class:`ModelError` issue."""
        issues: list[Issue] = []
        if not isinstance(data, dict) or not isinstance(data.get("tasks"), list):
            raise ModelError(
                Issue("a plan is an object with a 'tasks' list", source, None, "tasks")
            )
        tasks: list[PlannedTask] = []
        for k, raw in enumerate(data["tasks"]):
            where = f"tasks[{k}]"
            if not isinstance(raw, dict):
                issues.append(Issue("expected an object", source, None, where))
                continue
            name = raw.get("task")
            if not isinstance(name, str) or not name:
                issues.append(Issue("missing task name", source, None, f"{where}.task"))
                continue
            mode = _parse_mode(raw, source, f"{where}", issues)
            start, end = raw.get("start"), raw.get("end")
            if not _is_time(start) or not _is_time(end):
                issues.append(Issue("start and end must be finite numbers", source, None, where))
                continue
            start, end = float(start), float(end)  # type: ignore[arg-type]
            if end < start:
                issues.append(
                    Issue(f"ends ({end}) before it starts ({start})", source, None, where)
                )
                continue
            if mode is not None:
                tasks.append(PlannedTask(name, mode, start, end))
        objective = Objective()
        obj = data.get("objective")
        if isinstance(obj, dict):
            try:
                objective = Objective(
                    ObjectiveKind(obj.get("kind", "effort")),
                    float(obj.get("effort_weight", 1.0)),
                    float(obj.get("makespan_weight", 1.0)),
                )
            except (ValueError, TypeError, OverflowError):
                issues.append(Issue(f"bad objective {obj!r:.80}", source, None, "objective"))
        status = ProofStatus.HEURISTIC
        if "status" in data:
            try:
                status = ProofStatus(data["status"])
            except ValueError:
                issues.append(
                    Issue(f"unknown status {data['status']!r:.80}", source, None, "status")
                )
        solve_time = data.get("solve_time") or 0.0
        if not _is_time(solve_time) or solve_time < 0:
            issues.append(
                Issue(
                    f"must be a finite number of seconds, got {solve_time!r:.80}",
                    source,
                    None,
                    "solve_time",
                )
            )
        if issues:
            raise ModelError(issues)
        terms = None
        if isinstance(data.get("terms"), dict):
            t = data["terms"]
            try:
                terms = CostTerms(
                    float(t["human_effort"]),
                    float(t["robot_effort"]),
                    float(t["joint_effort"]),
                    float(t["makespan"]),
                    float(t.get("human_time", 0.0)),
                    float(t.get("robot_transitions", 0.0)),
                )
            except (KeyError, TypeError, ValueError, OverflowError):
                terms = None
        bound = data.get("bound")
        return cls(
            tasks=tuple(tasks),
            objective=objective,
            terms=terms,
            status=status,
            bound=float(bound) if isinstance(bound, int | float) and _is_time(bound) else None,
            solver=str(data.get("solver", "")),
            solve_time=float(solve_time),
            info=dict(data["info"]) if isinstance(data.get("info"), dict) else {},
        )

    @classmethod
    def from_json(cls, path: Path | str) -> Plan:
        """Read a plan file; a syntax error names the file and line."""
        p = Path(path)
        text = read_text(p, "plan file", MAX_PLAN_BYTES)
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ModelError(Issue(f"invalid JSON: {exc.msg}", p, exc.lineno)) from None
        except RecursionError:
            raise ModelError(Issue("refused: JSON nested too deep for a plan", p)) from None
        except ValueError:
            # The one ValueError json.loads raises besides JSONDecodeError: Python refuses to
            # convert an integer of more than 4300 digits.
            raise ModelError(Issue("invalid number: more than 4300 digits", p)) from None
        return cls.from_dict(data, str(p))


MAX_PLAN_BYTES = 64 * 2**20
"""Largest plan file read (bytes); a plan of 10 000 tasks takes about 1.5 MB."""


def _is_time(x: object) -> bool:
    if isinstance(x, bool) or not isinstance(x, int | float):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:  # an int too large for a float
        return False


def _parse_mode(raw: dict[str, Any], source: str, where: str, issues: list[Issue]) -> Mode | None:
    by_agents: Mode | None = None
    if "agents" in raw:
        agents = raw["agents"]
        try:
            if not isinstance(agents, list) or not all(isinstance(a, str) for a in agents):
                raise ValueError
            by_agents = Mode(agents)
        except ValueError:
            issues.append(
                Issue(
                    f"agents must be a list of agent names (human, robot, ...), got {agents!r:.80}",
                    source,
                    None,
                    f"{where}.agents",
                )
            )
            return None
    if "mode" not in raw:
        if by_agents is None:
            issues.append(Issue("give 'mode' or 'agents' (human, robot)", source, None, where))
        return by_agents
    try:
        if not isinstance(raw["mode"], str):
            raise ValueError
        mode = Mode(raw["mode"])
    except ValueError:
        issues.append(
            Issue(
                f"unknown mode {raw['mode']!r:.80} (human, robot, both, or agents joined by '+')",
                source,
                None,
                where,
            )
        )
        return None
    if by_agents is not None and by_agents != mode:
        issues.append(
            Issue(
                f"mode {mode.value!r} contradicts agents {raw['agents']!r}",
                source,
                None,
                f"{where}.agents",
            )
        )
        return None
    return mode


def decode(
    problem: SchedulingProblem, order: Sequence[int], modes: Sequence[Mode]
) -> list[PlannedTask]:
    """Schedule tasks in ``order`` with ``modes[k]`` for ``order[k]`` (serial generation).

    Each task starts at the latest of its release time, its predecessors' ends and the moments
    its agents finish their previous task in this order: no task is slotted into an earlier gap.
    Sorting any feasible schedule by start time and decoding it gives one no later, so the
    optimum over (order, modes) is the optimum over all schedules. ``order`` may cover a subset
    of tasks when it is closed under predecessors.
    """
    free = {a: problem.ready_time(a) for a in problem.crew}
    t0 = problem.start
    tasks, preds = problem.tasks, problem.predecessors
    end: dict[int, float] = {}
    out: list[PlannedTask] = []
    for k, mode in zip(order, modes, strict=True):
        task = tasks[k]
        duration = task.option(mode).duration
        start = task.release if task.release > t0 else t0
        team = mode.agents
        for a in team:
            if free[a] > start:
                start = free[a]
        for p in preds[k]:
            if end[p] > start:
                start = end[p]
        finish = start + duration
        end[k] = finish
        for a in team:
            free[a] = finish
        out.append(PlannedTask(task.name, mode, start, finish))
    return out


def plans_equal_cost(a: Plan, b: Plan, tol: float = 1e-6) -> bool:
    """True when both plans have terms and the same objective key (within ``tol``)."""
    if a.terms is None or b.terms is None:
        return False
    ka, kb = a.objective.key(a.terms), b.objective.key(b.terms)
    return all(math.isclose(x, y, abs_tol=tol) for x, y in zip(ka, kb, strict=True))
