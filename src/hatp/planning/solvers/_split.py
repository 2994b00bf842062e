"""The best split of the work between two lanes: an integral makespan bound and its modes.

Every plan of a two-lane crew ends no earlier than ``max(ready_0 + W_0, ready_1 + W_1)``,
where ``W_a`` is the work its chosen options put on lane ``a`` (a joint option counts on both
lanes). The least such value over every choice of one option per task (precedence and releases
ignored) is a lower bound on the makespan, and with integral durations it is found exactly by
dynamic programming over lane 1's work: for each reachable amount of it, the least work lane 0
is left with (a two-machine partition, pseudo-polynomial in the total work).

The lane-work bound of :mod:`.exact` is the LP relaxation of the same choice (it may split a
task between modes). Where the lanes are balanced, integrality is what the LP misses: on the
10 hrc_alb-like n=100 task sets with RF 0.4 (one human, one robot, makespan) this bound equals
the best bound CP-SAT proved in 10 s on each, and the LP bound at the root is 55 to 353 below it.
On the 10 with RF 0.2 both bounds are equal; there the split's modes are what counts: with them
fixed the exact search (see :func:`~.exact._dive`) finds a plan that keeps the busy lane
working from start to end, which meets the bound and is therefore optimal, on all 10. On the
RF 0.4 sets both lanes are full; the least work's split admits such a plan on 3, and splits of
the same bound drawn at random (``seed``) on 6 more, within 3 to 13 tries.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from hatp.planning.solvers._core import Option

MAX_CELLS = 10_000_000
"""Largest table (tasks × lane 1's possible work + 1) the dynamic programme fills: one byte a
cell for the choices (10 MB). It takes about 15 ms per million cells on the development machine
(the n=100 hrc_alb-like task sets: 0.7 to 4.9 million cells, 10 to 72 ms)."""


@dataclass(frozen=True)
class Split:
    """The least makespan bound over the lanes' work and one choice of options reaching it.

    Attributes:
        bound: The bound (the plan start or later).
        choice: Per task, the index of its option (in the options given) in that split.
        work: The work on lane 0 and lane 1 in that split.
        ready: When each lane's agent is free (as given).
    """

    bound: int
    choice: tuple[int, ...]
    work: tuple[int, int]
    ready: tuple[int, int]

    def fixed(self, options: Sequence[tuple[Option, ...]]) -> tuple[tuple[Option, ...], ...]:
        """Each task's option in this split, alone (``options``: those it was found on)."""
        return tuple((opts[j],) for opts, j in zip(options, self.choice, strict=True))


def best_split(
    options: Sequence[tuple[Option, ...]],
    ready: tuple[float, float],
    start: float,
    max_cells: int = MAX_CELLS,
    seed: int | None = None,
) -> Split | None:
    """The best split of the work between two lanes (see the module docstring).

    Of the splits that reach the bound, the one with the least work in all is returned: it
    leaves the most idle time to the lane that is not the bottleneck. With ``seed``, one drawn
    at random among them instead (ties between options broken at random in every cell), so
    that a search can try others when one fails.

    Args:
        options: Each task's options (two-lane codes: the lane flags say which lanes a mode
            uses).
        ready: When each lane's agent is free.
        start: The plan start.
        max_cells: Give up above this table size.
        seed: Draw a split at random (reproducibly) instead of the least work's.

    Returns:
        The split, or None when a duration or time is not integral or the table would exceed
        ``max_cells``.
    """
    times = [start, *ready, *(o[1] for opts in options for o in opts)]
    if not all(float(x).is_integer() for x in times):
        return None
    width = 1 + sum(max(int(o[1]) if o[4] else 0 for o in opts) for opts in options)
    if len(options) * width > max_cells:
        return None
    import numpy as np  # deferred: keeps the solver registry light

    unreachable = np.iinfo(np.int64).max // 4  # sums of durations stay far below it
    work0 = np.full(width, unreachable, dtype=np.int64)
    work0[0] = 0
    choices = np.zeros((len(options), width), dtype=np.int8)
    rng = None if seed is None else np.random.default_rng(seed)
    for k, opts in enumerate(options):
        cand = np.full((len(opts), width), unreachable, dtype=np.int64)
        for j, o in enumerate(opts):
            d = int(o[1])
            d0, d1 = (d if o[3] else 0), (d if o[4] else 0)
            cand[j, d1:] = work0[: width - d1] + d0
        least = cand.min(axis=0)
        if rng is None:
            choices[k] = cand.argmin(axis=0)
        else:
            # a random rank for each option in each cell; the least work first
            rank = rng.integers(0, 64, size=cand.shape, dtype=np.int8)
            choices[k] = np.where(cand == least, rank, 127).argmin(axis=0)
        work0 = np.minimum(least, unreachable)
    work1 = np.arange(width, dtype=np.int64)
    first, second, begin = int(ready[0]), int(ready[1]), int(start)
    # a lane with no work ends nothing: only the plan start counts for it
    end0 = np.where(work0 > 0, first + work0, begin)
    end1 = np.where(work1 > 0, second + work1, begin)
    value = np.maximum(np.maximum(end0, end1), begin)
    value[work0 >= unreachable] = unreachable
    bound = int(value.min())
    tied = np.flatnonzero(value == bound)
    at = int(tied[np.argmin(work0[tied] + work1[tied])] if rng is None else rng.choice(tied))
    w0, w1 = int(work0[at]), at
    choice = [0] * len(options)
    for k in range(len(options) - 1, -1, -1):
        j = int(choices[k, at])
        choice[k] = j
        o = options[k][j]
        at -= int(o[1]) if o[4] else 0
    return Split(bound, tuple(choice), (w0, w1), (first, second))
