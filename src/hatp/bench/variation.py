"""Seeded variations of a cell's durations and efforts (the trials of Table III)."""

from __future__ import annotations

import random
from dataclasses import replace

from hatp.model.actions import Cost
from hatp.model.cell import Cell

SPREAD = 0.2
"""Each task's duration and effort are scaled by a factor drawn uniformly in [1 - s, 1 + s]."""


def vary(cell: Cell, seed: int, spread: float = SPREAD) -> Cell:
    """A copy of ``cell`` whose task durations and efforts are scaled at random (seeded)."""
    rng = random.Random(seed)
    tasks = {
        name: replace(
            task,
            costs={
                m: Cost(
                    c.duration * rng.uniform(1 - spread, 1 + spread),
                    c.effort * rng.uniform(1 - spread, 1 + spread),
                )
                for m, c in task.costs.items()
            },
        )
        for name, task in cell.tasks.items()
    }
    return replace(cell, tasks=tasks, _cache={})
