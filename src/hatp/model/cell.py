"""A cell: domain, action library, process and gestures, grounded once and checked together.

``load_cell(dir)`` reads ``domain.pddl``, ``actions.yaml``, ``process.yaml`` and (optionally)
``gestures.yaml`` and returns a :class:`Cell` whose tasks are ground action instances with their
derived preconditions and net effects.

A cell without ``domain.pddl`` and ``actions.yaml`` is scheduling-only: each task of
``process.yaml`` gives its agents, durations and efforts (``{task: weld-frame, duration: {human:
40, robot: 25}, effort: {human: 6, robot: 1}}``), is a primitive of its own with no precondition
or effects, and precedence alone orders the work (no objects, init or goal).

Every user error in any file is collected and raised as one :class:`~hatp.errors.ModelError`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

from hatp.common import DEFAULT_CREW, Agent, Crew, Mode
from hatp.errors import Issue, ModelError
from hatp.model.actions import (
    ActionLibrary,
    Cost,
    ExecutorBinding,
    PrimitiveSpec,
    read_actions,
)
from hatp.model.conditions import (
    TRUE,
    Atom,
    Cond,
    Lit,
    atom_str,
    conj,
    forbidden_atoms,
    regress,
    required_atoms,
)
from hatp.model.domain import (
    Domain,
    Parameter,
    ground_atom,
    ground_cond,
    read_domain,
    scheduling_domain,
)
from hatp.model.gestures import GestureCommand, load_gestures
from hatp.model.process import AtomSpec, Process, read_process
from hatp.model.refs import ActionRef, task_name
from hatp.model.state import WorldState


@dataclass(frozen=True)
class GroundPrimitive:
    """A primitive applied to objects."""

    name: str
    action: str
    args: tuple[str, ...]
    pre: Cond
    add: frozenset[Atom]
    delete: frozenset[Atom]


@dataclass(frozen=True)
class GroundAction:
    """A primitive or composite applied to objects.

    Attributes:
        name: ``transport(ply1)``.
        action: Action name.
        args: Objects.
        steps: The primitives it runs, in order (a primitive: itself).
        pre: What must hold before it starts (for a composite: regressed through its steps).
        add: Net atoms made true.
        delete: Net atoms made false.
        costs: Per-mode duration and effort.
        composite: Whether it is a composite.
    """

    name: str
    action: str
    args: tuple[str, ...]
    steps: tuple[GroundPrimitive, ...]
    pre: Cond
    add: frozenset[Atom]
    delete: frozenset[Atom]
    costs: Mapping[Mode, Cost]
    composite: bool

    @property
    def modes(self) -> tuple[Mode, ...]:
        """Allowed modes."""
        return tuple(self.costs)


@dataclass(frozen=True)
class Task:
    """A task of the process: a ground action with the process's overrides applied."""

    name: str
    action: GroundAction
    costs: Mapping[Mode, Cost]
    line: int | None = None

    @property
    def modes(self) -> tuple[Mode, ...]:
        """Allowed modes."""
        return tuple(self.costs)


@dataclass
class Cell:
    """Everything hatp knows about one cell.

    Attributes:
        path: The cell directory.
        domain: PDDL domain.
        library: Primitives and composites.
        process: The process file as read.
        objects: Object -> type, the domain's constants included.
        init: Initial world state.
        goal: Goal condition.
        tasks: Task name -> task, in process order.
        precedence: Explicit ``(before, after)`` pairs by task name.
        transitions: ``(agent, from task or None, to task) -> effort``.
        gestures: Gesture label -> command.
    """

    path: Path
    domain: Domain
    library: ActionLibrary
    process: Process
    objects: Mapping[str, str]
    init: WorldState
    goal: Cond
    tasks: Mapping[str, Task]
    precedence: tuple[tuple[str, str], ...]
    transitions: Mapping[tuple[Agent, str | None, str], float]
    gestures: Mapping[str, GestureCommand] = field(default_factory=dict)
    _cache: dict[tuple[str, tuple[str, ...]], GroundAction] = field(
        default_factory=dict, repr=False
    )

    @property
    def name(self) -> str:
        """The process name."""
        return self.process.name

    @property
    def crew(self) -> Crew:
        """The cell's agents (its action library's ``agents:``)."""
        return self.library.crew

    @property
    def modes(self) -> tuple[Mode, ...]:
        """Every agent alone and every team an action allows, in the crew's order."""
        teams = {Mode([a]) for a in self.crew}
        teams |= {m for p in self.library.primitives.values() for m in p.costs}
        return tuple(sorted(teams, key=self.crew.team_order))

    def ground(self, ref: ActionRef) -> GroundAction:
        """Ground a primitive or composite on objects (cached).

        Raises:
            ModelError: unknown action or object, wrong arity or type, steps that cannot run.
        """
        key = (ref.action, ref.args)
        if key not in self._cache:
            issues: list[Issue] = []
            g = _ground(self.library, self.objects, ref, issues, str(ref), None)
            if g is None or issues:
                raise ModelError(issues or [Issue(f"cannot ground {ref}")])
            self._cache[key] = g
        return self._cache[key]

    def ground_primitive(self, ref: ActionRef) -> GroundPrimitive:
        """Ground one primitive (e.g. a recovery step)."""
        action = self.ground(ref)
        if action.composite:
            raise ModelError(Issue(f"{ref.action} is a composite, expected a primitive"))
        return action.steps[0]


