"""Recovery: which behaviours a step gets and in which order, when one can run, where a failed
task starts again, how a failed task is planned again, and a task's steps run with them on the
central node and a simulated cell."""

from __future__ import annotations

import pytest

from hatp.execution.central import CentralNode
from hatp.execution.clock import run_simulated
from hatp.execution.dispatch import Active, Outcome
from hatp.execution.events import EventKind
from hatp.execution.recovery import Retries, applicable, recoveries, restart_point, run_task
from hatp.execution.sim import Faults, ScriptedFault, SimulatedCell
from hatp.model.cell import Cell, load_cell
from hatp.planning.problem import Mode
from hatp.planning.replan import Failure, Planner
from hatp.planning.solvers.exact import ExactSolver
from tests.conftest import EXAMPLES

TRANSPORT = "transport(ply1)"


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell(EXAMPLES / "draping")


def _names(cell: Cell, k: int) -> list[str]:
    return [r.name for r, _ in recoveries(cell, cell.tasks[TRANSPORT].action, k)]


def test_a_step_gets_the_composites_recoveries_then_its_own(cell: Cell) -> None:
    # Step 1 is the detection: no composite recovery before it, its own rescan and postpone.
    assert _names(cell, 1) == ["rescan-from-second-pose", "next-ply"]
    # Step 3, the carry after the grasp: the composite's regrasp first.
    assert _names(cell, 3)[0] == "regrasp"
    _, binding = recoveries(cell, cell.tasks[TRANSPORT].action, 3)[0]
    assert binding == {"?p": "ply1"}


def test_a_recovery_runs_only_when_its_steps_can_run_in_order(cell: Cell) -> None:
    rec, binding = recoveries(cell, cell.tasks[TRANSPORT].action, 3)[0]
    # In the initial state the carrier is not at the table: its regrasp cannot run.
    assert applicable(cell, cell.init, rec, binding) is None
    action = cell.tasks[TRANSPORT].action
    state = cell.init
    for prim in action.steps[:3]:
        state = state.apply(prim.add, prim.delete)
    # Gripped, the ply cannot be detected on the table: not applicable either.
    assert applicable(cell, state, rec, binding) is None
    # Slipped back onto the table: the regrasp runs.
    state = state.apply({("ply-at", "ply1", "table")}, {("gripped", "ply1")})
    steps = applicable(cell, state, rec, binding)
    assert steps is not None and [s.action for s in steps] == [
        "gripper-reset",
        "piece-detection",
        "gripper-activation",
    ]


def test_a_failed_task_restarts_from_the_latest_step_it_can_run_from(cell: Cell) -> None:
    action = cell.tasks[TRANSPORT].action
    state = cell.init
    for prim in action.steps[:2]:
        state = state.apply(prim.add, prim.delete)
    # Failed at the grasp (step 2) with the detection still holding: start at the grasp.
    assert restart_point(cell, state, TRANSPORT, 2) == 2
    # Back in the initial state nothing done counts: from the start.
    assert restart_point(cell, cell.init, TRANSPORT, 2) == 0


def test_retries_change_agent_when_another_can_and_give_up_after_the_limit(cell: Cell) -> None:
    retries = Retries(cell, max_retries=2)
    assert retries.failed(TRANSPORT, Mode.ROBOT, postpone=False) == Failure(TRANSPORT, Mode.ROBOT)
    assert retries.failed(TRANSPORT, Mode.ROBOT, postpone=True) == Failure(TRANSPORT, None, True)
    only_human = next(n for n, t in cell.tasks.items() if t.modes == (Mode.HUMAN,))
    assert retries.failed(only_human, Mode.HUMAN, postpone=False) == Failure(only_human)
    assert retries.failed(only_human, Mode.HUMAN, postpone=False) == Failure(only_human)
    assert retries.failed(only_human, Mode.HUMAN, postpone=False) is None


def test_alternating_agents_use_up_one_retry_budget(cell: Cell) -> None:
    # Robot and joint transport take turns on a failing grasp: every try counts.
    retries = Retries(cell, max_retries=3)
    tries = [Mode.ROBOT, Mode.BOTH, Mode.ROBOT, Mode.BOTH]
    got = [retries.failed(TRANSPORT, mode, postpone=False) for mode in tries]
    assert got[:3] == [Failure(TRANSPORT, m) for m in tries[:3]]
    assert got[3] is None
    assert retries.exhausted(TRANSPORT) == (
        f"{TRANSPORT} failed 4 times (robot, both, robot, both): retry budget of 3 per task used up"
    )
    with pytest.raises(ValueError, match="max_retries"):
        Retries(cell, max_retries=-1)


def _run_transport(cell: Cell, faults: Faults) -> tuple[Outcome, int, list[EventKind]]:
    node = CentralNode(cell, Planner(cell, ExactSolver()), SimulatedCell(faults))

    async def main() -> tuple[Outcome, int, bool]:
        return await run_task(cell, node, Active(TRANSPORT, Mode.ROBOT, 0.0, 30.0, 0))

    outcome, steps, _ = run_simulated(main())
    return outcome, steps, [e.kind for e in node.events]


def test_a_failed_detection_is_rescanned_and_the_task_ends(cell: Cell) -> None:
    once = Faults(spread=0.0, scripted=(ScriptedFault("piece-detection(ply1, cam-top)", 1),))
    outcome, steps, kinds = _run_transport(cell, once)
    assert outcome is Outcome.DONE and steps == len(cell.tasks[TRANSPORT].action.steps)
    assert kinds.index(EventKind.FAILURE) < kinds.index(EventKind.RECOVERY)


def test_a_grasp_that_fails_past_its_recoveries_fails_the_task_at_that_step(cell: Cell) -> None:
    always = Faults(spread=0.0, scripted=(ScriptedFault("gripper-activation(ply1)", 5),))
    outcome, steps, kinds = _run_transport(cell, always)
    assert outcome is Outcome.FAILED and steps == 2
    assert EventKind.RECOVERY in kinds and EventKind.TASK_DONE not in kinds
