"""The dashboard's HTTP and WebSocket API.

=========================  ====================================================================
``GET /``                  the page (``?token=...`` enables its buttons)
``GET /static/*``          its script and style, bundled in the package
``GET /api/info``          cell name, live or replay, the command buttons, the colour scheme
                           (:func:`hatp.colours.scheme_json`)
``GET /api/events``        every event so far, each with the mark it is drawn as
``WS  /ws``                ``{"type": "history", "events": [...]}``, then ``{"type": "event", ...}``
``POST /api/command``      ``{"gesture": "Inspection"}`` with header ``X-HATP-Token``: 202, or
                           401 (token), 404 (no such gesture), 409 (a replay takes no commands)
=========================  ====================================================================
"""

from __future__ import annotations

import hmac
import secrets
from dataclasses import asdict
from importlib import resources
from typing import Any

from fastapi import FastAPI, Header, HTTPException, WebSocket, WebSocketDisconnect
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel

from hatp.colours import scheme_json
from hatp.web.hub import DashboardHub


def new_token() -> str:
    """A fresh command token."""
    return secrets.token_urlsafe(16)


class CommandBody(BaseModel):
    """A button press."""

    gesture: str


def create_app(hub: DashboardHub, token: str) -> FastAPI:
    """The dashboard application of ``hub``; commands need ``token``."""
    app = FastAPI(title=f"hatp dashboard: {hub.cell}", docs_url=None, redoc_url=None)
    static = resources.files("hatp.web") / "static"
    app.mount("/static", StaticFiles(directory=str(static)), name="static")
    labels = {b.gesture for b in hub.buttons}

    @app.get("/", response_class=HTMLResponse)
    def index() -> str:
        return (static / "index.html").read_text()

    @app.get("/api/info")
    def info() -> dict[str, Any]:
        return {
            "cell": hub.cell,
            "live": hub.live,
            "buttons": [asdict(b) for b in hub.buttons],
            "scheme": scheme_json(),
        }

    @app.get("/api/events")
    def events() -> list[dict[str, Any]]:
        return hub.events()

    @app.post("/api/command", status_code=202)
    def command(
        body: CommandBody, x_hatp_token: str | None = Header(default=None)
    ) -> dict[str, str]:
        if x_hatp_token is None or not hmac.compare_digest(x_hatp_token, token):
            raise HTTPException(401, "a valid X-HATP-Token header is needed")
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
