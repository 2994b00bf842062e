"""``hatp serve``: the web dashboard, replaying a journal or following a distributed run."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from hatp.cli.common import DASHBOARD_PORT, console


def serve(
    cell: Annotated[
        Path | None, typer.Argument(help="Cell directory (its gestures are the buttons).")
    ] = None,
    journal: Annotated[
        Path | None, typer.Option(help="Replay this SQLite journal instead of following a run.")
    ] = None,
    connect: Annotated[
        list[str] | None,
        typer.Option(help="Zenoh endpoint of the run to follow (default tcp/127.0.0.1:7447)."),
    ] = None,
    host: Annotated[str, typer.Option(help="Address to bind (loopback by default).")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Port.")] = DASHBOARD_PORT,
    allow_host: Annotated[
        list[str] | None,
        typer.Option(help="A name the dashboard answers to besides 127.0.0.1, localhost, [::1]."),
    ] = None,
    auth: Annotated[
        Path | None,
        typer.Option("--auth-file", help="The cell's user:password file: log in as operator."),
    ] = None,
    tls: Annotated[
        Path | None,
        typer.Option("--tls-dir", help="The cell's TLS folder (ca.pem, operator.pem/.key)."),
    ] = None,
) -> None:
    """The web dashboard: replay a journal, or follow a live distributed run (web extra)."""
    from hatp.errors import ModelError
    from hatp.web.serve import serve as serve_dashboard

    if cell is None and journal is None:
        raise ModelError("give a CELL directory to follow, or --journal FILE to replay")
    serve_dashboard(
        console, cell, journal, connect or [], host, port, allow_host or [], auth=auth, tls=tls
    )
