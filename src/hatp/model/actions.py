"""The action library of a cell: primitives (PDDL schema + agents, costs, recovery, executor) and
composites (ordered primitive steps), read from ``actions.yaml``.

Units: ``duration`` in seconds; ``effort`` in effort points, one scale for human and robot
(documented per cell; the draping cell uses Borg CR-10 exertion x minutes for the operator and
the same number scale for the robot's load).

Ranges (checked by :func:`quantity`, here and in ``process.yaml``): a duration is positive and at
most :data:`MAX_DURATION_S` (a zero-length task would start and end at one instant with its
successors, and the plan's symbolic check would fail); an effort is not negative and at most
:data:`MAX_EFFORT`. Efforts are unsigned by design: each is an exertion (the operator's) or a load
(the robot's); the objective's Eq. 1 subtracts a robot task's effort itself (and adds every
transition effort, the robot's too), so a negative figure would count in the wrong direction.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from hatp.common import DEFAULT_CREW, Agent, AgentKind, Crew, Mode
from hatp.errors import Issue, ModelError
from hatp.model.domain import Domain, Parameter
from hatp.model.refs import ActionRef, parse_ref
from hatp.model.yamlio import IssueCollector, YDict, line_of, load_yaml


@dataclass(frozen=True)
class Cost:
    """Duration (seconds) and effort (effort points) of an action for one mode."""

    duration: float
    effort: float


@dataclass(frozen=True)
class Step:
    """A step of a composite or a recovery behaviour: a primitive with argument bindings."""

    ref: ActionRef
    line: int | None = None


@dataclass(frozen=True)
class Recovery:
    """A recovery behaviour, tried in order when its action fails.

    Attributes:
        name: Label for the journal.
        steps: Primitives to run, bound to the failed action's parameters and constants.
        postpone: After the steps (if any), give up on the action for now and ask for a new plan
            that postpones it as far as precedence allows (e.g. move on to the next ply).
        after: For a composite: the step after which the transition failed (None: any step).
        line: Where it is defined.
    """

    name: str
    steps: tuple[Step, ...] = ()
    postpone: bool = False
    after: str | None = None
    line: int | None = None


@dataclass(frozen=True)
class ExecutorBinding:
    """Which executor runs a primitive and with which parameters."""

    name: str
    params: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class PrimitiveSpec:
    """A primitive action: its PDDL schema and its YAML annotations."""

    name: str
    parameters: tuple[Parameter, ...]
    costs: Mapping[Mode, Cost]
    recovery: tuple[Recovery, ...]
    executor: ExecutorBinding
    line: int | None = None
    spread: float | None = None
    """Coefficient of variation of the duration (simulation); None: the run's default."""

    @property
    def modes(self) -> tuple[Mode, ...]:
        """Allowed modes."""
        return tuple(self.costs)


@dataclass(frozen=True)
class CompositeSpec:
    """A composite action: an ordered sequence of primitive steps.

    Attributes:
        name: Composite name.
        parameters: Typed parameters the steps refer to.
        steps: The primitives, in order.
        modes: Allowed modes (those all steps allow, restricted by ``agents``).
        costs: Per mode: the sums over steps unless overridden.
        recovery: Behaviours for a failed transition between steps.
        line: Where it is defined.
    """

    name: str
    parameters: tuple[Parameter, ...]
    steps: tuple[Step, ...]
    modes: tuple[Mode, ...]
    costs: Mapping[Mode, Cost]
    recovery: tuple[Recovery, ...]
    line: int | None = None


