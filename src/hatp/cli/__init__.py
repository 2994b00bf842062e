"""The ``hatp`` command: one module per command group, each command a plain function with
Typer options, all registered here the same way.

Command modules import only Typer, Rich and hatp's light modules at import time; the work
(OR-Tools, torch, Zenoh, FastAPI) is imported inside the commands, so ``hatp --help`` is fast.

- ``hatp.cli.common``: consoles, user errors as one line (exit 2), output folders
- ``hatp.cli.model``: ``show``, ``validate``, ``export-pddl``
- ``hatp.cli.plan``: ``plan``
- ``hatp.cli.run``: ``run``
- ``hatp.cli.view``: the live view, one line per event, the summary (``run`` and ``up``)
- ``hatp.cli.serve``: ``serve``
- ``hatp.cli.journal``: ``journal show``
- ``hatp.cli.nodes``: ``node central|planner|sim-cell|recogniser|pose|ros2``, ``up``
- ``hatp.cli.ros2``: ``node fake-robot``
- ``hatp.cli.recognition``: ``train``, ``evaluate``, ``synth-stream``, ``recognise``
- ``hatp.cli.record``: ``record`` (a video or a camera -> a skeleton stream, MediaPipe env)
- ``hatp.cli.bags``: ``import-bag``
- ``hatp.cli.importers``: ``import hrc-alb|csv`` (scheduling-only cells from task tables)
- ``hatp.cli.bench``: ``bench planning|cell|transport|recognition|up``
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import typer

from hatp.cli import (
    bags,
    bench,
    importers,
    journal,
    model,
    nodes,
    plan,
    recognition,
    record,
    ros2,
    run,
    serve,
)
from hatp.cli.common import OneLineUsageErrors, user_errors

app = typer.Typer(
    name="hatp",
    help="Dynamic human-aware task planner for human-robot collaboration.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    cls=OneLineUsageErrors,
)


def _group(name: str, help: str) -> typer.Typer:
    group = typer.Typer(help=help, no_args_is_help=True)
    app.add_typer(group, name=name)
    return group


node_app = _group(
    "node", "A node of a distributed cell as a process on Zenoh (distributed extra) or ROS 2."
)
journal_app = _group("journal", "Journals of runs (hatp run --journal).")
import_app = _group("import", "Scheduling-only cells (no PDDL) from task tables.")
bench_app = _group("bench", "Benchmarks: JSON results with machine info plus a markdown table.")

COMMANDS: tuple[tuple[typer.Typer, str, Callable[..., Any]], ...] = (
    (app, "show", model.show),
    (app, "validate", model.validate),
    (app, "plan", plan.plan),
    (app, "export-pddl", model.export_pddl),
    (app, "run", run.run),
    (app, "serve", serve.serve),
    (node_app, "central", nodes.central),
    (node_app, "planner", nodes.planner),
    (node_app, "sim-cell", nodes.sim_cell),
    (node_app, "recogniser", nodes.recogniser),
    (node_app, "pose", nodes.pose),
    (node_app, "ros2", nodes.ros2),
    (node_app, "fake-robot", ros2.fake_robot),
    (app, "up", nodes.up),
    (journal_app, "show", journal.show),
    (app, "train", recognition.train),
    (app, "evaluate", recognition.evaluate),
    (app, "synth-stream", recognition.synth_stream),
    (app, "recognise", recognition.recognise),
    (app, "record", record.record),
    (app, "import-bag", bags.import_bag),
    (import_app, "hrc-alb", importers.hrc_alb),
    (import_app, "csv", importers.csv),
    (bench_app, "transport", bench.transport),
    (bench_app, "planning", bench.planning),
    (bench_app, "cell", bench.cell),
    (bench_app, "recognition", bench.recognition),
    (bench_app, "up", bench.up),
)
"""Every command: (its group, its name, its function)."""

for group, name, command in COMMANDS:
    group.command(name)(user_errors(command))


def main() -> None:
    """Entry point of the ``hatp`` script."""
    sys.exit(app())
