"""The action model: both cells load; every user error kind gives its message."""

from __future__ import annotations

from pathlib import Path

import pytest

from hatp.errors import ModelError
from hatp.model.cell import load_cell
from hatp.model.conditions import Lit
from hatp.planning.problem import Mode
from tests.conftest import EXAMPLES, edit


def test_draping_cell_loads_with_derived_composite_semantics() -> None:
    cell = load_cell(EXAMPLES / "draping")
    assert len(cell.tasks) == 20
    transport = cell.tasks["transport(ply1)"].action
    assert transport.composite and [s.action for s in transport.steps] == [
        "move",
        "piece-detection",
        "gripper-activation",
        "carry",
        "gripper-deactivation",
    ]
    # Regression through the steps: detection provides `detected`, so the composite does not
    # need it; the net effect moves the ply and forgets the intermediate carrier position.
    assert ("detected", "ply1") not in {lit.atom for lit in _lits(transport.pre)}
    assert ("ply-at", "ply1", "mould") in transport.add
    assert ("ply-at", "ply1", "table") in transport.delete
    assert ("carrier-at", "ply1", "table") not in transport.add
    # Composite costs are sums over steps; the process override removes robot-only transport.
    steps_robot = sum(
        cell.library.primitives[s.action].costs[Mode.ROBOT].duration for s in transport.steps
    )
    assert cell.tasks["transport(ply1)"].costs[Mode.ROBOT].duration == pytest.approx(steps_robot)
    assert set(cell.tasks["transport(ply5)"].modes) == {Mode.HUMAN, Mode.BOTH}
    assert cell.gestures["DrapeNext"].kind.value == "done"


def _lits(cond: object) -> list[Lit]:
    from hatp.model.conditions import literals

    return list(literals(cond))  # type: ignore[arg-type]


def test_kitting_cell_loads_with_disjunction_and_subtypes() -> None:
    cell = load_cell(EXAMPLES / "kitting")
    assert "fit-cover(lid, base, tray1)" in cell.tasks
    # `screw` is a subtype of `part`: pick-place(?p - part) accepts a screw.
    assert cell.objects["s1"] == "screw"
    assert cell.domain.is_subtype("screw", "part")


def _messages(cell_dir: Path) -> list[str]:
    with pytest.raises(ModelError) as exc:
        load_cell(cell_dir)
    return [str(i) for i in exc.value.issues]


def test_yaml_syntax_error_names_file_and_line(draping_copy: Path) -> None:
    edit(draping_copy / "actions.yaml", "  move:\n", "  move: [\n")
    (msg,) = _messages(draping_copy)
    assert "actions.yaml:" in msg and "YAML syntax" in msg


def test_pddl_syntax_error_names_line(draping_copy: Path) -> None:
    edit(draping_copy / "domain.pddl", "(:action draping", "(:action")
    (msg,) = _messages(draping_copy)
    assert "domain.pddl:" in msg and "PDDL syntax" in msg


def test_refused_requirement_is_named(draping_copy: Path) -> None:
    edit(draping_copy / "domain.pddl", ":equality)", ":equality :conditional-effects)")
    msgs = _messages(draping_copy)
    assert any(":conditional-effects is not supported" in m for m in msgs)


def test_unknown_predicate_in_domain(draping_copy: Path) -> None:
    edit(draping_copy / "domain.pddl", ":effect (draped ?p))", ":effect (drapped ?p))")
    msgs = _messages(draping_copy)
    assert any("unknown predicate 'drapped'" in m and "action draping" in m for m in msgs)


def test_unknown_action_in_process(draping_copy: Path) -> None:
    edit(draping_copy / "process.yaml", '"annotation(?p)"]', '"annotate(?p)"]')
    msgs = _messages(draping_copy)
    assert any("unknown action 'annotate'" in m and "process.yaml" in m for m in msgs)


def test_unknown_object_and_wrong_type(draping_copy: Path) -> None:
    edit(
        draping_copy / "process.yaml",
        "init:\n",
        "init:\n  - draped(ply9)\n  - ply-at(cam-top, table)\n",
    )
    msgs = _messages(draping_copy)
    assert any("unknown object 'ply9'" in m for m in msgs)
    assert any("cam-top has type campose, expected ply" in m for m in msgs)


def test_wrong_arity_in_composite_step(draping_copy: Path) -> None:
    edit(
        draping_copy / "actions.yaml",
        "- gripper-activation(?p)\n",
        "- gripper-activation(?p, table)\n",
    )
    msgs = _messages(draping_copy)
    assert any(
        "gripper-activation takes 1 arguments, got 2" in m and "actions.yaml:" in m for m in msgs
    )


