"""The ROS 2 bus: hatp's keys as ROS 2 topics, for a cell whose other parts speak ROS 2 (the
``[ros2]`` extra).

Topics. A key ``hatp/<cell>/...`` is the topic ``/hatp/<cell>/...`` (:func:`topic_of`): a key
chunk's ``-`` and ``.`` become ``_`` and a chunk that starts with a digit gets a ``_`` in front
(ROS names allow letters, digits and ``_`` only, and no token may start with a digit). Every topic
carries ``std_msgs/msg/String`` whose ``data`` is hatp's JSON message as it travels on every other
bus (:mod:`hatp.transport.messages`): no standard ROS type holds a plan, a journal event or an
execution snapshot, and one encoding for every transport keeps what a node receives the same.

QoS, chosen per key (:func:`qos_of`; a foreign node must use compatible settings):

==================================  ===========  ===============  =====  =======================
topic                               reliability  durability       depth  why
==================================  ===========  ===============  =====  =======================
``plan``, ``world``                 reliable     transient local  1      a late joiner gets the
                                                                         current plan and state
``event``, ``status``, ``dispatch``  reliable     volatile         1000   every event, none
                                                                         replayed (the journal
                                                                         keeps the history)
``gesture``, ``command``             reliable     volatile         1000   never replayed to a
                                                                         late joiner (an old
                                                                         command must not act
                                                                         again); a storm's burst
                                                                         fits (the central
                                                                         node's rate limit
                                                                         drops, and says so)
``exec/*``                          reliable     volatile         100    never lost, never
                                                                         replayed
``heartbeat/<node>``                best effort  volatile         5      a late beat is no beat
``skeleton/<camera>``               best effort  volatile         10     sensor data
anything else                       reliable     volatile         100
==================================  ===========  ===============  =====  =======================

Wildcards. ROS has none: a subscription to ``hatp/draping/**`` (or ``hatp/draping/heartbeat/*``)
subscribes to the cell's known topics that match (the keys of :class:`CellKeys`, the heartbeats
of the :data:`KNOWN_NODES`), and to any other matching ``std_msgs/msg/String`` topic the ROS
graph shows (looked up every :data:`GRAPH_PERIOD` seconds).

Request/reply (the planner service): a pair of topics, ``<topic>/request`` and
``<topic>/reply``, each message's ``data`` a correlation id, one space, and hatp's JSON. No
installed service type has a string request and a string reply (``std_srvs`` has none;
``test_msgs`` is a test package), so a pair of topics it is; a client takes from the reply topic
only the ids it sent. Discovery matches each end of a topic on its own: a new client can see the
service's reply publisher before that publisher has matched the client's reader, and a reply
published then is lost (the topics are volatile). So a service holds a reply (at most
:data:`REPLY_MATCH_WAIT` seconds) until its reply topic has as many readers as its request topic
has writers: one of each per client.

Callbacks run on the :class:`~hatp.transport.ros2.RosNode`'s threads (one by default: the
fastest), each subscription in a callback group of its own: on a multi-threaded node one topic's
messages still arrive in order, and a slow service (a plan) does not hold up the heartbeats.
Malformed payloads are logged once per kind and dropped (:class:`~hatp.transport.bus.Drops`).
"""

from __future__ import annotations

import importlib
import itertools
import re
import threading
import time
import uuid
from dataclasses import dataclass, field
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
from hatp.transport.keys import CellKeys, key_matches
from hatp.transport.messages import Message, MessageError, decode, encode
from hatp.transport.ros2 import RosNode, import_interface

STRING = "std_msgs/msg/String"
"""The ROS type of every hatp topic."""

KNOWN_NODES = ("central", "cell", "planner", "recogniser", "pose")
"""Heartbeat names subscribed to at once by a ``heartbeat/*`` subscription (others are found on
the ROS graph)."""

GRAPH_PERIOD = 0.5
"""Seconds between two looks at the ROS graph for new topics matching a wildcard."""
REPLY_MATCH_WAIT = 1.0
"""Most seconds a service holds a reply for a client's reply reader to be matched (discovery on
loopback takes milliseconds; a loaded machine, up to a few hundred)."""


