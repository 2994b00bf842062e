"""The ROS 2 foundation: hatp's own contexts, interfaces imported by name, and loopback only."""

from __future__ import annotations

import socket
import threading

import pytest

from hatp.transport.ros2 import RosNode, RosUnavailable, import_interface

pytestmark = pytest.mark.ros2


def test_two_nodes_in_contexts_of_their_own_talk_and_close_independently() -> None:
    string = import_interface("std_msgs/msg/String")
    got = threading.Event()
    seen: list[str] = []
    with RosNode("hatp_test_a") as a, RosNode("hatp_test_b") as b:
        b.node.create_subscription(
            string, "/hatp/test/ping", lambda m: (seen.append(m.data), got.set()), 10
        )
        pub = a.node.create_publisher(string, "/hatp/test/ping", 10)
        for _ in range(100):
            pub.publish(string(data="ping"))
            if got.wait(0.05):
                break
        assert seen and seen[0] == "ping"
        a.close()
        assert a.closed and not b.closed and b.context.ok()
    assert not b.context.ok()


def test_the_tests_see_only_loopback() -> None:
    assert [name for _, name in socket.if_nameindex()] == ["lo"]


def test_an_interface_is_imported_by_name_or_refused_with_the_name() -> None:
    assert import_interface("std_srvs/srv/Trigger").__name__ == "Trigger"
    with pytest.raises(ValueError, match="package/msg"):
        import_interface("std_srvs/Trigger")
    with pytest.raises(RosUnavailable, match="'no_such_pkg' not installed"):
        import_interface("no_such_pkg/action/Move")
    with pytest.raises(RosUnavailable, match="has no Nope"):
        import_interface("std_msgs/msg/Nope")
