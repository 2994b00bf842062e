"""The process of a cell (``process.yaml``): objects, initial state, goal, the work as tasks,
precedence between tasks, per-task overrides, sequence-dependent transition efforts.

Shorthands: ``foreach: {?p: ply}`` expands a list of atoms or tasks over every object of a type;
precedence takes pairs ``[a, b]``, chains ``{chain: [a, b, c]}`` and complete orders
``{before: [a, b], after: [c, d]}`` (each of ``before`` precedes each of ``after``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hatp.common import DEFAULT_CREW, Agent, Crew, Mode
from hatp.errors import Issue, ModelError
from hatp.model.actions import mode_of, quantity, read_crew
from hatp.model.refs import ActionRef, is_name, parse_ref, task_name
from hatp.model.yamlio import IssueCollector, YDict, line_of, load_yaml

_NAME_RULE = "a letter, then letters, digits, '-' or '_'"
MAX_EXPANDED = 100_000
"""Most entries one ``foreach`` may expand to (the product of its types' object counts times its
list): a larger one is a mistake that would exhaust memory."""


@dataclass(frozen=True)
class TaskSpec:
    """A task of the process: one action instance, with optional overrides.

    Attributes:
        name: Canonical name, ``transport(ply3)``.
        ref: The action and its arguments.
        modes: Allowed modes override (None: the action's).
        durations: Per-mode duration overrides (seconds).
        efforts: Per-mode effort overrides.
        line: Where it is defined.
        field_lines: Where each override is written (``agents``, ``duration.human``, ...): in an
            ``overrides`` entry, that entry's line, so an error in it is reported there.
    """

    name: str
    ref: ActionRef
    modes: tuple[Mode, ...] | None = None
    durations: Mapping[Mode, float] = field(default_factory=dict)
    efforts: Mapping[Mode, float] = field(default_factory=dict)
    line: int | None = None
    field_lines: Mapping[str, int | None] = field(default_factory=dict)

    def line_of(self, what: str) -> int | None:
        """Line of the override ``what`` (``agents``, ``duration.robot``), else the task's."""
        return self.field_lines.get(what, self.line)


@dataclass(frozen=True)
class AtomSpec:
    """An atom as written (``ply-at(ply1, table)``), before it is checked against the domain."""

    ref: ActionRef
    line: int | None


@dataclass(frozen=True)
class Process:
    """A parsed process file (names not yet checked against the domain; see ``cell``).

    Attributes:
        name: The process name.
        path: The file.
        objects: Object -> type (the domain's constants are added by the cell).
        init: Atoms true at the start.
        goal: Atoms (positive) or ``not`` atoms that must hold at the end.
        tasks: The work.
        precedence: ``(before, after, line)`` by task name.
        transitions: ``(agent, from task or None for the start, to task) -> effort``.
        object_lines: Where each object is declared.
        transition_lines: Where each transition is written.
        tasks_complete: False when a task entry could not be read at all (no name): a task
            named elsewhere may then be that one, so "unknown task" is not reported.
        flawed: Tasks whose entry (or an override of it) has an error, already reported: the
            cell does not ground them, which would only say the same again.
        crew: The ``agents:`` section (a cell without PDDL declares its crew here; a cell with
            ``actions.yaml`` declares it there), None when absent.
        crew_line: Where that section is.
    """

    name: str
    path: Path
    objects: Mapping[str, str]
    init: tuple[AtomSpec, ...]
    goal: tuple[tuple[AtomSpec, bool], ...]
    tasks: tuple[TaskSpec, ...]
    precedence: tuple[tuple[str, str, int | None], ...]
    transitions: Mapping[tuple[Agent, str | None, str], float]
    object_lines: Mapping[str, int | None] = field(default_factory=dict)
    transition_lines: Mapping[tuple[Agent, str | None, str], int | None] = field(
        default_factory=dict
    )
    tasks_complete: bool = True
    flawed: frozenset[str] = frozenset()
    crew: Crew | None = None
    crew_line: int | None = None


def _expand(
    raw: Any,
    inner_key: str,
    objects: Mapping[str, str],
    r: IssueCollector,
    section: str,
    container: Any,
) -> list[tuple[Any, int | None, str]]:
    """Flatten a list whose items may be ``{foreach: {?v: type}, <inner_key>: [...]}``.

    Returns ``(item, line, field)`` with variables substituted in string items."""
    out: list[tuple[Any, int | None, str]] = []
    if raw is None:
        return out
    # the objects of each type, found once: a foreach per entry would otherwise scan every
    # object for every entry (quadratic in a large cell)
    members_of: dict[str, list[str]] = {}
    if not isinstance(raw, list):
        r.error("expected a list", container, section, section)
        return out
    for k, item in enumerate(raw):
        f = f"{section}[{k}]"
        if isinstance(item, dict) and "foreach" in item:
            spec = item["foreach"]
            body = item.get(inner_key)
            if not isinstance(spec, dict) or not spec or not isinstance(body, list):
                r.error(
                    f"foreach needs a mapping {{?var: type}} and a list '{inner_key}'", raw, k, f
                )
                continue
            domains: list[list[str]] = []
            variables: list[str] = []
            for var, typ in spec.items():
                v = var if var.startswith("?") else "?" + var
                members: list[str] = []
                if isinstance(typ, str):
                    if typ not in members_of:
                        members_of[typ] = [o for o, t in objects.items() if t == typ]
                    members = members_of[typ]
                if not members:
                    r.error(f"no object of type {typ!r} for {v}", spec, var, f"{f}.foreach.{var}")
                variables.append(v)
                domains.append(members)
            count = math.prod(len(d) for d in domains) * len(body)
            if count > MAX_EXPANDED:
                r.error(
                    f"foreach expands to {count} entries, more than {MAX_EXPANDED}: refused",
                    raw,
                    k,
                    f,
                )
                continue
            for combo in itertools.product(*domains):
                binding = dict(zip(variables, combo, strict=True))
                for j, entry in enumerate(body):
                    out.append(
                        (_substitute(entry, binding), line_of(body, j), f"{f}.{inner_key}[{j}]")
                    )
        else:
            out.append((item, line_of(raw, k), f))
    return out


def _substitute(entry: Any, binding: Mapping[str, str]) -> Any:
    if isinstance(entry, str):
        # Only a string with a variable is rewritten: a literal (``from: start``) stays as
        # written, not normalised into the task ``start()``.
        ref = parse_ref(entry) if "?" in entry else None
        return str(ref.bind(dict(binding))) if ref else entry
    if isinstance(entry, dict):
        out = YDict({k: _substitute(v, binding) for k, v in entry.items()})
        out.line = getattr(entry, "line", 0)
        out.lines = getattr(entry, "lines", {})
        return out
    return entry


def _number(
    raw: Any, r: IssueCollector, container: Any, key: str, f: str, kind: str
) -> float | None:
    value = quantity(raw, kind)
    if isinstance(value, str):
        r.error(value, container, key, f)
        return None
    return value


def _task(item: Any, line: int | None, f: str, r: IssueCollector) -> TaskSpec | None:
    if isinstance(item, str):
        ref = parse_ref(item)
        if ref is None:
            r.issues.append(
                Issue(f"expected a task like 'transport(ply1)', got {item!r}", r.path, line, f)
            )
            return None
        return TaskSpec(task_name(ref.action, ref.args), ref, line=line)
    if not isinstance(item, dict) or "task" not in item:
        r.issues.append(
            Issue("expected 'action(args)' or {task: ..., agents: ...}", r.path, line, f)
        )
        return None
    ref = parse_ref(item["task"])
    if ref is None:
        r.error(
            f"expected a task like 'transport(ply1)', got {item['task']!r}",
            item,
            "task",
            f"{f}.task",
        )
        return None
    for u in sorted(set(item) - {"task", "agents", "duration", "effort"}):
        r.error(f"unknown key {u!r}", item, u, f"{f}.{u}")
    modes: tuple[Mode, ...] | None = None
    lines: dict[str, int | None] = {}
    if "agents" in item:
        raw = item["agents"]
        if not isinstance(raw, list) or not raw or any(mode_of(None, a) is None for a in raw):
            r.error(
                "agents must be a list of agents or teams (human, robot, both, a+b)",
                item,
                "agents",
                f"{f}.agents",
            )
        else:
            modes = tuple(m for a in raw if (m := mode_of(None, a)) is not None)
            lines["agents"] = line_of(item, "agents")
    per: list[dict[Mode, float]] = []
    for what in ("duration", "effort"):
        vals: dict[Mode, float] = {}
        raw = item.get(what)
        if isinstance(raw, dict):
            for agent, v in raw.items():
                mode = mode_of(None, agent)
                if mode is None:
                    r.error(f"unknown agent {agent!r}", raw, agent, f"{f}.{what}.{agent}")
                    continue
                x = _number(v, r, raw, agent, f"{f}.{what}.{agent}", what)
                if x is not None:
                    vals[mode] = x
                    lines[f"{what}.{agent}"] = line_of(raw, agent)
        elif raw is not None:
            r.error("expected a mapping agent -> number", item, what, f"{f}.{what}")
        per.append(vals)
    return TaskSpec(task_name(ref.action, ref.args), ref, modes, per[0], per[1], line, lines)


def _name_of(raw: Any) -> str | None:
    ref = parse_ref(raw)
    return None if ref is None else task_name(ref.action, ref.args)


def load_process(path: Path) -> Process:
    """Read ``process.yaml``.

    Raises:
        ModelError: every issue found in the file's structure. Names are checked by the cell.
    """
    process, issues = read_process(path)
    if issues or process is None:
        raise ModelError(issues)
    return process


def read_process(path: Path) -> tuple[Process | None, list[Issue]]:
    """Read ``process.yaml`` and collect its issues instead of raising, so a cell can check its
    other files in the same round.

    Returns:
        The process as far as it could be read (entries with an error left out) and every issue
        in the file's structure; no process when the file is not a YAML mapping or its objects
        are wrong (every later section names objects).
    """
    try:
        data = load_yaml(path)
    except ModelError as exc:
        return None, exc.issues
    r = IssueCollector(path)
    if not isinstance(data, YDict):
        return None, [Issue("expected a mapping", path, 1)]
    allowed = {
        "name",
        "objects",
        "init",
        "goal",
        "overrides",
        "tasks",
        "precedence",
        "transitions",
        "description",
        "agents",
    }
    for key in sorted(set(data) - allowed):
        r.error(f"unknown section {key!r} ({', '.join(sorted(allowed))})", data, key, key)

    objects: dict[str, str] = {}
    object_lines: dict[str, int | None] = {}
    raw_objects = data.get("objects") or {}
    if not isinstance(raw_objects, dict):
        r.error("expected a mapping type -> list of objects", data, "objects", "objects")
        raw_objects = {}
    for typ, names in raw_objects.items():
        if not isinstance(names, list):
            r.error("expected a list of object names", raw_objects, typ, f"objects.{typ}")
            continue
        if not is_name(typ):
            r.error(
                f"type {typ!r} is not a name ({_NAME_RULE})", raw_objects, typ, f"objects.{typ}"
            )
            continue
        for k, obj in enumerate(names):
            if not is_name(obj):
                # Refused here: tasks and atoms could never mention it, each use an error.
                r.error(
                    f"object {obj!r} is not a name ({_NAME_RULE})", names, k, f"objects.{typ}[{k}]"
                )
                continue
            if obj in objects:
                r.error(f"duplicate object {obj!r}", names, k, f"objects.{typ}[{k}]")
            objects[obj] = str(typ)
            object_lines[obj] = line_of(names, k)

    if r.issues:
        # Every later section names objects: with the declarations wrong, each use would be
        # one more error about the same mistake.
        return None, r.issues

    init: list[AtomSpec] = []
    for item, line, f in _expand(data.get("init"), "atoms", objects, r, "init", data):
        ref = parse_ref(item)
        if ref is None:
            r.issues.append(
                Issue(f"expected an atom like 'ply-at(ply1, table)', got {item!r}", path, line, f)
            )
        else:
            init.append(AtomSpec(ref, line))

    goal: list[tuple[AtomSpec, bool]] = []
    for item, line, f in _expand(data.get("goal"), "atoms", objects, r, "goal", data):
        text = item
        positive = True
        if isinstance(text, str) and text.strip().startswith("not "):
            positive, text = False, text.strip()[4:]
        ref = parse_ref(text)
        if ref is None:
            r.issues.append(
                Issue(f"expected an atom like 'draped(ply1)', got {item!r}", path, line, f)
            )
        else:
            goal.append((AtomSpec(ref, line), positive))

    tasks: list[TaskSpec] = []
    flawed: set[str] = set()
    seen: dict[str, int | None] = {}
    repeated: set[tuple[str, int | None]] = set()
    before = len(r.issues)
    entries = _expand(data.get("tasks"), "tasks", objects, r, "tasks", data)
    # a foreach refused (or without objects) leaves out tasks that other sections may name
    complete = len(r.issues) == before
    for item, line, f in entries:
        before = len(r.issues)
        t = _task(item, line, f, r)
        if t is None:
            complete = False
            continue
        if len(r.issues) != before:
            flawed.add(t.name)
        if t.name in seen:
            message = f"duplicate task {t.name!r} (first at line {seen[t.name]})"
            if seen[t.name] == line:
                if (t.name, line) in repeated:
                    continue
                repeated.add((t.name, line))
                message = (
                    f"{t.name!r} mentions no variable of its foreach, which repeats the same task "
                    "for every object: give it the foreach's variables or list it once outside"
                )
            r.issues.append(Issue(message, path, line, f))
            flawed.add(t.name)
            continue
        seen[t.name] = line
        tasks.append(t)
    position = {t.name: k for k, t in enumerate(tasks)}

    for item, line, f in _expand(data.get("overrides"), "overrides", objects, r, "overrides", data):
        before = len(r.issues)
        o = _task(item, line, f, r)
        if o is None:
            continue
        if len(r.issues) != before:
            flawed.add(o.name)
        pos = position.get(o.name)
        if pos is None:
            if complete:
                r.issues.append(Issue(f"override of unknown task {o.name!r}", path, line, f))
            continue
        base = tasks[pos]
        tasks[pos] = TaskSpec(
            base.name,
            base.ref,
            o.modes if o.modes is not None else base.modes,
            {**base.durations, **o.durations},
            {**base.efforts, **o.efforts},
            base.line,
            # an error in what the override sets is the override's, at its own line
            {**base.field_lines, **o.field_lines},
        )

    precedence: list[tuple[str, str, int | None]] = []
    for item, line, f in _expand(
        data.get("precedence"), "precedence", objects, r, "precedence", data
    ):
        pairs: list[tuple[Any, Any]] = []
        if isinstance(item, list) and len(item) == 2:
            pairs = [(item[0], item[1])]
        elif isinstance(item, dict) and "chain" in item and isinstance(item["chain"], list):
            chain = item["chain"]
            pairs = list(itertools.pairwise(chain))
        elif (
            isinstance(item, dict)
            and isinstance(item.get("before"), list)
            and isinstance(item.get("after"), list)
        ):
            pairs = [(a, b) for a in item["before"] for b in item["after"]]
        else:
            r.issues.append(
                Issue(
                    "expected [a, b], {chain: [...]} or {before: [...], after: [...]}",
                    path,
                    line,
                    f,
                )
            )
            continue
        for a, b in pairs:
            na, nb = _name_of(a), _name_of(b)
            if na is None or nb is None:
                r.issues.append(Issue(f"expected task names, got {a!r} and {b!r}", path, line, f))
                continue
            precedence.append((na, nb, line))

    transitions: dict[tuple[Agent, str | None, str], float] = {}
    transition_lines: dict[tuple[Agent, str | None, str], int | None] = {}
    raw_tr = data.get("transitions") or {}
    if not isinstance(raw_tr, dict):
        r.error(
            "expected a mapping agent -> list of {from, to, effort}",
            data,
            "transitions",
            "transitions",
        )
        raw_tr = {}
    for agent_name, entries in raw_tr.items():
        f0 = f"transitions.{agent_name}"
        try:
            agent = Agent(agent_name)
        except ValueError as exc:
            r.error(str(exc), raw_tr, agent_name, f0)
            continue
        for item, line, f in _expand(entries, "transitions", objects, r, f0, raw_tr):
            if not isinstance(item, dict) or not {"from", "to", "effort"} <= set(item):
                r.issues.append(Issue("expected {from, to, effort}", path, line, f))
                continue
            src = None if item["from"] == "start" else _name_of(item["from"])
            dst = _name_of(item["to"])
            eff = _number(item["effort"], r, item, "effort", f"{f}.effort", "effort")
            if (src is None and item["from"] != "start") or dst is None or eff is None:
                if eff is not None:
                    r.issues.append(
                        Issue("from/to must be task names (or from: start)", path, line, f)
                    )
                continue
            transitions[(agent, src, dst)] = eff
            transition_lines[(agent, src, dst)] = line

    if not tasks and not r.issues:
        r.error("the process has no tasks: nothing to plan", data, "tasks", "tasks")
    process = Process(
        str(data.get("name", path.parent.name)),
        path,
        objects,
        tuple(init),
        tuple(goal),
        tuple(tasks),
        tuple(precedence),
        transitions,
        object_lines,
        transition_lines,
        complete,
        frozenset(flawed),
        (read_crew(data["agents"], r, data) or DEFAULT_CREW) if "agents" in data else None,
        line_of(data, "agents") if "agents" in data else None,
    )
    return process, r.issues
