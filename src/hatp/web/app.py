"""The dashboard's HTTP and WebSocket API.

=========================  ====================================================================
``GET /``                  the page; ``?token=...`` (the URL printed at start) sets the cookie
                           that every other request then carries
``GET /static/*``          its script and style, bundled in the package
``GET /api/info``          cell name, live or replay, the command buttons, the colour scheme
                           (:func:`hatp.colours.scheme_json`)
``GET /api/events``        every event so far, each with the mark it is drawn as
``WS  /ws``                ``{"type": "history", "events": [...]}``, then ``{"type": "event", ...}``
``POST /api/command``      ``{"gesture": "Inspection"}``: 202, or 404 (no such gesture), 409 (a
                           replay takes no commands)
=========================  ====================================================================

Every request, reads included, is checked before it reaches a route (:class:`Guard`): its
``Host`` must name this server (loopback names, or those allowed), an ``Origin`` must be this
server's, and it must carry the token (the cookie, or an ``X-HATP-Token`` header for scripts):
403 or 401 otherwise, a closed handshake for a WebSocket. No header, whatever its bytes, gets
past the checks as anything but 4xx.
"""

from __future__ import annotations

import hmac
import secrets
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from importlib import resources
from typing import Any
from urllib.parse import parse_qs, urlsplit

from fastapi import FastAPI, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from hatp.colours import scheme_json
from hatp.web.hub import DashboardHub

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]")
"""The names the dashboard answers to unless more are allowed: a page that reaches it under
any other name (a DNS-rebinding attack's ``evil.example``) is refused."""

_HEX = frozenset("0123456789abcdefABCDEF:.")
_DEFAULT_PORTS = {"http": 80, "ws": 80, "https": 443, "wss": 443}

_NO_TOKEN_PAGE = """<!doctype html><meta charset="utf-8"><title>hatp dashboard</title>
<p>This dashboard needs its token: open the URL printed at start (<code>/?token=...</code>).</p>
"""


def new_token() -> str:
    """A fresh dashboard token."""
    return secrets.token_urlsafe(16)


def cookie_name(port: int) -> str:
    """The token cookie of the dashboard on ``port``: cookies are shared between the ports of
    a host, so two dashboards side by side keep theirs apart."""
    return f"hatp-token-{port}"


class CommandBody(BaseModel):
    """A button press."""

    gesture: str


@dataclass(frozen=True)
class Refusal:
    """Why a request is refused: an HTTP status (4xx) and a line saying what to do."""

    status: int
    detail: str


def served_port(scope: Scope) -> int:
    """The port the request came in on (0 where none is known)."""
    server = scope.get("server")
    return int(server[1]) if server and server[1] is not None else 0


def split_host(value: str) -> tuple[str, int | None] | None:
    """A ``Host`` header (or an origin's authority) as ``(name, port)``, the name in lower case
    and IPv6 addresses in brackets; ``None`` when it is not one."""
    if value.startswith("["):
        inside, closed, rest = value[1:].partition("]")
        name, port = f"[{inside}]", rest[1:]
        good = bool(closed) and rest[:1] in ("", ":") and all(c in _HEX for c in inside)
    else:
        name, _, port = value.partition(":")
        good = all(c.isascii() and (c.isalnum() or c in ".-_") for c in name)
    if not good or name in ("", "[]") or not (port == "" or _is_port(port)):
        return None
    return name.lower(), int(port) if port else None


def _is_port(text: str) -> bool:
    return text.isascii() and text.isdigit() and len(text) <= 5


