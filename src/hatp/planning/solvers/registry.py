"""Solver names -> where each solver lives; what ``--solver NAME`` and the facade accept.

The registry is lazy (a name -> (module, class) factory, as in unified-planning): a solver's
module, and whatever library it needs (OR-Tools for ``cpsat`` and ``auto``), is imported on the
first :func:`get_solver` of its name, so ``import hatp`` stays light. A solver whose library is
missing fails then, with a :class:`~hatp.errors.PlanningError` naming the package, not at import.
Each solver class declares what it is (``name``) and what it guarantees (its docstring: proof
status, limits), as before.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING

from hatp.errors import PlanningError

if TYPE_CHECKING:
    from hatp.planning.solvers.base import Solver


@dataclass(frozen=True)
class SolverEntry:
    """Where a solver lives, and which installed package it needs beyond hatp's core.

    Attributes:
        module: Dotted module path (``hatp.planning.solvers.cpsat``).
        cls: Name of the :class:`~hatp.planning.solvers.base.Solver` subclass in it.
        requires: Distribution it needs that may be absent (``ortools``), ``None`` for none.
    """

    module: str
    cls: str
    requires: str | None = None


_PACKAGE = "hatp.planning.solvers"

SOLVERS: Mapping[str, SolverEntry] = MappingProxyType(
    {
        "auto": SolverEntry(f"{_PACKAGE}.auto", "AutoSolver", "ortools"),
        "exact": SolverEntry(f"{_PACKAGE}.exact", "ExactSolver"),
        "cpsat": SolverEntry(f"{_PACKAGE}.cpsat", "CpSatSolver", "ortools"),
        "greedy": SolverEntry(f"{_PACKAGE}.greedy", "GreedySolver"),
        "enumerate": SolverEntry(f"{_PACKAGE}.enumerate", "EnumerateSolver"),
    }
)
"""Every solver by registry name; read-only. Iterate it for the names (``sorted(SOLVERS)``);
:func:`solver_class` and :func:`get_solver` import a solver's module on first use."""


def solver_class(name: str) -> type[Solver]:
    """The solver class registered as ``name``, importing its module on first use.

    Raises:
        PlanningError: unknown name (the message lists the known ones), or a package the solver
            needs is not installed (``solver 'cpsat' needs ortools: not installed``).
    """
    entry = SOLVERS.get(name)
    if entry is None:
        known = ", ".join(sorted(SOLVERS))
        raise PlanningError(f"unknown solver {name!r}; known solvers: {known}")
    try:
        module = importlib.import_module(entry.module)
    except ImportError as exc:
        if (exc.name or "hatp").partition(".")[0] == "hatp":
            raise  # a bug in hatp, not a missing package
        package = entry.requires or exc.name
        raise PlanningError(
            f"solver {name!r} needs {package}: not installed (pip install {package})"
        ) from exc
    cls: type[Solver] = getattr(module, entry.cls)
    return cls


def get_solver(name: str) -> Solver:
    """A fresh instance of the solver called ``name``.

    Raises:
        PlanningError: unknown name, or the solver's package is not installed
            (see :func:`solver_class`).
    """
    return solver_class(name)()