@pytest.mark.parametrize("bad", ["-5.0", ".nan"])
def test_negative_or_nan_duration(draping_copy: Path, bad: str) -> None:
    edit(draping_copy / "actions.yaml", "duration: {human: 90.0}", f"duration: {{human: {bad}}}")
    msgs = _messages(draping_copy)
    assert any("primitives.draping.duration.human" in m for m in msgs)


def test_precedence_cycle_names_the_tasks(draping_copy: Path) -> None:
    edit(
        draping_copy / "process.yaml",
        "precedence:\n",
        "precedence:\n  - [transport(ply3), inspection(ply1)]\n",
    )
    msgs = _messages(draping_copy)
    (cycle,) = [m for m in msgs if "precedence cycle" in m]
    assert "transport(ply3)" in cycle and "inspection(ply1)" in cycle


def test_unreachable_goal_names_the_fact(draping_copy: Path) -> None:
    edit(
        draping_copy / "process.yaml",
        'atoms: ["draped(?p)",',
        'atoms: ["pictured(?p)", "draped(?p)",',
    )
    msgs = _messages(draping_copy)
    line = _line_of(draping_copy / "process.yaml", '"pictured(?p)"')
    (msg,) = msgs  # one for the goal entry, listing its atoms, at its line
    assert "goal cannot be reached" in msg and f"process.yaml:{line}: goal:" in msg
    assert all(f"pictured(ply{k})" in msg for k in range(1, 6))


def test_duplicate_task_and_object(draping_copy: Path) -> None:
    edit(draping_copy / "process.yaml", "ply: [ply1, ply2,", "ply: [ply1, ply1, ply2,")
    msgs = _messages(draping_copy)
    assert any("duplicate object 'ply1'" in m for m in msgs)


def test_composite_steps_out_of_order_name_step_and_fact(draping_copy: Path) -> None:
    edit(
        draping_copy / "actions.yaml",
        "      - carry(?p, table, mould)\n      - gripper-deactivation(?p)\n",
        "      - gripper-deactivation(?p)\n      - carry(?p, table, mould)\n",
    )
    msgs = _messages(draping_copy)
    # Two per ply the composite is grounded on: the release needs the carrier at the mould,
    # which only the later carry provides; the carry needs the grip the release deleted.
    assert len(msgs) == 10, msgs
    assert "step 4 (gripper-deactivation(ply1))" in msgs[0]
    assert "carrier-at(ply1, mould)" in msgs[0] and "actions.yaml:" in msgs[0]
    assert "only a later step (carry(ply1, table, mould))" in msgs[0]
    assert "step 5 (carry(ply1, table, mould)) needs gripped(ply1)" in msgs[1]


def test_every_error_is_reported_not_only_the_first(draping_copy: Path) -> None:
    edit(draping_copy / "actions.yaml", "duration: {human: 90.0}", "duration: {human: -1}")
    edit(
        draping_copy / "actions.yaml",
        "agents: [human]\n    duration: {human: 15.0}",
        "agents: [droid]\n    duration: {human: 15.0}",
    )
    msgs = _messages(draping_copy)
    assert len(msgs) >= 2
    assert any("unknown agent 'droid'" in m for m in msgs)


def test_unknown_gesture_action(draping_copy: Path) -> None:
    edit(draping_copy / "gestures.yaml", "action: take-picture", "action: take-selfie")
    msgs = _messages(draping_copy)
    assert any("gestures.yaml" in m and "unknown action 'take-selfie'" in m for m in msgs)


def test_unknown_type_and_bad_spread(draping_copy: Path) -> None:
    edit(draping_copy / "process.yaml", "  ply: [ply1,", "  sheet: [ply0]\n  ply: [ply1,")
    edit(draping_copy / "actions.yaml", "spread: 0.25", "spread: -0.25")
    msgs = _messages(draping_copy)
    assert any("primitives.draping.spread" in m and "must not be negative" in m for m in msgs)
    with pytest.raises(ModelError) as exc:
        edit(draping_copy / "actions.yaml", "spread: -0.25", "spread: 0.25")
        load_cell(draping_copy)
    assert any("unknown type 'sheet'" in str(i) for i in exc.value.issues)


def _line_of(path: Path, text: str) -> int:
    """1-based line of the first line of ``path`` that contains ``text``."""
    return next(k for k, ln in enumerate(path.read_text().splitlines(), 1) if text in ln)