def _type_ok(domain: Domain, objects: Mapping[str, str], obj: str, typ: str) -> str | None:
    """None when ``obj`` fits ``typ``, else the reason."""
    if obj not in objects:
        return f"unknown object {obj!r}"
    if not domain.is_subtype(objects[obj], typ):
        return f"object {obj} has type {objects[obj]}, expected {typ}"
    return None


def _bind_args(
    domain: Domain,
    objects: Mapping[str, str],
    params: tuple[Parameter, ...],
    ref: ActionRef,
    issues: list[Issue],
    where: str,
    line: int | None,
) -> dict[str, str] | None:
    """Parameter -> object for ``ref``; None (with the issues recorded) on a wrong arity,
    an unknown object or a wrong type."""
    if len(params) != len(ref.args):
        issues.append(
            Issue(
                f"{ref.action} takes {len(params)} arguments, got {len(ref.args)}",
                None,
                line,
                where,
            )
        )
        return None
    bad = [
        reason
        for p, a in zip(params, ref.args, strict=True)
        if (reason := _type_ok(domain, objects, a, p.type))
    ]
    if bad:
        issues.extend(Issue(f"{ref}: {b}", None, line, where) for b in bad)
        return None
    return {p.name: a for p, a in zip(params, ref.args, strict=True)}


def _ground_primitive(
    lib: ActionLibrary,
    objects: Mapping[str, str],
    ref: ActionRef,
    issues: list[Issue],
    where: str,
    line: int | None,
) -> GroundPrimitive | None:
    schema = lib.domain.actions.get(ref.action)
    if schema is None:
        issues.append(Issue(f"unknown primitive {ref.action!r}", lib.path, line, where))
        return None
    binding = _bind_args(lib.domain, objects, schema.parameters, ref, issues, where, line)
    if binding is None:
        return None
    return GroundPrimitive(
        task_name(ref.action, ref.args),
        ref.action,
        ref.args,
        ground_cond(schema.precondition, binding),
        frozenset(ground_atom(a, binding) for a in schema.add),
        frozenset(ground_atom(a, binding) for a in schema.delete),
    )


