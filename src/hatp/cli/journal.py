"""``hatp journal show``: a run's journal, one line per event (as ``hatp run`` prints them)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from hatp.cli.common import console


def show(
    journal: Annotated[Path, typer.Argument(help="SQLite journal file (hatp run --journal).")],
) -> None:
    """Print every event of a journal as one line: time, kind, task, agent, data."""
    from hatp.execution.eventlog import format_event, read_journal

    events = read_journal(journal)
    for event in events:
        console.print(format_event(event), markup=False, highlight=False, soft_wrap=True)
    console.print(f"{len(events)} events in {journal}", highlight=False)