def _rclpy(module: str) -> Any:
    """An rclpy module, untyped (rclpy ships no type hints mypy can use)."""
    return importlib.import_module(module)


def own_group() -> Any:
    """A callback group of its own: the callbacks of one subscription run one at a time, in
    order, and beside the others'."""
    return _rclpy("rclpy.callback_groups").MutuallyExclusiveCallbackGroup()


_NOT_ROS = re.compile(r"[^A-Za-z0-9_]")


def ros_name(chunk: str) -> str:
    """A key chunk (or a gesture label) as a ROS name token: characters other than letters,
    digits and ``_`` become ``_``, a leading digit gets a ``_`` before it; ``*`` and ``**``
    stay."""
    if chunk in ("*", "**"):
        return chunk
    name = _NOT_ROS.sub("_", chunk)
    return f"_{name}" if name[:1].isdigit() else name


def topic_of(key: str) -> str:
    """The ROS topic of a hatp key (``hatp/draping/heartbeat/cell`` ->
    ``/hatp/draping/heartbeat/cell``).

    Raises:
        ValueError: an empty key or chunk.
    """
    chunks = key.split("/")
    if not all(chunks):
        raise ValueError(f"{key!r} is no key: empty chunk")
    return "/" + "/".join(ros_name(c) for c in chunks)


@dataclass(frozen=True)
class QosSpec:
    """The QoS of a topic (:func:`qos_of`).

    Attributes:
        reliable: Reliable (else best effort).
        latched: Transient local: a late subscriber gets the last ``depth`` messages.
        depth: Keep-last history depth.
    """

    reliable: bool
    latched: bool
    depth: int

    def profile(self) -> Any:
        """The ``rclpy.qos.QoSProfile``."""
        qos = _rclpy("rclpy.qos")
        reliability = qos.ReliabilityPolicy
        durability = qos.DurabilityPolicy
        return qos.QoSProfile(
            history=qos.HistoryPolicy.KEEP_LAST,
            depth=self.depth,
            reliability=reliability.RELIABLE if self.reliable else reliability.BEST_EFFORT,
            durability=durability.TRANSIENT_LOCAL if self.latched else durability.VOLATILE,
        )


LATCHED = QosSpec(reliable=True, latched=True, depth=1)
EVENTS = QosSpec(reliable=True, latched=False, depth=1000)
ORDERS = QosSpec(reliable=True, latched=False, depth=100)
INPUT = QosSpec(reliable=True, latched=False, depth=1000)
BEATS = QosSpec(reliable=False, latched=False, depth=5)
SENSOR = QosSpec(reliable=False, latched=False, depth=10)

_QOS_OF_KIND = {
    "plan": LATCHED,
    "world": LATCHED,
    "event": EVENTS,
    "status": EVENTS,
    "dispatch": EVENTS,
    "gesture": INPUT,
    "command": INPUT,
    "heartbeat": BEATS,
    "skeleton": SENSOR,
}


def qos_of(key: str) -> QosSpec:
    """The QoS of ``key``'s topic (the table of this module)."""
    chunks = key.split("/")
    kind = chunks[2] if len(chunks) > 2 and chunks[0] == "hatp" else ""
    return _QOS_OF_KIND.get(kind, ORDERS)


def _known_keys(expr: str) -> list[str]:
    """The keys of the cell named in ``expr`` that ``expr`` matches (none when the cell chunk is
    a wildcard: those come from the ROS graph)."""
    chunks = expr.split("/")
    if len(chunks) < 2 or chunks[0] != "hatp" or chunks[1] in ("*", "**"):
        return []
    try:
        keys = CellKeys(chunks[1])
    except ValueError:
        return []
    candidates = [
        keys.gesture,
        keys.command,
        keys.plan,
        keys.dispatch,
        keys.status,
        keys.world,
        keys.event,
        keys.exec_request,
        keys.exec_control,
        keys.exec_result,
        *(keys.heartbeat(n) for n in KNOWN_NODES),
    ]
    return [k for k in candidates if key_matches(expr, k)]


