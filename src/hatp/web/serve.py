"""Serving the dashboard: beside a run in this process, following a distributed run over Zenoh,
or replaying a journal."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Console

from hatp.common import DEFAULT_CREW, Crew, Mode
from hatp.execution.central import RunResult
from hatp.execution.events import Event
from hatp.execution.journal import read_journal
from hatp.model.cell import load_cell
from hatp.model.gestures import GestureCommand
from hatp.transport.bus import Bus
from hatp.transport.keys import CellKeys, check_chunk
from hatp.transport.messages import Command, JournalEvent, Message, MessageError
from hatp.web.app import create_app, new_token
from hatp.web.hub import DashboardHub

if TYPE_CHECKING:
    from hatp.execution.config import RunOptions

DEFAULT_PORT = 8765


@dataclass
class Server:
    """A dashboard served by uvicorn on a thread of its own."""

    url: str
    token: str
    stop: Callable[[], None]

    @property
    def command_url(self) -> str:
        """The page with its buttons enabled."""
        return f"{self.url}/?token={self.token}"


def start_server(
    hub: DashboardHub,
    host: str = "127.0.0.1",
    port: int = DEFAULT_PORT,
    allowed_hosts: Sequence[str] = (),
) -> Server:
    """Serve ``hub`` in the background (port 0: any free port), answering to loopback names,
    ``allowed_hosts`` and the address it is bound to.

    Raises:
        OSError: the port is taken.
    """
    import uvicorn

    token = new_token()
    # The address it is bound to is a name for it; a wildcard is none.
    own = [] if host in ("0.0.0.0", "::") else [host]
    app = create_app(hub, token, [*allowed_hosts, *own])
    config = uvicorn.Config(app, host=host, port=port, log_level="warning")
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, name="hatp-dashboard", daemon=True)
    thread.start()
    deadline = time.monotonic() + 10
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise OSError(f"the dashboard could not listen on {host}:{port}")
        time.sleep(0.02)
    bound = port
    for srv in server.servers:
        for sock in srv.sockets:
            bound = int(sock.getsockname()[1])

    def stop() -> None:
        server.should_exit = True
        thread.join(5)

    return Server(f"http://{host}:{bound}", token, stop)


def _announce(console: Console, server: Server, live: bool) -> None:
    # Reads need the token too: the URL with it is the one to open.
    console.print(f"dashboard: {server.command_url}", highlight=False)
    if live:
        console.print(f"command token: {server.token}", highlight=False)


def wait_for_ctrl_c(console: Console, server: Server) -> None:
    # Ctrl-C may come as soon as the line is out (a script waiting for it): catch it from before.
    try:
        console.print("serving until Ctrl-C")
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()


def follow_bus(hub: DashboardHub, bus: Bus, keys: CellKeys) -> None:
    """Feed ``hub`` with the events on ``bus`` (every event; a replay of none missed is the
    journal's job)."""

    def on_event(key: str, message: Message) -> None:
        if not isinstance(message, JournalEvent):
            bus.drops.other_kind(key, message)
            return
        try:
            event = message.to_event()
        except MessageError as exc:
            bus.drops.drop(f"an event of an unknown kind on {key}", str(exc))
            return
        hub.push(event)

    bus.subscribe(keys.event, on_event)


def command_sender(bus: Bus, keys: CellKeys) -> Callable[[str], None]:
    """Send a button's gesture on the command key (the path gestures take)."""
    return lambda gesture: bus.publish(keys.command, Command(gesture, "dashboard"))


def run_with_dashboard(
    console: Console,
    cell_dir: Path,
    options: RunOptions,
    *,
    report: Callable[[RunResult], None],
    host: str = "127.0.0.1",
    port: int = DEFAULT_PORT,
    linger: bool = True,
    allowed_hosts: Sequence[str] = (),
) -> RunResult:
    """``hatp run --dashboard``: the run on an in-process bus that the dashboard watches and
    sends commands to, every event printed as a line, ``report`` called with the result; the
    dashboard stays up after the run until Ctrl-C (``linger``)."""
    from hatp.execution.eventlog import format_event
    from hatp.nodes.central import run_on_bus
    from hatp.transport.inproc import InProcBus

    cell = load_cell(cell_dir)
    config = options.config(cell)
    keys = CellKeys(check_chunk(cell.path.name))
    with InProcBus() as bus:
        hub = DashboardHub(
            keys.cell, cell.gestures, command_sender(bus, keys), cell.crew, cell.modes
        )
        follow_bus(hub, bus, keys)
        server = start_server(hub, host, port, allowed_hosts)
        _announce(console, server, live=True)
        if not options.realtime:
            console.print("simulated time: the run ends at once; --realtime to watch it live")

        def show(event: Event) -> None:
            console.print(format_event(event), markup=False, highlight=False, soft_wrap=True)

        result = run_on_bus(cell, config, bus, keys, show)
        report(result)
        if linger:
            wait_for_ctrl_c(console, server)
        else:
            server.stop()
    return result


def replay_hub(
    journal: Path,
    cell: str,
    gestures: Mapping[str, GestureCommand],
    crew: Crew = DEFAULT_CREW,
    modes: Sequence[Mode] = (),
) -> DashboardHub:
    """A hub holding every event of ``journal`` (a replay: it takes no commands), with the
    lanes of ``crew``.

    Raises:
        ModelError: no such journal, or not one (as ``hatp journal show`` says).
    """
    hub = DashboardHub(cell, gestures, None, crew, modes)
    for event in read_journal(journal):
        hub.push(event)
    return hub


def serve(
    console: Console,
    cell_dir: Path | None,
    journal: Path | None,
    connect: list[str],
    host: str,
    port: int,
    allowed_hosts: Sequence[str] = (),
    *,
    auth: Path | None = None,
    tls: Path | None = None,
) -> None:
    """``hatp serve``: replay ``journal``, or follow the run of the cell over Zenoh (on a cell
    closed to strangers, logged in as ``operator`` with ``auth`` (the cell's user/password file)
    and/or ``tls`` (its TLS folder), see :mod:`hatp.transport.security`).

    Raises:
        ModelError: the cell, the journal or the credentials do not load.
    """
    cell = load_cell(cell_dir) if cell_dir is not None else None
    name = cell.path.name if cell is not None else (journal.stem if journal else "cell")
    keys = CellKeys(check_chunk(name))
    gestures = cell.gestures if cell is not None else {}
    # without a cell: the default crew's lanes, and any other agent's where its events show it
    crew = cell.crew if cell is not None else DEFAULT_CREW
    modes = cell.modes if cell is not None else ()
    if journal is not None:
        hub = replay_hub(journal, keys.cell, gestures, crew, modes)
        server = start_server(hub, host, port, allowed_hosts)
        _announce(console, server, live=False)
        wait_for_ctrl_c(console, server)
        return
    from hatp.transport.security import load_credentials, load_tls, tls_endpoint
    from hatp.transport.zenoh_bus import DEFAULT_ENDPOINT, ZenohBus, ZenohConfig

    creds = None if auth is None else load_credentials(auth, "operator")
    tls_files = None if tls is None else load_tls(tls, "operator")
    listen, endpoints = ("tcp/127.0.0.1:0",), tuple(connect or [DEFAULT_ENDPOINT])
    if tls_files is not None:
        listen, endpoints = (tls_endpoint(listen[0]),), tuple(tls_endpoint(e) for e in endpoints)
    bus = ZenohBus(ZenohConfig(listen, endpoints, credentials=creds, tls=tls_files, keys=keys))
    try:
        hub = DashboardHub(keys.cell, gestures, command_sender(bus, keys), crew, modes)
        follow_bus(hub, bus, keys)
        server = start_server(hub, host, port, allowed_hosts)
        _announce(console, server, live=True)
        wait_for_ctrl_c(console, server)
    finally:
        bus.close()
