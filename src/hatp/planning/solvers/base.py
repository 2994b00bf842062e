"""The solver interface: ``solve(problem, options) -> Plan``.

Every solver returns a plan over all tasks of the problem with its cost terms and proof status;
the facade (:func:`hatp.planning.solve`) looks solvers up by name in :mod:`.registry`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar

from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan
from hatp.planning.problem import SchedulingProblem


@dataclass(frozen=True)
class SolveOptions:
    """What a solver is asked to do.

    Attributes:
        objective: What to minimise (default: lexicographic, effort then makespan).
        time_limit: Wall-clock budget in seconds; a solver answers within it (best plan so far).
        seed: For randomised parts (CP-SAT workers, tie breaking).
        max_tasks: Size above which an exhaustive solver refuses (``None``: its own default).
        threads: Worker threads for solvers that parallelise (CP-SAT).
    """

    objective: Objective = field(default_factory=lambda: Objective(ObjectiveKind.LEXICOGRAPHIC))
    time_limit: float = 10.0
    seed: int = 0
    max_tasks: int | None = None
    threads: int = 1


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
