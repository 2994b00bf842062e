"""Typed messages of the cell bus and their JSON wire format.

Every message is a frozen dataclass with a ``TYPE`` tag. On the wire it is UTF-8 JSON::

    {"type": "gesture", "body": {"time": 12.5, "label": "Inspection", "confidence": 0.93, ...}}

:func:`decode` checks the tag and every field against the dataclass's type hints (``float``
accepts integers, lists become tuples, nested dataclasses are decoded recursively) and raises
:class:`MessageError` on anything else, so a bus can log and drop a malformed message instead of
handing a half-valid one to a node. Numbers must be finite (no ``NaN``, ``Infinity`` or a literal
too large for a float), and free-form objects (an event's data, a binding's parameters) may nest
at most :data:`MAX_DEPTH` levels.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, ClassVar

from hatp.errors import ModelError
from hatp.execution.events import Event, EventKind
from hatp.planning.plan import Plan
from hatp.planning.snapshot import ExecutionSnapshot


class MessageError(ValueError):
    """A payload that is not a valid message (bad JSON, unknown type, wrong field)."""


MAX_DEPTH = 32
"""How deep the free-form values of a message (``dict[str, Any]`` fields) may nest."""


@dataclass(frozen=True)
class SkeletonFrame:
    """One 3D skeleton from a pose node.

    Attributes:
        time: Capture time (seconds, the camera's clock).
        camera: Which camera saw it.
        layout: Joint layout name (``hatp.recognition.layouts``).
        joints: One ``(x, y, z)`` per joint, metres; a coordinate the camera did not see is
            ``None`` (``null`` on the wire: NaN is no JSON, and the decoder refuses it).
        frame: Frame number in the stream.
    """

    TYPE: ClassVar[str] = "skeleton"
    time: float
    camera: str
    layout: str
    joints: tuple[tuple[float | None, ...], ...]
    frame: int = 0


@dataclass(frozen=True)
class GestureEvent:
    """A gesture recognised by the recogniser node.

    Attributes:
        time: When it was recognised (seconds, the sender's clock).
        label: The gesture label (a key of ``gestures.yaml``).
        confidence: The recogniser's confidence in [0, 1].
        source: Which node sent it.
    """

    TYPE: ClassVar[str] = "gesture"
    time: float
    label: str
    confidence: float = 1.0
    source: str = ""


@dataclass(frozen=True)
class Command:
    """An operator command from a button or a script (the same path as a gesture).

    Attributes:
        gesture: The gesture label it stands for.
        source: Who sent it (``dashboard``, ``script``).
    """

    TYPE: ClassVar[str] = "command"
    gesture: str
    source: str = ""


@dataclass(frozen=True)
class PlanEntry:
    """One task of a plan: who does it and when (cell seconds)."""

    task: str
    mode: str
    start: float
    end: float


@dataclass(frozen=True)
class PlanMessage:
    """A plan the central node adopted (first plan or replan).

    Attributes:
        time: Cell time of the plan.
        replan: False for the first plan.
        reason: Why it was made.
        planning_ms: Planning time.
        status: The solver's proof status.
        cost: The plan's cost.
        tasks: The planned tasks.
    """

    TYPE: ClassVar[str] = "plan"
    time: float
    replan: bool
    reason: str
    planning_ms: float
    status: str
    cost: float | None
    tasks: tuple[PlanEntry, ...]


@dataclass(frozen=True)
class Dispatch:
    """A task sent to its agent(s)."""

    TYPE: ClassVar[str] = "dispatch"
    time: float
    task: str
    mode: str
    from_step: int = 0


@dataclass(frozen=True)
class ActionStatus:
    """How a task or one of its steps stands.

    Attributes:
        time: Cell time.
        task: The task.
        status: The event kind behind it (``step``, ``task-done``, ``failure``, ...).
        detail: The event's details.
    """

    TYPE: ClassVar[str] = "status"
    time: float
    task: str
    status: str
    detail: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class WorldChange:
    """The world state changed (a step's effects or a sensor event).

    Attributes:
        time: Cell time.
        source: The step or sensor behind it.
        add: Facts that became true (``at(ply1, mould)``).
        delete: Facts that became false.
        atoms: The whole state after the change.
    """

    TYPE: ClassVar[str] = "world"
    time: float
    source: str
    add: tuple[str, ...] = ()
    delete: tuple[str, ...] = ()
    atoms: tuple[tuple[str, ...], ...] = ()


@dataclass(frozen=True)
class JournalEvent:
    """One central-node event as journaled (the dashboard's and a replay's source)."""

    TYPE: ClassVar[str] = "event"
    seq: int
    time: float
    kind: str
    task: str | None
    data: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_event(cls, event: Event) -> JournalEvent:
        """Wrap a central-node event."""
        return cls(event.seq, event.time, event.kind.value, event.task, dict(event.data))

    def to_event(self) -> Event:
        """The central-node event back.

        Raises:
            MessageError: an unknown event kind.
        """
        try:
            kind = EventKind(self.kind)
        except ValueError:
            raise MessageError(f"unknown event kind {self.kind!r}") from None
        return Event(self.time, kind, self.task, dict(self.data), self.seq)


@dataclass(frozen=True)
class Heartbeat:
    """A node says it is alive.

    Attributes:
        node: The node's role (``cell``, ``recogniser``, ``planner``).
        time: The sender's monotonic clock (seconds).
        seq: Counts up from 0 per node run.
        run: The sender's run: a random id each node process draws at start, so that a second
            process claiming the same role, or a recorded heartbeat played back, is told apart
            from the node itself (:class:`~hatp.transport.heartbeat.HeartbeatCheck`).
    """

    TYPE: ClassVar[str] = "heartbeat"
    node: str
    time: float
    seq: int = 0
    run: str = ""


@dataclass(frozen=True)
class PlanRequest:
    """Ask the planner service for a plan.

    Attributes:
        snapshot: Where the run stands (``None``: a first plan from the cell's initial state),
            in the format of :meth:`ExecutionSnapshot.to_dict`, checked field by field on
            decode.
        objective: The objective kind for this plan (``None``: the service's own).
        time_limit: The planning budget for this plan, seconds (``None``: the service's own).
    """

    TYPE: ClassVar[str] = "plan-request"
    snapshot: ExecutionSnapshot | None = None
    objective: str | None = None
    time_limit: float | None = None


class PlanErrorKind(StrEnum):
    """Why a plan reply has no plan."""

    NONE = ""
    """It has a plan."""
    INVALID_PLAN = "invalid-plan"
    """The solver's plan did not validate (counted as such by the central node)."""
    NO_PLAN = "no-plan"
    """Nothing feasible is left, or the snapshot names what the cell cannot ground."""
    BAD_REQUEST = "bad-request"
    """The request was not a plan request (a protocol problem, not a planning one)."""


@dataclass(frozen=True)
class PlanReply:
    """The planner service's answer.

    Attributes:
        plan: The plan in hatp's plan format (:meth:`Plan.to_dict`, checked on decode);
            ``None`` on error.
        planning_ms: Planning time.
        error: Why there is no plan.
        kind: What kind of error it is (:class:`PlanErrorKind` values).
    """

    TYPE: ClassVar[str] = "plan-reply"
    plan: Plan | None
    planning_ms: float = 0.0
    error: str = ""
    kind: str = PlanErrorKind.NONE.value


@dataclass(frozen=True)
class SensorReading:
    """A sensor event reported with an execution result (``ply detected: ply1``)."""

    name: str
    add: tuple[tuple[str, ...], ...] = ()
    delete: tuple[tuple[str, ...], ...] = ()


@dataclass(frozen=True)
class ExecRequest:
    """The central node asks the cell node to execute one primitive.

    Attributes:
        run: The central node's run id (results of an earlier run are ignored).
        handle: The request's handle, unique within the run.
        task: The task the primitive belongs to.
        primitive: The ground primitive (``gripper-activation(ply1)``).
        mode: Who executes it (``human``, ``robot``, ``both``).
        binding: The executor binding's name (``actions.yaml``).
        params: The binding's parameters.
        nominal: The model's duration (seconds).
        spread: The cell file's coefficient of variation of the duration, if any.
    """

    TYPE: ClassVar[str] = "exec-request"
    run: str
    handle: int
    task: str
    primitive: str
    mode: str
    binding: str
    nominal: float
    params: dict[str, Any] = field(default_factory=dict)
    spread: float | None = None


@dataclass(frozen=True)
class ExecControl:
    """Change a running execution: ``cancel`` it, or ``finish`` a human action now (DrapeNext).

    Attributes:
        run: The central node's run id.
        handle: The execution.
        op: ``cancel`` or ``finish``.
    """

    TYPE: ClassVar[str] = "exec-control"
    run: str
    handle: int
    op: str


@dataclass(frozen=True)
class ExecResult:
    """How an execution ended, from the cell node.

    Attributes:
        run: The central node's run id it answers.
        handle: The execution.
        status: ``succeeded``, ``failed`` or ``cancelled``.
        message: Why it failed.
        sensors: What the sensors saw meanwhile.
        sender: The role of the node that executed it (``cell``); the central node takes
            results from the cell node only.
    """

    TYPE: ClassVar[str] = "exec-result"
    run: str
    handle: int
    status: str
    message: str = ""
    sensors: tuple[SensorReading, ...] = ()
    sender: str = ""


Message = (
    SkeletonFrame
    | GestureEvent
    | Command
    | PlanMessage
    | Dispatch
    | ActionStatus
    | WorldChange
    | JournalEvent
    | Heartbeat
    | PlanRequest
    | PlanReply
    | ExecRequest
    | ExecControl
    | ExecResult
)
"""Anything that travels on the bus."""

MESSAGE_TYPES: Mapping[str, type[Message]] = types.MappingProxyType(
    {cls.TYPE: cls for cls in typing.get_args(Message)}
)
"""Wire tag -> message class (read-only)."""


# Every message class gets its encoder and its checking decoder built once, here, from its type
# hints: resolving hints and walking ``dataclasses`` per message made a plan message cost more
# than half a millisecond to encode and decode.
_NESTED = (PlanEntry, SensorReading)
# Values with a documented JSON format of their own travel in it, checked by their parser.
_DOCUMENTED = (ExecutionSnapshot, Plan)

Converter = Callable[[object, str], Any]
"""Checks and converts one decoded JSON value (``where`` names it in errors)."""


def _converter(tp: Any) -> Converter:
    """The checking converter of values of type ``tp``."""
    origin = typing.get_origin(tp)
    if tp is Any:
        return _free_form
    if origin in (types.UnionType, typing.Union):
        options = [a for a in typing.get_args(tp) if a is not type(None)]
        nullable = len(options) < len(typing.get_args(tp))
        converters = [_converter(a) for a in options]
        if len(converters) == 1:
            # An optional value: its own error says what is wrong with it.
            (single,) = converters

            def optional(value: object, where: str) -> Any:
                return None if value is None and nullable else single(value, where)

            return optional

        def union(value: object, where: str) -> Any:
            if value is None and nullable:
                return None
            for convert in converters:
                try:
                    return convert(value, where)
                except MessageError:
                    continue
            raise MessageError(f"{where}: {value!r} does not fit {tp}")

        return union
    if tp in _DOCUMENTED:
        return _documented(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return _builder(tp)
    if tp in (bool, int, float, str):
        return _scalar(tp)
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            item = _converter(args[0])

            def sequence(value: object, where: str) -> Any:
                if not isinstance(value, list):
                    raise MessageError(f"{where}: {value!r} is not a list")
                return tuple(item(v, f"{where}[{k}]") for k, v in enumerate(value))

            return sequence
        items = [_converter(a) for a in args]

        def fixed(value: object, where: str) -> Any:
            if not isinstance(value, list) or len(value) != len(items):
                raise MessageError(f"{where}: expected {len(items)} items")
            return tuple(
                c(v, f"{where}[{k}]") for k, (c, v) in enumerate(zip(items, value, strict=True))
            )

        return fixed
    if origin is dict:

        def mapping(value: object, where: str) -> Any:
            if isinstance(value, dict) and all(isinstance(k, str) for k in value):
                _check_depth(value, where)
                return dict(value)
            raise MessageError(f"{where}: {value!r} is not an object")

        return mapping
    raise TypeError(f"unsupported message field type {tp}")


def _free_form(value: object, where: str) -> Any:
    _check_depth(value, where)
    return value


def _check_depth(value: object, where: str) -> None:
    """Refuse a free-form value nested deeper than :data:`MAX_DEPTH` (walked without recursion:
    the value is what a stranger sent)."""
    level: list[object] = [value]
    for _ in range(MAX_DEPTH):
        level = [
            child
            for item in level
            if isinstance(item, dict | list)
            for child in (item.values() if isinstance(item, dict) else item)
        ]
        if not level:
            return
    raise MessageError(f"{where}: nested deeper than {MAX_DEPTH} levels")


def _documented(tp: type[ExecutionSnapshot] | type[Plan]) -> Converter:
    def parse(value: object, where: str) -> Any:
        try:
            return tp.from_dict(value)
        except (ValueError, ModelError) as exc:
            raise MessageError(f"{where}: {exc}") from None

    return parse


def _scalar(tp: type[Any]) -> Converter:
    def scalar(value: object, where: str) -> Any:
        # bool is an int in Python, not on the wire; a float field takes integers.
        if tp is float and type(value) in (float, int):
            try:
                number = float(value)  # type: ignore[arg-type]
            except OverflowError:
                number = math.inf
            if not math.isfinite(number):
                raise MessageError(f"{where}: {value!r} is not a finite number")
            return number
        if type(value) is tp:
            return value
        raise MessageError(f"{where}: {value!r} is not a {tp.__name__}")

    return scalar


def _builder(cls: type[Any]) -> Converter:
    """The decoder of the dataclass ``cls`` from a JSON object."""
    hints = typing.get_type_hints(cls)
    fields = [
        (
            f.name,
            _converter(hints[f.name]),
            f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING,
        )
        for f in dataclasses.fields(cls)
    ]
    names = frozenset(name for name, _, _ in fields)

    def build(body: object, where: str) -> Any:
        if not isinstance(body, dict):
            raise MessageError(f"{where}: expected an object")
        if not body.keys() <= names:
            unknown = ", ".join(sorted(set(body) - names))
            raise MessageError(f"{where}: unknown field(s) {unknown}")
        kwargs: dict[str, Any] = {}
        for name, convert, required in fields:
            if name in body:
                kwargs[name] = convert(body[name], f"{where}.{name}")
            elif required:
                raise MessageError(f"{where}: missing field {name!r}")
        return cls(**kwargs)

    return build


def _encoder(cls: type[Any]) -> Callable[[Any], dict[str, Any]]:
    """The JSON object of a ``cls`` (JSON takes tuples, lists and dicts as they are; only
    nested dataclasses need converting)."""
    hints = typing.get_type_hints(cls)
    plain: list[str] = []
    nested: list[tuple[str, Callable[[Any], Any]]] = []
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        args = typing.get_args(tp)
        if any(a in _DOCUMENTED for a in args):
            nested.append((f.name, _to_dict))
        elif dataclasses.is_dataclass(tp) and isinstance(tp, type):
            nested.append((f.name, _encoder(tp)))
        elif typing.get_origin(tp) is tuple and args and args[0] in _NESTED:
            nested.append((f.name, _list_encoder(_encoder(args[0]))))
        else:
            plain.append(f.name)

    def to_plain(value: Any) -> dict[str, Any]:
        out = {name: getattr(value, name) for name in plain}
        for name, encode_field in nested:
            out[name] = encode_field(getattr(value, name))
        return out

    return to_plain


def _to_dict(value: ExecutionSnapshot | Plan | None) -> dict[str, Any] | None:
    return None if value is None else value.to_dict()


def _list_encoder(inner: Callable[[Any], dict[str, Any]]) -> Callable[[Any], Any]:
    return lambda values: [inner(v) for v in values]


_DECODERS: Mapping[str, Converter] = types.MappingProxyType(
    {tag: _builder(cls) for tag, cls in MESSAGE_TYPES.items()}
)
_ENCODERS: Mapping[type[Any], Callable[[Any], dict[str, Any]]] = types.MappingProxyType(
    {cls: _encoder(cls) for cls in MESSAGE_TYPES.values()}
)


def encode(message: Message) -> bytes:
    """The wire form of ``message``."""
    body = _ENCODERS[type(message)](message)
    return json.dumps({"type": message.TYPE, "body": body}, separators=(",", ":")).encode()


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not a finite number")


def _finite(text: str) -> float:
    number = float(text)
    if not math.isfinite(number):
        raise ValueError(f"{text[:20]} is not a finite number")
    return number


def decode(payload: bytes | str) -> Message:
    """Parse and check a wire payload.

    Raises:
        MessageError: not JSON, nested too deeply, an unknown type, a missing, unknown or
            mistyped field, a number that is not finite.
    """
    try:
        raw = json.loads(payload, parse_constant=_no_constant, parse_float=_finite)
    except RecursionError:
        raise MessageError("nested too deeply") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise MessageError(f"not JSON: {exc}") from None
    if not isinstance(raw, dict) or not isinstance(raw.get("type"), str):
        raise MessageError("expected {type, body}")
    build = _DECODERS.get(raw["type"])
    if build is None:
        raise MessageError(f"unknown message type {raw['type']!r}")
    value = build(raw.get("body"), raw["type"])
    assert isinstance(value, MESSAGE_TYPES[raw["type"]])
    return value
