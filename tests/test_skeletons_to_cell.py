"""The stream -> command path: gestures recognised in a recorded skeleton stream drive the
central node through gestures.yaml."""

from __future__ import annotations

import pytest

from hatp.execution.events import EventKind
from hatp.execution.runner import RunConfig, run_cell
from hatp.model.cell import load_cell
from hatp.planning.solvers.exact import ExactSolver
from tests.conftest import EXAMPLES

STREAM = EXAMPLES / "draping" / "skeletons" / "synthetic_stream.npz"


def test_recorded_stream_drives_the_cell() -> None:
    pytest.importorskip("torch", reason="gesture recognition needs the [recognition] extra")
    from hatp.cli.run import gestures_from_skeletons
    from hatp.recognition.stream import load_recording

    cell = load_cell(EXAMPLES / "draping")
    gestures = gestures_from_skeletons(STREAM, None, set(cell.gestures))
    script = [name for name, _, _ in load_recording(STREAM).segments if name in cell.gestures]
    assert [label for _, label in gestures] == script
    result = run_cell(cell, RunConfig(ExactSolver(), gestures=gestures))
    assert result.reached_goal and result.unmet_dispatches == 0
    commands = [e for e in result.events if e.kind is EventKind.COMMAND]
    assert [e.data["gesture"] for e in commands] == script
    # Each command arrives when the recogniser fired, and requests are planned first.
    for (t, _), e in zip(gestures, commands, strict=True):
        assert e.time == pytest.approx(t)
    requested = [
        e.task for e in commands if e.data.get("command") == "request" and "ignored" not in e.data
    ]
    assert len(requested) == 3
    done = {e.task for e in result.events if e.kind is EventKind.TASK_DONE}
    for task in requested:
        plan = next(
            e for e in result.events if e.kind is EventKind.PLAN and e.data["reason"].endswith(task)
        )
        rows = {name: (start, end) for name, _, start, end in plan.data["tasks"]}
        start = rows[task][0]
        # Nothing starts before it but what it needs, which ends before it starts.
        assert all(s >= start - 1e-9 or e <= start + 1e-9 for s, e in rows.values())
        assert task in done
