"""The world state: a set of ground atoms, immutable so a copy costs nothing."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from hatp.model.conditions import Atom, Cond, Lit, atom_str, holds, unmet


@dataclass(frozen=True)
class WorldState:
    """Ground atoms that are true (closed world: anything else is false)."""

    atoms: frozenset[Atom] = frozenset()

    @classmethod
    def of(cls, atoms: Iterable[Atom]) -> WorldState:
        """A state holding ``atoms``."""
        return cls(frozenset(atoms))

    def __contains__(self, atom: object) -> bool:
        return atom in self.atoms

    def __len__(self) -> int:
        return len(self.atoms)

    def holds(self, cond: Cond) -> bool:
        """Whether ``cond`` holds here."""
        return holds(cond, self.atoms)

    def unmet(self, cond: Cond) -> list[Lit | Cond]:
        """The parts of ``cond`` that fail here."""
        return unmet(cond, self.atoms)

    def apply(self, add: Iterable[Atom], delete: Iterable[Atom]) -> WorldState:
        """The state after effects: deletes first, then adds (PDDL semantics)."""
        return WorldState((self.atoms - frozenset(delete)) | frozenset(add))

    def __str__(self) -> str:
        return "{" + ", ".join(sorted(atom_str(a) for a in self.atoms)) + "}"