def test_errors_in_every_file_come_in_one_round(draping_copy: Path) -> None:
    # An agent typo in actions.yaml used to stop the load there, hiding the rest.
    edit(
        draping_copy / "actions.yaml",
        "agents: [human]\n    duration: {human: 15.0}",
        "agents: [humna]\n    duration: {human: 15.0}",
    )
    edit(
        draping_copy / "process.yaml",
        "precedence:\n",
        "precedence:\n  - [inspection(ply1), transprt(ply5)]\n",
    )
    edit(draping_copy / "gestures.yaml", "action: take-picture", "action: take-selfie")
    msgs = _messages(draping_copy)
    assert len(msgs) == 3, msgs  # one per mistake: no echo of the typo in its composite
    assert "actions.yaml" in msgs[0] and "unknown agent 'humna'" in msgs[0]
    assert "gestures.yaml" in msgs[1] and "unknown action 'take-selfie'" in msgs[1]
    assert "process.yaml" in msgs[2] and "unknown task 'transprt(ply5)'" in msgs[2]


def test_a_domain_that_does_not_parse_does_not_hide_the_process(draping_copy: Path) -> None:
    edit(draping_copy / "domain.pddl", "(:action draping", "(:action")
    edit(
        draping_copy / "process.yaml",
        "  - [inspection(ply2), transport(ply4)]\n",
        "  - [inspection(ply2)]\n",
    )
    msgs = _messages(draping_copy)
    assert len(msgs) == 2, msgs
    assert "domain.pddl:" in msgs[0] and "PDDL syntax" in msgs[0]
    line = _line_of(draping_copy / "process.yaml", "[inspection(ply2)]")
    assert f"process.yaml:{line}: precedence[" in msgs[1]


def test_an_override_error_is_reported_at_the_override(draping_copy: Path) -> None:
    process = draping_copy / "process.yaml"
    edit(
        process,
        "overrides:\n",
        "overrides:\n  - {task: inspection(ply2), agents: [both]}\n"
        "  - task: draping(ply3)\n    duration: {robot: 30.0}\n",
    )
    msgs = _messages(draping_copy)
    agents = _line_of(process, "{task: inspection(ply2), agents: [both]}")
    duration = _line_of(process, "duration: {robot: 30.0}")
    assert len(msgs) == 2, msgs
    assert msgs[0].startswith(f"{process}:{agents}: tasks.inspection(ply2).agents: ")
    assert "agent 'both' cannot do inspection" in msgs[0]
    assert msgs[1].startswith(f"{process}:{duration}: tasks.draping(ply3).duration: ")


def test_the_same_unknown_task_is_reported_once_per_place(draping_copy: Path) -> None:
    process = draping_copy / "process.yaml"
    edit(
        process,
        "precedence:\n",
        "precedence:\n  - {before: [inspection(ply1), inspection(ply2), inspection(ply3),"
        " inspection(ply4)], after: [transprt(ply5)]}\n  - [transprt(ply5), annotation(ply5)]\n",
    )
    edit(
        process,
        "  human:\n",
        '  robot:\n    - {from: start, to: "transprt(ply5)", effort: 1.0}\n  human:\n',
    )
    edit(process, "overrides:\n", "overrides:\n  - {task: transprt(ply5), agents: [human]}\n")
    msgs = _messages(draping_copy)
    assert len(msgs) == len(set(msgs)) == 4, msgs
    assert all("'transprt(ply5)'" in m for m in msgs)
    lines = sorted(int(m.split(":")[1]) for m in msgs)
    assert lines == sorted(
        _line_of(process, text)
        for text in (
            "{task: transprt(ply5)",
            "after: [transprt(ply5)]",
            "[transprt(ply5), annotation(ply5)]",
            'to: "transprt(ply5)"',
        )
    )


def test_an_error_in_a_domain_action_does_not_hide_the_other_files(draping_copy: Path) -> None:
    edit(draping_copy / "domain.pddl", ":effect (draped ?p))", ":effect (drapped ?p))")
    edit(
        draping_copy / "process.yaml",
        "  - [inspection(ply2), transport(ply4)]\n",
        "  - [inspection(ply2), transport(ply9)]\n",
    )
    msgs = _messages(draping_copy)
    # the domain's error, then the process's; the draping tasks are not grounded on the
    # broken schema (which would only repeat it)
    assert len(msgs) == 2, msgs
    assert "domain.pddl:" in msgs[0] and "unknown predicate 'drapped'" in msgs[0]
    assert "process.yaml:" in msgs[1] and "unknown task 'transport(ply9)'" in msgs[1]
