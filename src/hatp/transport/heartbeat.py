"""Heartbeats: every node says it is alive a few times per second (``hatp/<cell>/heartbeat/<n>``);
the central node stops the robot lane when a watched node goes silent past its deadline. A
heartbeat counts only on its node's own key (:func:`heartbeat_of`): one node cannot keep another
alive. Each heartbeat carries its sender's run id and a sequence number (:class:`HeartbeatCheck`):
a second process claiming a live node's role, or recorded heartbeats played back, keep nothing
alive either; a node that restarts after falling silent is taken back, and the restart logged."""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
import uuid
from collections.abc import AsyncIterator

from hatp.transport.bus import Bus, Drops, log, on_loop
from hatp.transport.keys import CellKeys
from hatp.transport.messages import Heartbeat, Message

PERIOD = 0.25
"""Seconds between two heartbeats: a deadline of 1 s tolerates three lost ones."""


def heartbeat_of(drops: Drops, key: str, message: Message) -> str | None:
    """The node a heartbeat on ``key`` says is alive; ``None`` for another message, and for a
    heartbeat whose node is not the one its key names (a forgery); both dropped and counted."""
    if not isinstance(message, Heartbeat):
        drops.other_kind(key, message)
        return None
    if key.rsplit("/", 1)[-1] != message.node:
        drops.drop(f"a forged heartbeat on {key}", f"it says it is from {message.node!r}")
        return None
    return message.node


TAKEOVER = 4 * PERIOD
"""Seconds a node's run must have been silent before heartbeats of another run of it count: a
restarted node is believed once the old one has missed four heartbeats."""


def new_run_id() -> str:
    """A node process's run id (random: nothing another process could predict or reuse)."""
    return uuid.uuid4().hex[:16]


class HeartbeatCheck:
    """The heartbeats to believe: on their node's own key, from one run of the node at a time,
    in sequence.

    Owns the last accepted ``(run, seq, receive time)`` per node; one per subscriber, called on
    one thread (the bus's or the loop's).

    Args:
        drops: Where refused heartbeats are counted (first of each kind logged).
        takeover: Seconds of silence of a run after which another run of the node is taken.
    """

    def __init__(self, drops: Drops, takeover: float = TAKEOVER) -> None:
        self.drops = drops
        self.takeover = takeover
        self._last: dict[str, tuple[str, int, float]] = {}

    def node_of(self, key: str, message: Message, now: float | None = None) -> str | None:
        """The node ``message`` on ``key`` keeps alive; ``None`` (counted) when it keeps none."""
        node = heartbeat_of(self.drops, key, message)
        if node is None:
            return None
        assert isinstance(message, Heartbeat)
        now = time.monotonic() if now is None else now
        last = self._last.get(node)
        if last is not None:
            run, seq, seen = last
            if message.run != run:
                if now - seen < self.takeover:
                    self.drops.drop(
                        f"a heartbeat of {node} from a second run",
                        f"run {message.run!r} while run {run!r} is alive",
                    )
                    return None
                log.info("%s restarted: run %s after run %s", node, message.run, run)
            elif message.seq <= seq:
                self.drops.drop(
                    f"a replayed heartbeat of {node}", f"seq {message.seq} after {seq}"
                )
                return None
        self._last[node] = (message.run, message.seq, now)
        return node


async def beat(bus: Bus, keys: CellKeys, node: str, period: float = PERIOD) -> None:
    """Publish ``node``'s heartbeat every ``period`` seconds until cancelled."""
    key = keys.heartbeat(node)
    run = new_run_id()
    seq = 0
    while True:
        bus.publish(key, Heartbeat(node, time.monotonic(), seq, run))
        seq += 1
        await asyncio.sleep(period)


@contextlib.asynccontextmanager
async def beating(
    bus: Bus, keys: CellKeys, node: str, period: float = PERIOD
) -> AsyncIterator[None]:
    """Send ``node``'s heartbeats while the block runs."""
    task = asyncio.ensure_future(beat(bus, keys, node, period))
    try:
        yield
    finally:
        task.cancel()


class HeartbeatThread:
    """Heartbeats from a thread, for nodes whose main loop blocks (a camera, a model).

    Args:
        bus: The cell bus.
        keys: The cell's keys.
        node: The node's role.
        period: Seconds between heartbeats.
    """

    def __init__(self, bus: Bus, keys: CellKeys, node: str, period: float = PERIOD) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._run, args=(bus, keys.heartbeat(node), node, period), daemon=True
        )

    def _run(self, bus: Bus, key: str, node: str, period: float) -> None:
        run = new_run_id()
        seq = 0
        while not self._stop.is_set():
            bus.publish(key, Heartbeat(node, time.monotonic(), seq, run))
            seq += 1
            self._stop.wait(period)

    def __enter__(self) -> HeartbeatThread:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


async def wait_for_nodes(bus: Bus, keys: CellKeys, nodes: set[str], timeout: float) -> None:
    """Return once every node in ``nodes`` sent a heartbeat.

    Raises:
        TimeoutError: naming the nodes not heard within ``timeout`` seconds.
    """
    loop = asyncio.get_running_loop()
    heard: set[str] = set()
    changed = asyncio.Event()

    check = HeartbeatCheck(bus.drops)

    def on_beat(key: str, message: Message) -> None:
        node = check.node_of(key, message)
        if node in nodes:
            heard.add(node)
            changed.set()

    sub = bus.subscribe(keys.heartbeat("*"), on_loop(loop, on_beat))
    try:
        deadline = loop.time() + timeout
        while not nodes <= heard:
            left = deadline - loop.time()
            if left <= 0:
                missing = ", ".join(sorted(nodes - heard))
                raise TimeoutError(f"no heartbeat from {missing} within {timeout:g} s")
            changed.clear()
            try:
                await asyncio.wait_for(changed.wait(), left)
            except TimeoutError:
                continue
    finally:
        sub.close()
