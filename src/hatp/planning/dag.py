"""buildDAG of Alg. 1: from a cell to the :class:`SchedulingProblem` the solvers work on.

Nodes are the process tasks with their allowed modes and per-mode costs. Arcs are the process
precedence plus the causal links that the PDDL preconditions and effects imply:

- *support*: a task needs a fact the initial state lacks and exactly one task adds it;
- *threat*: a task needs a fact of the initial state that exactly one other task deletes, so it
  runs first;
- *interference*: two tasks left unordered would break each other if they overlapped (one deletes
  what the other needs or adds); they are ordered as the process lists them.

The DAG is built once per cell (:class:`PlanDAG`) and reused for every replan.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from hatp.model.actions import Cost
from hatp.model.cell import Cell, GroundAction
from hatp.model.conditions import Atom, atom_str, literals, required_atoms
from hatp.planning.problem import (
    INITIAL,
    Agent,
    Mode,
    ModeOption,
    SchedulingProblem,
    TaskNode,
)

if TYPE_CHECKING:
    import networkx as nx


@dataclass(frozen=True)
class Arc:
    """A precedence arc of the plan DAG and why it is there."""

    before: str
    after: str
    reason: str


def _touches(action: GroundAction) -> frozenset[Atom]:
    """Atoms the action reads or writes positively."""
    return frozenset(lit.atom for lit in literals(action.pre)) | action.add


def interferes(a: GroundAction, b: GroundAction) -> bool:
    """Whether ``a`` and ``b`` break each other when they overlap in time."""
    return bool(a.delete & _touches(b)) or bool(b.delete & _touches(a))


def causal_arcs(cell: Cell, actions: Mapping[str, GroundAction]) -> list[Arc]:
    """Support and threat arcs among ``actions`` (name -> ground action)."""
    adders: dict[Atom, list[str]] = {}
    deleters: dict[Atom, list[str]] = {}
    for name, a in actions.items():
        for atom in a.add:
            adders.setdefault(atom, []).append(name)
        for atom in a.delete:
            deleters.setdefault(atom, []).append(name)
    arcs: list[Arc] = []
    for name, a in actions.items():
        for atom in sorted(required_atoms(a.pre)):
            if atom in cell.init:
                ds = [d for d in deleters.get(atom, []) if d != name]
                if len(ds) == 1 and not adders.get(atom):
                    arcs.append(Arc(name, ds[0], f"threat: {ds[0]} deletes {atom_str(atom)}"))
            else:
                sup = [s for s in adders.get(atom, []) if s != name]
                if len(sup) == 1:
                    arcs.append(Arc(sup[0], name, f"support: {atom_str(atom)}"))
    return arcs


def _options(costs: Mapping[Mode, Cost]) -> tuple[ModeOption, ...]:
    """A task's options from its per-mode costs."""
    return tuple(ModeOption(m, c.duration, c.effort) for m, c in costs.items())


def _reach(adjacent: Sequence[set[int]], start: int) -> set[int]:
    """Every node reachable from ``start`` along ``adjacent`` (``start`` excluded, unless on
    a cycle): its ancestors along predecessor sets, its descendants along successor sets."""
    seen: set[int] = set()
    todo = list(adjacent[start])
    while todo:
        k = todo.pop()
        if k not in seen:
            seen.add(k)
            todo.extend(adjacent[k])
    return seen


