"""Skeleton layouts: built-ins are consistent, YAML layouts load, bad YAML names file and field."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hatp.errors import ModelError
from hatp.recognition.graph import centre_distance, spatial_partition
from hatp.recognition.layouts import BUILTIN_LAYOUTS, get_layout, load_layout_yaml

GOOD_YAML = """\
name: tiny
joints: [pelvis, neck, head, l_hand, r_hand]
bones: [[pelvis, neck], [neck, head], [neck, l_hand], [neck, r_hand]]
centre: pelvis
lateral: [r_hand, l_hand]
"""


@pytest.mark.parametrize("name", sorted(BUILTIN_LAYOUTS))
def test_builtin_layout_is_a_connected_graph_around_its_centre(name: str) -> None:
    layout = BUILTIN_LAYOUTS[name]
    v = layout.num_joints
    assert len(set(layout.joints)) == v
    assert all(0 <= a < v and 0 <= b < v and a != b for a, b in layout.bones)
    assert layout.centre and all(0 <= c < v for c in layout.centre)
    # every joint reaches the centre, and the parent tree walks back to it
    assert (centre_distance(layout) >= 0).all()
    parents = layout.parents()
    for j in range(v):
        seen = 0
        while j not in layout.centre:
            j = parents[j]
            seen += 1
            assert seen <= v


def test_builtin_layouts_have_the_documented_sizes() -> None:
    sizes = {name: lay.num_joints for name, lay in BUILTIN_LAYOUTS.items()}
    assert sizes == {
        "coco19": 19,
        "kinect_v1": 20,
        "natops8": 8,
        "mediapipe33": 33,
        "k4abt32": 32,
    }
    coco = BUILTIN_LAYOUTS["coco19"]
    # CMU Panoptic order starts neck, nose, pelvis; the pelvis is the centre
    assert coco.joints[:3] == ("neck", "nose", "pelvis")
    assert coco.centre == (coco.index("pelvis"),)


def test_partitions_split_each_neighbourhood_into_root_closer_farther() -> None:
    layout = BUILTIN_LAYOUTS["coco19"]
    parts = spatial_partition(layout)
    assert parts.shape == (3, 19, 19)
    # each row of the summed partitions is a normalised neighbourhood
    np.testing.assert_allclose(parts.sum(axis=(0, 2)), 1.0, rtol=1e-6)
    elbow, wrist, shoulder = (layout.index(j) for j in ("r_elbow", "r_wrist", "r_shoulder"))
    assert parts[0, elbow, elbow] > 0  # root
    assert parts[1, elbow, shoulder] > 0  # shoulder is closer to the pelvis
    assert parts[2, elbow, wrist] > 0  # wrist is farther
    assert parts[:, elbow, layout.index("l_knee")].sum() == 0  # not a neighbour


def test_yaml_layout_loads(tmp_path: Path) -> None:
    path = tmp_path / "tiny.yaml"
    path.write_text(GOOD_YAML)
    layout = get_layout(str(path))
    assert layout.name == "tiny"
    assert layout.num_joints == 5
    assert layout.centre == (0,)
    assert layout.lateral == (4, 3)
    assert layout.parents() == (0, 0, 1, 1, 1)
    # the plain-data form round-trips (model files store it)
    from hatp.recognition.layouts import layout_from_dict

    assert layout_from_dict(layout.to_dict()) == layout


@pytest.mark.parametrize(
    ("text", "field", "words"),
    [
        (GOOD_YAML.replace("[pelvis, neck], ", "[pelvis, nek], "), "bones[0]", "nek"),
        (GOOD_YAML.replace("centre: pelvis", "centre: belly"), "centre", "belly"),
        (GOOD_YAML.replace("centre: pelvis\n", ""), "centre", "missing"),
        (GOOD_YAML.replace(", [neck, r_hand]", ""), "bones", "r_hand"),
        (GOOD_YAML.replace("head, l_hand", "head, head"), "joints", "twice"),
        (GOOD_YAML.replace("lateral: [r_hand, l_hand]", "lateral: r_hand"), "lateral", "right"),
    ],
)
def test_bad_yaml_layout_names_file_and_field(
    tmp_path: Path, text: str, field: str, words: str
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ModelError) as err:
        load_layout_yaml(path)
    issue = err.value.issues[0]
    assert issue.file == path
    assert issue.field == field
    assert words in issue.message
    assert str(path) in str(err.value)


def test_unparsable_yaml_gives_line(tmp_path: Path) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text("name: x\njoints: [a, b\n")
    with pytest.raises(ModelError) as err:
        load_layout_yaml(path)
    assert err.value.issues[0].file == path
    assert err.value.issues[0].line is not None


def test_unknown_layout_name_lists_the_builtins() -> None:
    with pytest.raises(ModelError, match="coco19"):
        get_layout("openpose25")


@pytest.mark.parametrize(
    ("value", "axis", "sign"),
    [
        ("1", 1, 1),
        ("2", 2, 1),
        ("y-up", 1, 1),
        ("y-down", 1, -1),
        ("z-down", 2, -1),
        ("{axis: 1, sign: -1}", 1, -1),
        ("{axis: x}", 0, 1),
    ],
)
def test_vertical_axis_with_a_sign_and_the_old_index_form(
    tmp_path: Path, value: str, axis: int, sign: int
) -> None:
    from hatp.recognition.layouts import layout_from_dict

    path = tmp_path / "v.yaml"
    path.write_text(GOOD_YAML + f"vertical: {value}\n")
    layout = load_layout_yaml(path)
    assert (layout.vertical, layout.vertical_sign) == (axis, sign)
    assert layout_from_dict(layout.to_dict()) == layout
    # the old form stays what model files hold where the axis points up
    assert layout.to_dict()["vertical"] == (axis if sign > 0 else f"{'xyz'[axis]}-down")


@pytest.mark.parametrize("value", ["3", "y-sideways", "w-up", "{axis: 1, sign: 2}", "true", "-1"])
def test_bad_vertical_names_the_field_and_the_forms(tmp_path: Path, value: str) -> None:
    path = tmp_path / "v.yaml"
    path.write_text(GOOD_YAML + f"vertical: {value}\n")
    with pytest.raises(ModelError, match="y-down") as err:
        load_layout_yaml(path)
    assert err.value.issues[0].field == "vertical"


def test_y_down_points_are_turned_upright_without_a_mirror(tmp_path: Path) -> None:
    path = tmp_path / "v.yaml"
    path.write_text(GOOD_YAML + "vertical: y-down\n")
    down = load_layout_yaml(path)
    up = load_layout_yaml(_write(tmp_path / "u.yaml", GOOD_YAML))
    p = np.array([[1.0, -2.0, 3.0], [0.5, 0.25, -1.0]], np.float32)
    np.testing.assert_array_equal(down.upright(p), [[-1.0, 2.0, 3.0], [-0.5, -0.25, -1.0]])
    np.testing.assert_array_equal(down.upright(down.upright(p)), p)
    assert up.upright(p) is p
    # the network sees a y-down recording as the same recording given y-up
    from hatp.recognition.data import PreprocessConfig, preprocess_sequence

    x = np.random.default_rng(0).normal(0, 0.3, (20, 5, 3)).astype(np.float32)
    cfg = PreprocessConfig(length=8, view=True)
    np.testing.assert_allclose(
        preprocess_sequence(x, None, down, cfg),
        preprocess_sequence(down.upright(x), None, up, cfg),
        atol=1e-6,
    )
    changed = preprocess_sequence(x, None, up, cfg)
    assert not np.allclose(changed, preprocess_sequence(x, None, down, cfg))


def test_center_is_accepted_as_well_as_centre(tmp_path: Path) -> None:
    american = load_layout_yaml(
        _write(tmp_path / "c.yaml", GOOD_YAML.replace("centre:", "center:"))
    )
    assert american == load_layout_yaml(_write(tmp_path / "g.yaml", GOOD_YAML))
    both = GOOD_YAML + "center: neck\n"
    with pytest.raises(ModelError, match="not both"):
        load_layout_yaml(_write(tmp_path / "b.yaml", both))
    with pytest.raises(ModelError, match="belly") as err:
        load_layout_yaml(
            _write(tmp_path / "x.yaml", GOOD_YAML.replace("centre: pelvis", "center: belly"))
        )
    assert err.value.issues[0].field == "center"


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", ["coco19", "kinect_v1", "mediapipe33", "k4abt32"])
def test_builtin_bodies_name_both_arms_and_the_legs(name: str) -> None:
    layout = BUILTIN_LAYOUTS[name]
    assert layout.part_names == ("left_arm", "right_arm", "legs")
    left, right = layout.part("left_arm"), layout.part("right_arm")
    assert layout.index("l_wrist") in left and layout.index("r_wrist") in right
    assert all(layout.joints[j].startswith("l_") for j in left)
    assert all(layout.joints[j].startswith("r_") for j in right)
    assert {layout.index("l_knee"), layout.index("r_ankle")} <= set(layout.part("legs"))
    # What preprocessing normalises with stays out of every part (the occlusion module's premise).
    assert layout.lateral is not None
    kept = set(layout.centre) | set(layout.lateral)
    assert not kept & {j for _, part in layout.parts for j in part}


def test_natops_parts_are_its_hands_and_a_layout_may_have_none() -> None:
    natops = BUILTIN_LAYOUTS["natops8"]
    assert natops.part_names == ("left_arm", "right_arm")
    assert natops.index("l_elbow") not in natops.part("left_arm")  # half of the centre
    with pytest.raises(ModelError, match=r"no body part 'legs'.*left_arm, right_arm"):
        natops.part("legs")


PARTS_YAML = (
    GOOD_YAML
    + """\
