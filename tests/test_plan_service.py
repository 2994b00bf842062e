"""Plan services: the central node plans through the planner node over the bus (in-process and
a real Zenoh peer on 127.0.0.1), and when the node is silent, slow or refuses the request it
says so and plans with its local planner."""

from __future__ import annotations

import asyncio
import re
import socket
import subprocess
import sys
import time
from collections.abc import Callable

import pytest

from hatp.errors import PlanningError
from hatp.execution.central import RunResult
from hatp.execution.clock import run_simulated
from hatp.execution.events import EventKind
from hatp.execution.runner import RunConfig
from hatp.model.cell import Cell, load_cell
from hatp.nodes.central import run_central, run_on_bus
from hatp.nodes.planner import BusPlanService, PlannerService
from hatp.planning.replan import ExecutionSnapshot, InvalidPlanError, Planner
from hatp.planning.service import LocalPlanService, PlanServiceUnavailable
from hatp.planning.solvers.exact import ExactSolver
from hatp.transport.bus import Bus
from hatp.transport.inproc import InProcBus
from hatp.transport.keys import CellKeys
from hatp.transport.messages import Message, PlanErrorKind, PlanReply
from tests.conftest import EXAMPLES

KEYS = CellKeys("draping")


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell(EXAMPLES / "draping")


def _config() -> RunConfig:
    # A failed grasp of ply1 makes a replan: a run with more than its first plan.
    from hatp.execution.sim import Faults, ScriptedFault

    faults = Faults(spread=0.0, scripted=(ScriptedFault("gripper-activation(ply1)", 2),))
    return RunConfig(ExactSolver(), faults=faults)


def _run(cell: Cell, bus: Bus, deadline: float = 5.0) -> RunResult:
    """A run on simulated time that plans through the planner node of ``bus``."""

    async def main() -> RunResult:
        return await run_central(
            cell, _config(), bus, KEYS, planner_node=True, plan_deadline=deadline
        )

    return run_simulated(main())


def _fallbacks(result: RunResult) -> list[str]:
    return [e.data["reason"] for e in result.events if e.kind is EventKind.PLANNER_FALLBACK]


def test_the_planner_node_serves_every_plan_of_the_run(cell: Cell) -> None:
    local = run_on_bus(cell, _config(), InProcBus(), KEYS)
    with InProcBus() as bus:
        service = PlannerService(Planner(cell, ExactSolver()))
        bus.serve(KEYS.planner, service)
        result = _run(cell, bus)
    assert result.reached_goal and len(result.planning_ms) > 1
    assert result.planned_by == ["planner node"] * len(result.planning_ms)
    assert service.served == result.count(EventKind.PLAN) == len(result.planning_ms)
    assert not _fallbacks(result)
    # The same plans as the local planner's: the same run.
    assert result.planned_by != local.planned_by
    assert [(e.kind, e.task) for e in result.events] == [(e.kind, e.task) for e in local.events]


def test_a_silent_planner_node_falls_back_to_the_local_planner(cell: Cell) -> None:
    with InProcBus() as bus:
        result = _run(cell, bus)
    assert result.reached_goal
    assert result.planned_by == ["local"] * len(result.planning_ms)
    reasons = _fallbacks(result)
    assert len(reasons) == len(result.planning_ms)
    assert all("did not answer" in r for r in reasons)
    # Said before each plan it stands in for.
    kinds = [
        e.kind for e in result.events if e.kind in (EventKind.PLAN, EventKind.PLANNER_FALLBACK)
    ]
    assert kinds == [EventKind.PLANNER_FALLBACK, EventKind.PLAN] * len(result.planning_ms)


def _slow(service: Callable[[Message], Message], seconds: float) -> Callable[[Message], Message]:
    def answer(message: Message) -> Message:
        time.sleep(seconds)
        return service(message)

    return answer


def test_a_planner_node_slower_than_its_deadline_is_not_waited_for(cell: Cell) -> None:
    with InProcBus() as bus:
        service = PlannerService(Planner(cell, ExactSolver()))
        bus.serve(KEYS.planner, _slow(service, 0.3))
        result = _run(cell, bus, deadline=0.1)
    assert result.reached_goal
    assert set(result.planned_by) == {"local"}
    assert all("after" in r and "deadline 0.1 s" in r for r in _fallbacks(result))


