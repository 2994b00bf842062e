"""The dashboard's HTTP and WebSocket API, with FastAPI's TestClient (no sockets), the checks
in front of it (token, Host, Origin, any header bytes) at the ASGI level and over a real socket."""

from __future__ import annotations

import asyncio
import socket
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("fastapi", reason="fastapi is not installed (the [web] extra)")
pytest.importorskip("httpx", reason="httpx is not installed (the [web] extra)")

from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from hatp.colours import scheme_json
from hatp.execution.central import RunResult
from hatp.execution.events import Event, EventKind
from hatp.execution.runner import RunConfig, run_cell
from hatp.model.cell import load_cell
from hatp.nodes.central import run_on_bus
from hatp.planning.solvers.registry import get_solver
from hatp.transport import CellKeys, InProcBus
from hatp.web.app import cookie_name, create_app, split_host
from hatp.web.hub import DashboardHub
from hatp.web.serve import command_sender, follow_bus, replay_hub, start_server

DRAPING = Path(__file__).resolve().parents[1] / "examples" / "draping"
TOKEN = "secret-token"
BASE = "http://127.0.0.1:8765"
WS = "ws://127.0.0.1:8765/ws"
AUTH = {"X-HATP-Token": TOKEN}


def _signed_in(app: Any) -> TestClient:
    """A client that opened the token URL, as the page does: the cookie is set."""
    client = TestClient(app, base_url=BASE)
    assert client.get(f"/?token={TOKEN}").status_code == 200
    return client


def _client(send: list[str] | None) -> tuple[DashboardHub, TestClient]:
    cell = load_cell(DRAPING)
    hub = DashboardHub("draping", cell.gestures, send.append if send is not None else None)
    return hub, _signed_in(create_app(hub, TOKEN))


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
    hub = DashboardHub("draping", load_cell(DRAPING).gestures, sent.append)
    client = TestClient(create_app(hub, TOKEN), base_url=BASE)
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
    # The page's own presses carry the cookie, not the header.
    assert _signed_in(client.app).post("/api/command", json=body).status_code == 202
    assert sent == ["Inspection", "Inspection"]


def test_a_replay_takes_no_commands(tmp_path: Path) -> None:
    journal = tmp_path / "run.sqlite"
    result = run_cell(load_cell(DRAPING), RunConfig(get_solver("greedy"), journal=journal))
    hub = replay_hub(journal, "draping", load_cell(DRAPING).gestures)
    client = _signed_in(create_app(hub, TOKEN))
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
    with client.websocket_connect(WS, headers=AUTH) as ws:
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
    client = TestClient(create_app(hub, TOKEN), base_url=BASE)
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
        with client.websocket_connect(WS, headers=AUTH) as ws:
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


def _replay_app(allowed: tuple[str, ...] = ()) -> Any:
    hub = DashboardHub("draping", load_cell(DRAPING).gestures)
    hub.push(Event(0.0, EventKind.PLAN, None, {"tasks": [], "planning_ms": 1.0}))
    return create_app(hub, TOKEN, allowed)


READS = ["/", "/static/app.js", "/api/info", "/api/events"]


def test_reads_need_the_token_too() -> None:
    client = TestClient(_replay_app(), base_url=BASE)
    for path in READS:
        assert client.get(path).status_code == 401, path
        assert client.get(path, headers={"X-HATP-Token": "guess"}).status_code == 401, path
        assert client.get(path, headers=AUTH).status_code == 200, path
    # The page without its token says where the token is.
    assert "URL printed at start" in client.get("/").text
    assert client.get(f"/api/events?token={TOKEN}").status_code == 401  # the URL is for "/"
    client.cookies.set(cookie_name(8765), "guess")
    assert client.get("/api/events").status_code == 401
    with pytest.raises(WebSocketDisconnect), client.websocket_connect(WS) as ws:
        ws.receive_json()


def test_the_token_url_sets_an_httponly_samesite_strict_cookie_for_its_port() -> None:
    client = TestClient(_replay_app(), base_url=BASE)
    wrong = client.get("/?token=guess")
    assert wrong.status_code == 401 and "set-cookie" not in wrong.headers
    page = client.get(f"/?token={TOKEN}")
    cookie = page.headers["set-cookie"]
    assert cookie.startswith(f"hatp-token-8765={TOKEN};")
    assert "HttpOnly" in cookie and "samesite=strict" in cookie.lower()
    for path in READS:
        assert client.get(path).status_code == 200, path
    # Another dashboard's cookie (another port) is not this one's.
    other = TestClient(_replay_app(), base_url="http://127.0.0.1:9000")
    other.cookies.set(cookie_name(8765), TOKEN)
    assert other.get("/api/events").status_code == 401


def test_only_loopback_names_on_the_served_port_are_served_unless_allowed() -> None:
    client = TestClient(_replay_app(("Cell-PC.lan", "fd00::7")), base_url=BASE)
    assert client.get("/api/events", headers={**AUTH, "Host": "[fd00::7]:8765"}).status_code == 200
    for host in ("127.0.0.1:8765", "localhost:8765", "LOCALHOST:8765", "[::1]:8765"):
        assert client.get("/api/events", headers={**AUTH, "Host": host}).status_code == 200, host
    assert (
        client.get("/api/events", headers={**AUTH, "Host": "cell-pc.lan:8765"}).status_code == 200
    )
    # DNS rebinding: evil.example resolved to 127.0.0.1 reaches the port with its own name.
    for host in (
        "evil.example:8765",
        "evil.example",
        "127.0.0.1:9999",
        "localhost",
        "127.0.0.2:8765",
    ):
        got = client.get("/api/events", headers={**AUTH, "Host": host})
        assert got.status_code == 403, host
        assert "--allow-host" in got.json()["detail"]
    for host in ("", "a b", "127.0.0.1:port", "127.0.0.1:99999999", "[::1"):
        assert client.get("/api/events", headers={**AUTH, "Host": host}).status_code == 400, host
    assert split_host("[::1]:8765") == ("[::1]", 8765) and split_host("[::1]") == ("[::1]", None)