def _ground(
    lib: ActionLibrary,
    objects: Mapping[str, str],
    ref: ActionRef,
    issues: list[Issue],
    where: str,
    line: int | None,
) -> GroundAction | None:
    if not lib.domain.pddl:
        # a cell without PDDL: the task is its own primitive, named as the task
        own = lib.primitives.get(task_name(ref.action, ref.args))
        if own is None:
            issues.append(Issue(f"unknown task {str(ref)!r}", None, line, where))
            return None
        prim = GroundPrimitive(own.name, own.name, (), TRUE, frozenset(), frozenset())
        return GroundAction(
            own.name, own.name, (), (prim,), TRUE, frozenset(), frozenset(), own.costs, False
        )
    if ref.action in lib.primitives:
        p = _ground_primitive(lib, objects, ref, issues, where, line)
        if p is None:
            return None
        return GroundAction(
            p.name,
            p.action,
            p.args,
            (p,),
            p.pre,
            p.add,
            p.delete,
            lib.primitives[ref.action].costs,
            False,
        )
    comp = lib.composites.get(ref.action)
    if comp is None:
        known = sorted(set(lib.primitives) | set(lib.composites))
        issues.append(
            Issue(f"unknown action {ref.action!r} (known: {', '.join(known)})", None, line, where)
        )
        return None
    binding = _bind_args(lib.domain, objects, comp.parameters, ref, issues, where, line)
    if binding is None:
        return None
    steps: list[GroundPrimitive] = []
    for st in comp.steps:
        g = _ground_primitive(
            lib, objects, st.ref.bind(binding), issues, f"composites.{comp.name}", st.line
        )
        if g is None:
            return None
        steps.append(g)
    # Net effect and the check that the steps can run in order: a step may not need a fact that
    # an earlier step deleted (or forbid one an earlier step added).
    add: frozenset[Atom] = frozenset()
    delete: frozenset[Atom] = frozenset()
    ok = True
    for k, s in enumerate(steps):
        for atom in sorted(required_atoms(s.pre) & delete):
            issues.append(
                Issue(
                    f"{ref}: step {k + 1} ({s.name}) needs {atom_str(atom)}, "
                    "which an earlier step deletes",
                    lib.path,
                    comp.steps[k].line,
                    f"composites.{comp.name}.steps[{k}]",
                )
            )
            ok = False
        for atom in sorted(forbidden_atoms(s.pre) & add):
            issues.append(
                Issue(
                    f"{ref}: step {k + 1} ({s.name}) needs not {atom_str(atom)}, "
                    "which an earlier step adds",
                    lib.path,
                    comp.steps[k].line,
                    f"composites.{comp.name}.steps[{k}]",
                )
            )
            ok = False
        for atom in sorted(required_atoms(s.pre) - add):
            later = next((t for t in steps[k + 1 :] if atom in t.add), None)
            if later is not None:
                issues.append(
                    Issue(
                        f"{ref}: step {k + 1} ({s.name}) needs {atom_str(atom)}, "
                        f"which only a later step ({later.name}) provides",
                        lib.path,
                        comp.steps[k].line,
                        f"composites.{comp.name}.steps[{k}]",
                    )
                )
                ok = False
        add, delete = (add - s.delete) | s.add, (delete - s.add) | s.delete
    if not ok:
        return None
    pre: Cond = TRUE
    for s in reversed(steps):
        pre = conj(s.pre, regress(pre, s.add, s.delete))
    if pre == conj():  # pragma: no branch - TRUE stays TRUE
        pre = TRUE
    name = task_name(ref.action, ref.args)
    if isinstance(pre, type(TRUE)) and not pre.value:
        issues.append(
            Issue(
                f"{name}: its steps cannot run in order",
                lib.path,
                comp.line,
                f"composites.{comp.name}",
            )
        )
        return None
    return GroundAction(name, comp.name, ref.args, tuple(steps), pre, add, delete, comp.costs, True)


def _atom_of(
    spec: AtomSpec,
    domain: Domain,
    objects: Mapping[str, str],
    path: Path,
    where: str,
    issues: list[Issue],
) -> Atom | None:
    pred = spec.ref.action
    if pred not in domain.predicates:
        issues.append(
            Issue(
                f"unknown predicate {pred!r} (known: {', '.join(sorted(domain.predicates))})",
                path,
                spec.line,
                where,
            )
        )
        return None
    types = domain.predicates[pred]
    if len(types) != len(spec.ref.args):
        issues.append(
            Issue(
                f"{pred} takes {len(types)} arguments, got {len(spec.ref.args)}",
                path,
                spec.line,
                where,
            )
        )
        return None
    bad = [
        r
        for a, t in zip(spec.ref.args, types, strict=True)
        if (r := _type_ok(domain, objects, a, t))
    ]
    if bad:
        issues.extend(Issue(f"{spec.ref}: {b}", path, spec.line, where) for b in bad)
        return None
    return (pred, *spec.ref.args)


