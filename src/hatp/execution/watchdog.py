"""The watchdog: which watched nodes have been silent past their deadline (heartbeats).

It owns the last heartbeat of each node and the set of silent ones; the central node asks it a
few times per deadline and stops the robot lane while a node is silent. Times are the loop's
clock (seconds), not cell time: a sped-up demo keeps real deadlines.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass


@dataclass(frozen=True)
class Silence:
    """A node found silent.

    Attributes:
        node: Its role.
        silent_for: Seconds since it was last heard (or since the watch began).
        deadline: Its deadline, seconds.
    """

    node: str
    silent_for: float
    deadline: float


class Watchdog:
    """Heartbeat deadlines of the watched nodes.

    Args:
        deadlines: Node role -> seconds it may stay silent.
        start: Loop time the watch begins (a node never heard counts as heard then).
    """

    def __init__(self, deadlines: Mapping[str, float], start: float) -> None:
        self.deadlines = dict(deadlines)
        self.start = start
        """Loop time the watch began (a node never heard counts as heard then)."""
        self._beats: dict[str, float] = {}
        self.silent: set[str] = set()
        """Nodes silent now."""
        self.holding = False
        """Whether the watchdog stopped the robot lane (and so resumes it when all are back)."""

    @property
    def period(self) -> float:
        """How often to check: a silence is noticed within a quarter of the shortest deadline."""
        return min(self.deadlines.values()) / 4

    def beat(self, node: str, now: float) -> bool:
        """Record a heartbeat; whether ``node`` was silent until now."""
        self._beats[node] = now
        if node in self.silent:
            self.silent.discard(node)
            return True
        return False

    def overdue(self, now: float) -> list[Silence]:
        """The watched nodes that became silent since the last check (marked silent)."""
        out = []
        for node, limit in self.deadlines.items():
            silent_for = now - self._beats.get(node, self.start)
            if node not in self.silent and silent_for > limit:
                self.silent.add(node)
                out.append(Silence(node, silent_for, limit))
        return out

    def release(self) -> bool:
        """Whether the robot lane it stopped may resume now (every node heard again); after a
        True the watchdog no longer holds it."""
        if self.holding and not self.silent:
            self.holding = False
            return True
        return False
