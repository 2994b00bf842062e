"""Command storms on simulated time: a per-source rate limit, repeated requests merged into the
pending one, the robot interrupted at most once per interval; each counted and journaled
(issue 13, item 3)."""

from __future__ import annotations

import math
import random
from asyncio import get_running_loop
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hatp.cli import app
from hatp.execution.central import CentralNode, RunResult
from hatp.execution.commands import OperatorCommand, RateLimit, Scenario, ScriptEntry
from hatp.execution.events import EventKind
from hatp.execution.runner import RunConfig, run_cell
from hatp.execution.sim import Faults
from hatp.model.cell import Cell, load_cell
from hatp.planning.solvers.greedy import GreedySolver
from tests.conftest import EXAMPLES

_MIXED = ("DrapeNext", "Inspection", "TakePicture", "Transport", "Detection", "Draping")
_OPEN = {"command_rate": 1e6, "command_burst": 10**6}
"""A rate limit that never drops: what coalescing and the interrupt interval do alone."""


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell(EXAMPLES / "draping")


def _storm(labels: list[str], start: float = 5.0, rate: float = 100.0) -> Scenario:
    return Scenario(tuple(ScriptEntry(g, at=start + k / rate) for k, g in enumerate(labels)))


def _run(cell: Cell, scenario: Scenario, **kw: object) -> RunResult:
    config = RunConfig(GreedySolver(), faults=Faults(spread=0.0), scenario=scenario, **kw)  # type: ignore[arg-type]
    return run_cell(cell, config)


def _robot_interruptions(result: RunResult, start: float, end: float) -> int:
    mode: dict[str | None, str] = {}
    n = 0
    for e in result.events:
        if e.kind is EventKind.DISPATCH:
            mode[e.task] = e.data["mode"]
        elif e.kind is EventKind.INTERRUPTED and start <= e.time <= end:
            n += mode[e.task] in ("robot", "both")
    return n


def _limited(result: RunResult, limit: str) -> int:
    return sum(
        1 for e in result.events if e.kind is EventKind.COMMAND_LIMITED and e.data["limit"] == limit
    )


def test_a_source_gets_its_burst_then_its_rate() -> None:
    limit = RateLimit(rate=2.0, burst=3)
    assert [limit.allow("a", 0.0) for _ in range(4)] == [True, True, True, False]
    assert limit.allow("b", 0.0)  # another source has its own bucket
    assert not limit.allow("a", 0.2) and limit.allow("a", 0.5)
    assert [limit.allow("a", 10.0) for _ in range(4)] == [True, True, True, False]
    unlimited = RateLimit(rate=math.inf, burst=1)
    assert all(unlimited.allow("a", 0.0) for _ in range(100))
    with pytest.raises(ValueError, match="rate"):
        RateLimit(rate=0.0)


def test_1000_identical_commands_at_100_per_s_replan_once(cell: Cell) -> None:
    # Before: 1 000 replans.
    result = _run(cell, _storm(["Detection"] * 1000))
    assert result.reached_goal and result.replans <= 2
    accepted = result.count(EventKind.COMMAND)
    assert accepted + result.coalesced_commands + result.rate_limited_commands == 1000
    # 5 at once, then 2/s for 10 s: about 25 pass the rate limit, the repeats are merged.
    assert 20 <= accepted + result.coalesced_commands <= 30
    # Drops are journaled once per run of drops between two accepted commands, not once each.
    passed = accepted + result.coalesced_commands
    assert result.rate_limited_commands > 900 and _limited(result, "rate") <= passed


def test_repeats_are_merged_even_without_a_rate_limit(cell: Cell) -> None:
    result = _run(cell, _storm(["Detection"] * 1000), **_OPEN)
    assert result.reached_goal and result.rate_limited_commands == 0
    assert result.replans <= 5 and result.coalesced_commands >= 990
    assert _limited(result, "coalesced") == result.coalesced_commands


@pytest.mark.parametrize("open_rate", [False, True])
def test_a_mixed_storm_interrupts_the_robot_at_most_once_per_interval(
    cell: Cell, open_rate: bool
) -> None:
    # Before: hundreds of robot interruptions in 30 s of cell time.
    rng = random.Random(1)
    labels = [rng.choice(_MIXED) for _ in range(3000)]
    kw = _OPEN if open_rate else {}
    result = _run(cell, _storm(labels), interrupt_interval=5.0, **kw)
    assert result.reached_goal and result.unmet_dispatches == 0
    assert _robot_interruptions(result, 5.0, 35.0) <= 30 / 5.0 + 1
    # Merged (and rate-limited): a bounded number of replans out of 3 000 commands.
    assert result.replans <= 20 and result.coalesced_commands >= 30
    assert open_rate or result.rate_limited_commands >= 2900


