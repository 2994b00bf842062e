"""The ROS 2 bindings file (``ros2.yaml``): which robot primitives run as which ROS 2 action or
service, how a goal is built from a primitive, how its outcome is read, and which topics are
sensors and liveness.

Layout (every key but ``bindings`` optional)::

    connect_timeout: 5                  # seconds to wait for the servers at start
    liveness: {topic: /robot/alive, type: std_msgs/msg/Header, deadline: 0.5, role: robot}
    bindings:
      motion:                           # an executor binding name of actions.yaml, or a
        action: pkg/action/Type         #   primitive name (a primitive's own entry wins)
        name: /robot/motion             # the action server
        agents: [robot, both]           # the modes it runs (default: robot, both)
        params: {speed: 0.25}           # more template values, over actions.yaml's params
        goal: {target: {frame: "{?to}"}, id: "{primitive_id}", duration: "{nominal}"}
        success: error_code.val == 1    # over the result; omitted: the goal's status decides
        message: {field: error_code.val, codes: {-1: planning failed}}   # or a field path
        feedback: progress              # a feedback field shown as progress
        timeout: 30                     # wall-clock seconds for the result
      gripper:
        service: pkg/srv/Type           # a service: ``request:`` instead of ``goal:``
        name: /robot/gripper
        request: {command: "{action} {?p}"}
        success: success
        message: message
    sensors:
      - topic: /robot/grasp_lost
        type: std_msgs/msg/String
        when: data != ""                # optional, over the message
        name: "grasp lost: {data}"
        delete: ["gripped({data})"]     # atoms the event removes; ``add:`` atoms it adds

Templates: a goal or request is a mapping shaped like the message; a leaf string may hold
``{placeholders}`` (``{{`` and ``}}`` for braces). A leaf that is one placeholder takes the
value's own type (a number stays a number); otherwise the text is formatted. Goal placeholders:
``{?p}`` an argument of the primitive by its PDDL parameter name; ``{primitive}`` its instance
(``move(ply1, home, table)``), ``{action}`` the binding parameter of that name when there is
one, else the primitive's name; ``{task}``, ``{mode}``, ``{nominal}`` (the model's
duration, seconds) and ``{primitive_id}`` (the instance's number among the cell's ground
primitives, sorted by name, from 1: for interfaces without a string field); any other name is a
binding parameter. Sensor placeholders are field paths of the message (``{header.frame_id}``).

Expressions (``success``, ``when``) are parsed, never ``eval``-ed: field paths, constants
(numbers, strings, true/false), ``== != < <= > >= in not in``, ``and or not`` and unary minus;
nothing else (no calls, no subscripts, no names but fields).
"""

from __future__ import annotations

import ast
import itertools
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from hatp.common import DEFAULT_CREW, Mode
from hatp.errors import Issue, ModelError
from hatp.model.actions import mode_of, team_names
from hatp.model.cell import Cell
from hatp.model.conditions import Atom
from hatp.model.refs import parse_ref, task_name
from hatp.model.yamlio import IssueCollector, YDict, line_of, load_yaml

BUILTINS = frozenset({"primitive", "action", "task", "mode", "nominal", "primitive_id"})
"""Goal placeholders every binding knows (``action`` gives way to a binding parameter)."""
DEFAULT_AGENTS = (Mode.ROBOT, Mode.BOTH)
"""The modes a binding runs unless it says: those the robot takes part in."""
DEFAULT_CONNECT_TIMEOUT = 5.0
"""Seconds to wait for the bound servers at start (discovery takes ~0.1 s on one machine)."""

_PLACEHOLDER = re.compile(r"\{\{|\}\}|\{([^{}]*)\}|[{}]")
_FIELD = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")
_NAME = re.compile(r"^\??[A-Za-z_][\w-]*$")


# --- templates ----------------------------------------------------------------------------------


