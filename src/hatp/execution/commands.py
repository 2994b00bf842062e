"""Operator commands and scripted scenarios (``scenario.yaml``): gestures at given times or
relative to events, and scripted faults."""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from hatp.errors import Issue, ModelError
from hatp.execution.sim import ScriptedFault
from hatp.model.yamlio import YDict, line_of, load_yaml

DEFAULT_COMMAND_RATE = 2.0
"""Default commands per second accepted from one source (cell time), on average."""
DEFAULT_COMMAND_BURST = 5
"""Default commands one source may send at once before its rate applies."""
DEFAULT_INTERRUPT_INTERVAL = 5.0
"""Default seconds (cell time) between two interruptions of the robot by operator requests."""


@dataclass(frozen=True)
class OperatorCommand:
    """A gesture the cell should react to (from the recogniser, a button or a script).

    Attributes:
        gesture: The label (a key of ``gestures.yaml``).
        confidence: The recogniser's confidence.
        source: Who sent it (the recogniser, the dashboard, a script): each source has its
            own rate limit.
    """

    gesture: str
    confidence: float = 1.0
    source: str = "operator"


@dataclass
class RateLimit:
    """A token bucket per source: ``burst`` commands at once, then ``rate`` per second.

    Args:
        rate: Commands per second, on average (> 0; ``math.inf``: no limit).
        burst: Commands accepted at once (>= 1).
    """

    rate: float = DEFAULT_COMMAND_RATE
    burst: int = DEFAULT_COMMAND_BURST
    _tokens: dict[str, float] = field(init=False, default_factory=dict)
    _seen: dict[str, float] = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        if not self.rate > 0 or self.burst < 1:
            raise ValueError(f"rate must be > 0 and burst >= 1, not {self.rate}, {self.burst}")

    def allow(self, source: str, now: float) -> bool:
        """Whether a command of ``source`` at time ``now`` (seconds) is accepted."""
        if math.isinf(self.rate):
            return True
        last = self._seen.get(source, now)
        tokens = min(
            float(self.burst), self._tokens.get(source, self.burst) + (now - last) * self.rate
        )
        self._seen[source] = now
        if tokens >= 1.0:
            self._tokens[source] = tokens - 1.0
            return True
        self._tokens[source] = tokens
        return False


@dataclass(frozen=True)
class ScriptEntry:
    """When to issue a gesture.

    Attributes:
        gesture: The label (a key of ``gestures.yaml``).
        at: Absolute time (seconds), or
        on: an event trigger ``start:TASK`` or ``done:TASK`` (key ``when`` in the file),
        delay: seconds after the trigger.
    """

    gesture: str
    at: float | None = None
    on: str | None = None
    delay: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """A scripted scenario: commands and faults."""

    commands: tuple[ScriptEntry, ...] = ()
    faults: tuple[ScriptedFault, ...] = ()


def load_scenario(
    path: Path,
    gestures: set[str],
    is_task: Callable[[str], bool] | None = None,
) -> Scenario:
    """Read a scenario file.

    Args:
        path: The file.
        gestures: The cell's gesture labels.
        is_task: Whether a name is a task of the cell that a trigger may name (None: not
            checked).

    Raises:
        ModelError: not a scenario, unknown gestures or trigger tasks, bad triggers or numbers;
            every issue found.
    """
    data = load_yaml(path)
    if not isinstance(data, YDict) or not {"commands", "faults"} & set(data):
        raise ModelError(
            Issue("not a scenario: expected a mapping with commands and faults", path, 1)
        )
    issues: list[Issue] = [
        Issue(f"unknown key {key!r} (commands, faults)", path, line_of(data, key), key)
        for key in data
        if key not in {"commands", "faults"}
    ]
    commands: list[ScriptEntry] = []
    raw = data.get("commands") or []
    if raw and not gestures:
        where = line_of(data, "commands")
        message = "the cell has no gestures.yaml: no command to play"
        issues.append(Issue(message, path, where, "commands"))
        raw = []
    for k, item in enumerate(raw if isinstance(raw, list) else []):
        f = f"commands[{k}]"
        line = line_of(raw, k)
        if not isinstance(item, dict) or "gesture" not in item:
            issues.append(Issue("expected {gesture, at} or {gesture, when, delay}", path, line, f))
            continue
        if item["gesture"] not in gestures:
            issues.append(
                Issue(
                    f"unknown gesture {item['gesture']!r} ({', '.join(sorted(gestures))})",
                    path,
                    line,
                    f,
                )
            )
            continue
        on = item.get("when")
        if on is not None and (
            not isinstance(on, str) or on.split(":", 1)[0] not in {"start", "done"}
        ):
            issues.append(
                Issue("when: must be 'start:TASK' or 'done:TASK'", path, line, f"{f}.when")
            )
            continue
        trigger = on.partition(":")[2] if isinstance(on, str) else ""
        if on is not None and is_task is not None and not is_task(trigger):
            issues.append(Issue(f"unknown task {trigger!r}", path, line, f"{f}.when"))
            continue
        at, delay = item.get("at"), item.get("delay", 0.0)
        if (at is None) == (on is None):
            issues.append(Issue("give exactly one of 'at' and 'when'", path, line, f))
            continue
        if not all(
            isinstance(x, int | float) and x >= 0
            for x in (delay, *([at] if at is not None else []))
        ):
            issues.append(Issue("at and delay must be numbers >= 0", path, line, f))
            continue
        commands.append(
            ScriptEntry(str(item["gesture"]), None if at is None else float(at), on, float(delay))
        )
    faults: list[ScriptedFault] = []
    rawf = data.get("faults") or []
    for k, item in enumerate(rawf if isinstance(rawf, list) else []):
        if not isinstance(item, dict) or not isinstance(item.get("primitive"), str):
            issues.append(
                Issue(
                    "expected {primitive: name(args), times: N}",
                    path,
                    line_of(rawf, k),
                    f"faults[{k}]",
                )
            )
            continue
        times = item.get("times", 1)
        if not isinstance(times, int) or times < 1:
            issues.append(
                Issue("times must be a whole number >= 1", path, line_of(rawf, k), f"faults[{k}]")
            )
            continue
        faults.append(ScriptedFault(item["primitive"].replace(" ", "").replace(",", ", "), times))
    if issues:
        raise ModelError(issues)
    return Scenario(tuple(commands), tuple(faults))


def random_scenario(
    seed: int, gestures: Sequence[str], count: int, horizon: float = 600.0
) -> Scenario:
    """``count`` gestures drawn from ``gestures`` at random times in (0.05, 0.9) x ``horizon``
    seconds; seeded, so a run can be repeated."""
    rng = random.Random(seed)
    times = sorted(rng.uniform(0.05, 0.9) * horizon for _ in range(count))
    return Scenario(tuple(ScriptEntry(rng.choice(list(gestures)), at=t) for t in times))
