"""The watchdog: nodes silent past their deadline are reported once, heard again they are not
silent any more, and the robot lane it stopped may resume only when every node is back."""

from __future__ import annotations

from hatp.execution.watchdog import Silence, Watchdog


def test_a_node_never_heard_is_silent_one_deadline_after_the_start() -> None:
    dog = Watchdog({"cell": 2.0, "recogniser": 4.0}, start=10.0)
    assert dog.period == 0.5
    assert dog.overdue(11.9) == []
    assert dog.overdue(12.5) == [Silence("cell", 2.5, 2.0)]
    # Reported once, not at every check.
    assert dog.overdue(13.0) == []
    assert dog.overdue(14.5) == [Silence("recogniser", 4.5, 4.0)]
    assert dog.silent == {"cell", "recogniser"}


def test_heartbeats_keep_a_node_alive_and_tell_when_a_silent_one_is_back() -> None:
    dog = Watchdog({"cell": 2.0}, start=0.0)
    assert dog.beat("cell", 1.5) is False
    assert dog.overdue(3.0) == []
    assert [s.node for s in dog.overdue(3.6)] == ["cell"]
    assert dog.beat("cell", 4.0) is True
    assert dog.beat("cell", 4.1) is False
    assert dog.silent == set()


def test_the_robot_lane_it_holds_resumes_only_when_every_node_is_back() -> None:
    dog = Watchdog({"cell": 1.0, "recogniser": 1.0}, start=0.0)
    assert len(dog.overdue(2.0)) == 2
    # Stopped by someone else (the operator): not the watchdog's to resume.
    assert dog.release() is False
    dog.holding = True
    dog.beat("cell", 2.5)
    assert dog.release() is False
    dog.beat("recogniser", 2.6)
    assert dog.release() is True and dog.holding is False
    assert dog.release() is False