def placeholders(text: str) -> list[str]:
    """The placeholder names of a template string.

    Raises:
        ValueError: a lone brace or an empty placeholder.
    """
    names = []
    for m in _PLACEHOLDER.finditer(text):
        token = m.group(0)
        if token in ("{{", "}}"):
            continue
        if m.group(1) is None or not m.group(1).strip():
            raise ValueError(f"{text!r}: a lone or empty brace (write {{{{ or }}}} for a brace)")
        names.append(m.group(1).strip())
    return names


def render(template: Any, lookup: Callable[[str], Any]) -> Any:
    """``template`` with its placeholders replaced by ``lookup(name)``.

    A mapping renders key by key; a string that is exactly one placeholder becomes the value
    itself; any other string is formatted; other values stay as they are.
    """
    if isinstance(template, Mapping):
        return {k: render(v, lookup) for k, v in template.items()}
    if not isinstance(template, str):
        return template
    whole = _PLACEHOLDER.fullmatch(template)
    if whole is not None and whole.group(1) is not None:
        return lookup(whole.group(1).strip())

    def one(m: re.Match[str]) -> str:
        token = m.group(0)
        if token in ("{{", "}}"):
            return token[0]
        return str(lookup(m.group(1).strip()))

    return _PLACEHOLDER.sub(one, template)


def template_names(template: Any) -> list[str]:
    """Every placeholder of a template (strings at any depth)."""
    if isinstance(template, Mapping):
        return [n for v in template.values() for n in template_names(v)]
    return placeholders(template) if isinstance(template, str) else []


# --- expressions --------------------------------------------------------------------------------

_COMPARE: dict[type[ast.cmpop], Callable[[Any, Any], bool]] = {
    ast.Eq: lambda a, b: bool(a == b),
    ast.NotEq: lambda a, b: bool(a != b),
    ast.Lt: lambda a, b: bool(a < b),
    ast.LtE: lambda a, b: bool(a <= b),
    ast.Gt: lambda a, b: bool(a > b),
    ast.GtE: lambda a, b: bool(a >= b),
    ast.In: lambda a, b: a in b,
    ast.NotIn: lambda a, b: a not in b,
}
_CONSTANTS = {"true": True, "false": False}


def _path(node: ast.expr) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _path(node.value)
        return None if base is None else f"{base}.{node.attr}"
    return None