@dataclass(frozen=True)
class ActionLibrary:
    """Primitives and composites of a cell.

    Attributes:
        domain: The PDDL domain.
        path: ``actions.yaml``.
        primitives: By name.
        composites: By name.
        crew: The cell's agents (the ``agents:`` section; default: the paper's ``human`` and
            ``robot``).
        broken: Actions whose entry has an error (a composite also when one of its steps'
            primitives has): a cell does not ground tasks of them, so one mistake in
            ``actions.yaml`` is one error, not one more per task that uses the action.
    """

    domain: Domain
    path: Path
    primitives: Mapping[str, PrimitiveSpec]
    composites: Mapping[str, CompositeSpec]
    broken: frozenset[str] = frozenset()
    crew: Crew = DEFAULT_CREW

    def parameters(self, action: str) -> tuple[Parameter, ...]:
        """Parameters of a primitive or composite; KeyError when unknown."""
        if action in self.primitives:
            return self.primitives[action].parameters
        return self.composites[action].parameters

    def knows(self, action: str) -> bool:
        """Whether ``action`` is a primitive or composite."""
        return action in self.primitives or action in self.composites

    def costs(self, action: str) -> Mapping[Mode, Cost]:
        """Per-mode costs of a primitive or composite."""
        if action in self.primitives:
            return self.primitives[action].costs
        return self.composites[action].costs


MAX_DURATION_S = 1e6
"""Longest duration of an action or task, seconds (11.6 days): beyond it, a typo."""
MAX_EFFORT = 1e6
"""Largest effort of an action, task or transition, effort points."""
MAX_SPREAD = 10.0
"""Largest coefficient of variation of a simulated duration."""

_YAML_TEXT_NUMBER = re.compile(r"^[-+]?[0-9]+(\.[0-9]*)?[eE][-+]?[0-9]+$")
"""A number in exponent form that YAML 1.1 reads as a string (no dot or no exponent sign)."""

_RANGES: dict[str, tuple[float, bool, float, str]] = {
    # kind: (lowest, lowest allowed, highest, why the lowest)
    "duration": (0.0, False, MAX_DURATION_S, "seconds; a task takes time"),
    "effort": (0.0, True, MAX_EFFORT, "effort is unsigned: Eq. 1 subtracts the robot's itself"),
    "spread": (0.0, True, MAX_SPREAD, "a coefficient of variation"),
}


def quantity(raw: Any, kind: str) -> float | str:
    """``raw`` as a ``kind`` (``duration``, ``effort`` or ``spread``) in its documented range;
    otherwise the message saying why not."""
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        if isinstance(raw, str) and _YAML_TEXT_NUMBER.match(raw):
            return f"expected a number, got {raw!r} (YAML reads 1e3 as text: write 1.0e+3)"
        return f"expected a number, got {raw!r:.60}"
    try:
        value = float(raw)
    except OverflowError:
        value = math.inf
    if not math.isfinite(value):
        return f"must be a finite number, got {value}"
    low, low_ok, high, why = _RANGES[kind]
    if value < low or (value == low and not low_ok):
        bound = "negative" if low_ok else "zero or negative"
        return f"must not be {bound}, got {value:g} ({why})"
    if value > high:
        return f"must be at most {high:g}, got {value:g}"
    return value


def team_names(crew: Crew) -> str:
    """What may name a mode in ``crew``, for messages."""
    if crew == DEFAULT_CREW:
        return "human, robot, both"
    return ", ".join(crew.agents) + ", or a team like " + "+".join(crew.agents[:2])


def mode_of(crew: Crew | None, name: object) -> Mode | None:
    """The mode ``name`` gives in ``crew`` (an agent or a team ``a+b``); None when it is none.
    With no crew (its section has an error, already reported) any well-formed name is taken."""
    if not isinstance(name, str):
        return None
    try:
        return Mode(name) if crew is None else crew.team(name)
    except ValueError:
        return None


def read_crew(raw: Any, r: IssueCollector, container: Any) -> Crew | None:
    """The ``agents:`` section (``name: human|robot``, in lane order); default: the paper's.
    None when the section has an error (reported): the crew is then not known, and names
    that may be right are not reported again as unknown."""
    if raw is None:
        return DEFAULT_CREW
    kinds: dict[str, str] = {}
    if not isinstance(raw, dict) or not raw:
        r.error("expected a mapping of agent name -> human or robot", container, "agents", "agents")
        return None
    before = len(r.issues)
    for name, kind in raw.items():
        f = f"agents.{name}"
        try:
            Agent(name)
        except ValueError as exc:
            r.error(str(exc), raw, name, f)
            continue
        if kind not in tuple(AgentKind):
            r.error(f"agent kind must be human or robot, got {kind!r:.40}", raw, name, f)
            continue
        kinds[name] = kind
    return Crew.of(**kinds) if len(r.issues) == before else None


