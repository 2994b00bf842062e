"""Action references written in cell files: ``transport(ply1)``, ``move(?p, home, table)``."""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass

_REF = re.compile(r"^\s*([A-Za-z][\w-]*)\s*(?:\(\s*(.*?)\s*\))?\s*$")
_NAME = re.compile(r"^\??[A-Za-z][\w-]*$")


@dataclass(frozen=True)
class ActionRef:
    """An action applied to arguments (objects, constants or ``?variables``).

    Attributes:
        action: Action name.
        args: Argument names.
    """

    action: str
    args: tuple[str, ...] = ()

    def __str__(self) -> str:
        return f"{self.action}({', '.join(self.args)})"

    def bind(self, binding: dict[str, str]) -> ActionRef:
        """Replace variables by their binding (unbound names stay)."""
        return ActionRef(self.action, tuple(binding.get(a, a) for a in self.args))


def parse_ref(text: object) -> ActionRef | None:
    """Parse ``name(arg, ...)``; None when the text is not of that shape."""
    if not isinstance(text, str):
        return None
    return _parse(text)


@functools.lru_cache(maxsize=65_536)
def _parse(text: str) -> ActionRef | None:
    # cached: a transition table names each task hundreds of times (the result is immutable)
    m = _REF.match(text)
    if not m:
        return None
    inner = m.group(2)
    args = tuple(a.strip() for a in inner.split(",")) if inner else ()
    if any(not _NAME.match(a) for a in args):
        return None
    return ActionRef(m.group(1), args)


def is_name(text: object) -> bool:
    """Whether ``text`` is a plain name (an object, a type): a letter, then letters, digits,
    ``-`` or ``_``; the only names an action reference can mention."""
    return isinstance(text, str) and bool(_NAME.match(text)) and not text.startswith("?")


def task_name(action: str, args: tuple[str, ...]) -> str:
    """The canonical task name of an action instance."""
    return str(ActionRef(action, args))