def _key_of_topic(expr: str, topic: str) -> str | None:
    """The key a topic found on the graph stands for under ``expr``: the expression's own chunks
    where it names them, the topic's where it has a wildcard; None when it does not match."""
    pattern = expr.split("/")
    chunks = topic.lstrip("/").split("/")

    def match(p: int, c: int) -> list[str] | None:
        if p == len(pattern):
            return [] if c == len(chunks) else None
        head = pattern[p]
        if head == "**":
            for k in range(c, len(chunks) + 1):
                rest = match(p + 1, k)
                if rest is not None:
                    return chunks[c:k] + rest
            return None
        if c == len(chunks):
            return None
        if head == "*" or ros_name(head) == chunks[c]:
            rest = match(p + 1, c + 1)
            return None if rest is None else [chunks[c] if head == "*" else head, *rest]
        return None

    found = match(0, 0)
    return None if found is None else "/".join(found)


@dataclass(eq=False)
class _Subscribed:
    """One hatp subscription: one ROS subscription per topic it covers."""

    bus: Ros2Bus
    expr: str
    handler: MessageHandler
    topics: dict[str, Any] = field(default_factory=dict)

    def close(self) -> None:
        self.bus._unsubscribe(self)


@dataclass(eq=False)
class _Served:
    bus: Ros2Bus
    key: str
    request: Any
    reply: Any

    def close(self) -> None:
        self.bus._unserve(self)


@dataclass
class _Client:
    """The request and reply topics of one service, on the client's side."""

    request: Any
    reply: Any
    pending: dict[str, list[str]] = field(default_factory=dict)
    arrived: threading.Condition = field(default_factory=threading.Condition)


@dataclass(frozen=True)
class Ros2BusConfig:
    """How a node process joins a cell on the ROS graph (``--transport ros2``; the DDS domain
    from ``ROS_DOMAIN_ID``): what :func:`~hatp.nodes.process.run_process` opens instead of a
    Zenoh session.

    Attributes:
        name: The name of the bus's node on the ROS graph.
    """

    name: str

    def open(self) -> Ros2Bus:
        """The bus (close it when done)."""
        return Ros2Bus(name=self.name)


