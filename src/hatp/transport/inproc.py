"""The in-process bus: the default transport, nodes as asyncio tasks or threads of one process."""

from __future__ import annotations

import threading
from dataclasses import dataclass

from hatp.transport.bus import (
    Bus,
    MessageHandler,
    RequestHandler,
    Subscription,
    TransportError,
    answer,
    call_safely,
    decode_or_drop,
    log,
)
from hatp.transport.keys import key_matches
from hatp.transport.messages import Message, MessageError, decode, encode


@dataclass(eq=False)
class _Entry:
    bus: InProcBus
    expr: str
    handler: MessageHandler

    def close(self) -> None:
        self.bus._drop(self)


@dataclass(eq=False)
class _Service:
    bus: InProcBus
    key: str
    handler: RequestHandler

    def close(self) -> None:
        self.bus._drop_service(self)


class InProcBus(Bus):
    """Delivers synchronously, in the publisher's thread, in subscription order.

    Thread-safe: publishers and subscribers may live on different threads.
    """

    def __init__(self) -> None:
        super().__init__()
        self._lock = threading.Lock()
        self._subs: list[_Entry] = []
        self._services: dict[str, _Service] = {}
        self._closed = False

    def publish_raw(self, key: str, payload: bytes) -> None:
        """Deliver ``payload`` to every matching subscriber."""
        with self._lock:
            if self._closed:
                return
            targets = [s for s in self._subs if key_matches(s.expr, key)]
        if not targets:
            return
        # Decoded once for all subscribers (handlers must not mutate what they get).
        message = decode_or_drop(self.drops, key, payload)
        if message is not None:
            for sub in targets:
                call_safely(sub.handler, key, message)

    def subscribe(self, key_expr: str, handler: MessageHandler) -> Subscription:
        """Add a subscriber."""
        entry = _Entry(self, key_expr, handler)
        with self._lock:
            self._subs.append(entry)
        return entry

    def serve(self, key: str, handler: RequestHandler) -> Subscription:
        """Register the one service of ``key``.

        Raises:
            TransportError: ``key`` already has a service.
        """
        service = _Service(self, key, handler)
        with self._lock:
            if key in self._services:
                raise TransportError(f"{key} already has a service")
            self._services[key] = service
        return service

    def request(self, key: str, message: Message, timeout: float = 5.0) -> Message:
        """Run the service of ``key`` in this thread (``timeout`` is not needed here)."""
        with self._lock:
            service = self._services.get(key)
        if service is None or self._closed:
            raise TransportError(f"no service on {key}")
        try:
            reply = answer(service.handler, key, encode(message))
        except MessageError as exc:
            self.drops.drop(f"a malformed request on {key}", str(exc)[:200])
            raise TransportError(f"malformed request on {key}: {exc}") from None
        except Exception as exc:
            log.exception("the service on %s failed", key)
            raise TransportError(f"the service on {key} failed: {exc}") from None
        return decode(reply)

    def close(self) -> None:
        """Drop every subscriber and service."""
        with self._lock:
            self._closed = True
            self._subs.clear()
            self._services.clear()

    def _drop(self, entry: _Entry) -> None:
        with self._lock:
            if entry in self._subs:
                self._subs.remove(entry)

    def _drop_service(self, service: _Service) -> None:
        with self._lock:
            if self._services.get(service.key) is service:
                del self._services[service.key]
