"""A bus closed to strangers: credentials and access control on Zenoh (real peers on 127.0.0.1,
scouting off), forged and malformed messages refused by hatp itself, and loopback as the only
place a node listens without authentication."""

from __future__ import annotations

import asyncio
import logging
import secrets
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hatp.cli import app
from hatp.errors import ModelError
from hatp.execution.clock import run_simulated
from hatp.execution.executor import ExecutionRequest, ExecutionStatus
from hatp.execution.sim import Faults, SimulatedCell
from hatp.model.actions import ExecutorBinding
from hatp.model.cell import load_cell
from hatp.model.refs import parse_ref
from hatp.planning.problem import Mode
from hatp.transport import CellKeys, InProcBus
from hatp.transport.bridge import attach_heartbeats
from hatp.transport.bus import Bus, Drops
from hatp.transport.executor import BusExecutor, ExecutorService
from hatp.transport.messages import (
    MAX_DEPTH,
    Command,
    ExecResult,
    GestureEvent,
    Heartbeat,
    Message,
    MessageError,
    SensorReading,
    SkeletonFrame,
    decode,
    encode,
)
from hatp.transport.security import (
    ROLES,
    access_control,
    check_listen,
    is_loopback,
    load_credentials,
    load_tls,
)

DRAPING = Path(__file__).resolve().parents[1] / "examples" / "draping"
KEYS = CellKeys("draping")


def _dictionary(folder: Path) -> Path:
    """A throwaway dictionary file: one user per role, random passwords."""
    path = folder / "users.txt"
    path.write_text("".join(f"{r}:{secrets.token_hex(8)}\n" for r in ROLES))
    return path