class _Reader(IssueCollector):
    """Reads one file, collecting every issue."""

    def __init__(self, path: Path, crew: Crew | None = DEFAULT_CREW) -> None:
        super().__init__(path)
        self.crew = crew
        """None while the ``agents:`` section is in error."""

    def names(self) -> str:
        return "agents and teams" if self.crew is None else team_names(self.crew)

    def modes(self, raw: Any, container: Any, key: str, fieldname: str) -> list[Mode] | None:
        names = self.names()
        if not isinstance(raw, list) or not raw:
            self.error(f"expected a list of agents ({names})", container, key, fieldname)
            return None
        out: list[Mode] = []
        for k, name in enumerate(raw):
            mode = mode_of(self.crew, name)
            if mode is None:
                self.error(f"unknown agent {name!r} ({names})", raw, k, f"{fieldname}[{k}]")
            elif mode in out:
                self.error(f"agent {name!r} listed twice", raw, k, f"{fieldname}[{k}]")
            else:
                out.append(mode)
        return out

    def number(self, raw: Any, container: Any, key: str, fieldname: str, *, kind: str) -> float:
        value = quantity(raw, kind)
        if isinstance(value, str):
            self.error(value, container, key, fieldname)
            return 0.0
        return value

    def values(
        self, node: YDict, modes: list[Mode], fieldname: str, *, required: bool, agents_ok: bool
    ) -> tuple[dict[Mode, float], dict[Mode, float]]:
        """Read ``duration`` and ``effort``, each a number or a per-agent mapping.

        With ``agents_ok`` false (the agents list had an error, already reported), agents
        outside ``modes`` are not reported again for each value."""
        out: list[dict[Mode, float]] = []
        for what in ("duration", "effort"):
            raw = node.get(what)
            vals: dict[Mode, float] = {}
            if raw is None:
                if required:
                    self.error(f"missing {what}", node, None, f"{fieldname}.{what}")
            elif isinstance(raw, dict):
                for agent, v in raw.items():
                    mode = mode_of(self.crew, agent)
                    f = f"{fieldname}.{what}.{agent}"
                    if mode is None:
                        names = self.names()
                        self.error(f"unknown agent {agent!r} ({names})", raw, agent, f)
                    elif mode not in modes:
                        if agents_ok:
                            self.error(
                                f"agent {agent!r} is not among the allowed agents", raw, agent, f
                            )
                    else:
                        vals[mode] = self.number(v, raw, agent, f, kind=what)
                for m in modes if required else ():
                    if m not in vals:
                        self.error(
                            f"missing {what} for agent {m.value}", node, what, f"{fieldname}.{what}"
                        )
            else:
                v = self.number(raw, node, what, f"{fieldname}.{what}", kind=what)
                vals = dict.fromkeys(modes, v)
            out.append(vals)
        return out[0], out[1]

    def step(self, raw: Any, container: Any, key: int, fieldname: str) -> Step | None:
        ref = parse_ref(raw)
        if ref is None:
            self.error(
                f"expected an action like 'move(?p, table, mould)', got {raw!r}",
                container,
                key,
                fieldname,
            )
            return None
        return Step(ref, line_of(container, key))

    def recoveries(self, raw: Any, container: Any, key: str, fieldname: str) -> list[Recovery]:
        if raw is None:
            return []
        if not isinstance(raw, list):
            self.error("expected a list of recovery behaviours", container, key, fieldname)
            return []
        out: list[Recovery] = []
        for k, item in enumerate(raw):
            f = f"{fieldname}[{k}]"
            if not isinstance(item, dict):
                self.error("expected a mapping with name and steps", raw, k, f)
                continue
            unknown = set(item) - {"name", "steps", "postpone", "after"}
            for u in sorted(unknown):
                self.error(f"unknown key {u!r}", item, u, f"{f}.{u}")
            steps_raw = item.get("steps", [])
            steps: list[Step] = []
            if not isinstance(steps_raw, list):
                self.error("steps must be a list", item, "steps", f"{f}.steps")
            else:
                for j, s in enumerate(steps_raw):
                    st = self.step(s, steps_raw, j, f"{f}.steps[{j}]")
                    if st:
                        steps.append(st)
            postpone = item.get("postpone", False)
            if not isinstance(postpone, bool):
                self.error("postpone must be true or false", item, "postpone", f"{f}.postpone")
                postpone = False
            if not steps and not postpone:
                self.error("a recovery needs steps or postpone: true", raw, k, f)
            after = item.get("after")
            out.append(
                Recovery(
                    str(item.get("name", f"recovery-{k + 1}")),
                    tuple(steps),
                    postpone,
                    None if after is None else str(after),
                    line_of(raw, k),
                )
            )
        return out