class Ros2Bus(Bus):
    """hatp's bus on ROS 2 topics (``std_msgs/msg/String``, hatp's JSON).

    Args:
        node: The ROS node to publish and subscribe on (None: a node of its own, named
            ``name``, closed with the bus).
        name: The name of the bus's own node.
        threads: Callback threads of the bus's own node (one is the fastest: see
            :class:`~hatp.transport.ros2.RosNode`).

    Raises:
        RosUnavailable: rclpy or std_msgs is not installed.
    """

    def __init__(self, node: RosNode | None = None, name: str = "hatp_bus", threads: int = 1):
        super().__init__()
        self._string = import_interface(STRING)
        self._owns = node is None
        self.ros = node if node is not None else RosNode(name, threads=threads)
        self._lock = threading.Lock()
        self._publishers: dict[str, Any] = {}
        self._subs: list[_Subscribed] = []
        self._services: list[_Served] = []
        self._clients: dict[str, _Client] = {}
        self._ids = itertools.count()
        self._me = uuid.uuid4().hex[:12]
        self._closed = False
        self._timer: Any = None

    # --- publish / subscribe ------------------------------------------------------------------

    def _publisher(self, key: str) -> Any:
        with self._lock:
            if self._closed:
                raise TransportError("the ROS 2 bus is closed")
            pub = self._publishers.get(key)
            if pub is None:
                pub = self.ros.node.create_publisher(
                    self._string, topic_of(key), qos_of(key).profile()
                )
                self._publishers[key] = pub
        return pub

    def publish_raw(self, key: str, payload: bytes) -> None:
        """Publish ``payload`` on ``key``'s topic (a publisher per key, kept; bytes that are no
        UTF-8 are replaced: a ``String`` carries text)."""
        self._publisher(key).publish(self._string(data=payload.decode("utf-8", "replace")))

    def advertise(self, *keys: str) -> None:
        """Create the publishers of ``keys`` now, not at their first message: subscribers that
        match them in the meantime get every message (on a volatile topic, what is published
        before a subscriber has matched is lost to it)."""
        for key in keys:
            self._publisher(key)

    def subscribers(self, key: str) -> int:
        """How many subscriptions this bus's publisher of ``key`` reaches (a sender waits for
        its receivers: a volatile topic's message before they match is lost)."""
        return int(self._publisher(key).get_subscription_count())

    def subscribe(self, key_expr: str, handler: MessageHandler) -> Subscription:
        """Subscribe to every topic ``key_expr`` covers; ``handler`` runs on a ROS thread."""
        sub = _Subscribed(self, key_expr, handler)
        wildcard = "*" in key_expr.split("/") or "**" in key_expr.split("/")
        with self._lock:
            if self._closed:
                raise TransportError("the ROS 2 bus is closed")
            self._subs.append(sub)
            if wildcard and self._timer is None:
                self._timer = self.ros.node.create_timer(GRAPH_PERIOD, self._look_at_graph)
        for key in _known_keys(key_expr) if wildcard else [key_expr]:
            self._cover(sub, key)
        if wildcard:
            self._look_at_graph()
        return sub

    def _cover(self, sub: _Subscribed, key: str) -> None:
        """Add ``key``'s topic to ``sub`` (once)."""
        topic = topic_of(key)
        with self._lock:
            if topic in sub.topics or sub not in self._subs:
                return

            def on_message(msg: Any) -> None:
                deliver(self.drops, sub.handler, key, msg.data.encode())

            sub.topics[topic] = self.ros.node.create_subscription(
                self._string,
                topic,
                on_message,
                qos_of(key).profile(),
                callback_group=own_group(),
            )

    def _look_at_graph(self) -> None:
        """Cover the graph's new topics that a wildcard subscription matches."""
        with self._lock:
            wild = [s for s in self._subs if "*" in s.expr]
        if not wild:
            return
        for topic, types in self.ros.node.get_topic_names_and_types():
            if STRING not in types:
                continue
            for sub in wild:
                key = _key_of_topic(sub.expr, topic)
                if key is not None and topic not in sub.topics:
                    self._cover(sub, key)

    def _unsubscribe(self, sub: _Subscribed) -> None:
        with self._lock:
            if sub in self._subs:
                self._subs.remove(sub)
            topics, sub.topics = list(sub.topics.values()), {}
        for ros_sub in topics:
            self._destroy(ros_sub)

    def _destroy(self, entity: Any) -> None:
        if self.ros.closed:
            return
        try:
            self.ros.node.destroy_subscription(entity)
        except Exception as exc:  # gone with its node
            log.debug("destroy subscription: %s", exc)

    # --- request / reply ----------------------------------------------------------------------

    def serve(self, key: str, handler: RequestHandler) -> Subscription:
        """Answer requests on ``<topic>/request`` on ``<topic>/reply``; malformed requests and
        failing handlers get no reply."""
        topic = topic_of(key)
        profile = ORDERS.profile()
        reply_pub = self.ros.node.create_publisher(self._string, f"{topic}/reply", profile)

        def on_request(msg: Any) -> None:
            rid, _, payload = msg.data.partition(" ")
            try:
                out = answer(handler, key, payload.encode())
            except MessageError as exc:
                self.drops.drop(f"a malformed request on {key}", str(exc)[:200])
                return
            except Exception:
                log.exception("the service on %s failed", key)
                return
            # Every client that can ask can hear the answer (the module docstring), or the wait
            # is over: a foreign node may ask without listening.
            deadline = time.monotonic() + REPLY_MATCH_WAIT
            while (
                reply_pub.get_subscription_count() < request_sub.get_publisher_count()
                and time.monotonic() < deadline
            ):
                time.sleep(0.005)
            reply_pub.publish(self._string(data=f"{rid} {out.decode()}"))

        request_sub = self.ros.node.create_subscription(
            self._string,
            f"{topic}/request",
            on_request,
            profile,
            callback_group=own_group(),
        )
        served = _Served(self, key, request_sub, reply_pub)
        with self._lock:
            self._services.append(served)
        return served

    def _unserve(self, served: _Served) -> None:
        with self._lock:
            if served not in self._services:
                return
            self._services.remove(served)
        if not self.ros.closed:
            self._destroy(served.request)
            self.ros.node.destroy_publisher(served.reply)

    def _client(self, key: str) -> _Client:
        with self._lock:
            if self._closed:
                raise TransportError("the ROS 2 bus is closed")
            client = self._clients.get(key)
            if client is not None:
                return client
            topic = topic_of(key)
            profile = ORDERS.profile()
            client = _Client(
                self.ros.node.create_publisher(self._string, f"{topic}/request", profile), None
            )

            def on_reply(msg: Any) -> None:
                rid, _, payload = msg.data.partition(" ")
                with client.arrived:
                    if rid in client.pending:
                        client.pending[rid].append(payload)
                        client.arrived.notify_all()

            client.reply = self.ros.node.create_subscription(
                self._string,
                f"{topic}/reply",
                on_reply,
                profile,
                callback_group=own_group(),
            )
            self._clients[key] = client
        return client

    def request(self, key: str, message: Message, timeout: float = 5.0) -> Message:
        """Publish a request on ``<topic>/request`` once a service listens and answers, and wait
        for the reply with its id. It blocks: never call it from a callback of the bus's own
        node (the reply comes through that node's callbacks); an asyncio node uses
        :meth:`arequest`.

        Raises:
            TransportError: no service matched within ``timeout``, no reply came, or the reply
                was malformed.
        """
        client = self._client(key)
        deadline = time.monotonic() + timeout
        rid = f"{self._me}-{next(self._ids)}"
        with client.arrived:
            client.pending[rid] = []
        try:
            # Volatile topics: a request before the service matched would be lost, and so
            # would its reply before the service's reply publisher matched ours.
            while not (
                client.request.get_subscription_count() and client.reply.get_publisher_count()
            ):
                if time.monotonic() >= deadline:
                    raise TransportError(f"no service on {key} within {timeout:g} s")
                time.sleep(0.005)
            client.request.publish(self._string(data=f"{rid} {encode(message).decode()}"))
            with client.arrived:
                got = client.arrived.wait_for(
                    lambda: bool(client.pending[rid]), max(0.0, deadline - time.monotonic())
                )
                payload = client.pending[rid][0] if got else None
        finally:
            with client.arrived:
                client.pending.pop(rid, None)
        if payload is None:
            raise TransportError(f"no reply on {key} within {timeout:g} s")
        try:
            return decode(payload)
        except MessageError as exc:
            self.drops.drop(f"a malformed reply on {key}", str(exc)[:200])
            raise TransportError(f"malformed reply on {key}: {exc}") from None

    # --- the end ------------------------------------------------------------------------------

    def close(self) -> None:
        """End every subscription and service; close the node if the bus made it."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            subs, self._subs = list(self._subs), []
            services = list(self._services)
            publishers = list(self._publishers.values())
            clients = list(self._clients.values())
            self._publishers.clear()
            self._clients.clear()
            timer, self._timer = self._timer, None
        if self._owns:
            # Its entities go with it.
            self.ros.close()
            return
        for sub in subs:
            for ros_sub in sub.topics.values():
                self._destroy(ros_sub)
        for served in services:
            self._unserve(served)
        for client in clients:
            self._destroy(client.reply)
            publishers.append(client.request)
        if not self.ros.closed:
            for pub in publishers:
                self.ros.node.destroy_publisher(pub)
            if timer is not None:
                self.ros.node.destroy_timer(timer)
