"""Export a cell to plain PDDL (domain file as written, plus a problem file), so that classical
planners and validators can work on the same problem."""

from __future__ import annotations

from hatp.model.cell import Cell
from hatp.model.conditions import And, Cond, Const, Lit, Or


def _cond(c: Cond) -> str:
    if isinstance(c, Lit):
        atom = f"({' '.join(c.atom)})"
        return atom if c.positive else f"(not {atom})"
    if isinstance(c, And):
        return "(and " + " ".join(_cond(p) for p in c.parts) + ")"
    if isinstance(c, Or):
        return "(or " + " ".join(_cond(p) for p in c.parts) + ")"
    assert isinstance(c, Const)
    return "(and)" if c.value else "(or)"


def problem_pddl(cell: Cell) -> str:
    """The PDDL problem of a cell: its process objects, initial state and goal."""
    objects = [o for o in cell.process.objects]
    by_type: dict[str, list[str]] = {}
    for o in objects:
        by_type.setdefault(cell.objects[o], []).append(o)
    obj = "\n    ".join(f"{' '.join(names)} - {t}" for t, names in sorted(by_type.items()))
    init = "\n    ".join(f"({' '.join(a)})" for a in sorted(cell.init.atoms))
    return (
        f"(define (problem {cell.name})\n"
        f"  (:domain {cell.domain.name})\n"
        f"  (:objects\n    {obj})\n"
        f"  (:init\n    {init})\n"
        f"  (:goal {_cond(cell.goal)}))\n"
    )