@dataclass(frozen=True)
class Expr:
    """A safe expression over a message's fields (``error_code.val == 1``).

    Attributes:
        source: The text as written.
        fields: The field paths it reads.
    """

    source: str
    fields: tuple[str, ...]
    _tree: ast.Expression = field(repr=False, compare=False)

    @classmethod
    def parse(cls, source: str) -> Expr:
        """Parse and check ``source``.

        Raises:
            ValueError: a syntax error or anything besides fields, constants, comparisons,
                ``and``/``or``/``not`` and unary minus.
        """
        try:
            tree = ast.parse(source.strip(), mode="eval")
        except SyntaxError as exc:
            raise ValueError(f"{source!r}: syntax error ({exc.msg})") from None
        fields: list[str] = []

        def check(node: ast.AST) -> None:
            if isinstance(node, ast.BoolOp | ast.Compare | ast.UnaryOp):
                if isinstance(node, ast.UnaryOp) and not isinstance(node.op, ast.Not | ast.USub):
                    raise ValueError(f"{source!r}: only 'not' and '-' as unary operators")
                if isinstance(node, ast.Compare) and not all(
                    type(op) in _COMPARE for op in node.ops
                ):
                    raise ValueError(f"{source!r}: an unknown comparison")
                for child in ast.iter_child_nodes(node):
                    if not isinstance(child, ast.boolop | ast.cmpop | ast.unaryop):
                        check(child)
                return
            if isinstance(node, ast.Tuple | ast.List):
                for child in node.elts:
                    check(child)
                return
            if isinstance(node, ast.Constant):
                if not isinstance(node.value, int | float | str | bool):
                    raise ValueError(f"{source!r}: constant {node.value!r} not allowed")
                return
            path = _path(node) if isinstance(node, ast.expr) else None
            if path is None:
                raise ValueError(
                    f"{source!r}: {type(node).__name__} not allowed (fields, constants, "
                    "comparisons, and/or/not)"
                )
            if path not in _CONSTANTS and not path.startswith("_") and "._" not in path:
                fields.append(path)
                return
            if path not in _CONSTANTS:
                raise ValueError(f"{source!r}: field {path!r}: no name may start with '_'")

        check(tree.body)
        return cls(source, tuple(dict.fromkeys(fields)), tree)

    def evaluate(self, lookup: Callable[[str], Any]) -> Any:
        """The value, with ``lookup(path)`` giving each field's value."""
        return self._eval(self._tree.body, lookup)

    def _eval(self, node: ast.AST, lookup: Callable[[str], Any]) -> Any:
        if isinstance(node, ast.BoolOp):
            values = (self._eval(v, lookup) for v in node.values)
            return all(values) if isinstance(node.op, ast.And) else any(values)
        if isinstance(node, ast.UnaryOp):
            value = self._eval(node.operand, lookup)
            return (not value) if isinstance(node.op, ast.Not) else -value
        if isinstance(node, ast.Compare):
            left = self._eval(node.left, lookup)
            for op, right_node in zip(node.ops, node.comparators, strict=True):
                right = self._eval(right_node, lookup)
                if not _COMPARE[type(op)](left, right):
                    return False
                left = right
            return True
        if isinstance(node, ast.Tuple | ast.List):
            return tuple(self._eval(e, lookup) for e in node.elts)
        if isinstance(node, ast.Constant):
            return node.value
        path = _path(node) if isinstance(node, ast.expr) else None
        assert path is not None  # checked by parse
        return _CONSTANTS[path] if path in _CONSTANTS else lookup(path)


# --- the file -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class MessageRule:
    """Where a failure's reason is read: a field, and names for its integer codes."""

    path: str
    codes: Mapping[int, str] = field(default_factory=dict)

    def text(self, value: Any) -> str:
        """The reason for a field value."""
        if self.codes and isinstance(value, int) and not isinstance(value, bool):
            return self.codes.get(value, f"code {value}")
        return str(value)


