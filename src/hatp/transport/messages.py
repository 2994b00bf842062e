"""Typed messages of the cell bus and their JSON wire format.

Every message is a frozen dataclass with a ``TYPE`` tag. On the wire it is UTF-8 JSON::

    {"type": "gesture", "body": {"time": 12.5, "label": "Inspection", "confidence": 0.93, ...}}

:func:`decode` checks the tag and every field against the dataclass's type hints (``float``
accepts integers, lists become tuples, nested dataclasses are decoded recursively) and raises
:class:`MessageError` on anything else, so a bus can log and drop a malformed message instead of
handing a half-valid one to a node.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from hatp.execution.events import Event, EventKind


class MessageError(ValueError):
    """A payload that is not a valid message (bad JSON, unknown type, wrong field)."""


@dataclass(frozen=True)
class SkeletonFrame:
    """One 3D skeleton from a pose node.

    Attributes:
        time: Capture time (seconds, the camera's clock).
        camera: Which camera saw it.
        layout: Joint layout name (``hatp.recognition.layouts``).
        joints: One ``(x, y, z)`` per joint, metres.
        frame: Frame number in the stream.
    """

    TYPE: ClassVar[str] = "skeleton"
    time: float
    camera: str
    layout: str
    joints: tuple[tuple[float, ...], ...]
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
    """

    TYPE: ClassVar[str] = "heartbeat"
    node: str
    time: float
    seq: int = 0


@dataclass(frozen=True)
class PlanRequest:
    """Ask the planner service for a plan from a state.

    Attributes:
        atoms: The current world state (``None``: the cell's initial state and a first plan).
        done: Process tasks already done.
        now: Cell time the plan starts at.
        requested: An action to plan first (``inspection(ply4)``), if any.
    """

    TYPE: ClassVar[str] = "plan-request"
    atoms: tuple[tuple[str, ...], ...] | None = None
    done: tuple[str, ...] = ()
    now: float = 0.0
    requested: str | None = None


@dataclass(frozen=True)
class PlanReply:
    """The planner service's answer.

    Attributes:
        plan: The plan in hatp's plan format (``Plan.to_dict``); ``None`` on error.
        planning_ms: Planning time.
        error: Why there is no plan.
    """

    TYPE: ClassVar[str] = "plan-reply"
    plan: dict[str, Any] | None
    planning_ms: float = 0.0
    error: str = ""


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
    """

    TYPE: ClassVar[str] = "exec-result"
    run: str
    handle: int
    status: str
    message: str = ""
    sensors: tuple[SensorReading, ...] = ()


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


# Resolving string annotations is slow (a message decode would be dominated by it): once here.
_NESTED = (PlanEntry, SensorReading)
_HINTS: Mapping[type[Any], Mapping[str, Any]] = types.MappingProxyType(
    {
        cls: types.MappingProxyType(typing.get_type_hints(cls))
        for cls in (*typing.get_args(Message), *_NESTED)
    }
)


_FIELDS: Mapping[type[Any], tuple[str, ...]] = types.MappingProxyType(
    {cls: tuple(f.name for f in dataclasses.fields(cls)) for cls in _HINTS}
)


def encode(message: Message) -> bytes:
    """The wire form of ``message``."""
    body = _plain(message)
    return json.dumps({"type": message.TYPE, "body": body}, separators=(",", ":")).encode()


def _plain(value: Any) -> Any:
    # ``dataclasses.asdict`` deep-copies every field, which made encoding the largest cost of
    # publishing an event; JSON takes tuples, lists and dicts as they are, so only nested
    # dataclasses need converting.
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f: _plain(getattr(value, f)) for f in _FIELDS[type(value)]}
    if isinstance(value, tuple | list) and value and dataclasses.is_dataclass(value[0]):
        return [_plain(v) for v in value]
    return value


def decode(payload: bytes | str) -> Message:
    """Parse and check a wire payload.

    Raises:
        MessageError: not JSON, an unknown type, a missing, unknown or mistyped field.
    """
    try:
        raw = json.loads(payload)
    except (ValueError, UnicodeDecodeError) as exc:
        raise MessageError(f"not JSON: {exc}") from None
    if not isinstance(raw, dict) or not isinstance(raw.get("type"), str):
        raise MessageError("expected {type, body}")
    cls = MESSAGE_TYPES.get(raw["type"])
    if cls is None:
        raise MessageError(f"unknown message type {raw['type']!r}")
    value = _build(cls, raw.get("body"), raw["type"])
    assert isinstance(value, cls)
    return value


def _build(cls: type[Any], body: object, where: str) -> Any:
    if not isinstance(body, dict):
        raise MessageError(f"{where}: expected an object")
    hints = _HINTS[cls]
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(body) - set(fields)
    if unknown:
        raise MessageError(f"{where}: unknown field(s) {', '.join(sorted(unknown))}")
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        if name not in body:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise MessageError(f"{where}: missing field {name!r}")
            continue
        kwargs[name] = _convert(body[name], hints[name], f"{where}.{name}")
    return cls(**kwargs)


def _convert(value: object, tp: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin in (types.UnionType, typing.Union):
        for option in typing.get_args(tp):
            if option is type(None):
                if value is None:
                    return None
                continue
            try:
                return _convert(value, option, where)
            except MessageError:
                continue
        raise MessageError(f"{where}: {value!r} does not fit {tp}")
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return _build(tp, value, where)
    if tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif tp is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
    elif tp is str:
        if isinstance(value, str):
            return value
    elif origin is tuple:
        if isinstance(value, list):
            args = typing.get_args(tp)
            item = args[0] if len(args) == 2 and args[1] is Ellipsis else None
            if item is None and len(args) != len(value):
                raise MessageError(f"{where}: expected {len(args)} items")
            return tuple(
                _convert(v, item if item is not None else args[k], f"{where}[{k}]")
                for k, v in enumerate(value)
            )
    elif origin is dict:
        if isinstance(value, dict) and all(isinstance(k, str) for k in value):
            return dict(value)
    else:
        raise MessageError(f"{where}: unsupported field type {tp}")
    raise MessageError(f"{where}: {value!r} is not a {getattr(tp, '__name__', tp)}")
