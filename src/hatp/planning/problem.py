"""The scheduling problem that every solver works on.

A :class:`SchedulingProblem` is the plan DAG of Alg. 1 reduced to numbers: tasks (nodes) with their
allowed modes and per-mode duration and effort, precedence arcs, and the sequence-dependent
transition efforts per agent (the weighted arcs of Fig. 5). It carries the execution state that
matters for replanning (when each agent becomes free, which task each agent did last), so solvers
need nothing else. The model layer builds it (:mod:`hatp.planning.dag`); benchmarks build it from
published instances.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

# re-exported: Agent and Mode lived here before hatp.common
from hatp.common import DEFAULT_CREW, Crew
from hatp.common import Agent as Agent
from hatp.common import Mode as Mode

if TYPE_CHECKING:
    import networkx as nx


@dataclass(frozen=True)
class ModeOption:
    """One way of executing a task.

    Attributes:
        mode: Who executes it.
        duration: Seconds.
        effort: Effort on the cell's common scale (the arc weight ``w_{i,j}`` of Eq. 1).
    """

    mode: Mode
    duration: float
    effort: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration >= 0):
            raise ValueError(f"duration must be finite and >= 0, got {self.duration}")
        if not math.isfinite(self.effort):
            raise ValueError(f"effort must be finite, got {self.effort}")


@dataclass(frozen=True)
class TaskNode:
    """A node of the plan DAG.

    Attributes:
        name: Unique task name (``transport(ply1)``).
        options: The allowed modes, at most one option per mode.
        release: Earliest start time (seconds), e.g. the end of a running predecessor.
    """

    name: str
    options: tuple[ModeOption, ...]
    release: float = 0.0

    def __post_init__(self) -> None:
        if not self.options:
            raise ValueError(f"task {self.name!r} has no allowed mode")
        modes = [o.mode for o in self.options]
        if len(set(modes)) != len(modes):
            raise ValueError(f"task {self.name!r} lists a mode twice")

    def option(self, mode: Mode) -> ModeOption:
        """The option for ``mode``; raises KeyError when the mode is not allowed."""
        for o in self.options:
            if o.mode is mode:
                return o
        raise KeyError(f"task {self.name!r} does not allow mode {mode.value}")

    @property
    def modes(self) -> tuple[Mode, ...]:
        """The allowed modes."""
        return tuple(o.mode for o in self.options)


INITIAL = -1
"""Index standing for "the agent's position before the first task" in transition keys."""


@dataclass(frozen=True)
class SchedulingProblem:
    """Tasks, precedence and transition efforts: what a solver needs.

    Attributes:
        tasks: The nodes; a task is referred to by its index in this tuple.
        precedence: Arcs ``(i, j)``: task ``i`` must end before task ``j`` starts.
        transitions: Effort an agent spends when it does task ``j`` right after task ``i`` in its
            own lane, keyed ``(agent, i, j)``; ``i == INITIAL`` for its first task. Missing keys
            cost 0. It is a cost for every agent: added to Eq. (1), the robot's too.
        agent_ready: Time (seconds) at which each agent becomes free; missing agents: ``start``.
        start: Time the plan starts (the current time when replanning).
        name: A label for reports.
        crew: The cell's agents and their kinds (default: the paper's ``human`` and ``robot``);
            every option's team and every transition's agent is one of them.
    """

    tasks: tuple[TaskNode, ...]
    precedence: tuple[tuple[int, int], ...] = ()
    transitions: Mapping[tuple[Agent, int, int], float] = field(default_factory=dict)
    agent_ready: Mapping[Agent, float] = field(default_factory=dict)
    start: float = 0.0
    name: str = "problem"
    crew: Crew = DEFAULT_CREW

    def __post_init__(self) -> None:
        names = [t.name for t in self.tasks]
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ValueError(f"duplicate task names: {', '.join(dup)}")
        n = len(self.tasks)
        for i, j in self.precedence:
            if not (0 <= i < n and 0 <= j < n) or i == j:
                raise ValueError(f"bad precedence arc ({i}, {j}) for {n} tasks")
        for agent, i, j in self.transitions:
            if not (INITIAL <= i < n and 0 <= j < n) or agent not in self.crew:
                raise ValueError(f"bad transition key ({agent}, {i}, {j})")
        for t in self.tasks:
            for o in t.options:
                for a in o.mode.agents:
                    if a not in self.crew:
                        raise ValueError(
                            f"task {t.name!r}: mode {o.mode.value!r} names {a!r}, not in "
                            f"the crew ({', '.join(self.crew)})"
                        )
        if not self._acyclic():
            cycle = self.find_cycle()
            raise ValueError("precedence cycle: " + " -> ".join(self.tasks[k].name for k in cycle))

    def _acyclic(self) -> bool:
        # Kahn's algorithm: cheap enough to run on every replan (networkx only to name a cycle).
        n = len(self.tasks)
        indeg = [0] * n
        succ: list[list[int]] = [[] for _ in range(n)]
        for i, j in set(self.precedence):
            succ[i].append(j)
            indeg[j] += 1
        stack = [k for k in range(n) if indeg[k] == 0]
        seen = 0
        while stack:
            k = stack.pop()
            seen += 1
            for j in succ[k]:
                indeg[j] -= 1
                if indeg[j] == 0:
                    stack.append(j)
        return seen == n

    def __len__(self) -> int:
        return len(self.tasks)

    @cached_property
    def index(self) -> Mapping[str, int]:
        """Task name -> index."""
        return {t.name: k for k, t in enumerate(self.tasks)}

    @cached_property
    def predecessors(self) -> tuple[tuple[int, ...], ...]:
        """Direct predecessors of each task (deduplicated, sorted)."""
        preds: list[set[int]] = [set() for _ in self.tasks]
        for i, j in self.precedence:
            preds[j].add(i)
        return tuple(tuple(sorted(p)) for p in preds)

    @cached_property
    def successors(self) -> tuple[tuple[int, ...], ...]:
        """Direct successors of each task (deduplicated, sorted)."""
        succs: list[set[int]] = [set() for _ in self.tasks]
        for i, j in self.precedence:
            succs[i].add(j)
        return tuple(tuple(sorted(s)) for s in succs)

    def ready_time(self, agent: Agent) -> float:
        """When ``agent`` can start its first task."""
        return max(self.start, self.agent_ready.get(agent, self.start))

    def transition(self, agent: Agent, before: int, after: int) -> float:
        """Transition effort for ``agent`` doing ``after`` right after ``before`` (or INITIAL)."""
        return self.transitions.get((agent, before, after), 0.0)

    def graph(self) -> nx.DiGraph:
        """The DAG as a networkx graph: nodes are task names with their options."""
        import networkx as nx  # deferred: keeps `import hatp` light

        g = nx.DiGraph(name=self.name)
        for t in self.tasks:
            g.add_node(t.name, options=t.options, release=t.release)
        for i, j in self.precedence:
            g.add_edge(self.tasks[i].name, self.tasks[j].name)
        return g

    def find_cycle(self) -> list[int]:
        """Indices of the tasks on one precedence cycle, in order; empty when acyclic."""
        import networkx as nx  # deferred: keeps `import hatp` light

        g = nx.DiGraph()
        g.add_nodes_from(range(len(self.tasks)))
        g.add_edges_from(self.precedence)
        try:
            edges = nx.find_cycle(g)
        except nx.NetworkXNoCycle:
            return []
        return [int(u) for u, _ in edges] + [int(edges[0][0])]

    def topological_order(self) -> list[int]:
        """One topological order (lexicographically smallest index first)."""
        import networkx as nx  # deferred: keeps `import hatp` light

        g = nx.DiGraph()
        g.add_nodes_from(range(len(self.tasks)))
        g.add_edges_from(self.precedence)
        return [int(k) for k in nx.lexicographical_topological_sort(g)]


def make_problem(
    tasks: Sequence[TaskNode],
    precedence: Sequence[tuple[str, str]] = (),
    transitions: Mapping[tuple[Agent, str | None, str], float] | None = None,
    **kwargs: object,
) -> SchedulingProblem:
    """Build a problem from task names instead of indices (``None`` = initial position).

    Args:
        tasks: The task nodes.
        precedence: ``(before, after)`` pairs of task names.
        transitions: ``(agent, before or None, after) -> effort``.
        **kwargs: Passed to :class:`SchedulingProblem` (``agent_ready``, ``start``, ``name``).
    """
    idx = {t.name: k for k, t in enumerate(tasks)}
    arcs = tuple((idx[a], idx[b]) for a, b in precedence)
    trans = {
        (agent, INITIAL if a is None else idx[a], idx[b]): w
        for (agent, a, b), w in (transitions or {}).items()
    }
    return SchedulingProblem(tuple(tasks), arcs, trans, **kwargs)  # type: ignore[arg-type]
