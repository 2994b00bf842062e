"""Key expressions of a cell, and Zenoh's matching rules for the in-process bus.

Every key of a cell lives under ``hatp/<cell>/``:

=============================  ==================  =====================================
key                            message             who publishes
=============================  ==================  =====================================
``hatp/<cell>/skeleton/<cam>``  SkeletonFrame       pose node (one key per camera)
``hatp/<cell>/gesture``         GestureEvent        recogniser node
``hatp/<cell>/command``         Command             dashboard buttons, scripts
``hatp/<cell>/plan``            PlanMessage         central node (first plan and replans)
``hatp/<cell>/dispatch``        Dispatch            central node
``hatp/<cell>/status``          ActionStatus        central node (steps, done, failures)
``hatp/<cell>/world``           WorldChange         central node (effects, sensor events)
``hatp/<cell>/event``           JournalEvent        central node (every journaled event)
``hatp/<cell>/heartbeat/<n>``   Heartbeat           every node ``n``
``hatp/<cell>/planner``         PlanRequest/Reply   planner node (request/reply service)
``hatp/<cell>/exec/request``    ExecRequest         central node (a primitive to execute)
``hatp/<cell>/exec/control``    ExecControl         central node (cancel, finish now)
``hatp/<cell>/exec/result``     ExecResult          cell node (how an execution ended)
=============================  ==================  =====================================

On a cell closed to strangers (``--auth-file``, ``--tls-dir``: :mod:`hatp.transport.security`) the
"who publishes" column is enforced: each node takes a key only from its owners.

``*`` matches one chunk (the text between two ``/``) and ``**`` any number of chunks, zero
included: ``hatp/draping/**`` is everything of the draping cell, ``hatp/*/heartbeat/*`` every
heartbeat of every cell.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

_CHUNK = re.compile(r"[A-Za-z0-9_.\-]+")


def check_chunk(name: str) -> str:
    """``name`` when it can stand as one key chunk (a cell or node name).

    Raises:
        ValueError: empty, or holding characters other than letters, digits, ``_ . -``.
    """
    if not _CHUNK.fullmatch(name):
        raise ValueError(f"{name!r} cannot be a key chunk (letters, digits, _ . - only)")
    return name


@dataclass(frozen=True)
class CellKeys:
    """The keys of one cell.

    Args:
        cell: The cell's name (a key chunk, e.g. ``draping``).
    """

    cell: str

    def __post_init__(self) -> None:
        check_chunk(self.cell)

    @property
    def root(self) -> str:
        """``hatp/<cell>``."""
        return f"hatp/{self.cell}"

    @property
    def all(self) -> str:
        """Every key of the cell."""
        return f"{self.root}/**"

    def skeleton(self, camera: str = "*") -> str:
        """The skeleton stream of ``camera`` (``*``: every camera)."""
        return f"{self.root}/skeleton/{camera if camera == '*' else check_chunk(camera)}"

    @property
    def gesture(self) -> str:
        """Recognised gestures."""
        return f"{self.root}/gesture"

    @property
    def command(self) -> str:
        """Operator commands (buttons, scripts)."""
        return f"{self.root}/command"

    @property
    def plan(self) -> str:
        """Plans adopted by the central node."""
        return f"{self.root}/plan"

    @property
    def dispatch(self) -> str:
        """Dispatched tasks."""
        return f"{self.root}/dispatch"

    @property
    def status(self) -> str:
        """Action status."""
        return f"{self.root}/status"

    @property
    def world(self) -> str:
        """World-state changes."""
        return f"{self.root}/world"

    @property
    def event(self) -> str:
        """Every journaled event."""
        return f"{self.root}/event"

    def heartbeat(self, node: str = "*") -> str:
        """Heartbeats of ``node`` (``*``: every node)."""
        return f"{self.root}/heartbeat/{node if node == '*' else check_chunk(node)}"

    @property
    def planner(self) -> str:
        """The planner's request/reply service."""
        return f"{self.root}/planner"

    @property
    def exec_request(self) -> str:
        """Primitives the central node sends to the cell node."""
        return f"{self.root}/exec/request"

    @property
    def exec_control(self) -> str:
        """Cancel / finish-now orders for running executions."""
        return f"{self.root}/exec/control"

    @property
    def exec_result(self) -> str:
        """Outcomes of executions, from the cell node."""
        return f"{self.root}/exec/result"


def key_matches(expr: str, key: str) -> bool:
    """Whether the concrete ``key`` is in the key expression ``expr`` (``*``, ``**``)."""
    return _match(expr.split("/"), key.split("/"))


def _match(pattern: list[str], chunks: list[str]) -> bool:
    if not pattern:
        return not chunks
    head, rest = pattern[0], pattern[1:]
    if head == "**":
        return any(_match(rest, chunks[k:]) for k in range(len(chunks) + 1))
    if not chunks:
        return False
    return (head == "*" or head == chunks[0]) and _match(rest, chunks[1:])