class PlanDAG:
    """The plan DAG of a cell, built once; :meth:`problem` cuts it to the work left.

    Args:
        cell: A loaded cell.
    """

    def __init__(self, cell: Cell) -> None:
        self.cell = cell
        actions = {n: t.action for n, t in cell.tasks.items()}
        arcs = [Arc(a, b, "process") for a, b in cell.precedence]
        arcs += causal_arcs(cell, actions)
        import networkx as nx  # deferred: keeps `import hatp` light

        g = nx.DiGraph()
        g.add_nodes_from(cell.tasks)
        for arc in arcs:
            if not g.has_edge(arc.before, arc.after):
                g.add_edge(arc.before, arc.after, reason=arc.reason)
        order = list(cell.tasks)
        closure = nx.transitive_closure_dag(g)
        for i, x in enumerate(order):
            for y in order[i + 1 :]:
                if closure.has_edge(x, y) or closure.has_edge(y, x):
                    continue
                if interferes(actions[x], actions[y]):
                    g.add_edge(x, y, reason="interference")
                    closure = nx.transitive_closure_dag(g)
        self.graph: nx.DiGraph = g
        """Task names with arcs carrying ``reason``."""
        self._options: dict[str, tuple[ModeOption, ...]] = {}
        """Each process task's options, built on first use and shared by every replan."""

    @property
    def arcs(self) -> list[Arc]:
        """All arcs with their reasons."""
        return [Arc(u, v, d["reason"]) for u, v, d in self.graph.edges(data=True)]

    def problem(
        self,
        *,
        done: Iterable[str] = (),
        running: Mapping[str, tuple[Mode, float]] | None = None,
        now: float = 0.0,
        last_task: Mapping[Agent, str] | None = None,
        extra: Mapping[str, GroundAction] | None = None,
        first: str | Sequence[str] | None = None,
        modes: Mapping[str, Iterable[Mode]] | None = None,
        last: Iterable[str] = (),
        residual: Mapping[str, GroundAction] | None = None,
        name: str | None = None,
    ) -> SchedulingProblem:
        """The scheduling problem of the work not yet done.

        Args:
            done: Finished tasks (left out).
            running: Task -> (mode, expected end) of tasks being executed: left out, but their
                agents are busy and their successors wait until the end.
            now: The current time; nothing starts earlier.
            last_task: The task each agent did last (for transition efforts).
            extra: Actions to insert that the process lacks (a requested TakePicture).
            first: A task (process or extra) that must come before every other task not started
                (but those it needs), or several, each before the ones after it.
            modes: Per task, the modes still possible (e.g. after the robot failed a grasp).
            last: Tasks postponed as far as precedence allows: every other task that does not
                depend on them comes first.
            residual: Partly executed tasks -> what is left of them (their remaining steps and
                costs).
            name: Problem label.

        Raises:
            ValueError: an unknown task name, or a task left with no mode.
        """
        cell = self.cell
        done_set = set(done)
        running = dict(running or {})
        extra = dict(extra or {})
        restrict = {k: set(v) for k, v in (modes or {}).items()}
        firsts = [first] if isinstance(first, str) else list(first or ())
        # A running task may also be an inserted action (a scan the operator asked for): it is
        # neither planned nor in ``extra``, only waited for.
        for n in [*done_set, *restrict, *firsts, *last]:
            if n not in cell.tasks and n not in extra:
                raise ValueError(f"unknown task {n!r}")
        names = [n for n in cell.tasks if n not in done_set and n not in running]
        names += [n for n in extra if n not in cell.tasks]
        index = {n: k for k, n in enumerate(names)}

        release: dict[str, float] = dict.fromkeys(names, now)
        for r, (_, end) in running.items():
            for succ in self.graph.successors(r) if r in self.graph else ():
                if succ in release:
                    release[succ] = max(release[succ], end)
        nodes: list[TaskNode] = []
        for n in names:
            if residual and n in residual:
                opts = _options(residual[n].costs)
            elif n in cell.tasks:
                cached = self._options.get(n)
                if cached is None:
                    cached = self._options[n] = _options(cell.tasks[n].costs)
                opts = cached
            else:
                opts = _options(extra[n].costs)
            allowed = restrict.get(n)
            if allowed is not None:
                opts = tuple(o for o in opts if o.mode in allowed)
            if not opts:
                raise ValueError(f"task {n!r} has no mode left")
            nodes.append(TaskNode(n, opts, release[n]))

        arcs: set[tuple[int, int]] = set()
        for u, v in self.graph.edges():
            if u in index and v in index:
                arcs.add((index[u], index[v]))
        # Inserted actions get their causal links against the remaining tasks.
        if extra:
            actions = {n: cell.tasks[n].action for n in names if n in cell.tasks} | extra
            for arc in causal_arcs(cell, actions):
                if arc.before in index and arc.after in index:
                    arcs.add((index[arc.before], index[arc.after]))
        if firsts or last:
            # Only requests and postponements need the graph (ancestors, descendants).
            preds: list[set[int]] = [set() for _ in names]
            succs: list[set[int]] = [set() for _ in names]
            for i, j in arcs:
                preds[j].add(i)
                succs[i].add(j)
            placed: set[int] = set()
            for name_ in firsts:
                if name_ not in index:
                    continue
                # Before every task not started, except what it needs itself (its ancestors) and the
                # requests placed before it.
                f = index[name_]
                above = _reach(preds, f)
                new_arcs = {
                    (f, j)
                    for j in range(len(names))
                    if j != f and j not in above and j not in placed
                }
                arcs |= new_arcs
                for _, j in new_arcs:
                    preds[j].add(f)
                    succs[f].add(j)
                placed.add(f)
            for p in last:
                if p not in index:
                    continue
                k = index[p]
                below = _reach(succs, k)
                new = {(j, k) for j in range(len(names)) if j != k and j not in below}
                arcs |= new
                for j, _ in new:
                    preds[k].add(j)
                    succs[j].add(k)

        trans: dict[tuple[Agent, int, int], float] = {}
        for (agent, a, b), w in cell.transitions.items():
            if b not in index:
                continue
            if a is None:
                if not last_task or agent not in last_task:
                    trans[(agent, INITIAL, index[b])] = w
            elif a in index:
                trans[(agent, index[a], index[b])] = w
            elif last_task and last_task.get(agent) == a:
                trans[(agent, INITIAL, index[b])] = w
        ready = {
            a: max([now] + [end for _, (m, end) in running.items() if a in m.agents])
            for a in cell.crew
        }
        return SchedulingProblem(
            tuple(nodes),
            tuple(sorted(arcs)),
            trans,
            ready,
            now,
            name or cell.name,
            cell.crew,
        )
