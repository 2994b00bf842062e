"""Shared fixtures: the example cells, and copies of them to break."""

from __future__ import annotations

import os
import shutil
import socket
import time
from collections.abc import Callable
from pathlib import Path

import pytest

# torch's intra-op thread pool, on the recogniser's small windows, spins against the other
# processes on a 2-core machine: the streaming tests ran 25x slower with two threads than with
# one. Set before torch is imported, and inherited by the node processes the tests start.
os.environ.setdefault("OMP_NUM_THREADS", "1")

# Under pytest-xdist (``make test`` runs two workers) each worker talks DDS on a domain of its
# own, so that two ROS 2 tests running at once never see each other's nodes, topics or actions.
# Domains 10 and up: their DDS ports (7400 + 250 d + ...) lie below the ephemeral range, where
# a test's own sockets could take them. Set over any ROS_DOMAIN_ID of the caller's (which both
# workers would share; inside scripts/loopback-only no other domain can be reached anyway),
# before any test starts a node; the processes the tests start inherit it.
_WORKER = os.environ.get("PYTEST_XDIST_WORKER", "")
if _WORKER.startswith("gw") and _WORKER[2:].isdigit():
    os.environ["ROS_DOMAIN_ID"] = str(10 + int(_WORKER[2:]))
    # A worker starts with COLUMNS=80 and LINES=24 in its environment, which rich takes as a
    # fixed console width, so a test's own COLUMNS (a wide terminal) would be ignored; without
    # them the worker's console is sized as under plain pytest.
    for _name in ("COLUMNS", "LINES"):
        os.environ.pop(_name, None)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


@pytest.fixture
def draping_copy(tmp_path: Path) -> Path:
    """A writable copy of the draping cell."""
    dst = tmp_path / "draping"
    shutil.copytree(EXAMPLES / "draping", dst, ignore=shutil.ignore_patterns("skeletons"))
    return dst


def edit(path: Path, old: str, new: str) -> None:
    """Replace ``old`` (which must occur) by ``new`` in a file."""
    text = path.read_text()
    assert old in text, f"{old!r} not in {path}"
    path.write_text(text.replace(old, new, 1))


def loopback_only() -> str | None:
    """Why the ROS 2 tests may not run here (None: they may).

    They talk DDS, which multicasts discovery: only inside ``scripts/loopback-only``'s network
    namespace (``make test`` runs pytest there), where nothing can leave the machine.
    """
    from hatp.transport.ros2 import LOOPBACK_ENV, ros_available

    if not ros_available():
        return "rclpy not installed (the [ros2] extra)"
    if os.environ.get(LOOPBACK_ENV) != "1":
        return "not inside scripts/loopback-only (DDS must not reach the network): run make test"
    # The namespace's own interfaces (sysfs may still show the host's).
    interfaces = sorted(name for _, name in socket.if_nameindex())
    if interfaces != ["lo"]:
        return f"network interfaces besides lo: {interfaces}"
    return None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Skip the ``ros2`` tests, with the reason, where DDS could reach the network."""
    ros2 = [item for item in items if item.get_closest_marker("ros2")]
    if not ros2:
        return
    why = loopback_only()
    if why is not None:
        for item in ros2:
            item.add_marker(pytest.mark.skip(reason=why))
    else:
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def until(test: Callable[[], bool], timeout: float = 10.0) -> bool:
    """Whether ``test()`` came true within ``timeout`` seconds (polled every 10 ms): for what
    another process or thread does at its own pace."""
    deadline = time.monotonic() + timeout
    while not test():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True
