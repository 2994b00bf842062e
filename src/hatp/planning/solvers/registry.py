"""Solver names -> classes: what ``--solver NAME`` and :func:`hatp.planning.facade.solve` accept."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from hatp.errors import PlanningError
from hatp.planning.solvers.auto import AutoSolver
from hatp.planning.solvers.base import Solver
from hatp.planning.solvers.cpsat import CpSatSolver
from hatp.planning.solvers.enumerate import EnumerateSolver
from hatp.planning.solvers.exact import ExactSolver
from hatp.planning.solvers.greedy import GreedySolver

SOLVERS: Mapping[str, type[Solver]] = MappingProxyType(
    {cls.name: cls for cls in (AutoSolver, ExactSolver, CpSatSolver, GreedySolver, EnumerateSolver)}
)
"""Every solver by registry name; read-only."""


def get_solver(name: str) -> Solver:
    """A fresh instance of the solver called ``name``.

    Raises:
        PlanningError: unknown name; the message lists the known ones.
    """
    cls = SOLVERS.get(name)
    if cls is None:
        known = ", ".join(sorted(SOLVERS))
        raise PlanningError(f"unknown solver {name!r}; known solvers: {known}")
    return cls()
