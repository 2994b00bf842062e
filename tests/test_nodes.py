"""Nodes of a distributed cell: the central node executing on a cell node over the bus, the
planner service, the recogniser and the replayed pose stream, in one loop and as processes."""

from __future__ import annotations

import asyncio
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from hatp.errors import PlanningError
from hatp.execution.clock import run_simulated
from hatp.execution.commands import load_scenario
from hatp.execution.events import EventKind
from hatp.execution.executor import ExecutionRequest, ExecutionStatus
from hatp.execution.runner import RunConfig, run_cell, simulated_cell
from hatp.execution.sim import Faults, SimulatedCell
from hatp.model.actions import ExecutorBinding
from hatp.model.cell import load_cell
from hatp.model.refs import ActionRef, parse_ref
from hatp.nodes.central import run_central
from hatp.nodes.planner import BusPlanService, PlannerService
from hatp.nodes.sim_cell import run_sim_cell
from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.problem import Mode
from hatp.planning.replan import ExecutionSnapshot, Planner, Request
from hatp.planning.solvers.base import SolveOptions
from hatp.planning.solvers.registry import get_solver
from hatp.planning.validate import validate_plan
from hatp.transport.executor import BusExecutor, ExecutorService
from hatp.transport.inproc import InProcBus
from hatp.transport.keys import CellKeys
from hatp.transport.messages import ExecResult
from tests.conftest import EXAMPLES

DRAPING = EXAMPLES / "draping"
SCENARIO = DRAPING / "scenario.yaml"
STREAM = DRAPING / "skeletons" / "synthetic_stream.npz"


def _config(seed: int = 3) -> RunConfig:
    cell = load_cell(DRAPING)
    scenario = load_scenario(SCENARIO, set(cell.gestures))
    return RunConfig(get_solver("auto"), scenario=scenario, seed=seed)


def test_a_cell_node_over_the_bus_gives_the_same_run_as_the_cell_in_process() -> None:
    cell = load_cell(DRAPING)
    config = _config()
    reference = run_cell(cell, config)

    async def main() -> tuple[object, int]:
        bus, keys, stop = InProcBus(), CellKeys("draping"), asyncio.Event()
        node = asyncio.ensure_future(run_sim_cell(cell, simulated_cell(config), bus, keys, stop))
        result = await run_central(cell, config, bus, keys, remote_cell=True, wait_for=["cell"])
        stop.set()
        return result, await node

    result, served = run_simulated(main())
    events = result.events  # type: ignore[attr-defined]
    assert reference.reached_goal and result.reached_goal  # type: ignore[attr-defined]
    # Scripted faults, recoveries and gestures included: the same events at the same times.
    assert [(e.kind, e.task, round(e.time, 6)) for e in events] == [
        (e.kind, e.task, round(e.time, 6)) for e in reference.events
    ]
    assert any(e.kind is EventKind.RECOVERY for e in events)
    assert served == sum(1 for e in events if e.kind is EventKind.STEP) + sum(
        1 for e in events if e.kind is EventKind.FAILURE
    )


def _request(cell: object, primitive: str, mode: Mode, nominal: float) -> ExecutionRequest:
    ref = parse_ref(primitive)
    assert ref is not None
    prim = cell.ground_primitive(ref)  # type: ignore[attr-defined]
    return ExecutionRequest("t", prim, mode, ExecutorBinding("sim"), nominal)