def _params(raw: Any, reader: _Reader, container: Any, key: str, fieldname: str) -> list[Parameter]:
    """``parameters: {?p: ply}`` or ``["?p - ply"]``."""
    out: list[Parameter] = []
    if raw is None:
        return out
    items: list[tuple[str, str]] = []
    if isinstance(raw, dict):
        items = [(str(k), str(v)) for k, v in raw.items()]
    elif isinstance(raw, list):
        for k, item in enumerate(raw):
            parts = str(item).split("-", 1) if " - " in str(item) else [str(item), "object"]
            if len(parts) != 2:
                reader.error(f"expected '?name - type', got {item!r}", raw, k, f"{fieldname}[{k}]")
                continue
            items.append((parts[0].strip(), parts[1].strip()))
    else:
        reader.error("expected a mapping ?name: type", container, key, fieldname)
    for name, typ in items:
        if not name.startswith("?"):
            name = "?" + name
        out.append(Parameter(name, typ))
    return out


def load_actions(path: Path, domain: Domain) -> ActionLibrary:
    """Read ``actions.yaml`` against a domain.

    Raises:
        ModelError: every issue found (unknown actions, agents, bad costs, bad steps, ...).
    """
    lib, issues = read_actions(path, domain)
    if issues or lib is None:
        raise ModelError(issues)
    return lib


