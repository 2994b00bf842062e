"""The dashboard's HTTP and WebSocket API, with FastAPI's TestClient (no sockets)."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("fastapi", reason="fastapi is not installed (the [web] extra)")
pytest.importorskip("httpx", reason="httpx is not installed (the [web] extra)")

from fastapi.testclient import TestClient

from hatp.colours import scheme_json
from hatp.execution.central import RunResult
from hatp.execution.events import Event, EventKind
from hatp.execution.runner import RunConfig, run_cell
from hatp.model.cell import load_cell
from hatp.nodes.central import run_on_bus
from hatp.planning.solvers.registry import get_solver
from hatp.transport import CellKeys, InProcBus
from hatp.web.app import create_app
from hatp.web.hub import DashboardHub
from hatp.web.serve import command_sender, follow_bus, replay_hub

DRAPING = Path(__file__).resolve().parents[1] / "examples" / "draping"
TOKEN = "secret-token"


def _client(send: list[str] | None) -> tuple[DashboardHub, TestClient]:
    cell = load_cell(DRAPING)
    hub = DashboardHub("draping", cell.gestures, send.append if send is not None else None)
    return hub, TestClient(create_app(hub, TOKEN))


def test_page_assets_and_info_are_served() -> None:
    _, client = _client([])
    page = client.get("/")
    assert page.status_code == 200 and 'id="gantt"' in page.text
    assert "/static/app.js" in page.text and "http" not in page.text.replace("http-equiv", "")
    assert client.get("/static/app.js").status_code == 200
    assert client.get("/static/style.css").status_code == 200
    info = client.get("/api/info").json()
    assert info["cell"] == "draping" and info["live"] is True
    labels = {b["gesture"] for b in info["buttons"]}
    assert {"Inspection", "DrapeNext", "TakePicture"} <= labels and "unknown" not in labels
    # The page draws with the scheme the PNGs use, not a copy of its own.
    assert info["scheme"] == scheme_json()


def test_commands_need_the_token() -> None:
    sent: list[str] = []
    _, client = _client(sent)
    body = {"gesture": "Inspection"}
    assert client.post("/api/command", json=body).status_code == 401
    bad = client.post("/api/command", json=body, headers={"X-HATP-Token": "guess"})
    assert bad.status_code == 401
    ok = {"X-HATP-Token": TOKEN}
    assert client.post("/api/command", json={"gesture": "Telepathy"}, headers=ok).status_code == 404
    assert client.post("/api/command", json={"nope": 1}, headers=ok).status_code == 422
    assert sent == []
    assert client.post("/api/command", json=body, headers=ok).status_code == 202
    assert sent == ["Inspection"]


def test_a_replay_takes_no_commands(tmp_path: Path) -> None:
    journal = tmp_path / "run.sqlite"
    result = run_cell(load_cell(DRAPING), RunConfig(get_solver("greedy"), journal=journal))
    hub = replay_hub(journal, "draping", load_cell(DRAPING).gestures)
    client = TestClient(create_app(hub, TOKEN))
    assert client.get("/api/info").json()["live"] is False
    events = client.get("/api/events").json()
    assert [e["kind"] for e in events] == [e.kind.value for e in result.events]
    refused = client.post(
        "/api/command", json={"gesture": "Inspection"}, headers={"X-HATP-Token": TOKEN}
    )
    assert refused.status_code == 409


def test_websocket_sends_history_then_live_events() -> None:
    hub, client = _client(None)
    hub.push(Event(0.0, EventKind.PLAN, None, {"tasks": [], "planning_ms": 1.0}))
    with client.websocket_connect("/ws") as ws:
        first = ws.receive_json()
        assert first["type"] == "history" and [e["kind"] for e in first["events"]] == ["plan"]
        # The first plan is no mark; a failure and a command are, as in the run Gantt.
        assert first["events"][0]["mark"] is None
        hub.push(Event(0.5, EventKind.FAILURE, "t0", {"step": "s", "reason": "grasp failed"}))
        assert ws.receive_json()["event"]["mark"] == "failure"
        hub.push(Event(0.7, EventKind.COMMAND, None, {"gesture": "DrapeNext"}))
        assert ws.receive_json()["event"]["mark"] == "command"
        pusher = threading.Thread(
            target=hub.push, args=(Event(1.0, EventKind.DISPATCH, "t1", {"mode": "robot"}),)
        )
        pusher.start()
        pusher.join()
        second = ws.receive_json()
        assert second["type"] == "event" and second["event"]["task"] == "t1"


def test_a_command_button_causes_a_replan_in_the_event_stream() -> None:
    cell = load_cell(DRAPING)
    keys = CellKeys("draping")
    bus = InProcBus()
    hub = DashboardHub("draping", cell.gestures, command_sender(bus, keys))
    follow_bus(hub, bus, keys)
    client = TestClient(create_app(hub, TOKEN))
    started = threading.Event()
    out: list[RunResult] = []

    def on_event(event: Event) -> None:
        if event.kind is EventKind.DISPATCH:
            started.set()

    # The wall clock at 200x: the 9-minute draping run takes about 3 s.
    config = RunConfig(get_solver("greedy"), realtime=True, speed=200.0)
    run = threading.Thread(target=lambda: out.append(run_on_bus(cell, config, bus, keys, on_event)))
    run.start()
    try:
        assert started.wait(10)
        with client.websocket_connect("/ws") as ws:
            assert ws.receive_json()["type"] == "history"
            pressed = client.post(
                "/api/command", json={"gesture": "Detection"}, headers={"X-HATP-Token": TOKEN}
            )
            assert pressed.status_code == 202
            replan = _next_matching(
                ws, lambda e: e["kind"] == "plan" and e["data"]["reason"].startswith("Detection")
            )
            assert replan["data"]["replan"] is True and replan["data"]["planning_ms"] > 0
            assert replan["mark"] == "replan"
    finally:
        run.join(30)
        bus.close()
    assert out and out[0].reached_goal


def _next_matching(ws: Any, test: Any, limit: float = 10.0) -> dict[str, Any]:
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        item = ws.receive_json()
        if item["type"] == "event" and test(item["event"]):
            return dict(item["event"])
    raise AssertionError("no matching event in time")