@dataclass(frozen=True)
class RosBinding:
    """One action or service binding.

    Attributes:
        key: The executor binding name or primitive name it is filed under.
        kind: ``action`` or ``service``.
        interface: ``pkg/action/Type`` or ``pkg/srv/Type``.
        name: The server's name (``/robot/motion``).
        goal: The goal (or request) template.
        agents: The modes it runs; other modes go to the fallback executor.
        params: Template values over the primitive's ``executor.params``.
        success: What a succeeded goal's result must satisfy (None: the status decides).
        message: Where a failure's reason is read (None: a generic reason).
        feedback: The feedback field shown as progress.
        timeout: Wall-clock seconds a result may take (None: the central node's timeout).
        line: Where it is defined.
        lines: Where each of its keys is.
    """

    key: str
    kind: Literal["action", "service"]
    interface: str
    name: str
    goal: Mapping[str, Any]
    agents: tuple[Mode, ...] = DEFAULT_AGENTS
    params: Mapping[str, Any] = field(default_factory=dict)
    success: Expr | None = None
    message: MessageRule | None = None
    feedback: str | None = None
    timeout: float | None = None
    line: int | None = None
    lines: Mapping[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class SensorTopic:
    """A topic whose messages are sensor events.

    Attributes:
        topic: The topic.
        type: ``pkg/msg/Type``.
        name: The event's name (a template over the message's fields).
        add: Atoms the event adds (templates).
        delete: Atoms it removes (templates).
        when: Which messages count (None: all).
        line: Where it is defined.
    """

    topic: str
    type: str
    name: str
    add: tuple[str, ...] = ()
    delete: tuple[str, ...] = ()
    when: Expr | None = None
    line: int | None = None


@dataclass(frozen=True)
class Liveness:
    """A topic whose every message is a heartbeat of the robot (``/joint_states`` will do).

    Attributes:
        topic: The topic.
        type: ``pkg/msg/Type``.
        deadline: Seconds of silence before the robot lane stops.
        role: The name the central node's watchdog knows it by.
        line: Where it is defined.
    """

    topic: str
    type: str
    deadline: float
    role: str = "robot"
    line: int | None = None


@dataclass(frozen=True)
class Bindings:
    """A bindings file, read against a cell.

    Attributes:
        path: The file.
        bindings: Key (binding or primitive name) -> binding.
        sensors: Sensor topics.
        liveness: The robot's heartbeat topic, if any.
        connect_timeout: Seconds to wait for the servers at start.
        primitive_ids: Ground primitive instance -> its number (``{primitive_id}``).
    """

    path: Path
    bindings: Mapping[str, RosBinding]
    sensors: tuple[SensorTopic, ...] = ()
    liveness: Liveness | None = None
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT
    primitive_ids: Mapping[str, int] = field(default_factory=dict)

    def lookup(self, action: str, executor: str, mode: Mode) -> RosBinding | None:
        """The binding that runs primitive ``action`` (executor binding ``executor``) in
        ``mode``: the primitive's own entry, else its executor binding's; None: the fallback."""
        for key in (action, executor):
            b = self.bindings.get(key)
            if b is not None:
                return b if mode in b.agents else None
        return None

    def binds(self, cell: Cell, action: str) -> bool:
        """Whether primitive ``action`` goes to ROS 2 in any mode."""
        spec = cell.library.primitives.get(action)
        if spec is None:
            return False
        return any(self.lookup(action, spec.executor.name, m) for m in spec.costs)


def primitive_ids(cell: Cell) -> dict[str, int]:
    """Every ground primitive instance of ``cell`` -> its number from 1, in name order (the
    same in every process that reads the same cell)."""
    names: list[str] = []
    for spec in cell.library.primitives.values():
        choices = [
            sorted(o for o, t in cell.objects.items() if cell.domain.is_subtype(t, p.type))
            for p in spec.parameters
        ]
        names += [task_name(spec.name, args) for args in itertools.product(*choices)]
    return {name: k for k, name in enumerate(sorted(names), start=1)}


def _interface(value: Any, kind: str) -> str | None:
    parts = value.split("/") if isinstance(value, str) else []
    if len(parts) == 3 and parts[1] == kind and all(_NAME.match(p) for p in parts):
        return str(value)
    return None


def _ros_name(value: Any) -> bool:
    return isinstance(value, str) and bool(re.fullmatch(r"/?[A-Za-z_~][\w/]*", value))


def _seconds(r: IssueCollector, node: YDict, key: str, where: str) -> float | None:
    raw = node.get(key)
    if raw is None:
        return None
    if isinstance(raw, bool) or not isinstance(raw, int | float) or not math.isfinite(raw):
        r.error(f"expected seconds (a number), got {raw!r:.40}", node, key, where)
        return None
    if raw <= 0:
        r.error(f"must be above 0 seconds, got {raw}", node, key, where)
        return None
    return float(raw)


def _expr(r: IssueCollector, node: YDict, key: str, where: str) -> Expr | None:
    raw = node.get(key)
    if raw is None:
        return None
    try:
        return Expr.parse(str(raw) if not isinstance(raw, bool) else str(raw).lower())
    except ValueError as exc:
        r.error(str(exc), node, key, where)
        return None


def _field_path(r: IssueCollector, node: YDict, key: str, where: str) -> str | None:
    raw = node.get(key)
    if raw is None:
        return None
    if not isinstance(raw, str) or not _FIELD.match(raw) or "._" in raw or raw.startswith("_"):
        r.error(f"expected a field path like 'result.code', got {raw!r:.40}", node, key, where)
        return None
    return raw


class _Reader(IssueCollector):
    """Collects the issues of one bindings file."""

    def __init__(self, path: Path, own: set[str]) -> None:
        super().__init__(path)
        self.own = own
        """Primitives with an entry of their own (their executor binding's entry skips them)."""


def _binding(r: _Reader, cell: Cell, key: str, node: Any, where: str) -> RosBinding | None:
    if not isinstance(node, YDict):
        r.error("expected a mapping with action or service, name, goal", node, None, where)
        return None
    kind: Literal["action", "service"] = "service" if "service" in node else "action"
    template_key = "request" if kind == "service" else "goal"
    allowed = {kind, "name", template_key, "agents", "params", "success", "message"}
    allowed |= {"feedback", "timeout"} if kind == "action" else {"timeout"}
    for u in sorted(set(node) - allowed):
        hint = " (a service has no feedback)" if u == "feedback" else ""
        r.error(f"unknown key {u!r}{hint}", node, u, f"{where}.{u}")
    if "action" in node and "service" in node:
        r.error("give one of action and service", node, "service", where)
    interface = _interface(node.get(kind), "srv" if kind == "service" else "action")
    if interface is None:
        r.error(
            f"{kind}: expected 'package/{'srv' if kind == 'service' else 'action'}/Type', "
            f"got {node.get(kind)!r:.60}",
            node,
            kind if kind in node else None,
            f"{where}.{kind}",
        )
    name = node.get("name")
    if not _ros_name(name):
        r.error(f"expected a ROS name like /robot/motion, got {name!r:.60}", node, "name", where)
    goal = node.get(template_key, YDict())
    if not isinstance(goal, dict):
        r.error(
            f"{template_key}: expected a mapping shaped like the message",
            node,
            template_key,
            f"{where}.{template_key}",
        )
        goal = {}
    crew = cell.crew
    # unless it says: every mode a robot takes part in (the default crew's robot and both)
    agents: tuple[Mode, ...] = (
        DEFAULT_AGENTS
        if crew == DEFAULT_CREW
        else tuple(
            sorted(
                {m for p in cell.library.primitives.values() for m in p.costs if crew.robotic(m)},
                key=crew.team_order,
            )
        )
    )
    raw_agents = node.get("agents")
    if raw_agents is not None:
        if (
            not isinstance(raw_agents, list)
            or not raw_agents
            or any(mode_of(crew, a) is None for a in raw_agents)
        ):
            r.error(
                f"agents: expected a list of {team_names(crew)}", node, "agents", f"{where}.agents"
            )
        else:
            agents = tuple(m for a in raw_agents if (m := mode_of(crew, a)) is not None)
    params = node.get("params", {})
    if not isinstance(params, dict):
        r.error("params: expected a mapping", node, "params", f"{where}.params")
        params = {}
    message: MessageRule | None = None
    raw_message = node.get("message")
    if isinstance(raw_message, YDict):
        codes_raw = raw_message.get("codes", {})
        path = _field_path(r, raw_message, "field", f"{where}.message.field")
        for u in sorted(set(raw_message) - {"field", "codes"}):
            r.error(f"unknown key {u!r}", raw_message, u, f"{where}.message.{u}")
        codes: dict[int, str] = {}
        if not isinstance(codes_raw, dict):
            r.error(
                "codes: expected integer code -> text",
                raw_message,
                "codes",
                f"{where}.message.codes",
            )
        else:
            for code, text in codes_raw.items():
                try:
                    codes[int(code)] = str(text)
                except ValueError:
                    r.error(
                        f"code {code!r} is not an integer",
                        codes_raw,
                        code,
                        f"{where}.message.codes",
                    )
        if path is not None:
            message = MessageRule(path, codes)
    elif raw_message is not None:
        path = _field_path(r, node, "message", f"{where}.message")
        message = MessageRule(path) if path is not None else None
    binding = RosBinding(
        key=key,
        kind=kind,
        interface=interface or "",
        name=str(name),
        goal=goal,
        agents=agents,
        params=dict(params),
        success=_expr(r, node, "success", f"{where}.success"),
        message=message,
        feedback=_field_path(r, node, "feedback", f"{where}.feedback"),
        timeout=_seconds(r, node, "timeout", f"{where}.timeout"),
        line=node.line,
        lines=dict(node.lines),
    )
    # Every placeholder must mean something for every primitive the binding runs.
    try:
        names = template_names(goal)
    except ValueError as exc:
        r.error(str(exc), node, template_key, f"{where}.{template_key}")
        return binding
    served = [
        p
        for p in cell.library.primitives.values()
        if p.name == key or (p.executor.name == key and p.name not in r.own)
    ]
    for prim in served:
        known = {p.name for p in prim.parameters} | BUILTINS | set(prim.executor.params)
        known |= set(binding.params)
        for n in names:
            if n not in known:
                r.error(
                    f"placeholder {{{n}}} is neither a parameter of {prim.name} "
                    f"({', '.join(p.name for p in prim.parameters)}), a binding parameter nor "
                    f"one of {', '.join(sorted(BUILTINS))}",
                    node,
                    template_key,
                    f"{where}.{template_key}",
                )
    return binding


def _atoms(r: _Reader, cell: Cell, node: YDict, key: str, where: str) -> tuple[str, ...]:
    raw = node.get(key, [])
    if not isinstance(raw, list):
        r.error("expected a list of atoms like 'gripped({data})'", node, key, f"{where}.{key}")
        return ()
    out = []
    for k, item in enumerate(raw):
        ref = parse_ref(re.sub(r"\{[^{}]*\}", "x", item)) if isinstance(item, str) else None
        if ref is None:
            r.error(
                f"expected an atom like 'gripped({{data}})', got {item!r:.40}",
                raw,
                k,
                f"{where}.{key}[{k}]",
            )
            continue
        arity = cell.domain.predicates.get(ref.action)
        if arity is None:
            known = ", ".join(sorted(cell.domain.predicates))
            r.error(f"unknown predicate {ref.action!r} ({known})", raw, k, f"{where}.{key}[{k}]")
        elif len(arity) != len(ref.args):
            r.error(
                f"{ref.action} takes {len(arity)} arguments, got {len(ref.args)}",
                raw,
                k,
                f"{where}.{key}[{k}]",
            )
        else:
            out.append(item)
    return tuple(out)


def _sensor(r: _Reader, cell: Cell, node: Any, raw: Any, k: int) -> SensorTopic | None:
    where = f"sensors[{k}]"
    if not isinstance(node, YDict):
        r.error("expected a mapping with topic, type, name", raw, k, where)
        return None
    for u in sorted(set(node) - {"topic", "type", "name", "add", "delete", "when"}):
        r.error(f"unknown key {u!r}", node, u, f"{where}.{u}")
    topic, typ = node.get("topic"), _interface(node.get("type"), "msg")
    if not _ros_name(topic):
        r.error(
            f"expected a topic like /robot/grasp_lost, got {topic!r:.60}",
            node,
            "topic",
            f"{where}.topic",
        )
    if typ is None:
        r.error(
            f"expected 'package/msg/Type', got {node.get('type')!r:.60}",
            node,
            "type",
            f"{where}.type",
        )
    name = node.get("name", str(topic))
    if not isinstance(name, str):
        r.error("name: expected text", node, "name", f"{where}.name")
        name = str(topic)
    add, delete = _atoms(r, cell, node, "add", where), _atoms(r, cell, node, "delete", where)
    for text, key in ((name, "name"), *((a, "add") for a in add), *((d, "delete") for d in delete)):
        try:
            bad = [n for n in placeholders(text) if not _FIELD.match(n)]
        except ValueError as exc:
            r.error(str(exc), node, key, f"{where}.{key}")
            continue
        for n in bad:
            r.error(
                f"placeholder {{{n}}} is not a field path of the message",
                node,
                key,
                f"{where}.{key}",
            )
    return SensorTopic(
        str(topic),
        typ or "",
        name,
        add,
        delete,
        _expr(r, node, "when", f"{where}.when"),
        line_of(raw, k),
    )


def load_bindings(path: Path, cell: Cell) -> Bindings:
    """Read a bindings file against ``cell``.

    Raises:
        ModelError: every issue found, each with its file, line and field.
    """
    data = load_yaml(path)
    if not isinstance(data, YDict) or not isinstance(data.get("bindings"), YDict):
        raise ModelError(
            Issue(
                "expected a mapping with a 'bindings' mapping",
                path,
                getattr(data, "line", 1),
                "bindings",
            )
        )
    raw = data["bindings"]
    executors = {p.executor.name for p in cell.library.primitives.values()}
    r = _Reader(path, {k for k in raw if k in cell.library.primitives})
    for u in sorted(set(data) - {"bindings", "sensors", "liveness", "connect_timeout"}):
        r.error(f"unknown section {u!r} (bindings, sensors, liveness, connect_timeout)", data, u, u)
    bindings: dict[str, RosBinding] = {}
    for key, node in raw.items():
        where = f"bindings.{key}"
        if key not in cell.library.primitives and key not in executors:
            r.error(
                f"{key!r} is neither a primitive nor an executor binding of the cell "
                f"({', '.join(sorted(executors | set(cell.library.primitives)))})",
                raw,
                key,
                where,
            )
            continue
        b = _binding(r, cell, key, node, where)
        if b is not None:
            bindings[key] = b
    sensors: list[SensorTopic] = []
    raw_sensors = data.get("sensors", [])
    if not isinstance(raw_sensors, list):
        r.error("sensors: expected a list of topics", data, "sensors", "sensors")
        raw_sensors = []
    for k, node in enumerate(raw_sensors):
        s = _sensor(r, cell, node, raw_sensors, k)
        if s is not None:
            sensors.append(s)
    liveness: Liveness | None = None
    live = data.get("liveness")
    if live is not None:
        if not isinstance(live, YDict):
            r.error("liveness: expected {topic, type, deadline}", data, "liveness", "liveness")
        else:
            for u in sorted(set(live) - {"topic", "type", "deadline", "role"}):
                r.error(f"unknown key {u!r}", live, u, f"liveness.{u}")
            typ = _interface(live.get("type"), "msg")
            if not _ros_name(live.get("topic")):
                r.error(
                    f"expected a topic, got {live.get('topic')!r:.60}",
                    live,
                    "topic",
                    "liveness.topic",
                )
            if typ is None:
                r.error(
                    f"expected 'package/msg/Type', got {live.get('type')!r:.60}",
                    live,
                    "type",
                    "liveness.type",
                )
            deadline = _seconds(r, live, "deadline", "liveness.deadline")
            if deadline is None and "deadline" not in live:
                r.error(
                    "missing deadline (seconds of silence before the robot stops)",
                    live,
                    None,
                    "liveness.deadline",
                )
            liveness = Liveness(
                str(live.get("topic")),
                typ or "",
                deadline or 1.0,
                str(live.get("role", "robot")),
                live.line,
            )
    connect = _seconds(r, data, "connect_timeout", "connect_timeout")
    if r.issues:
        raise ModelError(r.issues)
    return Bindings(
        path,
        bindings,
        tuple(sensors),
        liveness,
        DEFAULT_CONNECT_TIMEOUT if connect is None else connect,
        primitive_ids(cell),
    )


def atom_of(text: str) -> Atom | None:
    """A rendered atom text (``gripped(ply4)``) as an atom; None when malformed."""
    ref = parse_ref(text)
    return None if ref is None else (ref.action, *ref.args)
