"""The dashboard in a real browser: Playwright for Python driving Debian's chromium (headless).

The browser is the system's (``apt-get install chromium``), never one fetched by
``playwright install``. The screenshot is kept in ``out/dashboard.png``: the live Gantt with its
marks (failures, commands, replans) and legend, in the run Gantt's colours.
"""

from __future__ import annotations

import shutil
import threading
from pathlib import Path

import pytest

CHROMIUM = Path("/usr/bin/chromium")
if not CHROMIUM.exists():
    pytest.skip(
        "no /usr/bin/chromium (apt-get install -y chromium) for the browser test",
        allow_module_level=True,
    )
pytest.importorskip("playwright.sync_api", reason="playwright is not installed (the [web] extra)")
pytest.importorskip("uvicorn", reason="uvicorn is not installed (the [web] extra)")

from playwright.sync_api import sync_playwright  # noqa: E402

from hatp.colours import MARK_STYLES, MODE_COLOURS  # noqa: E402
from hatp.execution.central import RunResult  # noqa: E402
from hatp.execution.commands import Scenario, load_scenario  # noqa: E402
from hatp.execution.events import Event, EventKind  # noqa: E402
from hatp.execution.runner import RunConfig  # noqa: E402
from hatp.model.cell import load_cell  # noqa: E402
from hatp.nodes.central import run_on_bus  # noqa: E402
from hatp.planning.problem import Mode  # noqa: E402
from hatp.planning.solvers.registry import get_solver  # noqa: E402
from hatp.transport import CellKeys, InProcBus  # noqa: E402
from hatp.web.hub import DashboardHub  # noqa: E402
from hatp.web.serve import command_sender, follow_bus, start_server  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
]


def test_the_gantt_renders_its_marks_and_legend_and_a_button_causes_a_replan(
    tmp_path: Path,
) -> None:
    cell = load_cell(ROOT / "examples" / "draping")
    # The scenario's faults (a detection and a grasp failure), not its commands: the button is
    # the only command.
    faults = load_scenario(
        ROOT / "examples" / "draping" / "scenario.yaml", set(cell.gestures)
    ).faults
    keys = CellKeys("draping")
    bus = InProcBus()
    hub = DashboardHub("draping", cell.gestures, command_sender(bus, keys))
    follow_bus(hub, bus, keys)
    server = start_server(hub, "127.0.0.1", 0)
    assert server.url.startswith("http://127.0.0.1:")
    started = threading.Event()
    out: list[RunResult] = []

    def on_event(event: Event) -> None:
        if event.kind is EventKind.DISPATCH:
            started.set()

    # The wall clock at 40x: the 9-minute run takes about 14 s, time enough to press a button.
    config = RunConfig(
        get_solver("greedy"), realtime=True, speed=40.0, scenario=Scenario(faults=faults)
    )
    run = threading.Thread(target=lambda: out.append(run_on_bus(cell, config, bus, keys, on_event)))
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=FLAGS)
            page = browser.new_page(viewport={"width": 1280, "height": 1000})
            page.goto(server.command_url)
            page.wait_for_selector("button[data-gesture=Detection]:not([disabled])")
            # The token became a cookie no script reads, and left the address bar.
            assert "token" not in page.url and page.evaluate("document.cookie") == ""
            # The run starts once the page watches, so the button is pressed early in it.
            run.start()
            assert started.wait(10)
            page.wait_for_selector("svg#gantt rect.planned", timeout=10_000)
            page.wait_for_selector("svg#gantt rect.executed", timeout=10_000)
            assert page.locator("#mode").inner_text() == "live"
            page.click("button[data-gesture=Detection]")
            # A failed grasp replans too, so the button's replan is looked for among them.
            page.wait_for_function(
                "[...document.querySelectorAll('#plans tbody tr')]"
                ".some(r => r.innerText.includes('Detection'))",
                timeout=10_000,
            )
            # The replan can reach the page (the event stream) before the POST's reply does.
            page.wait_for_function(
                "document.getElementById('command-note').innerText === 'sent Detection'",
                timeout=10_000,
            )
            page.wait_for_selector("svg#gantt g.mark.command", timeout=10_000)
            page.wait_for_selector("svg#gantt g.mark.replan", timeout=10_000)
            page.wait_for_selector("svg#gantt g.mark.failure", timeout=10_000)
            page.wait_for_selector("svg#gantt g.mark.failed", timeout=20_000)
            assert page.locator("svg#gantt rect.executed.failed").count() >= 1
            assert page.locator("svg#gantt text.mark-note.command").first.text_content() == (
                "Detection"
            )
            page.wait_for_function(
                "document.querySelectorAll('svg#gantt rect.executed').length >= 6", timeout=20_000
            )
            # The legend names every mark, and those drawn are not dimmed.
            legend = page.locator("#legend").inner_text()
            for style in MARK_STYLES.values():
                assert style.label in legend
            for mode in ("human", "robot", "both"):
                assert mode in legend
            for kind in ("failure", "failed", "command", "replan"):
                item = page.locator(f"#legend .legend-item[data-kind={kind}]")
                assert "absent" not in (item.get_attribute("class") or "")
            # The bars are in the run Gantt's colours (served, not a copy in the page).
            fill = page.eval_on_selector(
                "svg#gantt rect.executed.human", "r => getComputedStyle(r).fill"
            )
            assert fill == _rgb(MODE_COLOURS[Mode.HUMAN])
            page.wait_for_function(
                "document.querySelector('#outcome').innerText.includes('goal reached')",
                timeout=30_000,
            )
            shot = tmp_path / "dashboard.png"
            page.screenshot(path=str(shot), full_page=True)
            browser.close()
        kept = ROOT / "out" / "dashboard.png"
        kept.parent.mkdir(exist_ok=True)
        shutil.copyfile(shot, kept)
    finally:
        if run.is_alive():
            run.join(60)
        server.stop()
        bus.close()
    assert out and out[0].reached_goal