parts:
  left_arm: [l_hand]
  upper: [neck, head]
"""
)


def test_yaml_layout_parts_load_and_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "tiny.yaml"
    path.write_text(PARTS_YAML)
    layout = load_layout_yaml(path)
    assert layout.parts == (("left_arm", (3,)), ("upper", (1, 2)))
    from hatp.recognition.layouts import layout_from_dict

    back = layout_from_dict(layout.to_dict())
    assert back.parts == layout.parts
    # A model file written before layouts had parts still loads, with none.
    old = layout.to_dict()
    del old["parts"]
    assert layout_from_dict(old).parts == ()
    assert load_layout_yaml(_layout_file(tmp_path, GOOD_YAML)).parts == ()


def _layout_file(folder: Path, text: str) -> Path:
    path = folder / "layout.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "field", "line", "words"),
    [
        (
            PARTS_YAML.replace("upper: [neck, head]", "upper: [neck, hed]"),
            "parts.upper[1]",
            8,
            "hed",
        ),
        (
            PARTS_YAML.replace("upper: [neck, head]", "upper: [neck, neck]"),
            "parts.upper[1]",
            8,
            "twice",
        ),
        (PARTS_YAML.replace("[l_hand]", "[]"), "parts.left_arm", 7, "non-empty"),
        (PARTS_YAML.replace("[l_hand]", "l_hand"), "parts.left_arm", 7, "list"),
        (GOOD_YAML + "parts: [l_hand]\n", "parts", 6, "map part names"),
        (GOOD_YAML.replace("centre: pelvis", "centre: belly"), "centre", 4, "belly"),
    ],
)
def test_bad_parts_name_file_line_and_field(
    tmp_path: Path, text: str, field: str, line: int, words: str
) -> None:
    path = _layout_file(tmp_path, text)
    with pytest.raises(ModelError) as err:
        load_layout_yaml(path)
    issue = err.value.issues[0]
    assert (issue.file, issue.line, issue.field) == (path, line, field)
    assert words in issue.message
    assert f"{path}:{line}: {field}: " in str(err.value)
