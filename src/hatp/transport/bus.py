"""The message-bus interface every transport implements.

Publish/subscribe by key expression (:mod:`hatp.transport.keys`) plus request/reply for services
(the planner). Payloads travel encoded (:mod:`hatp.transport.messages`) on every transport, the
in-process one included, so what a node receives is what it would receive over the network.

Handlers run on the transport's thread: the publisher's for the in-process bus, a Zenoh thread for
Zenoh. An asyncio node hands messages over to its loop with :func:`on_loop`. A handler that raises
is logged, never propagated: one bad message must not take a node down. Dropped messages are
counted per kind (:class:`Drops`) and the first of each kind is logged: a stranger flooding the
bus with garbage must not flood the log too.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Callable
from typing import Protocol

from hatp.transport.messages import Message, MessageError, decode, encode

log = logging.getLogger("hatp.transport")

MessageHandler = Callable[[str, Message], None]
"""Called with the concrete key and the decoded message."""

RequestHandler = Callable[[Message], Message]
"""Answers a request with a reply."""


class TransportError(RuntimeError):
    """A request got no (valid) reply, or the bus is closed."""


class Subscription(Protocol):
    """A live subscription or service; :meth:`close` ends it."""

    def close(self) -> None:
        """Stop receiving."""


class Drops:
    """The messages a node dropped, counted per kind; the first drop of each kind is logged
    (a warning naming the kind and why), the others only counted.

    Thread-safe: the transport's threads and the node's loop drop messages.
    """

    def __init__(self) -> None:
        self.counts: Counter[str] = Counter()
        self._lock = threading.Lock()

    def drop(self, kind: str, why: str) -> None:
        """Count a dropped message of ``kind``; log it if it is the first of its kind."""
        with self._lock:
            self.counts[kind] += 1
            first = self.counts[kind] == 1
        if first:
            log.warning("dropped %s: %s (more of this kind are counted, not logged)", kind, why)

    def other_kind(self, key: str, message: Message) -> None:
        """Count a valid message that is not what ``key`` carries (a gesture on the heartbeat
        key)."""
        self.drop(f"a {message.TYPE} message on {key}", "another kind of message than the key's")


class Bus(ABC):
    """Publish/subscribe and request/reply between the nodes of a cell.

    Attributes:
        drops: What this bus and the nodes on it dropped (malformed, forged, stale messages).
    """

    def __init__(self) -> None:
        self.drops = Drops()

    def publish(self, key: str, message: Message) -> None:
        """Send ``message`` to every subscriber whose expression matches ``key``."""
        self.publish_raw(key, encode(message))

    @abstractmethod
    def publish_raw(self, key: str, payload: bytes) -> None:
        """Send an already encoded payload (foreign senders, tests of malformed input)."""

    @abstractmethod
    def subscribe(self, key_expr: str, handler: MessageHandler) -> Subscription:
        """Call ``handler`` with every valid message published under ``key_expr``."""

    @abstractmethod
    def serve(self, key: str, handler: RequestHandler) -> Subscription:
        """Answer requests sent to ``key`` with ``handler``."""

    @abstractmethod
    def request(self, key: str, message: Message, timeout: float = 5.0) -> Message:
        """Send a request and wait for its reply (blocking).

        Raises:
            TransportError: no service answered in time, or its reply was malformed.
        """

    async def arequest(self, key: str, message: Message, timeout: float = 5.0) -> Message:
        """:meth:`request` without blocking the event loop."""
        return await asyncio.to_thread(self.request, key, message, timeout)

    @abstractmethod
    def close(self) -> None:
        """Release the transport; subscriptions end."""

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def decode_or_drop(drops: Drops, key: str, payload: bytes) -> Message | None:
    """The message in ``payload``; ``None`` (counted in ``drops``) when it is malformed."""
    try:
        return decode(payload)
    except MessageError as exc:
        drops.drop(f"a malformed message on {key}", str(exc)[:200])
        return None


def call_safely(handler: MessageHandler, key: str, message: Message) -> None:
    """Run ``handler``; an error in it is logged, not propagated."""
    try:
        handler(key, message)
    except Exception:
        log.exception("a handler failed on %s; message dropped", key)


def deliver(drops: Drops, handler: MessageHandler, key: str, payload: bytes) -> None:
    """Decode ``payload`` and call ``handler``; malformed payloads and handler errors are
    logged and dropped."""
    message = decode_or_drop(drops, key, payload)
    if message is not None:
        call_safely(handler, key, message)


def answer(handler: RequestHandler, key: str, payload: bytes) -> bytes:
    """Decode a request, run ``handler`` and encode its reply.

    Raises:
        MessageError: a malformed request (the caller logs it and sends no reply).
    """
    return encode(handler(decode(payload)))


def on_loop(loop: asyncio.AbstractEventLoop, handler: MessageHandler) -> MessageHandler:
    """A handler that runs ``handler`` on ``loop``'s thread (safe from any thread)."""

    def forward(key: str, message: Message) -> None:
        if not loop.is_closed():
            loop.call_soon_threadsafe(handler, key, message)

    return forward