def test_a_replay_draws_stops_and_interrupted_attempts_as_the_run_gantt_does() -> None:
    robot = {"mode": "robot", "from_step": 0}
    plan = {"replan": False, "reason": "first plan", "planning_ms": 1.0, "status": "optimal"}
    events = [
        Event(0.0, EventKind.PLAN, None, {**plan, "tasks": [["transport(ply1)", "robot", 0, 30]]}),
        Event(0.0, EventKind.DISPATCH, "transport(ply1)", robot),
        Event(5.0, EventKind.COMMAND, None, {"gesture": "Stop", "command": "stop"}),
        Event(5.0, EventKind.INTERRUPTED, "transport(ply1)", {"steps_done": 1}),
        Event(5.0, EventKind.STOP, None, {"reason": "operator"}),
        Event(20.0, EventKind.RESUME, None),
        Event(20.0, EventKind.DISPATCH, "transport(ply1)", robot),
        Event(45.0, EventKind.TASK_DONE, "transport(ply1)", {"mode": "robot"}),
        Event(45.0, EventKind.GOAL, None, {"reason": "goal reached"}),
    ]
    hub = DashboardHub("draping", load_cell(ROOT / "examples" / "draping").gestures)
    for e in events:
        hub.push(e)
    server = start_server(hub, "127.0.0.1", 0)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=FLAGS)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            # Without the token the page is not served, with it the replay is.
            refused = page.goto(server.url + "/")
            assert refused is not None and refused.status == 401
            assert "URL printed at start" in page.inner_text("body")
            page.goto(server.command_url)
            page.wait_for_selector("svg#gantt g.mark.stop")
            assert page.locator("svg#gantt rect.stop-span").count() == 1
            assert page.locator("svg#gantt rect.executed.interrupted").count() == 1
            assert page.locator("svg#gantt g.mark.interrupted").count() == 1
            assert page.locator("svg#gantt g.mark.command").count() == 1
            # Nothing failed: that legend entry is dimmed, those drawn are not.
            for kind, absent in (("stop", False), ("interrupted", False), ("failed", True)):
                item = page.locator(f"#legend .legend-item[data-kind={kind}]")
                assert ("absent" in (item.get_attribute("class") or "")) is absent
            browser.close()
    finally:
        server.stop()