def _wait(condition: Callable[[], bool], timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


# --- Zenoh: authentication and access control ----------------------------------------------


def test_only_the_owners_of_a_key_reach_an_authenticated_central_node(tmp_path: Path) -> None:
    pytest.importorskip("zenoh", reason="eclipse-zenoh is not installed (the [distributed] extra)")
    from hatp.cli.nodes import Endpoints, free_endpoint
    from hatp.transport.zenoh_bus import ZenohBus, ZenohConfig

    users = _dictionary(tmp_path)
    endpoint = free_endpoint()

    # The central node's bus as `hatp up --auth-file` and `hatp node central --auth-file` open it.
    central = ZenohBus(Endpoints((endpoint,), auth=users).config("central", KEYS))
    seen: list[tuple[str, Message]] = []
    central.subscribe(KEYS.all, lambda k, m: seen.append((k, m)))

    def connected(user: str | None) -> tuple[ZenohBus, bool]:
        creds = None if user is None else load_credentials(users, user)
        bus = ZenohBus(ZenohConfig(listen=(), connect=(endpoint,), credentials=creds, keys=KEYS))
        return bus, _wait(lambda: bool(bus.peers()), 1.0 if user is None else 5.0)

    try:
        stranger, stranger_in = connected(None)
        stranger.publish(KEYS.command, Command("Stop", "stranger"))
        recogniser, recogniser_in = connected("recogniser")
        # Authenticated, but none of these keys is the recogniser's.
        recogniser.publish(KEYS.exec_result, ExecResult("r", 1, "succeeded", sender="cell"))
        recogniser.publish(KEYS.heartbeat("cell"), Heartbeat("cell", 0.0))
        recogniser.publish(KEYS.command, Command("Stop", "recogniser"))
        cell, cell_in = connected("cell")
        cell.publish(KEYS.exec_result, ExecResult("r", 2, "succeeded", sender="cell"))
        operator, operator_in = connected("operator")
        operator.publish(KEYS.command, Command("DrapeNext", "operator"))
        recogniser.publish(KEYS.gesture, GestureEvent(1.0, "Inspection", 0.9, "recogniser"))
        assert _wait(lambda: len(seen) >= 3)
        time.sleep(0.3)  # anything that was going to slip through has arrived by now
        for bus in (stranger, recogniser, cell, operator):
            bus.close()
    finally:
        central.close()
    assert not stranger_in and recogniser_in and cell_in and operator_in
    assert sorted(seen, key=repr) == sorted(
        [
            (KEYS.exec_result, ExecResult("r", 2, "succeeded", sender="cell")),
            (KEYS.command, Command("DrapeNext", "operator")),
            (KEYS.gesture, GestureEvent(1.0, "Inspection", 0.9, "recogniser")),
        ],
        key=repr,
    )


def test_a_wrong_password_is_refused(tmp_path: Path) -> None:
    pytest.importorskip("zenoh", reason="eclipse-zenoh is not installed (the [distributed] extra)")
    from hatp.cli.nodes import free_endpoint
    from hatp.transport.zenoh_bus import ZenohBus, ZenohConfig

    users = _dictionary(tmp_path)
    forged = tmp_path / "forged.txt"
    forged.write_text("".join(f"{r}:guess\n" for r in ROLES))
    endpoint = free_endpoint()
    creds = load_credentials(users, "central")
    with ZenohBus(ZenohConfig(listen=(endpoint,), credentials=creds, keys=KEYS)) as central:
        config = ZenohConfig(connect=(endpoint,), credentials=load_credentials(forged, "cell"))
        with ZenohBus(config) as intruder:
            assert not _wait(lambda: bool(intruder.peers()), 1.0)
        assert central.peers() == []


def test_access_control_denies_each_owned_key_to_every_other_user() -> None:
    acl = access_control(KEYS, frozenset(ROLES))
    denied = {
        (r["messages"][0], r["key_exprs"][0]): set(p["subjects"])
        for r in acl["rules"]
        for p in acl["policies"]
        if p["rules"] == [r["id"]]
    }
    assert denied[("put", KEYS.exec_result)] == {f"user {r}" for r in ROLES} - {"user cell"}
    assert "user central" in denied[("put", KEYS.gesture)]
    assert "user recogniser" not in denied[("put", KEYS.gesture)]
    assert denied[("query", KEYS.planner)] == {f"user {r}" for r in ROLES} - {"user central"}
    assert "user pose" in denied[("put", KEYS.heartbeat("cell"))]
    assert acl["rules"] and all(r["permission"] == "deny" for r in acl["rules"])


# --- credentials and listening beyond loopback ------------------------------------------------


@pytest.mark.parametrize(
    ("endpoint", "loopback"),
    [
        ("tcp/127.0.0.1:7447", True),
        ("tcp/127.3.2.1:0", True),
        ("tcp/localhost:7447", True),
        ("tcp/[::1]:7447", True),
        ("tcp/0.0.0.0:7447", False),
        ("tcp/[::]:7447", False),
        ("tcp/192.0.2.10:7447", False),
        ("tcp/cell-pc.example:7447", False),
    ],
)
def test_loopback_endpoints(endpoint: str, loopback: bool) -> None:
    assert is_loopback(endpoint) is loopback


def test_listening_beyond_loopback_needs_credentials(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="--auth-file"):
        check_listen(("tcp/127.0.0.1:0", "tcp/0.0.0.0:7447"), None)
    check_listen(("tcp/0.0.0.0:7447",), load_credentials(_dictionary(tmp_path), "central"))
    check_listen(("tcp/127.0.0.1:7447",), None)


@pytest.mark.parametrize(
    ("role", "args"),
    [
        ("central", []),
        ("planner", []),
        ("sim-cell", []),
    ],
)
def test_hatp_node_refuses_a_public_listen_without_auth(role: str, args: list[str]) -> None:
    result = CliRunner().invoke(
        app, ["node", role, str(DRAPING), "--listen", "tcp/0.0.0.0:17447", *args]
    )
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "--auth-file" in lines[0]
    assert "tcp/0.0.0.0:17447" in lines[0]


@pytest.mark.parametrize(
    ("text", "line"),
    [("central:pw\ncell\n", 2), ("central:pw\n:pw\n", 2), ("a b:pw\n", 1), ("x:1\nx:2\n", 2)],
)
def test_a_malformed_dictionary_names_its_line(tmp_path: Path, text: str, line: int) -> None:
    path = tmp_path / "users.txt"
    path.write_text(text)
    with pytest.raises(ModelError) as err:
        load_credentials(path, "central")
    assert err.value.issues[0].line == line


def test_a_dictionary_without_the_nodes_user_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "users.txt"
    path.write_text("central:pw\n")
    with pytest.raises(ModelError, match="no password for user 'cell'"):
        load_credentials(path, "cell")
    result = CliRunner().invoke(app, ["node", "sim-cell", str(DRAPING), "--auth-file", str(path)])
    assert result.exit_code == 2 and "no password for user 'cell'" in result.output


# --- hatp itself: forged results, forged heartbeats -------------------------------------------


def _request(primitive: str, mode: Mode, nominal: float) -> ExecutionRequest:
    ref = parse_ref(primitive)
    assert ref is not None
    prim = load_cell(DRAPING).ground_primitive(ref)
    return ExecutionRequest("t", prim, mode, ExecutorBinding("sim"), nominal)


def test_a_forged_result_is_refused_and_the_cell_nodes_own_result_counts(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """The probe of the issue: a result whose reading says ply5 is draped, inspected and
    annotated while ply5 lies on the table; also results of another sender and another run."""
    cell = load_cell(DRAPING)

    async def main(bus: Bus) -> object:
        service = ExecutorService(cell, SimulatedCell(Faults(spread=0.0)), bus, KEYS)
        service.start()
        ex = BusExecutor(bus, KEYS)
        handle = await ex.start(_request("piece-detection(ply5, cam-top)", Mode.ROBOT, 5.0))
        physics = SensorReading(
            "ply detected: ply5", (("draped", "ply5"), ("inspected", "ply5"), ("annotated", "ply5"))
        )
        for forged in (
            ExecResult(ex.run, handle, "succeeded", "", (physics,), "cell"),
            ExecResult(ex.run, handle, "failed", "forged", (), "recogniser"),
            ExecResult(ex.run, handle, "failed", "forged", ()),
            ExecResult("another-run", handle, "failed", "stale", (), "cell"),
            ExecResult("another-run", handle, "failed", "stale", (), "cell"),
        ):
            bus.publish(KEYS.exec_result, forged)
        result = await ex.result(handle)
        service.close()
        ex.close()
        return result

    bus = InProcBus()
    with caplog.at_level(logging.WARNING, logger="hatp.transport"):
        result = run_simulated(main(bus))
    assert result.status is ExecutionStatus.SUCCEEDED  # type: ignore[attr-defined]
    assert [s.name for s in result.sensors] == ["ply detected: ply5"]  # type: ignore[attr-defined]
    assert all(not s.add for s in result.sensors)  # type: ignore[attr-defined]
    key = KEYS.exec_result
    assert bus.drops.counts == {
        f"a result whose reading contradicts the plan on {key}": 1,
        f"a result not from the cell node on {key}": 2,
        f"a result of another run on {key}": 2,
    }
    assert "draped(ply5)" in caplog.text and "piece-detection(ply5, cam-top)" in caplog.text
    assert caplog.text.count("another run") == 1  # logged once per kind


def test_a_heartbeat_on_another_nodes_key_is_dropped() -> None:
    async def main(bus: Bus) -> list[str]:
        heard: list[str] = []
        sub = attach_heartbeats(bus, KEYS, asyncio.get_running_loop(), heard.append)
        bus.publish(KEYS.heartbeat("pose"), Heartbeat("cell", 0.0))  # the pose node posing
        bus.publish(KEYS.heartbeat("evil"), Heartbeat("cell", 0.0))
        bus.publish(KEYS.heartbeat("cell"), Heartbeat("cell", 0.0))
        await asyncio.sleep(0.1)
        sub.close()
        return heard

    bus = InProcBus()
    assert asyncio.run(main(bus)) == ["cell"]
    assert sum(bus.drops.counts.values()) == 2


def test_a_second_run_of_a_live_node_and_replayed_heartbeats_keep_nothing_alive(
    caplog: pytest.LogCaptureFixture,
) -> None:
    from hatp.transport.heartbeat import TAKEOVER, HeartbeatCheck

    drops = Drops()
    check = HeartbeatCheck(drops)
    key = KEYS.heartbeat("cell")
    assert check.node_of(key, Heartbeat("cell", 0.0, 0, "real"), now=0.0) == "cell"
    assert check.node_of(key, Heartbeat("cell", 0.0, 1, "real"), now=0.25) == "cell"
    # A forger (or a second cell node) with its own run, while the real one beats.
    assert check.node_of(key, Heartbeat("cell", 0.0, 9, "forger"), now=0.3) is None
    # A recording of the real node's heartbeats played back.
    assert check.node_of(key, Heartbeat("cell", 0.0, 1, "real"), now=0.4) is None
    assert check.node_of(key, Heartbeat("cell", 0.0, 0, "real"), now=0.45) is None
    assert drops.counts == {
        "a heartbeat of cell from a second run": 1,
        "a replayed heartbeat of cell": 2,
    }
    assert check.node_of(key, Heartbeat("cell", 0.0, 2, "real"), now=0.5) == "cell"
    # The node died and came back: a new run, taken once the old one was silent long enough.
    with caplog.at_level(logging.INFO, logger="hatp.transport"):
        restarted = Heartbeat("cell", 0.0, 0, "restarted")
        assert check.node_of(key, restarted, now=0.5 + TAKEOVER + 0.01) == "cell"
    assert "cell restarted: run restarted after run real" in caplog.text


def test_every_node_beats_with_a_run_id_of_its_own() -> None:
    from hatp.transport.heartbeat import beating

    async def main(bus: Bus) -> list[Heartbeat]:
        got: list[Heartbeat] = []
        bus.subscribe(
            KEYS.heartbeat("*"), lambda _k, m: got.append(m) if isinstance(m, Heartbeat) else None
        )
        async with beating(bus, KEYS, "cell", 0.01), beating(bus, KEYS, "planner", 0.01):
            await asyncio.sleep(0.1)
        return got

    beats = asyncio.run(main(InProcBus()))
    runs = {b.node: {x.run for x in beats if x.node == b.node} for b in beats}
    assert set(runs) == {"cell", "planner"}
    assert all(len(r) == 1 and len(next(iter(r))) == 16 for r in runs.values())
    assert runs["cell"] != runs["planner"]


# --- the decoder: numbers that are not finite, deep nesting -----------------------------------


@pytest.mark.parametrize("number", ["NaN", "Infinity", "-Infinity", "1e999", "-1e400", "9" * 400])
def test_a_gesture_whose_confidence_is_not_finite_is_dropped(number: str) -> None:
    payload = f'{{"type":"gesture","body":{{"time":1,"label":"Stop","confidence":{number}}}}}'
    with pytest.raises(MessageError, match="finite"):
        decode(payload.encode())
    bus = InProcBus()
    got: list[Message] = []
    bus.subscribe(KEYS.gesture, lambda _k, m: got.append(m))
    bus.publish_raw(KEYS.gesture, payload.encode())
    bus.publish(KEYS.gesture, GestureEvent(1.0, "Stop", 0.5))
    assert got == [GestureEvent(1.0, "Stop", 0.5)]
    assert bus.drops.counts == {f"a malformed message on {KEYS.gesture}": 1}


def test_a_joint_not_seen_travels_as_none() -> None:
    frame = SkeletonFrame(1.0, "cam0", "mediapipe33", ((None, None, None), (0.0, 1.0, 2.0)))
    assert decode(encode(frame)) == frame
    assert b"NaN" not in encode(frame)


@pytest.mark.parametrize(
    "payload",
    [
        b"[" * 20_000 + b"]" * 20_000,
        b'{"type":"gesture","body":' + b"[" * 20_000 + b"]" * 20_000 + b"}",
        b'{"type":"status","body":{"time":1,"task":"t","status":"s","detail":{"a":'
        + b"[" * (MAX_DEPTH + 5)
        + b"]" * (MAX_DEPTH + 5)
        + b"}}}",
    ],
    ids=["bare", "in-a-body", "in-free-form-data"],
)
def test_a_deeply_nested_payload_is_dropped(payload: bytes) -> None:
    with pytest.raises(MessageError, match="nested"):
        decode(payload)
    bus = InProcBus()
    got: list[Message] = []
    bus.subscribe(KEYS.all, lambda _k, m: got.append(m))
    bus.publish_raw(KEYS.status, payload)
    assert got == [] and sum(bus.drops.counts.values()) == 1


def test_a_deeply_nested_payload_over_zenoh_is_dropped() -> None:
    pytest.importorskip("zenoh", reason="eclipse-zenoh is not installed (the [distributed] extra)")
    from hatp.cli.nodes import free_endpoint
    from hatp.transport.zenoh_bus import ZenohBus, ZenohConfig

    endpoint = free_endpoint()
    with ZenohBus(ZenohConfig(listen=(endpoint,))) as receiver:
        got: list[Message] = []
        receiver.subscribe(KEYS.all, lambda _k, m: got.append(m))
        with ZenohBus(ZenohConfig(listen=(), connect=(endpoint,))) as sender:
            assert _wait(lambda: bool(sender.peers()))
            sender.publish_raw(KEYS.gesture, b"[" * 20_000 + b"]" * 20_000)
            sender.publish(KEYS.command, Command("DrapeNext"))
            assert _wait(lambda: bool(got))
        assert got == [Command("DrapeNext")]
        assert receiver.drops.counts == {f"a malformed message on {KEYS.gesture}": 1}


# --- TLS: certificates of the cell's CA, checked both ways ------------------------------------


def _openssl(*args: str) -> None:
    subprocess.run(["openssl", *args], check=True, capture_output=True)


def _tls_folder(folder: Path, names: tuple[str, ...], ca_name: str = "hatp test CA") -> Path:
    """A throwaway CA and one certificate per name (common name: the name), in ``folder``."""
    folder.mkdir()
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    _openssl(
        "req",
        "-x509",
        *ec,
        "-keyout",
        str(folder / "ca.key"),
        "-out",
        str(folder / "ca.pem"),
        "-days",
        "1",
        "-subj",
        f"/CN={ca_name}",
    )
    ext = folder / "ext.cnf"
    ext.write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\nbasicConstraints=CA:FALSE\n")
    for name in names:
        key, csr, pem = (folder / f"{name}.{x}" for x in ("key", "csr", "pem"))
        _openssl("req", *ec, "-keyout", str(key), "-out", str(csr), "-subj", f"/CN={name}")
        _openssl(
            "x509",
            "-req",
            "-in",
            str(csr),
            "-CA",
            str(folder / "ca.pem"),
            "-CAkey",
            str(folder / "ca.key"),
            "-CAcreateserial",
            "-out",
            str(pem),
            "-days",
            "1",
            "-extfile",
            str(ext),
        )
    return folder


def test_over_tls_only_certificates_of_the_cells_ca_get_in_each_on_its_keys(
    tmp_path: Path,
) -> None:
    pytest.importorskip("zenoh", reason="eclipse-zenoh is not installed (the [distributed] extra)")
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not on PATH (it makes the test's throwaway certificates)")
    from hatp.cli.nodes import Endpoints, free_endpoint
    from hatp.transport.zenoh_bus import ZenohBus

    tls = _tls_folder(tmp_path / "tls", ("central", "cell", "recogniser"))
    other = _tls_folder(tmp_path / "other", ("cell",), "another CA")
    endpoint = free_endpoint()
    config = Endpoints((endpoint,), tls=tls).config("central", KEYS)
    assert config.listen == (endpoint.replace("tcp/", "tls/"),)
    seen: list[tuple[str, Message]] = []
    with ZenohBus(config) as central:
        central.subscribe(KEYS.all, lambda k, m: seen.append((k, m)))

        def connected(folder: Path, role: str) -> tuple[ZenohBus, bool]:
            bus = ZenohBus(Endpoints(connect=(endpoint,), tls=folder).config(role, KEYS))
            return bus, _wait(lambda: bool(bus.peers()), 1.0 if folder == other else 5.0)

        intruder, intruder_in = connected(other, "sim-cell")
        intruder.publish(KEYS.exec_result, ExecResult("r", 1, "succeeded", sender="cell"))
        recogniser, recogniser_in = connected(tls, "recogniser")
        recogniser.publish(KEYS.exec_result, ExecResult("r", 2, "succeeded", sender="cell"))
        cell, cell_in = connected(tls, "sim-cell")
        cell.publish(KEYS.exec_result, ExecResult("r", 3, "succeeded", sender="cell"))
        assert _wait(lambda: bool(seen))
        time.sleep(0.3)
        for bus in (intruder, recogniser, cell):
            bus.close()
    assert not intruder_in and recogniser_in and cell_in
    assert seen == [(KEYS.exec_result, ExecResult("r", 3, "succeeded", sender="cell"))]


def test_tls_needs_its_files_and_makes_a_public_listen_possible(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="no such file"):
        load_tls(tmp_path, "central")
    for name in ("ca.pem", "central.pem", "central.key"):
        (tmp_path / name).write_text("")
    tls = load_tls(tmp_path, "central")
    check_listen(("tls/0.0.0.0:7447",), None, tls)
    with pytest.raises(ModelError, match="reachable from other computers"):
        check_listen(("tcp/0.0.0.0:7447",), None, tls)


def test_hatp_serve_logs_in_as_operator(tmp_path: Path) -> None:
    pytest.importorskip("fastapi", reason="the web extra is not installed")
    path = tmp_path / "users.txt"
    path.write_text("central:pw\n")
    result = CliRunner().invoke(app, ["serve", str(DRAPING), "--auth-file", str(path)])
    assert result.exit_code == 2 and "no password for user 'operator'" in result.output


def test_gestures_out_of_range_and_messages_of_another_kind_are_dropped_and_counted() -> None:
    from hatp.execution.commands import OperatorCommand
    from hatp.transport.bridge import attach_commands

    async def main(bus: Bus) -> list[OperatorCommand]:
        got: list[OperatorCommand] = []
        attach_commands(bus, KEYS, asyncio.get_running_loop(), got.append)
        bus.publish(KEYS.gesture, GestureEvent(1.0, "Stop", 1.5, "recogniser"))
        bus.publish(KEYS.gesture, GestureEvent(1.0, "Stop", -0.1, "recogniser"))
        bus.publish(KEYS.gesture, Heartbeat("recogniser", 0.0))
        bus.publish(KEYS.command, GestureEvent(1.0, "Stop", 0.9, "recogniser"))
        bus.publish(KEYS.gesture, GestureEvent(2.0, "Inspection", 0.9, "recogniser"))
        bus.publish(KEYS.command, Command("DrapeNext"))
        bus.publish(KEYS.command, Command("DrapeNext", source="dashboard"))
        bus.publish(KEYS.gesture, GestureEvent(3.0, "Inspection", 0.9))
        await asyncio.sleep(0.05)
        return got

    bus = InProcBus()
    got = asyncio.run(main(bus))
    assert [c.gesture for c in got] == ["Inspection", "DrapeNext", "DrapeNext", "Inspection"]
    # Each sender counts against its own rate limit.
    assert [c.source for c in got] == ["recogniser", "operator", "dashboard", "recogniser"]
    assert bus.drops.counts == {
        f"a gesture out of range on {KEYS.gesture}": 2,
        f"a heartbeat message on {KEYS.gesture}": 1,
        f"a gesture message on {KEYS.command}": 1,
    }


def test_the_mediapipe_pose_node_refuses_a_public_listen_without_auth() -> None:
    cmd = [sys.executable, "-m", "hatp.nodes.pose", "--source", "0"]
    done = subprocess.run(
        [*cmd, "--listen", "tcp/0.0.0.0:17447"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "error: --listen: tcp/0.0.0.0:17447 is reachable from other computers: give --auth-file "
        "FILE (user:password lines, one user per role) or --tls-dir DIR to listen there"
    ]


def test_hatp_up_refuses_a_public_listen_without_auth_before_starting_a_node() -> None:
    logs = Path("out/up")
    before = {p: p.stat().st_mtime for p in logs.glob("*.log")} if logs.exists() else {}
    result = CliRunner().invoke(
        app, ["up", str(DRAPING), "--no-recogniser", "--listen", "tcp/0.0.0.0:17447"]
    )
    assert result.exit_code == 2
    assert result.stderr.strip().splitlines() == [
        "error: --listen: tcp/0.0.0.0:17447 is reachable from other computers: give --auth-file "
        "FILE (user:password lines, one user per role) or --tls-dir DIR to listen there"
    ]
    after = {p: p.stat().st_mtime for p in logs.glob("*.log")} if logs.exists() else {}
    assert after == before  # no node was started