class Guard:
    """The checks every request passes before the routes (ASGI middleware).

    Args:
        app: The application behind it.
        token: The dashboard's token.
        hosts: The names a request's ``Host`` (and an ``Origin``) may use.
    """

    def __init__(self, app: ASGIApp, token: str, hosts: Iterable[str]) -> None:
        self.app = app
        self.token = token.encode()
        self.hosts = frozenset(h.lower() for h in hosts)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Pass the request on, or refuse it."""
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        refusal = self.check(scope)
        if refusal is None:
            await self.app(scope, receive, send)
        elif scope["type"] == "websocket":
            # Closing before the handshake is accepted answers the upgrade with 403.
            close: Message = {"type": "websocket.close", "code": 1008, "reason": refusal.detail}
            await send(close)
        elif scope["path"] == "/" and refusal.status == 401:
            await HTMLResponse(_NO_TOKEN_PAGE, 401)(scope, receive, send)
        else:
            await JSONResponse({"detail": refusal.detail}, refusal.status)(scope, receive, send)

    def check(self, scope: Scope) -> Refusal | None:
        """Why ``scope`` is refused, or ``None``."""
        headers: dict[bytes, list[str]] = {}
        for name, value in scope["headers"]:
            # Latin-1 decodes any byte: a header is judged, never a decoding error.
            headers.setdefault(bytes(name).lower(), []).append(bytes(value).decode("latin-1"))
        port = served_port(scope)
        scheme = str(scope.get("scheme", "http"))
        host = headers.get(b"host", [])
        if len(host) != 1:
            return Refusal(400, "a request needs one Host header")
        where = split_host(host[0])
        if where is None:
            return Refusal(400, "the Host header is not a host name")
        if not self._ours(where, scheme, port):
            return Refusal(403, f"this dashboard is not served as {host[0]!r} (--allow-host)")
        for origin in headers.get(b"origin", []):
            if not self._our_origin(origin, scheme, port):
                return Refusal(403, f"requests from the page of {origin!r} are refused")
        if not self._has_token(headers, scope, port):
            return Refusal(401, "the dashboard's token is needed: open the URL printed at start")
        return None

    def _ours(self, where: tuple[str, int | None], scheme: str, port: int) -> bool:
        name, given = where
        if given is None:
            given = _DEFAULT_PORTS.get(scheme)
        # Port 0: served where no port is known (a Unix socket); the name alone is checked.
        return name in self.hosts and (port == 0 or given == port)

    def _our_origin(self, origin: str, scheme: str, port: int) -> bool:
        # A browser sends "null" from sandboxed frames and files: no page of ours.
        try:
            parts = urlsplit(origin)
        except ValueError:
            return False
        page_scheme = {"ws": "http", "wss": "https"}.get(scheme, scheme)
        where = split_host(parts.netloc) if parts.netloc else None
        ours = where is not None and self._ours(where, parts.scheme, port)
        return ours and parts.scheme == page_scheme

    def _has_token(self, headers: dict[bytes, list[str]], scope: Scope, port: int) -> bool:
        offered = list(headers.get(b"x-hatp-token", []))
        if scope["type"] == "http" and scope["path"] == "/":
            query = bytes(scope.get("query_string", b"")).decode("latin-1")
            offered += parse_qs(query).get("token", [])
        name = cookie_name(port)
        for line in headers.get(b"cookie", []):
            for pair in line.split(";"):
                key, _, value = pair.strip().partition("=")
                if key == name:
                    offered.append(value)
        # Compared as bytes: compare_digest refuses str with non-ASCII characters.
        return any(hmac.compare_digest(t.encode("utf-8", "replace"), self.token) for t in offered)


def create_app(hub: DashboardHub, token: str, allowed_hosts: Iterable[str] = ()) -> FastAPI:
    """The dashboard application of ``hub``, behind ``token``.

    Args:
        hub: What it shows and where its buttons go.
        token: Needed by every request (the cookie set by ``/?token=...``, or a header).
        allowed_hosts: Names (or addresses) it answers to besides :data:`LOOPBACK_HOSTS`.
    """
    app = FastAPI(title=f"hatp dashboard: {hub.cell}", docs_url=None, redoc_url=None)
    # An IPv6 address comes in a Host header in brackets.
    extra = [f"[{h}]" if ":" in h and not h.startswith("[") else h for h in allowed_hosts]
    app.add_middleware(Guard, token=token, hosts=(*LOOPBACK_HOSTS, *extra))
    static = resources.files("hatp.web") / "static"
    app.mount("/static", StaticFiles(directory=str(static)), name="static")
    labels = {b.gesture for b in hub.buttons}

    @app.get("/", response_class=HTMLResponse)
    def index(request: Request) -> HTMLResponse:
        page = HTMLResponse((static / "index.html").read_text())
        if "token" in request.query_params:
            # The Guard let it in, so the token is right: the page's own requests carry it
            # from here on, where no script can read it and no other site can send it.
            page.set_cookie(
                cookie_name(served_port(request.scope)), token, httponly=True, samesite="strict"
            )
        return page

    @app.get("/api/info")
    def info() -> dict[str, Any]:
        return {
            "cell": hub.cell,
            "live": hub.live,
            "buttons": [asdict(b) for b in hub.buttons],
            "agents": [{"name": a.value, "kind": hub.crew.kind(a).value} for a in hub.crew],
            "scheme": scheme_json(hub.crew, hub.modes),
        }

    @app.get("/api/events")
    def events() -> list[dict[str, Any]]:
        return hub.events()

    @app.post("/api/command", status_code=202)
    def command(body: CommandBody) -> dict[str, str]:
        if hub.send is None:
            raise HTTPException(409, "this is a replay: it takes no commands")
        if body.gesture not in labels:
            raise HTTPException(404, f"no gesture {body.gesture!r} in this cell")
        hub.send(body.gesture)
        return {"sent": body.gesture}

    @app.websocket("/ws")
    async def stream(ws: WebSocket) -> None:
        await ws.accept()
        client, history, queue = hub.watch()
        try:
            await ws.send_json({"type": "history", "events": history})
            while True:
                item = await queue.get()
                await ws.send_json({"type": "event", "event": item})
        except WebSocketDisconnect:
            pass
        finally:
            hub.unwatch(client)

    return app