def test_a_bus_plan_service_tells_planning_errors_from_transport_problems(cell: Cell) -> None:
    planner = Planner(cell, ExactSolver())
    plan = planner.plan()
    replies = {
        PlanErrorKind.BAD_REQUEST: (PlanServiceUnavailable, "refused the request"),
        PlanErrorKind.NO_PLAN: (PlanningError, "nothing left"),
        PlanErrorKind.INVALID_PLAN: (InvalidPlanError, "invalid plan: nothing left"),
    }
    for kind, (error, text) in replies.items():
        with InProcBus() as bus:
            bus.serve(
                KEYS.planner, lambda _m, k=kind: PlanReply(None, 0.0, "nothing left", k.value)
            )
            with pytest.raises(error, match=text):
                BusPlanService(bus, KEYS, planner, 5.0).replan(None)
    with InProcBus() as bus:
        bus.serve(KEYS.planner, lambda _m: PlanReply(plan))
        assert BusPlanService(bus, KEYS, planner, 5.0).replan(None) == plan
        # A plan that does not fit the snapshot is refused here, whatever the node says.
        state = cell.init
        for e in plan.tasks[:2]:
            action = cell.tasks[e.task].action
            state = state.apply(action.add, action.delete)
        done = ExecutionSnapshot(state, tuple(e.task for e in plan.tasks[:2]))
        with pytest.raises(InvalidPlanError):
            BusPlanService(bus, KEYS, planner, 5.0).replan(done)
    assert LocalPlanService(planner).replan(None).tasks == plan.tasks


def _endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


@pytest.mark.parametrize("planner_node", ["serving", "silent", "slow"])
def test_over_zenoh_the_planner_node_serves_or_the_local_planner_stands_in(
    cell: Cell, planner_node: str
) -> None:
    pytest.importorskip("zenoh", reason="eclipse-zenoh is not installed (the [distributed] extra)")
    from hatp.transport.zenoh_bus import ZenohBus, ZenohConfig

    endpoint = _endpoint()
    service = PlannerService(Planner(cell, ExactSolver()))
    with (
        ZenohBus(ZenohConfig(listen=(endpoint,))) as central,
        ZenohBus(ZenohConfig(listen=(), connect=(endpoint,))) as peer,
    ):
        if planner_node != "silent":
            handler = service if planner_node == "serving" else _slow(service, 1.5)
            peer.serve(KEYS.planner, handler)
        time.sleep(0.5)  # the peers connect
        result = _run(cell, central, deadline=1.0)
    assert result.reached_goal
    if planner_node == "serving":
        assert set(result.planned_by) == {"planner node"} and not _fallbacks(result)
        assert service.served == result.count(EventKind.PLAN)
    else:
        assert set(result.planned_by) == {"local"}
        assert len(_fallbacks(result)) == len(result.planning_ms)


def test_the_planner_node_process_serves_every_plan_of_a_run_as_hatp_up_starts_it(
    cell: Cell,
) -> None:
    # What `hatp up` does: the planner node as a process on Zenoh, the central node planning
    # through it; the node's "plans served" at its end is the run's plan count.

    pytest.importorskip("zenoh", reason="eclipse-zenoh is not installed (the [distributed] extra)")
    from hatp.transport.heartbeat import wait_for_nodes
    from hatp.transport.zenoh_bus import ZenohBus, ZenohConfig

    endpoint = _endpoint()
    cmd = [sys.executable, "-m", "hatp.cli", "node", "planner", str(cell.path)]
    cmd += ["--connect", endpoint, "--solver", "exact"]
    with ZenohBus(ZenohConfig(listen=(endpoint,))) as bus:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            asyncio.run(wait_for_nodes(bus, KEYS, {"planner"}, 60))
            result = _run(cell, bus, deadline=30.0)
        finally:
            proc.terminate()
            out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    served = re.search(r"planner: (\d+) plans served", out)
    assert served is not None, out
    assert result.reached_goal and len(result.planning_ms) > 1
    assert int(served.group(1)) == len(result.planning_ms) == result.count(EventKind.PLAN)
    assert result.planned_by == ["planner node"] * len(result.planning_ms)


def test_a_planner_node_whose_heartbeats_stopped_is_not_asked_until_they_come_back(
    cell: Cell,
) -> None:
    from hatp.transport.messages import Heartbeat

    planner = Planner(cell, ExactSolver())
    plan = planner.plan()
    asked: list[Message] = []

    def answer(message: Message) -> Message:
        asked.append(message)
        return PlanReply(plan)

    with InProcBus() as bus:
        bus.serve(KEYS.planner, answer)
        service = BusPlanService(bus, KEYS, planner, 5.0, silence=0.2)
        # Never heard: asked all the same (its first heartbeat may be on its way).
        assert service.replan(None) == plan and len(asked) == 1
        bus.publish(KEYS.heartbeat("planner"), Heartbeat("planner", time.monotonic(), 0))
        assert service.replan(None) == plan and len(asked) == 2
        time.sleep(0.3)
        t0 = time.perf_counter()
        with pytest.raises(PlanServiceUnavailable, match=r"silent \(no heartbeat for 0\.\d s\)"):
            service.replan(None)
        # Not asked, no deadline waited out.
        assert len(asked) == 2 and time.perf_counter() - t0 < 1.0
        bus.publish(KEYS.heartbeat("planner"), Heartbeat("planner", time.monotonic(), 1))
        assert service.replan(None) == plan and len(asked) == 3
        service.close()
        time.sleep(0.3)
        # Closed: the watch is off, beats or not.
        assert service.replan(None) == plan and len(asked) == 4