def load_cell(path: Path | str) -> Cell:
    """Load and check a cell directory.

    Every file is checked in the same round: an error in one does not hide those in another
    (``process.yaml`` is read even when ``domain.pddl`` does not parse). Only what an error
    makes meaningless is skipped: a file that cannot be read stops its own checks and those
    that need it (no domain: ``actions.yaml`` cannot be checked; no action library: tasks
    cannot be grounded), and a task of an action with an error is not grounded (one mistake,
    one error). Each issue is reported once, at the line of the entry at fault.

    Raises:
        ModelError: every issue found across the cell's files.
    """
    root = Path(path)
    if not root.is_dir():
        raise ModelError(Issue("not a cell directory", root))
    issues: list[Issue] = []
    # neither domain.pddl nor actions.yaml: a scheduling-only cell, whose process gives each
    # task's agents, durations and efforts itself
    pddl = (root / "domain.pddl").is_file() or (root / "actions.yaml").is_file()
    for needed in ("domain.pddl", "actions.yaml", "process.yaml") if pddl else ("process.yaml",):
        if not (root / needed).is_file():
            issues.append(Issue(f"missing {needed}", root / needed))
    domain: Domain | None = None
    if (root / "domain.pddl").is_file():
        domain, found = read_domain(root / "domain.pddl")
        issues += found
    library: ActionLibrary | None = None
    if domain is not None and (root / "actions.yaml").is_file():
        library, found = read_actions(root / "actions.yaml", domain)
        issues += found
    process: Process | None = None
    if (root / "process.yaml").is_file():
        process, found = read_process(root / "process.yaml")
        issues += found
    if not pddl and process is not None:
        library, found = _own_actions(process)
        domain = library.domain
        issues += found
    elif process is not None and process.crew is not None:
        issues.append(
            Issue(
                "a cell with actions.yaml declares its agents there, not in process.yaml",
                process.path,
                process.crew_line,
                "agents",
            )
        )
    gestures: Mapping[str, GestureCommand] = {}
    if (root / "gestures.yaml").is_file():
        known = None if library is None else set(library.primitives) | set(library.composites)
        try:
            crew = DEFAULT_CREW if library is None else library.crew
            gestures = load_gestures(root / "gestures.yaml", known, crew)
        except ModelError as exc:
            issues += exc.issues
    if domain is None or library is None or process is None:
        raise ModelError(issues)
    cell, found = _check_cell(root, domain, library, process)
    issues += found
    cell.gestures = gestures
    if not issues:
        issues += check_reachability(cell)
    if issues:
        raise ModelError(issues)
    return cell


def _own_actions(process: Process) -> tuple[ActionLibrary, list[Issue]]:
    """The action library of a cell without PDDL: each task of the process its own primitive,
    with the agents, durations and efforts its entry gives (every allowed agent needs both), run
    by the simulated executor. A task whose entry lacks them is marked broken: reported once."""
    ppath = process.path
    issues: list[Issue] = []
    why = "a cell without domain.pddl has no objects or predicates: its tasks are ordered by"
    sections: list[tuple[str, int | None, bool]] = [
        ("objects", next(iter(process.object_lines.values()), None), bool(process.objects)),
        ("init", process.init[0].line if process.init else None, bool(process.init)),
        ("goal", process.goal[0][0].line if process.goal else None, bool(process.goal)),
    ]
    for section, line, present in sections:
        if present:
            issues.append(Issue(f"{why} precedence alone", ppath, line, section))
    primitives: dict[str, PrimitiveSpec] = {}
    broken: set[str] = set()
    crew = process.crew or DEFAULT_CREW
    for t in process.tasks:
        if t.name in process.flawed:
            continue
        modes = t.modes if t.modes is not None else tuple(dict.fromkeys([*t.durations, *t.efforts]))
        missing = [
            f"{what} for {m.value}"
            for m in modes
            for what, given in (("duration", t.durations), ("effort", t.efforts))
            if m not in given
        ]
        if not modes or missing:
            need = (
                ", ".join(missing) if missing else "its agents with a duration and an effort each"
            )
            issues.append(
                Issue(
                    f"task {t.name} needs {need} "
                    "(a cell without domain.pddl has no action library)",
                    ppath,
                    t.line,
                    f"tasks.{t.name}",
                )
            )
            broken.add(t.name)
            continue
        strangers = [m for m in modes if any(a not in crew for a in m.agents)]
        if strangers:
            issues.append(
                Issue(
                    f"task {t.name}: unknown agent in {strangers[0].value!r} "
                    f"(agents: {', '.join(crew)})",
                    ppath,
                    t.line,
                    f"tasks.{t.name}",
                )
            )
            broken.add(t.name)
            continue
        costs = {m: Cost(t.durations[m], t.efforts[m]) for m in modes}
        primitives[t.name] = PrimitiveSpec(t.name, (), costs, (), ExecutorBinding("sim"), t.line)
    domain = scheduling_domain(process.name, ppath, {n: p.line for n, p in primitives.items()})
    return ActionLibrary(domain, ppath, primitives, {}, frozenset(broken), crew), issues


