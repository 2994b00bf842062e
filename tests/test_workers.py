"""make test's pytest-xdist workers: each is set apart from the other (conftest.py)."""

from __future__ import annotations

import os

import pytest


def test_a_worker_has_a_dds_domain_of_its_own_and_no_fixed_console_width() -> None:
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    if worker is None:
        pytest.skip("not under pytest-xdist (make test runs two workers)")
    # gw0 and gw1 on domains 10 and 11: two ROS 2 tests at once never meet.
    assert os.environ["ROS_DOMAIN_ID"] == str(10 + int(worker.removeprefix("gw")))
    assert "COLUMNS" not in os.environ and "LINES" not in os.environ


@pytest.mark.ros2
def test_a_node_process_a_test_starts_is_on_the_workers_domain() -> None:
    # A ROS 2 node in a process of its own, as the node tests start them: it joins the worker's
    # domain, not domain 0.
    import subprocess
    import sys

    if os.environ.get("PYTEST_XDIST_WORKER") is None:
        pytest.skip("not under pytest-xdist (make test runs two workers)")
    code = (
        "from hatp.transport.ros2 import RosNode\n"
        "with RosNode('hatp_domain_probe') as n:\n"
        "    print(n.context.get_domain_id())\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert out.stdout.strip() == os.environ["ROS_DOMAIN_ID"]
