"""The solver interface: ``solve(problem, options) -> Plan``.

Every solver returns a plan over all tasks of the problem with its cost terms and proof status;
the facade (:func:`hatp.planning.solve`) looks solvers up by name in :mod:`.registry`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar, TypeAlias

from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan
from hatp.planning.problem import SchedulingProblem

DEFAULT_THREADS = 2
"""Worker threads of ``hatp plan``, ``run`` and ``bench planning`` when ``--threads`` is not
given, measured on the 2-core development machine (shared, load 4-6): on 8 hrc_alb n=50 task
sets (makespan, 10 s) ``auto`` proved 8 with 2 threads, 7 with 4 or 8, and 3 of 4 with 1;
``cpsat`` proved 6 with 2 or 4 threads and 5 with 8. More workers than cores only share them."""


@dataclass(frozen=True)
class Progress:
    """An improvement during a search.

    Attributes:
        phase: What is minimised (``effort``, ``makespan``, ``weighted``).
        best: The best objective value found so far, in the objective's units.
        bound: The best proven lower bound, in the same units.
        elapsed: Seconds since the search started.
    """

    phase: str
    best: float
    bound: float
    elapsed: float

    @property
    def gap(self) -> float:
        """Relative gap ``(best - bound) / |best|`` (0 when both are 0)."""
        if self.best == self.bound:
            return 0.0
        return (self.best - self.bound) / max(abs(self.best), 1e-9)


ProgressCallback: TypeAlias = Callable[[Progress], None]
"""What :attr:`SolveOptions.progress` is called with."""


@dataclass(frozen=True)
class SolveOptions:
    """What a solver is asked to do.

    Attributes:
        objective: What to minimise (default: lexicographic, effort then makespan).
        time_limit: Wall-clock budget in seconds; a solver answers within it (best plan so far).
        seed: For randomised parts (CP-SAT workers, tie breaking).
        max_tasks: Size above which an exhaustive solver refuses (``None``: its own default).
        threads: Worker threads for solvers that parallelise (CP-SAT's workers, ``auto``'s
            CP-SAT phase; from 31 to 100 tasks ``auto``'s exact search runs beside them);
            None: the solver's own default (``cpsat`` 1, deterministic; ``auto``
            :data:`~hatp.planning.solvers.auto.CPSAT_WORKERS`). The command line passes
            :data:`DEFAULT_THREADS`.
        progress: Called with each improvement of a long search, for an anytime display;
            None: silent.
    """

    objective: Objective = field(default_factory=lambda: Objective(ObjectiveKind.LEXICOGRAPHIC))
    time_limit: float = 10.0
    seed: int = 0
    max_tasks: int | None = None
    threads: int | None = None
    progress: ProgressCallback | None = field(default=None, compare=False)


class Solver(ABC):
    """A planning engine. Subclasses set ``name`` and implement :meth:`solve`."""

    name: ClassVar[str]
    """Registry name (``--solver NAME``)."""

    @abstractmethod
    def solve(self, problem: SchedulingProblem, options: SolveOptions) -> Plan:
        """Plan every task of ``problem``.

        Raises:
            hatp.errors.PlanningError: the instance is refused (too large) or infeasible.
        """