def test_a_cell_of_its_own_crew_gets_a_lane_per_agent_and_stops_on_the_robots_named() -> None:
    from hatp.colours import mode_colour

    cell = load_cell(ROOT / "examples" / "draping-two-robots")
    plan = {"replan": False, "reason": "first plan", "planning_ms": 1.0, "status": "optimal"}
    team = "operator+ur10"
    tasks = [["transport(ply1)", "kuka", 0, 20], ["transport(ply5)", team, 0, 23]]
    events = [
        Event(0.0, EventKind.PLAN, None, {**plan, "tasks": tasks}),
        Event(0.0, EventKind.DISPATCH, "transport(ply1)", {"mode": "kuka", "from_step": 0}),
        Event(0.0, EventKind.DISPATCH, "transport(ply5)", {"mode": team, "from_step": 0}),
        Event(5.0, EventKind.STOP, None, {"reason": "operator"}),
        Event(9.0, EventKind.RESUME, None),
        Event(12.0, EventKind.STOP, None, {"reason": "operator", "agents": ["kuka"]}),
        Event(15.0, EventKind.RESUME, None, {"agents": ["kuka"]}),
        Event(20.0, EventKind.TASK_DONE, "transport(ply1)", {"mode": "kuka"}),
        Event(23.0, EventKind.TASK_DONE, "transport(ply5)", {"mode": team}),
    ]
    hub = DashboardHub("draping-two-robots", cell.gestures, None, cell.crew, cell.modes)
    for e in events:
        hub.push(e)
    server = start_server(hub, "127.0.0.1", 0)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=FLAGS)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(server.command_url)
            page.wait_for_selector("svg#gantt rect.executed")
            labels = page.locator("svg#gantt text.lane-label").evaluate_all(
                "nodes => nodes.map((n) => n.textContent)"
            )
            lanes = [t.split(" · ")[0] for t in labels if " · " in t]
            assert lanes == ["operator", "operator", "ur10", "ur10", "kuka", "kuka"], labels
            # a stop of every robot shaded on each robot's lane, one of the kuka on its own
            spans = page.locator("svg#gantt rect.stop-span")
            assert spans.count() == 3
            titles = spans.evaluate_all("rs => rs.map((r) => r.textContent)")
            assert sorted(t.split(" stopped")[0] for t in titles) == ["kuka", "kuka", "ur10"]
            # the team's bar on both its lanes, in the colour the PNG Gantt gives it
            bars = page.locator('svg#gantt rect.executed[data-task="transport(ply5)"]')
            assert bars.count() == 2
            fill = bars.first.evaluate("r => getComputedStyle(r).fill")
            assert fill == _rgb(mode_colour(Mode(team), cell.crew))
            rows = page.locator("#lanes tr.lane td:first-child").all_inner_texts()
            assert rows == ["operator", "ur10", "kuka"]
            browser.close()
    finally:
        server.stop()


def _rgb(colour: str) -> str:
    """``#rrggbb`` as a browser's computed style writes it."""
    r, g, b = (int(colour[k : k + 2], 16) for k in (1, 3, 5))
    return f"rgb({r}, {g}, {b})"


def test_the_dashboard_of_hatp_up_follows_the_distributed_run_and_sends_commands(
    tmp_path: Path,
) -> None:
    import signal
    import subprocess
    import sys

    pytest.importorskip("zenoh", reason="eclipse-zenoh is not installed (the [distributed] extra)")
    draping = ROOT / "examples" / "draping"
    cmd = [sys.executable, "-m", "hatp.cli", "up", str(draping), "--no-recogniser", "--no-live"]
    cmd += ["--speed", "40", "--dashboard", "--port", "0", "--gantt", str(tmp_path / "g.png")]
    up = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    try:
        assert up.stdout is not None
        url = None
        for line in up.stdout:
            lines.append(line)
            if line.startswith("dashboard: "):
                url = line.split()[1]
                break
        assert url is not None, "".join(lines)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=FLAGS)
            page = browser.new_page(viewport={"width": 1280, "height": 1000})
            page.goto(url)
            page.wait_for_selector("button[data-gesture=Detection]:not([disabled])")
            # The run starts once the nodes are heard; the page follows it over Zenoh.
            page.wait_for_selector("svg#gantt rect.executed", timeout=60_000)
            page.click("button[data-gesture=Detection]")
            try:
                page.wait_for_function(
                    "[...document.querySelectorAll('#plans tbody tr')]"
                    ".some(r => r.innerText.includes('Detection'))",
                    timeout=20_000,
                )
            except Exception:
                shown = page.locator("#plans").inner_text(), page.locator("#log").inner_text()
                raise AssertionError("\n".join(shown)) from None
            page.wait_for_function(
                "document.querySelector('#outcome').innerText.includes('goal reached')",
                timeout=60_000,
            )
            kept = ROOT / "out" / "dashboard-up.png"
            kept.parent.mkdir(exist_ok=True)
            page.screenshot(path=str(kept), full_page=True)
            browser.close()
        for line in up.stdout:
            lines.append(line)
            if "serving until Ctrl-C" in line:
                break
        up.send_signal(signal.SIGINT)
        assert up.wait(30) == 0, "".join(lines)
    finally:
        if up.poll() is None:
            up.kill()
            up.wait()
    text = "".join(lines)
    assert "goal reached" in text
    assert "sim-cell: exited with code 0" in text
