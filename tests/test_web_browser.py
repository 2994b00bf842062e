"""The dashboard in a real browser: Playwright for Python driving Debian's chromium (headless).

The browser is the system's (``apt-get install chromium``), never one fetched by
``playwright install``. The screenshot is kept in ``out/dashboard.png``.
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

from hatp.execution.central import RunResult  # noqa: E402
from hatp.execution.events import Event, EventKind  # noqa: E402
from hatp.execution.runner import RunConfig  # noqa: E402
from hatp.model.cell import load_cell  # noqa: E402
from hatp.nodes.central import run_on_bus  # noqa: E402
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


def test_the_gantt_renders_and_a_button_causes_a_replan(tmp_path: Path) -> None:
    cell = load_cell(ROOT / "examples" / "draping")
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
    config = RunConfig(get_solver("greedy"), realtime=True, speed=40.0)
    run = threading.Thread(target=lambda: out.append(run_on_bus(cell, config, bus, keys, on_event)))
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=FLAGS)
            page = browser.new_page(viewport={"width": 1280, "height": 1000})
            page.goto(server.command_url)
            page.wait_for_selector("button[data-gesture=Detection]:not([disabled])")
            # The run starts once the page watches, so the button is pressed early in it.
            run.start()
            assert started.wait(10)
            page.wait_for_selector("svg#gantt rect.planned", timeout=10_000)
            page.wait_for_selector("svg#gantt rect.executed", timeout=10_000)
            assert page.locator("#mode").inner_text() == "live"
            assert page.locator("#plans tbody tr").count() == 1
            page.click("button[data-gesture=Detection]")
            page.wait_for_function(
                "document.querySelectorAll('#plans tbody tr').length >= 2", timeout=10_000
            )
            assert "Detection" in page.locator("#plans tbody tr").nth(1).inner_text()
            assert page.locator("#command-note").inner_text() == "sent Detection"
            page.wait_for_function(
                "document.querySelectorAll('svg#gantt rect.executed').length >= 6", timeout=20_000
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