def read_actions(path: Path, domain: Domain) -> tuple[ActionLibrary | None, list[Issue]]:
    """Read ``actions.yaml`` against a domain and collect its issues instead of raising, so a
    cell can check its other files in the same round.

    Returns:
        The library as far as it could be read (with the actions in error marked
        :attr:`~ActionLibrary.broken`) and every issue; no library when the file is not a YAML
        mapping.
    """
    try:
        data = load_yaml(path)
    except ModelError as exc:
        return None, exc.issues
    r = _Reader(path)
    if not isinstance(data, YDict):
        return None, [Issue("expected a mapping with primitives and composites", path, 1)]
    for key in sorted(set(data) - {"agents", "primitives", "composites", "units"}):
        r.error(f"unknown section {key!r} (agents, primitives, composites, units)", data, key, key)
    r.crew = read_crew(data.get("agents"), r, data)

    prims_raw = data.get("primitives") or YDict()
    primitives: dict[str, PrimitiveSpec] = {}
    # primitives whose agents list has an error: what their composites allow is then unknown,
    # and saying so again for each composite would repeat the one mistake
    bad_agents: set[str] = set()
    if not isinstance(prims_raw, dict):
        r.error(
            "expected a mapping of primitive name -> settings", data, "primitives", "primitives"
        )
        prims_raw = YDict()
    for name, node in prims_raw.items():
        f = f"primitives.{name}"
        if name not in domain.actions:
            r.error(
                f"unknown primitive {name!r}: not an action of domain {domain.name!r} "
                f"({', '.join(sorted(domain.actions))})",
                prims_raw,
                name,
                f,
            )
            continue
        if not isinstance(node, YDict):
            r.error("expected a mapping with agents, duration, effort", prims_raw, name, f)
            continue
        for u in sorted(
            set(node) - {"agents", "duration", "effort", "recovery", "executor", "source", "spread"}
        ):
            r.error(f"unknown key {u!r}", node, u, f"{f}.{u}")
        before = len(r.issues)
        modes = r.modes(node.get("agents"), node, "agents", f"{f}.agents") or []
        if len(r.issues) != before:
            bad_agents.add(name)
        durations, efforts = r.values(
            node, modes, f, required=True, agents_ok=name not in bad_agents
        )
        costs = {
            m: Cost(durations[m], efforts[m]) for m in modes if m in durations and m in efforts
        }
        executor = ExecutorBinding("sim")
        ex = node.get("executor")
        if isinstance(ex, str):
            executor = ExecutorBinding(ex)
        elif isinstance(ex, dict) and isinstance(ex.get("name"), str):
            params = ex.get("params", {})
            if not isinstance(params, dict):
                r.error("executor params must be a mapping", ex, "params", f"{f}.executor.params")
                params = {}
            executor = ExecutorBinding(ex["name"], dict(params))
        elif ex is not None:
            r.error("executor is a name or {name, params}", node, "executor", f"{f}.executor")
        spread = None
        if "spread" in node:
            spread = r.number(node["spread"], node, "spread", f"{f}.spread", kind="spread")
        schema = domain.actions[name]
        primitives[name] = PrimitiveSpec(
            name,
            schema.parameters,
            costs,
            tuple(r.recoveries(node.get("recovery"), node, "recovery", f"{f}.recovery")),
            executor,
            line_of(prims_raw, name),
            spread,
        )
    for name in sorted(set(domain.actions) - set(primitives)):
        r.issues.append(
            Issue(
                f"domain action {name!r} has no entry in primitives (agents, duration, effort)",
                path,
                getattr(prims_raw, "line", None),
                "primitives",
            )
        )

    # With the agents section in error, the crew is every agent the primitives name (the
    # cell fails on that error anyway; this only keeps the rest from echoing it).
    crew = r.crew or Crew.of(
        **dict.fromkeys(
            (a.value for p in primitives.values() for m in p.costs for a in m.agents), "robot"
        )
        or {"robot": "robot"}
    )
    r.crew = crew
    comps_raw = data.get("composites") or YDict()
    composites: dict[str, CompositeSpec] = {}
    if not isinstance(comps_raw, dict):
        r.error(
            "expected a mapping of composite name -> settings", data, "composites", "composites"
        )
        comps_raw = YDict()
    for name, node in comps_raw.items():
        f = f"composites.{name}"
        if name in domain.actions:
            r.error(f"composite {name!r} has the name of a primitive", comps_raw, name, f)
            continue
        if not isinstance(node, YDict):
            r.error("expected a mapping with parameters and steps", comps_raw, name, f)
            continue
        for u in sorted(
            set(node)
            - {"parameters", "steps", "agents", "duration", "effort", "recovery", "source"}
        ):
            r.error(f"unknown key {u!r}", node, u, f"{f}.{u}")
        params = _params(node.get("parameters"), r, node, "parameters", f"{f}.parameters")
        for p in params:
            if p.type != "object" and p.type not in domain.types:
                r.error(f"unknown type {p.type!r}", node, "parameters", f"{f}.parameters.{p.name}")
        steps_raw = node.get("steps")
        steps: list[Step] = []
        if not isinstance(steps_raw, list) or not steps_raw:
            r.error("a composite needs a non-empty list of steps", node, "steps", f"{f}.steps")
        else:
            for k, s in enumerate(steps_raw):
                st = r.step(s, steps_raw, k, f"{f}.steps[{k}]")
                if st is not None:
                    steps.append(st)
        # every team the steps' primitives allow (a composite can do no other), in crew order
        modes = sorted({m for p in primitives.values() for m in p.costs}, key=crew.team_order)
        for st in steps:
            if st.ref.action in primitives:
                modes = [m for m in modes if m in primitives[st.ref.action].costs]
        steps_ok = not any(st.ref.action in bad_agents for st in steps)
        agents_ok = True
        if "agents" in node:
            before = len(r.issues)
            allowed = r.modes(node["agents"], node, "agents", f"{f}.agents") or []
            agents_ok = len(r.issues) == before
            for m in allowed if steps_ok else ():
                if m not in modes:
                    r.error(
                        f"agent {m.value!r} is not allowed by every step",
                        node,
                        "agents",
                        f"{f}.agents",
                    )
            modes = [m for m in modes if m in allowed]
        if not modes and steps and steps_ok:
            r.error("no agent can do every step", node, "steps", f"{f}.steps")
        costs = {
            m: Cost(
                sum(
                    primitives[s.ref.action].costs[m].duration
                    for s in steps
                    if s.ref.action in primitives
                ),
                sum(
                    primitives[s.ref.action].costs[m].effort
                    for s in steps
                    if s.ref.action in primitives
                ),
            )
            for m in modes
        }
        durations, efforts = r.values(node, modes, f, required=False, agents_ok=agents_ok)
        costs = {
            m: Cost(durations.get(m, c.duration), efforts.get(m, c.effort))
            for m, c in costs.items()
        }
        composites[name] = CompositeSpec(
            name,
            tuple(params),
            tuple(steps),
            tuple(modes),
            costs,
            tuple(r.recoveries(node.get("recovery"), node, "recovery", f"{f}.recovery")),
            line_of(comps_raw, name),
        )
    lib = ActionLibrary(domain, path, primitives, composites, crew=crew)
    _check_refs(lib, r)
    return replace(lib, broken=_broken(lib, r.issues)), r.issues