def _check_cell(
    root: Path, domain: Domain, library: ActionLibrary, process: Process
) -> tuple[Cell, list[Issue]]:
    """Ground the process against the domain and library; the cell and the issues found."""
    ppath = process.path
    issues: list[Issue] = []

    objects: dict[str, str] = dict(domain.constants)
    # (a cell without PDDL has no types: its objects are refused once, by _own_actions)
    for obj, typ in process.objects.items() if domain.pddl else ():
        oline = process.object_lines.get(obj)
        if obj in domain.constants:
            issues.append(
                Issue(
                    f"object {obj!r} is already a domain constant", ppath, oline, f"objects.{typ}"
                )
            )
        if typ != "object" and typ not in domain.types:
            issues.append(
                Issue(
                    f"unknown type {typ!r} (types: {', '.join(sorted(domain.types))})",
                    ppath,
                    oline,
                    f"objects.{typ}",
                )
            )
        objects[obj] = typ

    atoms = process.init if domain.pddl else ()  # without PDDL: refused once, as objects
    init = {a for s in atoms if (a := _atom_of(s, domain, objects, ppath, "init", issues))}
    goal_parts: list[Cond] = []
    for spec, positive in process.goal if domain.pddl else ():
        atom = _atom_of(spec, domain, objects, ppath, "goal", issues)
        if atom is not None:
            goal_parts.append(Lit(atom, positive))

    tasks: dict[str, Task] = {}
    for t in process.tasks:
        if t.ref.action in library.broken or t.name in library.broken or t.name in process.flawed:
            continue  # its action's entry, or its own, has an error, reported there
        where = f"tasks.{t.name}"
        g = _ground(library, objects, t.ref, issues, where, t.line)
        if g is None:
            continue
        costs = dict(g.costs)
        reported = len(issues)
        if t.modes is not None:
            for m in t.modes:
                if m not in costs:
                    issues.append(
                        Issue(
                            f"agent {m.value!r} cannot do {g.action} "
                            f"(allowed: {', '.join(x.value for x in g.modes)})",
                            ppath,
                            t.line_of("agents"),
                            f"{where}.agents",
                        )
                    )
            costs = {m: c for m, c in costs.items() if m in t.modes}
        for what, over in (("duration", t.durations), ("effort", t.efforts)):
            for m, v in over.items():
                if m not in costs:
                    issues.append(
                        Issue(
                            f"agent {m.value!r} is not allowed for this task",
                            ppath,
                            t.line_of(f"{what}.{m.value}"),
                            f"{where}.{what}",
                        )
                    )
                    continue
                c = costs[m]
                costs[m] = Cost(v, c.effort) if what == "duration" else Cost(c.duration, v)
        if costs:
            tasks[t.name] = Task(t.name, g, costs, t.line)
        elif t.modes is not None and len(issues) == reported:
            # (when an agent above was refused, that is the reason: not one more error)
            issues.append(Issue("no agent left for this task", ppath, t.line_of("agents"), where))
    # File-less issues come from grounding process entries; they belong to the process file.
    issues = [Issue(i.message, i.file or ppath, i.line, i.field) for i in issues]

    known_names = {t.name for t in process.tasks}
    # a task entry that could not be read may be the one named: do not call it unknown
    report_unknown = process.tasks_complete
    precedence: list[tuple[str, str]] = []
    pairs: set[tuple[str, str]] = set()
    for before, after, pline in process.precedence:
        for n in (before, after):
            if n not in known_names and report_unknown:
                issues.append(
                    Issue(f"unknown task {n!r} in precedence", ppath, pline, "precedence")
                )
        if before in known_names and after in known_names:
            if before == after:
                issues.append(
                    Issue(f"task {before} cannot precede itself", ppath, pline, "precedence")
                )
            elif (before, after) not in pairs:
                pairs.add((before, after))
                precedence.append((before, after))
    import networkx as nx  # deferred: keeps `import hatp` light

    g = nx.DiGraph()
    g.add_nodes_from(known_names)
    g.add_edges_from(precedence)
    try:
        cycle = nx.find_cycle(g)
        names = [u for u, _ in cycle] + [cycle[0][0]]
        cline = next((ln for x, y, ln in process.precedence if (x, y) == cycle[0]), None)
        issues.append(Issue(f"precedence cycle: {' -> '.join(names)}", ppath, cline, "precedence"))
    except nx.NetworkXNoCycle:
        pass

    strangers: set[Agent] = set()
    for key in process.transitions:
        agent, src, dst = key
        if agent not in library.crew:
            if agent in strangers:
                continue  # one mistake, one error: not one per transition of that agent
            strangers.add(agent)
            issues.append(
                Issue(
                    f"unknown agent {agent.value!r} (agents: {', '.join(library.crew)})",
                    ppath,
                    process.transition_lines.get(key),
                    f"transitions.{agent.value}",
                )
            )
            continue
        for tn in (src, dst):
            if tn is not None and tn not in known_names and report_unknown:
                issues.append(
                    Issue(
                        f"unknown task {tn!r}",
                        ppath,
                        process.transition_lines.get(key),
                        f"transitions.{agent.value}",
                    )
                )

    cell = Cell(
        root,
        domain,
        library,
        process,
        objects,
        WorldState.of(init),
        conj(*goal_parts),
        tasks,
        tuple(precedence),
        {k: w for k, w in process.transitions.items() if k[0] in library.crew},
    )
    return cell, issues