def test_bus_executor_finishes_cancels_and_ignores_other_runs() -> None:
    cell = load_cell(DRAPING)

    async def main() -> list[object]:
        bus, keys = InProcBus(), CellKeys("draping")
        service = ExecutorService(cell, SimulatedCell(Faults(spread=0.0)), bus, keys)
        service.start()
        ex = BusExecutor(bus, keys)
        human = await ex.start(_request(cell, "draping(ply1)", Mode.HUMAN, 100.0))
        robot = await ex.start(_request(cell, "move(ply1, home, table)", Mode.ROBOT, 100.0))
        await asyncio.sleep(1.0)
        assert ex.status(human) is ExecutionStatus.RUNNING
        assert not ex.finish(robot)  # only a human action can be finished by the operator
        assert ex.finish(human)
        finished = await ex.result(human)
        await ex.cancel(robot)
        cancelled = await ex.result(robot)
        # A result of another run with the same handle changes nothing.
        third = await ex.start(_request(cell, "move(ply2, home, table)", Mode.ROBOT, 5.0))
        bus.publish(
            keys.exec_result, ExecResult("another-run", third, "failed", "stale", (), "cell")
        )
        last = await ex.result(third)
        t = asyncio.get_running_loop().time()
        service.close()
        ex.close()
        return [finished, cancelled, last, t]

    finished, cancelled, last, t = run_simulated(main())
    assert finished.status is ExecutionStatus.SUCCEEDED  # type: ignore[attr-defined]
    assert finished.message == "done by operator"  # type: ignore[attr-defined]
    assert cancelled.status is ExecutionStatus.CANCELLED  # type: ignore[attr-defined]
    assert last.status is ExecutionStatus.SUCCEEDED  # type: ignore[attr-defined]
    assert t == pytest.approx(6.0)  # the finished and cancelled actions did not run their 100 s


def test_a_request_the_cell_cannot_ground_fails_and_the_node_goes_on() -> None:
    cell = load_cell(DRAPING)

    async def main() -> list[ExecResult]:
        bus, keys = InProcBus(), CellKeys("draping")
        service = ExecutorService(cell, SimulatedCell(Faults(spread=0.0)), bus, keys)
        service.start()
        got: list[ExecResult] = []
        bus.subscribe(keys.exec_result, lambda _k, m: got.append(m))  # type: ignore[arg-type,misc]
        from hatp.transport.messages import ExecRequest

        bus.publish(keys.exec_request, ExecRequest("r", 1, "t", "fly(ply1)", "robot", "sim", 1.0))
        bus.publish(
            keys.exec_request,
            ExecRequest("r", 2, "t", "move(ply1, home, table)", "robot", "sim", 1.0),
        )
        await asyncio.sleep(5.0)
        service.close()
        return got

    got = run_simulated(main())
    assert [(r.handle, r.status) for r in got] == [(1, "failed"), (2, "succeeded")]
    assert "fly" in got[0].message


def test_planner_service_plans_and_replans_and_says_why_not() -> None:
    cell = load_cell(DRAPING)
    service = PlannerService(Planner(cell, get_solver("exact")))
    with InProcBus() as bus:
        keys = CellKeys("draping")
        bus.serve(keys.planner, service)
        client = BusPlanService(bus, keys, Planner(cell, get_solver("exact")), 5.0)
        first = client.replan(None)
        assert validate_plan(cell, first) == []
        done = tuple(e.task for e in first.tasks[:3])
        # The state after the first three tasks, from the plan's own effects.
        state = cell.init
        for task in done:
            action = cell.ground(parse_ref(task))  # type: ignore[arg-type]
            state = state.apply(action.add, action.delete)
        picture = Request(parse_ref("inspection(ply1)"))  # type: ignore[arg-type]
        snapshot = ExecutionSnapshot(state, done, requested=(picture,), now=100.0)
        again = client.replan(snapshot)
        assert {e.task for e in again.tasks}.isdisjoint(done)
        # It comes first of everything that does not feed it.
        feeds = nx.ancestors(service.planner.dag.graph, "inspection(ply1)")
        start = again.entry("inspection(ply1)").start
        assert all(e.start >= start for e in again.tasks if e.task not in feeds)
        assert all(e.start >= 100.0 for e in again.tasks)
        unknown = ExecutionSnapshot(state, done, requested=(Request(ActionRef("fly", ("ply1",))),))
        with pytest.raises(PlanningError, match="fly"):
            client.replan(unknown)
        # The objective of one request is the request's.
        effort = client.replan(None, SolveOptions(Objective(ObjectiveKind.EFFORT)))
        assert effort.objective.kind.value == "effort" and first.objective.kind.value != "effort"
    assert service.served == 3


