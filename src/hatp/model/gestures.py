"""Gesture label -> operator command, read from ``gestures.yaml``."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

from hatp.common import DEFAULT_CREW, Crew, Mode
from hatp.errors import Issue, ModelError
from hatp.model.yamlio import YDict, line_of, load_yaml


class CommandKind(StrEnum):
    """What an operator command asks of the central node."""

    REQUEST = "request"
    """Do this action (primitive or composite) first; inserted when the plan lacks it."""
    DONE = "done"
    """The current human action is finished (e.g. DrapeNext after draping)."""
    STOP = "stop"
    """Pause the robot lane safely (its current primitive is cancelled; done steps are kept)."""
    RESUME = "resume"
    """Let the robot lane go on after a stop."""
    IGNORE = "ignore"
    """No command (the "unknown" class)."""


class Binding(StrEnum):
    """How a requested action's parameters are filled."""

    CURRENT = "current"
    """From the human's current or last task (the ply being worked on)."""
    LAST = "last"
    """From the task that finished last, whoever did it (TakePicture after an Inspection)."""
    NEXT = "next"
    """From the next task of the plan not yet started."""


@dataclass(frozen=True)
class GestureCommand:
    """The command a gesture stands for.

    Attributes:
        gesture: The recogniser's label.
        kind: What to do.
        action: For requests: the action to do.
        bind: For requests: where its arguments come from.
        mode: For requests: who should do it (None: the planner chooses). For ``stop`` and
            ``resume``: whose robots (``kuka``; None: every robot of the crew).
        stop_robot: Also pause the robot's current operation (the Inspection gesture).
    """

    gesture: str
    kind: CommandKind
    action: str | None = None
    bind: Binding = Binding.CURRENT
    mode: Mode | None = None
    stop_robot: bool = False


def load_gestures(
    path: Path, known_actions: set[str] | None, crew: Crew = DEFAULT_CREW
) -> Mapping[str, GestureCommand]:
    """Read ``gestures.yaml``: ``gestures: {Label: {command: request, action: ..., bind: ...}}``.

    ``known_actions`` None (the action library could not be read) skips the check that each
    requested action exists; a ``mode`` names an agent or team of ``crew``.

    Raises:
        ModelError: unknown commands, actions, bindings or modes; every issue found.
    """
    data = load_yaml(path)
    issues: list[Issue] = []
    section = data.get("gestures") if isinstance(data, YDict) else None
    if not isinstance(section, YDict):
        raise ModelError(Issue("expected a mapping 'gestures: {label: {command: ...}}'", path, 1))
    out: dict[str, GestureCommand] = {}
    for label, spec in section.items():
        f = f"gestures.{label}"
        line = line_of(section, label)
        if not isinstance(spec, YDict) or "command" not in spec:
            issues.append(Issue("expected {command: request|done|stop|ignore, ...}", path, line, f))
            continue
        try:
            kind = CommandKind(spec["command"])
        except ValueError:
            issues.append(
                Issue(
                    f"unknown command {spec['command']!r} (request, done, stop, resume, ignore)",
                    path,
                    line_of(spec, "command"),
                    f"{f}.command",
                )
            )
            continue
        for u in sorted(set(spec) - {"command", "action", "bind", "mode", "stop_robot", "meaning"}):
            issues.append(Issue(f"unknown key {u!r}", path, line_of(spec, u), f"{f}.{u}"))
        action = spec.get("action")
        if kind is CommandKind.REQUEST and (
            not isinstance(action, str)
            or (known_actions is not None and action not in known_actions)
        ):
            known = ", ".join(sorted(known_actions or ()))
            issues.append(
                Issue(
                    f"unknown action {action!r} (known: {known})",
                    path,
                    line_of(spec, "action"),
                    f"{f}.action",
                )
            )
            continue
        try:
            bind = Binding(spec.get("bind", "current"))
            mode = crew.team(str(spec["mode"])) if spec.get("mode") is not None else None
        except ValueError as exc:
            issues.append(Issue(str(exc), path, line, f))
            continue
        if kind in (CommandKind.STOP, CommandKind.RESUME) and mode is not None:
            humans = [a for a in mode.agents if a not in crew.robots]
            if humans:
                issues.append(
                    Issue(
                        f"a {kind.value} names robots; {humans[0]!r} is not one "
                        f"(robots: {', '.join(crew.robots) or 'none'})",
                        path,
                        line_of(spec, "mode"),
                        f"{f}.mode",
                    )
                )
                continue
        stop = spec.get("stop_robot", False)
        if not isinstance(stop, bool):
            issues.append(Issue("stop_robot must be true or false", path, line, f"{f}.stop_robot"))
            continue
        out[str(label)] = GestureCommand(
            str(label), kind, action if isinstance(action, str) else None, bind, mode, stop
        )
    if issues:
        raise ModelError(issues)
    return out
