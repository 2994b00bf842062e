"""Shared vocabulary at the bottom of the package: who works in a cell, and who executes a task.

Every layer speaks of agents and modes (the model's cost tables, the planner's lanes, the
executors, the bus messages), so they live here, below :mod:`hatp.model` and
:mod:`hatp.planning`, and import nothing from hatp.
"""

from __future__ import annotations

from enum import StrEnum


class Agent(StrEnum):
    """An agent of the cell."""

    HUMAN = "human"
    """The operator."""
    ROBOT = "robot"
    """The robot (arm, gripper and camera)."""


class Mode(StrEnum):
    """Who executes a task."""

    HUMAN = "human"
    """The operator alone; occupies the human lane."""
    ROBOT = "robot"
    """The robot alone; occupies the robot lane."""
    BOTH = "both"
    """Human and robot together (e.g. collaborative transport); occupies both lanes."""

    @property
    def agents(self) -> tuple[Agent, ...]:
        """The agents this mode occupies."""
        if self is Mode.HUMAN:
            return (Agent.HUMAN,)
        if self is Mode.ROBOT:
            return (Agent.ROBOT,)
        return (Agent.HUMAN, Agent.ROBOT)