@pytest.mark.parametrize(
    "origin",
    [
        "http://evil.example",
        "null",
        "http://127.0.0.1:9999",
        "https://127.0.0.1:8765",
        "x",
        "http://[::1",
    ],
)
def test_a_page_of_another_origin_gets_no_history_and_sends_no_command(origin: str) -> None:
    sent: list[str] = []
    hub = DashboardHub("draping", load_cell(DRAPING).gestures, sent.append)
    hub.push(Event(0.0, EventKind.PLAN, None, {"tasks": [], "planning_ms": 1.0}))
    client = _signed_in(create_app(hub, TOKEN))
    # The token does not help a foreign page: the check is on where the request comes from.
    headers = {**AUTH, "Origin": origin}
    with (
        pytest.raises(WebSocketDisconnect) as refused,
        client.websocket_connect(WS, headers=headers) as ws,
    ):
        ws.receive_json()
    assert refused.value.code == 1008
    posted = client.post("/api/command", json={"gesture": "Inspection"}, headers=headers)
    assert posted.status_code == 403 and sent == []
    assert client.get("/api/events", headers=headers).status_code == 403
    mine = {**AUTH, "Origin": BASE}
    with client.websocket_connect(WS, headers=mine) as ws:
        assert ws.receive_json()["type"] == "history"
    assert (
        client.post("/api/command", json={"gesture": "Inspection"}, headers=mine).status_code == 202
    )


def _asgi_status(app: Any, headers: list[tuple[bytes, bytes]], method: str = "GET") -> int:
    """The status ``app`` answers a request with these exact header bytes (no client library
    between, which would refuse or re-encode some of them)."""
    scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": method,
        "path": "/api/command" if method == "POST" else "/api/events",
        "raw_path": b"/api/events",
        "root_path": "",
        "scheme": "http",
        "query_string": b"",
        "headers": headers,
        "client": ("127.0.0.1", 40000),
        "server": ("127.0.0.1", 8765),
    }
    body = b'{"gesture": "Inspection"}'
    sent: list[dict[str, Any]] = []

    async def receive() -> dict[str, Any]:
        return {"type": "http.request", "body": body, "more_body": False}

    async def send(message: dict[str, Any]) -> None:
        sent.append(message)

    asyncio.run(app(scope, receive, send))
    return int(next(m["status"] for m in sent if m["type"] == "http.response.start"))


_APP = _replay_app()
_HOST = (b"host", b"127.0.0.1:8765")


@settings(max_examples=150, deadline=None)
@given(
    name=st.sampled_from([b"x-hatp-token", b"host", b"origin", b"cookie", b"content-type"]),
    value=st.binary(max_size=60),
    method=st.sampled_from(["GET", "POST"]),
)
def test_any_header_bytes_are_a_4xx_never_a_500(name: bytes, value: bytes, method: str) -> None:
    headers = [(name, value)] if name == b"host" else [_HOST, (name, value)]
    status = _asgi_status(_APP, headers, method)
    assert 400 <= status < 500, (name, value, status)
    # With the token too: the odd header is refused or harmless, never a crash.
    with_token = [*headers, (b"x-hatp-token", TOKEN.encode())]
    status = _asgi_status(_APP, with_token, method)
    assert status < 500, (name, value, status)


def test_over_a_real_socket_strangers_get_4xx_and_no_events() -> None:
    server = start_server(DashboardHub("draping", load_cell(DRAPING).gestures), "127.0.0.1", 0)
    port = int(server.url.rsplit(":", 1)[1])

    def ask(head: bytes) -> bytes:
        with socket.create_connection(("127.0.0.1", port), timeout=5) as conn:
            conn.sendall(head + b"\r\n")
            reply = b""
            while chunk := conn.recv(65536):
                reply += chunk
        return reply

    here = b"Host: 127.0.0.1:%d\r\nConnection: close\r\n" % port
    upgrade = (
        b"GET /ws HTTP/1.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
        b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
        b"Host: 127.0.0.1:%d\r\nX-HATP-Token: %s\r\n" % (port, server.token.encode())
    )
    try:
        cases = {
            b"GET /api/events HTTP/1.1\r\n" + here: b"401",
            b"GET /api/events HTTP/1.1\r\nHost: evil.example:%d\r\nConnection: close\r\n"
            b"X-HATP-Token: %s\r\n" % (port, server.token.encode()): b"403",
            b"POST /api/command HTTP/1.1\r\n" + here + b"X-HATP-Token: \xc3\xa9t\xe9\r\n"
            b"Content-Length: 2\r\n\r\n{}": b"401",
            b"GET / HTTP/1.1\r\n" + here + b"Cookie: hatp-token-1=\xff\r\n": b"401",
            upgrade + b"Origin: http://evil.example\r\n": b"403",
            upgrade + b"Origin: null\r\n": b"403",
        }
        for head, status in cases.items():
            reply = ask(head)
            assert reply.split(b" ", 2)[1] == status, (head, reply[:200])
            assert b"planning_ms" not in reply and b"history" not in reply
        ok = ask(
            b"GET /api/events HTTP/1.1\r\n" + here + b"X-HATP-Token: %s\r\n" % server.token.encode()
        )
        assert ok.startswith(b"HTTP/1.1 200")
    finally:
        server.stop()
