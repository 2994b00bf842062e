"""Command binding: a gesture's action gets its object from the current human task, the last
task done, or the next task of the plan it can be done on once the running tasks end."""

from __future__ import annotations

import pytest

from hatp.execution.binding import BindingContext, after_running, bind, bind_to
from hatp.model.cell import Cell, load_cell
from hatp.model.gestures import Binding
from hatp.model.refs import ActionRef
from tests.conftest import EXAMPLES


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell(EXAMPLES / "draping")


def _ctx(cell: Cell, **kw: object) -> BindingContext:
    base: dict[str, object] = {
        "state": cell.init,
        "running": (),
        "human_running": (),
        "last_human": None,
        "done": (),
        "planned": (),
    }
    return BindingContext(**(base | kw))  # type: ignore[arg-type]


def test_current_is_the_running_human_task_else_the_last_one_else_the_latest_done(
    cell: Cell,
) -> None:
    running = _ctx(
        cell,
        running=("draping(ply2)",),
        human_running=("draping(ply2)",),
        last_human="draping(ply1)",
        done=("transport(ply3)",),
    )
    assert bind(cell, "inspection", Binding.CURRENT, running) == ActionRef("inspection", ("ply2",))
    idle = _ctx(cell, last_human="draping(ply1)", done=("transport(ply3)",))
    assert bind(cell, "inspection", Binding.CURRENT, idle) == ActionRef("inspection", ("ply1",))
    nobody = _ctx(cell, done=("transport(ply3)", "transport(ply4)"))
    assert bind(cell, "inspection", Binding.CURRENT, nobody) == ActionRef("inspection", ("ply4",))


def test_last_is_the_latest_task_done_and_nothing_done_binds_nothing(cell: Cell) -> None:
    done = _ctx(cell, done=("draping(ply1)", "inspection(ply2)"))
    assert bind(cell, "take-picture", Binding.LAST, done) == ActionRef("take-picture", ("ply2",))
    assert bind(cell, "take-picture", Binding.LAST, _ctx(cell)) is None


def test_next_skips_the_ply_the_running_transport_carries_away(cell: Cell) -> None:
    ctx = _ctx(
        cell,
        running=("transport(ply1)",),
        planned=("transport(ply1)", "transport(ply2)", "draping(ply1)"),
    )
    # transport(ply1) is running: binding its ply again would name a ply leaving the table.
    ref = bind(cell, "transport", Binding.NEXT, ctx)
    assert ref == ActionRef("transport", ("ply2",))
    after = after_running(cell, cell.init, ["transport(ply1)"])
    assert after != cell.init


def test_parameters_are_taken_by_type_from_the_task_arguments(cell: Cell) -> None:
    params = cell.library.parameters("inspection")
    assert bind_to(cell, "inspection", params, "draping(ply3)") == ActionRef(
        "inspection", ("ply3",)
    )
    assert bind_to(cell, "inspection", params, "not a task") is None
