"""ROS 2 underneath hatp: one rclpy context and node per hatp process, spun on a thread of its own
(the ``[ros2]`` extra: ROS 2 Jazzy from PyPI, no ROS installation).

Every ROS 2 part of hatp (the executor that drives a robot's actions and services, the bus on the
ROS graph, the skeleton input) takes a :class:`RosNode` rather than calling ``rclpy.init``: the
context is hatp's own (never rclpy's global one), so several can live in one process (the tests
run a fake robot and a central node side by side) and closing one leaves the others alone.
Callbacks run on the node's spin thread, as Zenoh handlers run on Zenoh's threads; an asyncio
caller hands results to its loop with ``loop.call_soon_threadsafe``.

Discovery: DDS multicasts by default. hatp never changes that for the user's robot network, but
the tests and benchmarks run inside a network namespace with only loopback
(``scripts/loopback-only``) and set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.

Interface types are imported by name (``pkg/action/Type``, ``pkg/srv/Type``, ``pkg/msg/Type``) so
a user's own interface packages work as the standard ones do.
"""

from __future__ import annotations

import importlib
import os
import threading
from typing import Any

EXTRA_HINT = "ROS 2 needs the [ros2] extra: pip install -e '.[ros2]'"
"""What a user without rclpy is told."""

LOOPBACK_ENV = "HATP_LOOPBACK_ONLY"
"""Set to 1 by ``scripts/loopback-only`` inside its network namespace."""


class RosUnavailable(RuntimeError):
    """rclpy (or an interface package) is not installed."""


def import_interface(name: str, what: str = "interface") -> Any:
    """The Python class of a ROS 2 interface named ``pkg/kind/Type`` (kind: msg, srv, action).

    Raises:
        ValueError: ``name`` is not of that form.
        RosUnavailable: the package is not installed or has no such type.
    """
    parts = name.split("/")
    if len(parts) != 3 or parts[1] not in ("msg", "srv", "action") or not all(parts):
        raise ValueError(f"{what} {name!r}: expected 'package/msg|srv|action/Type'")
    package, kind, type_name = parts
    try:
        module = importlib.import_module(f"{package}.{kind}")
    except ImportError as exc:
        raise RosUnavailable(
            f"{what} {name!r}: package {package!r} not installed ({exc})"
        ) from None
    try:
        return getattr(module, type_name)
    except AttributeError:
        raise RosUnavailable(f"{what} {name!r}: {package}.{kind} has no {type_name}") from None


def _rclpy() -> Any:
    try:
        return importlib.import_module("rclpy")
    except ImportError:
        raise RosUnavailable(EXTRA_HINT) from None


def ros_available() -> bool:
    """Whether rclpy imports (the ``[ros2]`` extra is installed)."""
    try:
        _rclpy()
    except RosUnavailable:
        return False
    return True


class RosNode:
    """A ROS 2 node in a context of its own, spun on a daemon thread until :meth:`close`.

    Attributes:
        node: The ``rclpy.node.Node``: create publishers, subscriptions, clients and servers on it.
        context: Its ``rclpy.context.Context``.
    """

    def __init__(
        self, name: str, namespace: str = "", *, domain_id: int | None = None, threads: int = 1
    ) -> None:
        """Start the node.

        Args:
            name: The node's name on the ROS graph.
            namespace: Its namespace (``/hatp``).
            domain_id: The DDS domain (None: ``ROS_DOMAIN_ID`` or 0).
            threads: Callback threads. One (a single-threaded executor) is the fastest, and
                right wherever callbacks only hand their data over. More (a multi-threaded
                executor) only where a callback blocks, as an action server's goals do. Beside
                a robot's 100 Hz feedback, two threads delivered its action results and topic
                messages up to 2 s late.
        """
        rclpy = _rclpy()
        from rclpy.context import Context
        from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

        if domain_id is None and os.environ.get("ROS_DOMAIN_ID", "").isdigit():
            domain_id = int(os.environ["ROS_DOMAIN_ID"])
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        try:
            self.node = rclpy.create_node(name, namespace=namespace, context=self.context)
            # One thread: the single-threaded executor (the multi-threaded one warns); more
            # threads cost latency under the GIL: a ping-pong between two nodes took 0.6 ms
            # with one, 4 ms with two and 28 ms with six.
            self._executor: Any = (
                SingleThreadedExecutor(context=self.context)
                if threads == 1
                else MultiThreadedExecutor(num_threads=threads, context=self.context)
            )
            self._executor.add_node(self.node)
        except Exception:
            self.context.try_shutdown()
            raise
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._spin, name=f"ros2-{name}", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        try:
            while not self._closed.is_set() and self.context.ok():
                self._executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            pass

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed.is_set()

    def close(self) -> None:
        """Stop spinning, destroy the node and shut its context down (idempotent)."""
        if self._closed.is_set():
            return
        self._closed.set()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)
        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()

    def __enter__(self) -> RosNode:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