def test_retargeting_makes_the_models_layout_from_mediapipe() -> None:
    from hatp.errors import ModelError
    from hatp.recognition.layouts import COCO19, MEDIAPIPE33, NATOPS8
    from hatp.recognition.retarget import retarget, retarget_map

    mapping = retarget_map(MEDIAPIPE33, COCO19)
    rng = np.random.default_rng(0)
    joints = rng.normal(size=(MEDIAPIPE33.num_joints, 3))
    out = retarget(joints, mapping)
    assert out.shape == (COCO19.num_joints, 3)
    shoulders = joints[[MEDIAPIPE33.index("l_shoulder"), MEDIAPIPE33.index("r_shoulder")]]
    np.testing.assert_allclose(out[COCO19.index("neck")], shoulders.mean(axis=0), rtol=1e-6)
    np.testing.assert_allclose(
        out[COCO19.index("l_wrist")], joints[MEDIAPIPE33.index("l_wrist")], rtol=1e-6
    )
    with pytest.raises(ModelError, match="l_hip"):
        retarget_map(NATOPS8, COCO19)


torch_missing = pytest.mark.skipif(
    __import__("importlib").util.find_spec("torch") is None,
    reason="torch is not installed (the [recognition] extra)",
)


@torch_missing
def test_recogniser_node_finds_the_recorded_streams_gestures() -> None:
    from hatp.nodes.recogniser import RecogniserNode
    from hatp.nodes.replay import frame_message
    from hatp.recognition.model import DRAPING_MODEL, GestureModel
    from hatp.recognition.stream import StreamingRecogniser, load_recording

    model = GestureModel.load(DRAPING_MODEL)
    recording = load_recording(STREAM)
    offline = [e.label for e in StreamingRecogniser(model).run(recording.frames())]
    with InProcBus() as bus:
        keys = CellKeys("draping")
        node = RecogniserNode(model, bus, keys)
        heard: list[str] = []
        bus.subscribe(keys.gesture, lambda _k, m: heard.append(m.label))  # type: ignore[attr-defined]
        bus.subscribe(keys.skeleton(), node.on_frame)
        for k in range(len(recording.times)):
            bus.publish(keys.skeleton("cam0"), frame_message(recording, k, "cam0"))
    assert offline and heard == offline
    assert node.frames == len(recording.times)


@torch_missing
def test_recogniser_node_says_once_why_a_sparse_stream_gives_nothing(
    caplog: pytest.LogCaptureFixture,
) -> None:
    from hatp.nodes.recogniser import RecogniserNode
    from hatp.recognition.model import DRAPING_MODEL, GestureModel
    from hatp.recognition.stream import StreamConfig, load_recording

    model = GestureModel.load(DRAPING_MODEL)
    recording = load_recording(STREAM)
    with InProcBus() as bus:
        node = RecogniserNode(model, bus, CellKeys("draping"), StreamConfig(max_gap_s=0.1))
        for t, joints in list(recording.frames())[::5]:  # 6 fps: gaps of 0.17 s
            node.take("cam0", t, recording.layout, joints, "cam0")
    said = [r.getMessage() for r in caplog.records if "no gesture can be recognised" in r.message]
    assert len(said) == 1 and "raise --max-gap" in said[0]
    assert node.gestures == []


@torch_missing
def test_recogniser_node_refuses_a_model_without_a_window_before_it_starts(
    tmp_path: Path,
) -> None:
    from rich.console import Console

    from hatp.cli.nodes import RecogniserOptions, run_recogniser_node
    from hatp.cli.recognition import StreamOptions
    from hatp.errors import ModelError
    from hatp.recognition.model import DRAPING_MODEL, GestureModel

    shipped = GestureModel.load(DRAPING_MODEL)
    path = tmp_path / "windowless.pt"
    GestureModel(shipped.net, shipped.layout, shipped.class_names, shipped.preprocess).save(path)
    with pytest.raises(ModelError, match="--window SECONDS"):
        run_recogniser_node(Console(), DRAPING, RecogniserOptions(model=path))
    with pytest.raises(ModelError, match="min_coverage"):
        options = RecogniserOptions(model=path, stream=StreamOptions(window=2.0, min_coverage=3))
        run_recogniser_node(Console(), DRAPING, options)