def check_reachability(cell: Cell) -> list[Issue]:
    """Whether the tasks can reach the goal from the initial state.

    Runs the tasks one at a time, each time the first one (in file order) whose predecessors are
    done and whose precondition holds; reports the blocked tasks with their missing facts, or the
    goal facts that still fail at the end.
    """
    path = cell.process.path
    preds: dict[str, set[str]] = {n: set() for n in cell.tasks}
    for a, b in cell.precedence:
        preds[b].add(a)
    state = cell.init
    done: set[str] = set()
    pending = list(cell.tasks)
    while pending:
        for name in pending:
            task = cell.tasks[name]
            if preds[name] <= done and state.holds(task.action.pre):
                state = state.apply(task.action.add, task.action.delete)
                done.add(name)
                pending.remove(name)
                break
        else:
            issues = []
            for name in pending:
                if preds[name] <= done:
                    missing = "; ".join(str(u) for u in state.unmet(cell.tasks[name].action.pre))
                    issues.append(
                        Issue(
                            f"the goal cannot be reached: task {name} needs {missing}, "
                            "which no other task provides",
                            path,
                            cell.tasks[name].line,
                            "tasks",
                        )
                    )
            return issues or [
                Issue("the goal cannot be reached: the tasks block each other", path, None, "tasks")
            ]
    # one issue per goal entry that fails (a foreach entry lists its atoms), at its line
    failing: dict[int | None, list[str]] = {}
    for spec, positive in cell.process.goal:
        lit = Lit((spec.ref.action, *spec.ref.args), positive)
        if not state.holds(lit):
            failing.setdefault(spec.line, []).append(str(lit))
    return [
        Issue(
            f"the goal cannot be reached: {'; '.join(lits)} does not hold after all tasks",
            path,
            line,
            "goal",
        )
        for line, lits in failing.items()
    ]


def residual(task: Task, done_steps: int, cell: Cell) -> GroundAction:
    """What is left of a task after its first ``done_steps`` primitive steps ran.

    The precondition is regressed through the remaining steps; per-mode costs are the task's,
    scaled by the share of nominal duration (and effort) the remaining steps carry.

    Raises:
        ValueError: ``done_steps`` is not between 0 and the number of steps - 1.
    """
    action = task.action
    if not 0 <= done_steps < len(action.steps):
        raise ValueError(f"{task.name}: cannot skip {done_steps} of {len(action.steps)} steps")
    if done_steps == 0:
        return replace(action, costs=dict(task.costs))
    steps = action.steps[done_steps:]
    add: frozenset[Atom] = frozenset()
    delete: frozenset[Atom] = frozenset()
    for s in steps:
        add, delete = (add - s.delete) | s.add, (delete - s.add) | s.delete
    pre: Cond = TRUE
    for s in reversed(steps):
        pre = conj(s.pre, regress(pre, s.add, s.delete))
    costs: dict[Mode, Cost] = {}
    for mode, cost in task.costs.items():
        nominal = [
            cell.library.primitives[s.action].costs.get(mode, Cost(0.0, 0.0)) for s in action.steps
        ]
        total_d = sum(c.duration for c in nominal)
        total_e = sum(c.effort for c in nominal)
        left_d = sum(c.duration for c in nominal[done_steps:])
        left_e = sum(c.effort for c in nominal[done_steps:])
        costs[mode] = Cost(
            cost.duration * (left_d / total_d if total_d else 1.0),
            cost.effort * (left_e / total_e if total_e else 1.0),
        )
    return GroundAction(
        action.name, action.action, action.args, steps, pre, add, delete, costs, True
    )
