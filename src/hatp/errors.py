"""Exceptions raised for user errors.

Every user error (a malformed cell file, an unknown name, a cycle, an invalid plan file) is a
:class:`ModelError`. It carries where the error is (file, line, field) so the CLI can print one
line per error, no traceback.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Issue:
    """One problem found in a user's input.

    Attributes:
        message: What is wrong, in words a cell author understands.
        file: The file it is in, if any.
        line: 1-based line number, where the parser gives one.
        field: Dotted path of the offending field (``actions.move.duration.robot``).
    """

    message: str
    file: Path | str | None = None
    line: int | None = None
    field: str | None = None

    def __str__(self) -> str:
        where = ""
        if self.file is not None:
            where = str(self.file)
            if self.line is not None:
                where += f":{self.line}"
            where += ": "
        field = f"{self.field}: " if self.field else ""
        return f"{where}{field}{self.message}"


class ModelError(Exception):
    """A user error in a cell's files, a process or a plan; carries every issue found, each once.

    Args:
        issues: One or more :class:`Issue`; a plain string becomes one issue. An issue equal to
            an earlier one (same message, file, line and field: one entry expanded by a
            ``foreach``, one pair of a ``{before, after}`` precedence) is kept once, in the
            order first found.
    """

    def __init__(self, issues: Issue | str | list[Issue]) -> None:
        if isinstance(issues, str):
            issues = [Issue(issues)]
        elif isinstance(issues, Issue):
            issues = [issues]
        if not issues:
            raise ValueError("ModelError needs at least one issue")
        self.issues: list[Issue] = list(dict.fromkeys(issues))
        super().__init__("\n".join(str(i) for i in self.issues))


class PlanningError(Exception):
    """The planner could not produce a plan (infeasible problem, instance too large, time out)."""
