"""The ``hatp`` command."""

from __future__ import annotations

import sys
from collections.abc import Callable
from functools import wraps
from typing import Any, TypeVar

import typer
from rich.console import Console

from hatp.errors import ModelError, PlanningError

app = typer.Typer(
    name="hatp",
    help="Dynamic human-aware task planner for human-robot collaboration.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Benchmarks: JSON results with machine info plus a markdown table.")
app.add_typer(bench_app, name="bench")

console = Console()
err_console = Console(stderr=True)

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


def _register_parts() -> None:
    # Each part adds its own commands; imports stay light so `hatp --help` is fast.
    from hatp.recognition.cli import register as register_recognition

    register_recognition(app, bench_app, user_errors)


_register_parts()


def main() -> None:
    """Entry point of the ``hatp`` script."""
    sys.exit(app())