def _broken(lib: ActionLibrary, issues: list[Issue]) -> frozenset[str]:
    """The actions whose entries the issues are about (by their field ``primitives.NAME...``
    or ``composites.NAME...``), those whose domain schema has an error or no entry here, and
    the composites with a step on a broken or unknown primitive."""
    broken = {
        parts[1]
        for i in issues
        if i.field and len(parts := i.field.split(".", 2)) > 1
        if parts[0] in ("primitives", "composites")
    }
    broken |= lib.domain.broken | (set(lib.domain.actions) - set(lib.primitives))
    for c in lib.composites.values():
        if any(s.ref.action in broken or s.ref.action not in lib.primitives for s in c.steps):
            broken.add(c.name)
    return frozenset(broken)


def _check_refs(lib: ActionLibrary, r: _Reader) -> None:
    """Steps and recoveries name known primitives with the right number of arguments, and use
    only their owner's parameters and the domain's constants."""

    def check(step: Step, owner_params: tuple[Parameter, ...], where: str) -> None:
        ref = step.ref
        if ref.action not in lib.primitives:
            r.issues.append(Issue(f"unknown primitive {ref.action!r}", lib.path, step.line, where))
            return
        params = lib.primitives[ref.action].parameters
        if len(params) != len(ref.args):
            r.issues.append(
                Issue(
                    f"{ref.action} takes {len(params)} arguments, got {len(ref.args)}",
                    lib.path,
                    step.line,
                    where,
                )
            )
            return
        owner = {p.name: p.type for p in owner_params}
        for arg, param in zip(ref.args, params, strict=True):
            if arg.startswith("?"):
                if arg not in owner:
                    r.issues.append(
                        Issue(f"{arg} is not a parameter here", lib.path, step.line, where)
                    )
                    continue
                typ = owner[arg]
            elif arg in lib.domain.constants:
                typ = lib.domain.constants[arg]
            else:
                r.issues.append(
                    Issue(
                        f"unknown constant {arg!r} (domain constants: "
                        f"{', '.join(sorted(lib.domain.constants)) or 'none'})",
                        lib.path,
                        step.line,
                        where,
                    )
                )
                continue
            if not lib.domain.is_subtype(typ, param.type):
                r.issues.append(
                    Issue(
                        f"argument {arg} of {ref.action} has type {typ}, expected {param.type}",
                        lib.path,
                        step.line,
                        where,
                    )
                )

    for p in lib.primitives.values():
        for rec in p.recovery:
            for st in rec.steps:
                check(st, p.parameters, f"primitives.{p.name}.recovery.{rec.name}")
    for c in lib.composites.values():
        names = [s.ref.action for s in c.steps]
        for k, st in enumerate(c.steps):
            check(st, c.parameters, f"composites.{c.name}.steps[{k}]")
        for rec in c.recovery:
            if rec.after is not None and rec.after not in names:
                r.issues.append(
                    Issue(
                        f"recovery {rec.name!r}: 'after: {rec.after}' is not a step of {c.name}",
                        lib.path,
                        rec.line,
                        f"composites.{c.name}.recovery",
                    )
                )
            for st in rec.steps:
                check(st, c.parameters, f"composites.{c.name}.recovery.{rec.name}")
