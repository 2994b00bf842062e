"""``hatp node fake-robot``: the draping cell's robot as a ROS 2 node of its own (ros2 extra)."""

from __future__ import annotations

import math
import signal
import threading
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from hatp.cli.common import CellDir, console
from hatp.errors import Issue, ModelError

if TYPE_CHECKING:
    from hatp.model.cell import Cell


def _scale(value: float) -> float:
    if not math.isfinite(value) or value < 0:
        raise typer.BadParameter(f"{value} is not a finite number >= 0")
    return value


def _instance(cell: Cell, text: str, option: str) -> str:
    from hatp.model.refs import parse_ref

    ref = parse_ref(text)
    if ref is None:
        raise ModelError(
            Issue(
                f"{text!r} is not a primitive instance like move(ply1, home, table)", field=option
            )
        )
    try:
        return cell.ground_primitive(ref).name
    except ModelError as exc:
        raise ModelError([replace(i, field=option) for i in exc.issues]) from None


def fake_robot(
    cell: CellDir,
    durations_scale: Annotated[
        float,
        typer.Option(
            help="Wall-clock seconds per nominal second (0.02 beside hatp run --speed 50).",
            callback=_scale,
        ),
    ] = 1.0,
    faults: Annotated[
        str, typer.Option(help="Fault rates: grasp=0.3,detect=0.2,timeout=0.01 (seeded).")
    ] = "",
    seed: Annotated[int, typer.Option(help="Seed of the random faults.")] = 0,
    commands: Annotated[
        Path | None, typer.Option(help="Scenario file whose scripted faults the robot plays.")
    ] = None,
    reject: Annotated[
        list[str] | None, typer.Option(help="Reject this primitive's goal once (repeatable).")
    ] = None,
    hang: Annotated[
        list[str] | None, typer.Option(help="Never answer this primitive once (repeatable).")
    ] = None,
    service: Annotated[
        list[str] | None,
        typer.Option(help="Serve this executor binding as a service (default: gripper)."),
    ] = None,
    namespace: Annotated[str, typer.Option(help="Where its servers and topics live.")] = (
        "/fake_robot"
    ),
) -> None:
    """A fake robot: the cell's robot primitives as ROS 2 actions and services, until stopped."""
    from hatp.execution.commands import load_scenario
    from hatp.execution.sim import Faults
    from hatp.model.cell import load_cell
    from hatp.nodes.fake_robot import FakeRobot, FakeRobotConfig
    from hatp.transport.ros2 import RosNode, RosUnavailable

    loaded = load_cell(cell)
    scripted = load_scenario(commands, set(loaded.gestures)).faults if commands else ()
    config = FakeRobotConfig(
        namespace=namespace,
        durations_scale=durations_scale,
        faults=Faults.parse(faults),
        seed=seed,
        scripted=scripted,
        reject=tuple(_instance(loaded, r, "--reject") for r in reject or []),
        hang=tuple(_instance(loaded, h, "--hang") for h in hang or []),
        services=frozenset(service if service is not None else ["gripper"]),
    )
    stop = threading.Event()
    # SIGTERM (the tests, make) ends it as Ctrl-C does: the node leaves the graph cleanly.
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        ros = RosNode("fake_robot", threads=8)
    except RosUnavailable as exc:
        raise ModelError(Issue(str(exc), field="hatp node fake-robot")) from None
    try:
        robot = FakeRobot(loaded, config, ros)
        robot.say(f"ready: {', '.join(robot.servers)}")
        try:
            while not stop.wait(0.2):
                pass
        except KeyboardInterrupt:
            pass
    finally:
        ros.close()
    console.print("fake-robot: stopped", highlight=False)
