"""CLI commands of the recognition part (``hatp train``, ``hatp evaluate``, ``hatp bench recognition``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import typer


def register(app: typer.Typer, bench_app: typer.Typer, user_errors: Callable[[Any], Any]) -> None:
    """Add this part's commands to the ``hatp`` app and its ``bench`` sub-app."""
