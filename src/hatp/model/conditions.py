"""Conditions over ground atoms: evaluation, simplification and regression.

A ground atom is a tuple ``(predicate, arg1, ...)``. Preconditions are formulas built from atoms
with ``and``, ``or`` and ``not``; equality is decided when an action is grounded, so it never
reaches this level. Effects are STRIPS add and delete sets (delete first, then add).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import TypeAlias

Atom: TypeAlias = tuple[str, ...]
"""A ground atom: predicate name followed by object names."""


def atom_str(atom: Atom) -> str:
    """``('at', 'ply1', 'table')`` -> ``at(ply1, table)``."""
    return f"{atom[0]}({', '.join(atom[1:])})"


@dataclass(frozen=True)
class Lit:
    """An atom that must hold (``positive``) or must not hold."""

    atom: Atom
    positive: bool = True

    def __str__(self) -> str:
        return atom_str(self.atom) if self.positive else f"not {atom_str(self.atom)}"


@dataclass(frozen=True)
class And:
    """All parts hold."""

    parts: tuple[Cond, ...]

    def __str__(self) -> str:
        return " and ".join(_paren(p) for p in self.parts)


@dataclass(frozen=True)
class Or:
    """At least one part holds."""

    parts: tuple[Cond, ...]

    def __str__(self) -> str:
        return " or ".join(_paren(p) for p in self.parts)


@dataclass(frozen=True)
class Const:
    """True or false (what remains of a decided equality or a regressed atom)."""

    value: bool

    def __str__(self) -> str:
        return "true" if self.value else "false"


Cond: TypeAlias = Lit | And | Or | Const
"""A ground condition in negation normal form."""

TRUE = Const(True)
FALSE = Const(False)


def _paren(c: Cond) -> str:
    return f"({c})" if isinstance(c, And | Or) else str(c)


def holds(cond: Cond, state: frozenset[Atom]) -> bool:
    """Whether ``cond`` holds in ``state`` (closed world)."""
    if isinstance(cond, Lit):
        return (cond.atom in state) == cond.positive
    if isinstance(cond, And):
        return all(holds(p, state) for p in cond.parts)
    if isinstance(cond, Or):
        return any(holds(p, state) for p in cond.parts)
    return cond.value


def unmet(cond: Cond, state: frozenset[Atom]) -> list[Lit | Cond]:
    """The parts of ``cond`` that fail in ``state``: failing literals of a conjunction, or a
    whole disjunction none of whose parts holds. Empty when ``cond`` holds."""
    if holds(cond, state):
        return []
    if isinstance(cond, And):
        out: list[Lit | Cond] = []
        for p in cond.parts:
            out.extend(unmet(p, state))
        return out
    return [cond]


def conj(*parts: Cond) -> Cond:
    """Simplified conjunction (flattens, drops ``true``, short-circuits ``false``)."""
    flat: list[Cond] = []
    for p in parts:
        items = p.parts if isinstance(p, And) else (p,)
        for q in items:
            if q == FALSE:
                return FALSE
            if q != TRUE and q not in flat:
                flat.append(q)
    if not flat:
        return TRUE
    return flat[0] if len(flat) == 1 else And(tuple(flat))


def disj(*parts: Cond) -> Cond:
    """Simplified disjunction."""
    flat: list[Cond] = []
    for p in parts:
        items = p.parts if isinstance(p, Or) else (p,)
        for q in items:
            if q == TRUE:
                return TRUE
            if q != FALSE and q not in flat:
                flat.append(q)
    if not flat:
        return FALSE
    return flat[0] if len(flat) == 1 else Or(tuple(flat))


def regress(cond: Cond, add: frozenset[Atom], delete: frozenset[Atom]) -> Cond:
    """What must hold before an action with these effects for ``cond`` to hold after it."""
    if isinstance(cond, Lit):
        if cond.atom in add:
            return TRUE if cond.positive else FALSE
        if cond.atom in delete:
            return FALSE if cond.positive else TRUE
        return cond
    if isinstance(cond, And):
        return conj(*(regress(p, add, delete) for p in cond.parts))
    if isinstance(cond, Or):
        return disj(*(regress(p, add, delete) for p in cond.parts))
    return cond


def literals(cond: Cond) -> Iterator[Lit]:
    """Every literal in ``cond``."""
    if isinstance(cond, Lit):
        yield cond
    elif isinstance(cond, And | Or):
        for p in cond.parts:
            yield from literals(p)


def required_atoms(cond: Cond) -> frozenset[Atom]:
    """Atoms that every way of satisfying ``cond`` needs true (positive literals of the top
    conjunction)."""
    if isinstance(cond, Lit):
        return frozenset([cond.atom]) if cond.positive else frozenset()
    if isinstance(cond, And):
        out: set[Atom] = set()
        for p in cond.parts:
            out |= required_atoms(p)
        return frozenset(out)
    return frozenset()


def forbidden_atoms(cond: Cond) -> frozenset[Atom]:
    """Atoms that every way of satisfying ``cond`` needs false."""
    if isinstance(cond, Lit):
        return frozenset() if cond.positive else frozenset([cond.atom])
    if isinstance(cond, And):
        out: set[Atom] = set()
        for p in cond.parts:
            out |= forbidden_atoms(p)
        return frozenset(out)
    return frozenset()
