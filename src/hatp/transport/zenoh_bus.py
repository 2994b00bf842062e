"""The Zenoh bus: nodes as processes, on one computer or several (``eclipse-zenoh``, the
``[distributed]`` extra).

Sessions run in peer mode. Multicast scouting is off unless asked for, so a node only talks to
the endpoints it is given: by default it listens on an ephemeral port of 127.0.0.1 and connects to
nothing; ``hatp up`` gives the central node a fixed loopback port and the others connect to it.
On a real cell, list the other computers' endpoints (``tcp/192.0.2.10:7447``) in ``connect``
and give every node the cell's credentials (:mod:`hatp.transport.security`): peers then log in
with user and password, and each node takes a message kind on a key only from the roles that own
it.
"""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass
from typing import Any

from hatp.transport.bus import (
    Bus,
    MessageHandler,
    RequestHandler,
    Subscription,
    TransportError,
    answer,
    deliver,
    log,
)
from hatp.transport.keys import CellKeys
from hatp.transport.messages import Message, MessageError, decode, encode
from hatp.transport.security import ROLES, Credentials, TlsFiles, access_control

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""Where ``hatp up`` and ``hatp node central`` listen unless told otherwise."""


@dataclass(frozen=True)
class ZenohConfig:
    """How a node joins the Zenoh network.

    Attributes:
        listen: Endpoints to listen on (``tcp/127.0.0.1:7447``; port 0: any free port).
        connect: Endpoints of other peers to connect to.
        multicast_scouting: Find peers by UDP multicast on the LAN (off: explicit endpoints only).
        credentials: Log in with these and let in only the dictionary's users (None: anyone
            who reaches the endpoints, fine on loopback only).
        tls: Certificates for ``tls/`` endpoints: peers must present one the cell's CA signed.
        keys: The cell whose keys access control guards (with ``credentials`` or ``tls``).
    """

    listen: tuple[str, ...] = ("tcp/127.0.0.1:0",)
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = False
    credentials: Credentials | None = None
    tls: TlsFiles | None = None
    keys: CellKeys | None = None

    def to_zenoh(self) -> Any:
        """The ``zenoh.Config`` of a peer-mode session."""
        import zenoh

        cfg = zenoh.Config()
        cfg.insert_json5("mode", '"peer"')
        cfg.insert_json5(
            "scouting/multicast/enabled", "true" if self.multicast_scouting else "false"
        )
        cfg.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        cfg.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        creds = self.credentials
        if creds is not None:
            login = {"user": creds.user, "password": creds.password}
            login["dictionary_file"] = str(creds.dictionary)
            cfg.insert_json5("transport/auth/usrpwd", json.dumps(login))
        if self.tls is not None:
            cfg.insert_json5("transport/link/tls", json.dumps(self.tls.to_zenoh()))
        if self.keys is not None and (creds is not None or self.tls is not None):
            users = creds.users if creds is not None else frozenset(ROLES)
            acl = access_control(
                self.keys, users, passwords=creds is not None, certificates=self.tls is not None
            )
            cfg.insert_json5("access_control", json.dumps(acl))
        return cfg


@dataclass(eq=False)
class _Declared:
    entity: Any

    def close(self) -> None:
        try:
            self.entity.undeclare()
        except Exception as exc:  # already gone with its session
            log.debug("undeclare: %s", exc)


class ZenohBus(Bus):
    """A Zenoh peer session as a :class:`~hatp.transport.bus.Bus`.

    Args:
        config: Endpoints and scouting.

    Raises:
        TransportError: the session could not be opened (a port in use, a bad endpoint).
    """

    def __init__(self, config: ZenohConfig | None = None) -> None:
        import zenoh

        super().__init__()
        self.config = config or ZenohConfig()
        try:
            self._session: Any = zenoh.open(self.config.to_zenoh())
        except Exception as exc:
            raise TransportError(f"cannot open a Zenoh session: {exc}") from None
        self._publishers: dict[str, Any] = {}
        self._lock = threading.Lock()

    def publish_raw(self, key: str, payload: bytes) -> None:
        """Put ``payload`` on ``key`` (a publisher is declared per key and kept)."""
        with self._lock:
            pub = self._publishers.get(key)
            if pub is None:
                pub = self._session.declare_publisher(key)
                self._publishers[key] = pub
        pub.put(payload)

    def subscribe(self, key_expr: str, handler: MessageHandler) -> Subscription:
        """Declare a subscriber; ``handler`` runs on a Zenoh thread."""

        def on_sample(sample: Any) -> None:
            deliver(self.drops, handler, str(sample.key_expr), sample.payload.to_bytes())

        return _Declared(self._session.declare_subscriber(key_expr, on_sample))

    def serve(self, key: str, handler: RequestHandler) -> Subscription:
        """Declare a queryable; malformed requests and failing handlers get no reply."""

        def on_query(query: Any) -> None:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            try:
                query.reply(query.key_expr, answer(handler, key, payload))
            except MessageError as exc:
                self.drops.drop(f"a malformed request on {key}", str(exc)[:200])
            except Exception:
                log.exception("the service on %s failed", key)

        return _Declared(self._session.declare_queryable(key, on_query))

    def request(self, key: str, message: Message, timeout: float = 5.0) -> Message:
        """Query ``key`` and return the first valid reply."""
        replies = self._session.get(key, payload=encode(message), timeout=timeout)
        for reply in replies:
            if reply.ok is None:
                continue
            try:
                return decode(reply.ok.payload.to_bytes())
            except MessageError as exc:
                self.drops.drop(f"a malformed reply on {key}", str(exc)[:200])
        raise TransportError(f"no reply on {key} within {timeout:g} s")

    def peers(self) -> list[str]:
        """Zenoh ids of the peers this session is connected to."""
        return [str(z) for z in self._session.info.peers_zid()]

    def close(self) -> None:
        """Close the session."""
        with self._lock:
            for pub in self._publishers.values():
                _Declared(pub).close()
            self._publishers.clear()
        self._session.close()
