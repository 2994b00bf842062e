"""The ROS 2 bindings file without ROS: the loader's errors (file, line, field), templates and the
safe expressions of success rules."""

from __future__ import annotations

from pathlib import Path

import pytest

from hatp.errors import ModelError
from hatp.model.bindings import Expr, load_bindings, placeholders, primitive_ids, render
from hatp.model.cell import load_cell
from hatp.planning.problem import Mode

from .conftest import EXAMPLES, edit


def test_the_example_binds_the_robots_primitives_and_leaves_the_operator_to_the_fallback() -> None:
    cell = load_cell(EXAMPLES / "draping")
    b = load_bindings(EXAMPLES / "draping" / "ros2.yaml", cell)
    assert sorted(b.bindings) == ["camera", "gripper", "inspection", "motion", "vision"]
    assert b.lookup("move", "motion", Mode.ROBOT) is b.bindings["motion"]
    assert b.lookup("move", "motion", Mode.BOTH) is b.bindings["motion"]
    assert b.lookup("move", "motion", Mode.HUMAN) is None
    assert b.lookup("draping", "operator", Mode.HUMAN) is None
    assert b.binds(cell, "gripper-activation") and not b.binds(cell, "record-note")
    assert b.liveness is not None and b.liveness.deadline == 0.5
    assert b.bindings["gripper"].kind == "service"
    assert b.bindings["motion"].message is not None
    assert b.bindings["motion"].message.text(2) == "grasp failed"
    assert b.bindings["motion"].message.text(9) == "code 9"
    # One number per ground primitive, the same wherever the cell is read.
    ids = primitive_ids(cell)
    assert ids == primitive_ids(load_cell(EXAMPLES / "draping"))
    assert sorted(ids.values()) == list(range(1, len(ids) + 1))
    assert "move(ply1, home, table)" in ids


def test_templates_keep_a_lone_placeholders_type_and_format_the_rest() -> None:
    values = {"?p": "ply1", "nominal": 7.0, "primitive_id": 3}
    goal = {"a": {"id": "{primitive_id}", "t": "{nominal}"}, "text": "ply {?p} {{x}}", "n": 2}
    assert render(goal, values.__getitem__) == {
        "a": {"id": 3, "t": 7.0},
        "text": "ply ply1 {x}",
        "n": 2,
    }
    assert placeholders("{a} and {?b}") == ["a", "?b"]
    with pytest.raises(ValueError, match="lone or empty brace"):
        placeholders("oops {")


def test_expressions_read_fields_and_refuse_everything_else() -> None:
    fields = {"error_code.val": 1, "ok": True, "name": "x"}
    rule = Expr.parse(
        "error_code.val == 1 and ok and name in ('x', 'y') and not -error_code.val > 0"
    )
    assert rule.fields == ("error_code.val", "ok", "name")
    assert rule.evaluate(fields.__getitem__) is True
    assert Expr.parse("ok == false").evaluate(fields.__getitem__) is False
    for bad in (
        "__import__('os').system('true')",
        "ok.__class__",
        "f(1)",
        "a[0]",
        "lambda: 1",
        "1 +",
        "a + b",
    ):
        with pytest.raises(ValueError):
            Expr.parse(bad)


def test_loader_errors_name_file_line_and_field(draping_copy: Path) -> None:
    path = draping_copy / "ros2.yaml"
    edit(path, "  motion:  ", "  motoin:  ")
    edit(
        path,
        "action: test_msgs/action/NestedMessage\n    name: /fake_robot/vision",
        "action: NestedMessage\n    name: /fake_robot/vision",
    )
    edit(path, "timeout: 200", "timeout: -1")
    edit(path, "success: bool_value", "success: __import__('os')")
    edit(path, 'request: {string_value: "{primitive}"', 'request: {string_value: "{?q}"')
    edit(path, 'delete: ["gripped({data})"]', 'delete: ["held({data})"]')
    edit(path, "deadline: 0.5", "deadline: soon")
    with pytest.raises(ModelError) as err:
        load_bindings(path, load_cell(draping_copy))
    text = "\n".join(str(i) for i in err.value.issues)
    where = f"{path}:"
    for expected in (
        f"{where}19: bindings.motoin: 'motoin' is neither a primitive nor an executor binding",
        f"{where}30: bindings.vision.action: action: expected 'package/action/Type'",
        "bindings.inspection.timeout: must be above 0 seconds, got -1",
        "bindings.gripper.success: \"__import__('os')\": Call not allowed",
        "bindings.gripper.request: placeholder {?q} is neither a parameter of gripper-activation",
        "sensors[2].delete[0]: unknown predicate 'held'",
        "liveness.deadline: expected seconds (a number), got 'soon'",
    ):
        assert expected in text, text


def test_a_file_without_bindings_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "ros2.yaml"
    path.write_text("sensors: []\n")
    with pytest.raises(ModelError, match=r"ros2.yaml:1: bindings: expected a mapping"):
        load_bindings(path, load_cell(EXAMPLES / "draping"))