def test_requests_that_stop_the_robot_wait_for_the_interval(cell: Cell) -> None:
    # Inspection every 10 s for the whole run: each new one would stop the robot.
    presses = Scenario(tuple(ScriptEntry("Inspection", at=5.0 + 10 * k) for k in range(70)))
    free = _run(cell, presses, interrupt_interval=0.0)
    assert _robot_interruptions(free, 0.0, free.makespan) >= 2
    held = _run(cell, presses, interrupt_interval=1000.0)
    assert held.reached_goal and _robot_interruptions(held, 0.0, held.makespan) == 1
    assert held.skipped_interruptions >= 1
    assert _limited(held, "interrupt") == held.skipped_interruptions
    # Still planned, only without stopping the robot.
    assert held.refused_requests == free.refused_requests


def test_commands_of_another_source_are_not_held_back(cell: Cell) -> None:
    def storm(node: CentralNode) -> None:
        # A noisy source floods; the operator's one request still gets through.
        loop = get_running_loop()
        for k in range(200):
            loop.call_later(5.0 + k / 100, node.command, OperatorCommand("TakePicture", source="x"))
        loop.call_later(6.0, node.command, OperatorCommand("Detection", source="operator"))

    config = RunConfig(GreedySolver(), faults=Faults(spread=0.0))
    result = run_cell(cell, config, on_node=storm)
    assert result.reached_goal and result.rate_limited_commands >= 190
    requested = [e for e in result.events if e.kind is EventKind.COMMAND]
    assert any(e.data["gesture"] == "Detection" for e in requested)
    assert {e.data["source"] for e in result.events if e.kind is EventKind.COMMAND_LIMITED} == {"x"}


def test_hatp_run_shows_what_it_held_back(tmp_path: Path) -> None:
    storm = "\n".join(f"  - {{gesture: Detection, at: {5 + k / 100:.2f}}}" for k in range(50))
    scenario = tmp_path / "storm.yaml"
    scenario.write_text(f"commands:\n{storm}\n")
    args = ["run", str(EXAMPLES / "draping"), "--commands", str(scenario), "--solver", "greedy"]
    result = CliRunner().invoke(app, [*args, "--no-live", "--gantt", str(tmp_path / "g.png")])
    assert result.exit_code == 0, result.output
    row = next(line for line in result.output.splitlines() if "rate-limited" in line)
    assert row.split("│")[-2].split() == ["4", "/", "45", "/", "0"]


def test_the_storm_limits_are_options_that_reach_the_central_node() -> None:
    from hatp.execution.config import RunOptions

    cell = load_cell(EXAMPLES / "draping")
    config = RunOptions(command_rate=math.inf, coalesce_requests=False).config(cell)
    assert config.command_rate == math.inf and not config.coalesce_requests
    for role in (["run"], ["node", "central"]):
        bad = CliRunner().invoke(app, [*role, str(EXAMPLES / "kitting"), "--command-rate", "0"])
        assert bad.exit_code == 2, bad.output
        assert bad.output.strip().splitlines()[-1].endswith("'--command-rate': 0.0 is not above 0")


def test_1000_posts_to_the_dashboard_api_replan_a_few_times(cell: Cell) -> None:
    # Before: 1 000 API POSTs -> 895 replans. The real server, over HTTP on loopback, in front of
    # a run on the wall clock (40x), the posts from one script (one source: the dashboard).
    import threading

    httpx = pytest.importorskip("httpx", reason="httpx is not installed (the [web] extra)")
    pytest.importorskip("uvicorn", reason="uvicorn is not installed (the [web] extra)")
    from hatp.nodes.central import run_on_bus
    from hatp.transport import CellKeys, InProcBus
    from hatp.web.hub import DashboardHub
    from hatp.web.serve import command_sender, follow_bus, start_server

    keys, bus = CellKeys("draping"), InProcBus()
    hub = DashboardHub("draping", cell.gestures, command_sender(bus, keys))
    follow_bus(hub, bus, keys)
    server = start_server(hub, "127.0.0.1", 0)
    started = threading.Event()
    out: list[RunResult] = []
    config = RunConfig(
        GreedySolver(), realtime=True, speed=40.0, faults=Faults(spread=0.0), scenario=Scenario()
    )
    run = threading.Thread(
        target=lambda: out.append(
            run_on_bus(
                cell, config, bus, keys, lambda e: e.kind is EventKind.DISPATCH and started.set()
            )
        )
    )
    try:
        run.start()
        assert started.wait(10)
        statuses: list[int] = []
        with httpx.Client(base_url=server.url, headers={"X-HATP-Token": server.token}) as client:
            for _ in range(1000):
                posted = client.post("/api/command", json={"gesture": "Detection"})
                statuses.append(posted.status_code)
        run.join(60)
    finally:
        server.stop()
    assert statuses == [202] * 1000  # accepted by the API; the central node limits them
    [result] = out
    assert result.reached_goal
    passed = result.count(EventKind.COMMAND) + result.coalesced_commands
    assert passed + result.rate_limited_commands == 1000
    # The limits run on cell time (40x here): the posts span minutes of it, so more pass the
    # rate limit than in the simulated storm above; their repeats merge all the same.
    assert result.rate_limited_commands > 500 and result.coalesced_commands > 0
    assert result.replans <= 10, result.replans