def test_up_refuses_a_missing_pose_environment(tmp_path: Path) -> None:
    from rich.console import Console

    from hatp.cli.nodes import PoseOptions, run_pose
    from hatp.errors import ModelError

    with pytest.raises(ModelError, match="make pose-env"):
        import os

        cwd = os.getcwd()
        os.chdir(tmp_path)
        try:
            run_pose(Console(), DRAPING, PoseOptions(source="video.mp4"))
        finally:
            os.chdir(cwd)


def test_transport_bench_sees_every_gesture_replan_in_process() -> None:
    from hatp.bench.transport import inprocess

    r = inprocess(load_cell(DRAPING), "greedy", 5, 50)
    # Every press caused a replan, and the round trip holds the node's planning time.
    assert r["missed"] == 0 and r["latency_ms"]["n"] == 5
    assert r["latency_ms"]["min"] >= r["planning_ms"]["min"] > 0
    assert r["messages_per_s"] > 0


def test_transport_bench_times_both_plan_paths_to_the_same_plan() -> None:
    from hatp.bench.transport import plan_paths, replan_snapshot

    cell = load_cell(DRAPING)
    paths = plan_paths(cell, "greedy", 3, zenoh=False)
    assert set(paths) == {"local", "planner node, in-process bus"}
    assert all(p["n"] == 3 and p["min"] > 0 for p in paths.values())
    # What is timed is a replan with work left and a request first.
    snapshot = replan_snapshot(cell, Planner(cell, get_solver("greedy")))
    assert snapshot.done and snapshot.requested and snapshot.now > 0


@pytest.mark.parametrize("starter", ["plan", "event"])
def test_a_replay_waiting_for_the_run_listens_before_its_first_heartbeat(starter: str) -> None:
    # `hatp up` starts the central node's run once the pose node has beaten: the first plan
    # (or, were it lost, any later event of the run) must then reach the replay, which plays.
    from hatp.nodes.replay import replay
    from hatp.recognition.stream import load_recording
    from hatp.transport.messages import JournalEvent, PlanEntry, PlanMessage, SkeletonFrame

    recording = load_recording(STREAM)
    keys = CellKeys("draping")

    async def main() -> tuple[int, int]:
        frames: list[SkeletonFrame] = []
        with InProcBus() as bus:
            stop = asyncio.Event()
            beaten = asyncio.Event()
            bus.subscribe(keys.heartbeat("pose"), lambda _k, _m: beaten.set())
            bus.subscribe(keys.skeleton(), lambda _k, m: frames.append(m))  # type: ignore[arg-type]
            node = asyncio.ensure_future(
                replay(recording, bus, keys, stop, speed=1000.0, after_plan=True, period=0.05)
            )
            await asyncio.wait_for(beaten.wait(), 5)
            await asyncio.sleep(0.1)
            assert frames == []  # nothing before the run
            if starter == "plan":
                entry = PlanEntry("transport(ply1)", "robot", 0.0, 4.0)
                bus.publish(
                    keys.plan, PlanMessage(0.0, False, "first plan", 1.0, "optimal", 3.0, (entry,))
                )
            else:
                bus.publish(keys.event, JournalEvent(1, 0.2, "dispatch", "transport(ply1)"))
            while len(frames) < len(recording.times):
                await asyncio.sleep(0.05)
            stop.set()
            sent = await asyncio.wait_for(node, 5)
        return sent, len(frames)

    sent, got = asyncio.run(main())
    assert sent == got == len(recording.times)
