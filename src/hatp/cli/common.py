"""What the command modules share: the consoles, user errors as one line each, output files."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from functools import wraps
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console
from typer.core import TyperGroup

from hatp.errors import ModelError, PlanningError

console = Console()
err_console = Console(stderr=True)

DASHBOARD_PORT = 8765
"""Where the dashboard listens (127.0.0.1) unless told otherwise."""

CellDir = Annotated[
    Path, typer.Argument(help="Cell directory (domain.pddl, actions.yaml, process.yaml).")
]

# The options of a run, the same for hatp run and hatp up.
GanttOpt = Annotated[Path | None, typer.Option(help="Gantt picture of planned against executed.")]
LiveOpt = Annotated[bool, typer.Option(help="Live terminal view.")]


def _command_rate(value: float) -> float:
    # NaN compares false: refused with the rest.
    if not value > 0:
        raise typer.BadParameter(f"{value} is not above 0")
    return value


CommandRateOpt = Annotated[
    float,
    typer.Option(
        callback=_command_rate,
        help="Operator commands per second accepted from each source, after a burst of 5 "
        "(inf: no limit).",
    ),
]
MaxRetriesOpt = Annotated[
    int, typer.Option(help="Retries of a failed task, every agent counted; then a safe stop.")
]
MaxReplansOpt = Annotated[int, typer.Option(help="Replans per run; then a safe stop.")]
CoalesceOpt = Annotated[
    bool, typer.Option(help="Merge a request repeated while it is pending into the first.")
]
LogOpt = Annotated[
    bool, typer.Option(help="Print every event as one line (always off a terminal).")
]

ThreadsOpt = Annotated[
    int,
    typer.Option(
        min=1,
        help="Solver worker threads (CP-SAT's workers; auto's CP-SAT phase, beside which its "
        "exact search runs from 31 to 100 tasks). The default is what proved fastest on a "
        "2-core machine.",
    ),
]

F = TypeVar("F", bound=Callable[..., Any])


def user_errors(fn: F) -> F:
    """Print user errors one line each, no traceback, and exit with code 2."""

    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except ModelError as exc:
            for issue in exc.issues:
                err_console.print(f"[red]error:[/red] {issue}", highlight=False, soft_wrap=True)
            raise typer.Exit(2) from None
        except PlanningError as exc:
            err_console.print(f"[red]error:[/red] {exc}", highlight=False, soft_wrap=True)
            raise typer.Exit(2) from None

    return wrapper  # type: ignore[return-value]


def _click_class(name: str) -> type[Exception]:
    # Typer vendors click in recent versions and uses the package in older ones: take the
    # exception classes from the public BadParameter, whichever click it comes from.
    return next(c for c in typer.BadParameter.__mro__ if c.__name__ == name)


_UsageError = _click_class("UsageError")
_ClickException = _click_class("ClickException")


class OneLineUsageErrors(TyperGroup):
    """The root command group: a usage error (an unknown command or option, a missing argument)
    is one line naming the command, exit 2, like every other user error."""

    def main(
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        windows_expand_args: bool = True,
        **extra: Any,
    ) -> Any:
        """Run the command; usage errors as one line."""
        try:
            code = super().main(args, prog_name, complete_var, False, windows_expand_args, **extra)
        except _ClickException as exc:
            code = getattr(exc, "exit_code", 2)
            # Typer has printed the help for a group called without a command.
            if type(exc).__name__ != "NoArgsIsHelpError":
                ctx = getattr(exc, "ctx", None) if isinstance(exc, _UsageError) else None
                where = f"{ctx.command_path}: " if ctx is not None else ""
                message = exc.format_message()  # type: ignore[attr-defined]
                err_console.print(f"[red]error:[/red] {where}{message}", highlight=False)
        except typer.Abort:
            err_console.print("aborted")
            code = 1
        if not standalone_mode:
            return code
        # A command returns None; typer.Exit(n) comes back as n.
        sys.exit(code if isinstance(code, int) else 0)


def output(path: Path) -> Path:
    """``path`` with its folder created: every file a command writes goes through here, so a
    first run on a fresh clone (no ``out/``) works."""
    path.parent.mkdir(parents=True, exist_ok=True)
    return path
