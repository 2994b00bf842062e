"""What the dashboard shows and where its buttons go, shared by the run's thread and the web
server's loop."""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from hatp.common import DEFAULT_CREW, Crew, Mode
from hatp.execution.events import Event
from hatp.execution.timeline import mark_of
from hatp.model.gestures import CommandKind, GestureCommand


def event_json(event: Event) -> dict[str, Any]:
    """An event as the page reads it; ``mark`` is the mark it is drawn as (see
    :mod:`hatp.colours`), or ``None``."""
    mark = mark_of(event)
    return {
        "seq": event.seq,
        "time": event.time,
        "kind": event.kind.value,
        "task": event.task,
        "data": event.data,
        "text": event.describe(),
        "mark": mark.value if mark is not None else None,
    }


@dataclass(frozen=True)
class Button:
    """An operator command the page offers (one per gesture of the cell)."""

    gesture: str
    command: str
    action: str


class DashboardHub:
    """The events so far, the pages watching, and the command path.

    Args:
        cell: The cell's name.
        gestures: The cell's gestures (``cell.gestures``): the buttons.
        send: Sends an operator command (a gesture label) the same way a recognised gesture
            goes; ``None`` for a replay, where commands are refused.
        crew: The cell's agents: the page's lanes, in this order.
        modes: The cell's agents alone and teams (``cell.modes``): their colours.
    """

    def __init__(
        self,
        cell: str,
        gestures: Mapping[str, GestureCommand],
        send: Callable[[str], None] | None = None,
        crew: Crew = DEFAULT_CREW,
        modes: Sequence[Mode] = (),
    ) -> None:
        self.cell = cell
        self.crew = crew
        self.modes = tuple(modes)
        self.buttons = [
            Button(g.gesture, g.kind.value, g.action or "")
            for g in gestures.values()
            if g.kind is not CommandKind.IGNORE
        ]
        self.send = send
        self._lock = threading.Lock()
        self._events: list[dict[str, Any]] = []
        self._clients: dict[int, tuple[asyncio.AbstractEventLoop, asyncio.Queue[dict[str, Any]]]]
        self._clients = {}
        self._next = 0

    @property
    def live(self) -> bool:
        """Whether commands are accepted."""
        return self.send is not None

    def push(self, event: Event) -> None:
        """Take an event (from any thread) and pass it to every page watching."""
        item = event_json(event)
        with self._lock:
            self._events.append(item)
            clients = list(self._clients.values())
        for loop, queue in clients:
            if not loop.is_closed():
                loop.call_soon_threadsafe(queue.put_nowait, item)

    def events(self) -> list[dict[str, Any]]:
        """Every event so far."""
        with self._lock:
            return list(self._events)

    def watch(self) -> tuple[int, list[dict[str, Any]], asyncio.Queue[dict[str, Any]]]:
        """Start watching from the running loop: an id, the events so far and a queue that gets
        every later one (none lost between the two)."""
        queue: asyncio.Queue[dict[str, Any]] = asyncio.Queue()
        with self._lock:
            self._next += 1
            self._clients[self._next] = (asyncio.get_running_loop(), queue)
            return self._next, list(self._events), queue

    def unwatch(self, client: int) -> None:
        """Stop sending to ``client``."""
        with self._lock:
            self._clients.pop(client, None)
