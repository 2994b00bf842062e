"""Skeleton layouts as data: joint names, bones and the body centre.

A layout says what a pose estimator's keypoint array means. Everything downstream (the graph of the
network, preprocessing, the bone stream) is derived from it, so supporting a new estimator means
writing a layout, not code. Users add one in YAML::

    name: my_estimator
    joints: [pelvis, neck, head, l_shoulder, l_elbow, l_wrist, r_shoulder, r_elbow, r_wrist]
    bones: [[pelvis, neck], [neck, head], [neck, l_shoulder], [l_shoulder, l_elbow],
            [l_elbow, l_wrist], [neck, r_shoulder], [r_shoulder, r_elbow], [r_elbow, r_wrist]]
    centre: pelvis            # (or center:) one joint, or a list whose mean is the centre
    lateral: [r_shoulder, l_shoulder]   # optional: right then left, for view normalisation
    vertical: y-up            # optional: the axis pointing up, default y-up
    parts:                    # optional: body parts that can be hidden together (occlusion)
      left_arm: [l_elbow, l_wrist]
      right_arm: [r_elbow, r_wrist]

``vertical`` is ``x-up``, ``y-up``, ``z-up``, or ``-down`` for data whose axis points down (a
camera's optical frame is ``y-down``); also ``{axis: 1, sign: -1}``, or the axis's index alone
(0, 1, 2: up). Points of a ``-down`` layout are turned half a turn about the next axis (z for y:
``(x, y, z) -> (-x, -y, z)``, as :func:`hatp.recognition.retarget.from_optical` does) before the
network sees them, so that the axis points up and the frame stays right-handed (flipping one axis
would mirror the body).

``parts`` names groups of joints that an occlusion hides together (an arm behind the body, legs
behind a table): occlusion augmentation hides them in training (:mod:`hatp.recognition.occlusion`)
and the occlusion benchmark hides them in testing. The built-in layouts' parts are ``left_arm``,
``right_arm`` (elbow to fingers) and ``legs`` (knees to feet) where the layout has those joints.
The shoulders and hips are in no part: they carry the body centre, the lateral axis and the
scale, and stay in sight when an arm or the legs do not.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hatp.errors import Issue, ModelError
from hatp.model.yamlio import load_yaml

FloatArray = NDArray[np.float32]


@dataclass(frozen=True)
class Layout:
    """A skeleton layout.

    Attributes:
        name: Short identifier (``coco19``).
        joints: Joint names, in the order of the keypoint array.
        bones: Undirected edges as pairs of joint indices.
        centre: Indices of the joints whose mean is the body centre (one joint for most layouts;
            MediaPipe has no pelvis, so it uses both hips).
        lateral: ``(right, left)`` joint indices whose difference gives the body's left-right axis,
            used by view normalisation; ``None`` where the layout has no such pair.
        vertical: Index of the vertical coordinate axis.
        vertical_sign: ``1`` where that axis points up, ``-1`` where it points down.
        description: Where the layout comes from.
        parts: Named body parts, each a tuple of joint indices, in the file's order (module
            docstring); empty where the layout names none.
    """

    name: str
    joints: tuple[str, ...]
    bones: tuple[tuple[int, int], ...]
    centre: tuple[int, ...]
    lateral: tuple[int, int] | None = None
    vertical: int = 1
    vertical_sign: int = 1
    description: str = field(default="", compare=False)
    # Not compared: parts change what can be hidden, not what the network's input means.
    parts: tuple[tuple[str, tuple[int, ...]], ...] = field(default=(), compare=False)

    @property
    def num_joints(self) -> int:
        """Number of keypoints ``V``."""
        return len(self.joints)

    @property
    def part_names(self) -> tuple[str, ...]:
        """The names of the layout's body parts."""
        return tuple(name for name, _ in self.parts)

    def part(self, name: str) -> tuple[int, ...]:
        """Joint indices of body part ``name``.

        Raises:
            ModelError: the layout has no such part (its parts named).
        """
        for part, joints in self.parts:
            if part == name:
                return joints
        known = ", ".join(self.part_names) or "none"
        raise ModelError(
            Issue(
                f"layout {self.name!r} has no body part {name!r} (its parts: {known})",
                field="parts",
            )
        )

    def index(self, joint: str) -> int:
        """Index of ``joint``; raises :class:`KeyError` for an unknown name."""
        return self.joints.index(joint)

    def parents(self) -> tuple[int, ...]:
        """Parent of every joint in a breadth-first tree from the centre (centre joints: itself).

        The bone stream is ``x[v] - x[parent[v]]``; a tree built here (instead of trusting the order
        of ``bones``) works for any layout, cycles included.
        """
        neighbours = self.neighbours()
        parent = [-1] * self.num_joints
        queue = deque(self.centre)
        for c in self.centre:
            parent[c] = c
        while queue:
            v = queue.popleft()
            for w in neighbours[v]:
                if parent[w] < 0:
                    parent[w] = v
                    queue.append(w)
        return tuple(parent)

    def upright(self, points: FloatArray) -> FloatArray:
        """Points ``(..., 3)`` with the vertical axis turned up (the same points where it is);
        the half turn of the module docstring, its own inverse."""
        if self.vertical_sign > 0:
            return points
        out = points.copy()
        out[..., [self.vertical, (self.vertical + 2) % 3]] *= -1.0
        return out

    def neighbours(self) -> tuple[tuple[int, ...], ...]:
        """Adjacent joints of every joint."""
        adj: list[list[int]] = [[] for _ in self.joints]
        for a, b in self.bones:
            adj[a].append(b)
            adj[b].append(a)
        return tuple(tuple(sorted(n)) for n in adj)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (joint names, not indices), as in a YAML file; stored in model files."""
        return {
            "name": self.name,
            "joints": list(self.joints),
            "bones": [[self.joints[a], self.joints[b]] for a, b in self.bones],
            "centre": [self.joints[c] for c in self.centre],
            "lateral": None if self.lateral is None else [self.joints[i] for i in self.lateral],
            # The old form (an index) where it points up: model files stay readable by older code.
            "vertical": (
                self.vertical if self.vertical_sign > 0 else f"{AXES[self.vertical]}-down"
            ),
            "description": self.description,
            "parts": {name: [self.joints[j] for j in joints] for name, joints in self.parts},
        }


def layout_from_dict(data: Mapping[str, Any], source: Path | str | None = None) -> Layout:
    """Build and validate a layout from plain data (a parsed YAML file or a model file's entry).

    Args:
        data: Mapping with ``name``, ``joints``, ``bones``, ``centre`` and optionally ``lateral``,
            ``vertical``, ``description``, ``parts``.
        source: File the data came from, named in errors.

    Raises:
        ModelError: Naming the file, the line (where the data was read from YAML) and the
            offending field.
    """

    def fail(message: str, fld: str, line: int | None = None) -> ModelError:
        if line is None:
            line = _line(data, fld.split("[")[0].split(".")[0])
        return ModelError(Issue(message, file=source, line=line, field=fld))

    if not isinstance(data, Mapping):
        raise fail("a layout must be a mapping", "layout")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise fail("missing or empty layout name", "name")
    joints = data.get("joints")
    if not isinstance(joints, list) or not joints or not all(isinstance(j, str) for j in joints):
        raise fail("must be a non-empty list of joint names", "joints")
    if len(set(joints)) != len(joints):
        dup = next(j for j in joints if joints.count(j) > 1)
        raise fail(f"joint {dup!r} is listed twice", "joints")
    index = {j: i for i, j in enumerate(joints)}

    def joint_index(value: object, fld: str) -> int:
        if isinstance(value, str) and value in index:
            return index[value]
        if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < len(joints):
            return value
        raise fail(f"unknown joint {value!r}", fld)

    raw_bones = data.get("bones")
    if not isinstance(raw_bones, list):
        raise fail("must be a list of [joint, joint] pairs", "bones")
    bones: list[tuple[int, int]] = []
    for k, bone in enumerate(raw_bones):
        if not isinstance(bone, list | tuple) or len(bone) != 2:
            raise fail(f"bone {bone!r} is not a [joint, joint] pair", f"bones[{k}]")
        a, b = (joint_index(x, f"bones[{k}]") for x in bone)
        if a == b:
            raise fail(f"bone joins {joints[a]!r} to itself", f"bones[{k}]")
        bones.append((a, b))
    if "centre" in data and "center" in data:
        raise fail("give centre or center, not both", "center")
    centre_key = "center" if "center" in data else "centre"
    raw_centre = data.get(centre_key)
    if raw_centre is None:
        raise fail("missing centre joint (centre: or center:)", "centre")
    centre_list = raw_centre if isinstance(raw_centre, list) else [raw_centre]
    if not centre_list:
        raise fail("needs at least one joint", centre_key)
    centre = tuple(joint_index(c, centre_key) for c in centre_list)
    raw_lateral = data.get("lateral")
    lateral: tuple[int, int] | None = None
    if raw_lateral is not None:
        if not isinstance(raw_lateral, list) or len(raw_lateral) != 2:
            raise fail("must be [right_joint, left_joint]", "lateral")
        lateral = (joint_index(raw_lateral[0], "lateral"), joint_index(raw_lateral[1], "lateral"))
    vertical, vertical_sign = _vertical(data.get("vertical", 1), fail)
    description = data.get("description", "")
    parts = _parts(data.get("parts"), index, fail)
    layout = Layout(
        name=name,
        joints=tuple(joints),
        bones=tuple(bones),
        centre=centre,
        lateral=lateral,
        vertical=vertical,
        vertical_sign=vertical_sign,
        description=str(description),
        parts=parts,
    )
    unreachable = [layout.joints[v] for v, p in enumerate(layout.parents()) if p < 0]
    if unreachable:
        raise fail(
            f"joints not connected to the centre by bones: {', '.join(unreachable)}", "bones"
        )
    return layout


AXES = "xyz"


def _line(container: object, key: str | int) -> int | None:
    """Where ``key`` of a mapping or item of a sequence read by :func:`load_yaml` is (its
    ``lines``); ``None`` for plain data."""
    lines = getattr(container, "lines", None)
    if isinstance(lines, dict):
        found = lines.get(key)
        return found if isinstance(found, int) else getattr(container, "line", None)
    if isinstance(lines, list) and isinstance(key, int) and 0 <= key < len(lines):
        line = lines[key]
        return line if isinstance(line, int) else None
    return getattr(container, "line", None)


def _parts(
    raw: object, index: Mapping[str, int], fail: Callable[[str, str, int | None], ModelError]
) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """The ``parts`` entry: a mapping of part names to non-empty lists of joint names."""
    if raw is None:
        return ()
    if not isinstance(raw, Mapping):
        raise fail("must map part names to lists of joint names", "parts", None)
    parts: list[tuple[str, tuple[int, ...]]] = []
    for name, joints in raw.items():
        fld, line = f"parts.{name}", _line(raw, name)
        if not isinstance(name, str) or not name:
            raise fail("a part name must be a non-empty name", "parts", line)
        if not isinstance(joints, list) or not joints:
            raise fail("must be a non-empty list of joint names", fld, line)
        found: list[int] = []
        for k, joint in enumerate(joints):
            if not isinstance(joint, str) or joint not in index:
                raise fail(f"unknown joint {joint!r}", f"{fld}[{k}]", _line(joints, k) or line)
            if index[joint] in found:
                raise fail(
                    f"joint {joint!r} is listed twice", f"{fld}[{k}]", _line(joints, k) or line
                )
            found.append(index[joint])
        parts.append((name, tuple(found)))
    return tuple(parts)


def _vertical(value: object, fail: Callable[[str, str], ModelError]) -> tuple[int, int]:
    """``(axis, sign)`` of a layout's ``vertical`` entry (module docstring: the forms)."""
    axis: object = value
    sign: object = 1
    if isinstance(value, str):
        name, _, direction = value.partition("-")
        axis = AXES.find(name) if len(name) == 1 else -1
        sign = {"up": 1, "down": -1}.get(direction, 0)
    elif isinstance(value, Mapping):
        if set(value) - {"axis", "sign"} or "axis" not in value:
            raise fail(
                f"expected {{axis: 0|1|2|x|y|z, sign: 1|-1}}, not {dict(value)!r}", "vertical"
            )
        axis, sign = value["axis"], value.get("sign", 1)
        if isinstance(axis, str) and len(axis) == 1:
            axis = AXES.find(axis)
    ok_axis = isinstance(axis, int) and not isinstance(axis, bool) and axis in (0, 1, 2)
    ok_sign = isinstance(sign, int) and not isinstance(sign, bool) and sign in (1, -1)
    if not ok_axis or not ok_sign:
        raise fail(
            f"must be x-up, y-up, z-up, x-down, y-down, z-down, {{axis: 1, sign: -1}} or an "
            f"axis index 0, 1, 2 (up), not {value!r}",
            "vertical",
        )
    return int(axis), int(sign)  # type: ignore[call-overload]


def load_layout_yaml(path: Path | str) -> Layout:
    """Read a user layout from a YAML file, within the model files' limits (size, nesting,
    aliases: :func:`hatp.model.yamlio.load_yaml`).

    Raises:
        ModelError: Unreadable file, not YAML, over a limit, or an invalid field (file, line and
            field named).
    """
    path = Path(path)
    return layout_from_dict(load_yaml(path), source=path)


def _builtin(
    name: str,
    joints: str,
    bones: str,
    centre: str,
    lateral: str | None,
    description: str,
    parts: Mapping[str, str] | None = None,
) -> Layout:
    """A layout from compact text: joints separated by spaces, bones as ``a-b`` pairs, each
    part's joints separated by spaces."""
    return layout_from_dict(
        {
            "name": name,
            "joints": joints.split(),
            "bones": [b.split("-") for b in bones.split()],
            "centre": centre.split(),
            "lateral": None if lateral is None else lateral.split(),
            "description": description,
            "parts": None if parts is None else {k: v.split() for k, v in parts.items()},
        }
    )


COCO19 = _builtin(
    "coco19",
    """neck nose pelvis l_shoulder l_elbow l_wrist l_hip l_knee l_ankle
    r_shoulder r_elbow r_wrist r_hip r_knee r_ankle l_eye l_ear r_eye r_ear""",
    """neck-nose neck-pelvis neck-l_shoulder l_shoulder-l_elbow l_elbow-l_wrist
    pelvis-l_hip l_hip-l_knee l_knee-l_ankle neck-r_shoulder r_shoulder-r_elbow r_elbow-r_wrist
    pelvis-r_hip r_hip-r_knee r_knee-r_ankle nose-l_eye l_eye-l_ear nose-r_eye r_eye-r_ear""",
    "pelvis",
    "r_shoulder l_shoulder",
    "19 keypoints in CMU Panoptic order (MeTRAbs 'coco_19'), used by the reference paper",
    {
        "left_arm": "l_elbow l_wrist",
        "right_arm": "r_elbow r_wrist",
        "legs": "l_knee l_ankle r_knee r_ankle",
    },
)

KINECT_V1 = _builtin(
    "kinect_v1",
    """hip_centre spine shoulder_centre head l_shoulder l_elbow l_wrist l_hand
    r_shoulder r_elbow r_wrist r_hand l_hip l_knee l_ankle l_foot r_hip r_knee r_ankle r_foot""",
    """hip_centre-spine spine-shoulder_centre shoulder_centre-head
    shoulder_centre-l_shoulder l_shoulder-l_elbow l_elbow-l_wrist l_wrist-l_hand
    shoulder_centre-r_shoulder r_shoulder-r_elbow r_elbow-r_wrist r_wrist-r_hand
    hip_centre-l_hip l_hip-l_knee l_knee-l_ankle l_ankle-l_foot
    hip_centre-r_hip r_hip-r_knee r_knee-r_ankle r_ankle-r_foot""",
    "hip_centre",
    "r_shoulder l_shoulder",
    "Kinect SDK v1, 20 joints (MSRC-12; MSR Action3D is reordered into it by its loader)",
    {
        "left_arm": "l_elbow l_wrist l_hand",
        "right_arm": "r_elbow r_wrist r_hand",
        "legs": "l_knee l_ankle l_foot r_knee r_ankle r_foot",
    },
)

NATOPS8 = _builtin(
    "natops8",
    "l_hand_tip r_hand_tip l_elbow r_elbow l_wrist r_wrist l_thumb r_thumb",
    """l_elbow-l_wrist l_wrist-l_hand_tip l_wrist-l_thumb
    r_elbow-r_wrist r_wrist-r_hand_tip r_wrist-r_thumb l_elbow-r_elbow""",
    # No torso: the elbows are the most stable points, and their midpoint stands in for the body.
    "l_elbow r_elbow",
    "r_elbow l_elbow",
    "NATOPS (UEA archive) 8 upper-limb points; the left-right elbow edge joins the two arms",
    # The elbows are the centre: an arm is its hand.
    {"left_arm": "l_wrist l_hand_tip l_thumb", "right_arm": "r_wrist r_hand_tip r_thumb"},
)

MEDIAPIPE33 = _builtin(
    "mediapipe33",
    """nose l_eye_inner l_eye l_eye_outer r_eye_inner r_eye r_eye_outer l_ear r_ear
    mouth_l mouth_r l_shoulder r_shoulder l_elbow r_elbow l_wrist r_wrist
    l_pinky r_pinky l_index r_index l_thumb r_thumb l_hip r_hip l_knee r_knee
    l_ankle r_ankle l_heel r_heel l_foot_index r_foot_index""",
    # MediaPipe's drawing list leaves the mouth and the head apart from the body; the four
    # edges to the nose (first line) are added so every joint has a distance to the centre.
    """nose-mouth_l nose-mouth_r l_shoulder-nose r_shoulder-nose
    nose-l_eye_inner l_eye_inner-l_eye l_eye-l_eye_outer l_eye_outer-l_ear
    nose-r_eye_inner r_eye_inner-r_eye r_eye-r_eye_outer r_eye_outer-r_ear mouth_l-mouth_r
    l_shoulder-r_shoulder l_shoulder-l_elbow l_elbow-l_wrist
    l_wrist-l_pinky l_wrist-l_index l_wrist-l_thumb l_pinky-l_index
    r_shoulder-r_elbow r_elbow-r_wrist r_wrist-r_pinky r_wrist-r_index r_wrist-r_thumb
    r_pinky-r_index l_shoulder-l_hip r_shoulder-r_hip l_hip-r_hip l_hip-l_knee r_hip-r_knee
    l_knee-l_ankle r_knee-r_ankle l_ankle-l_heel r_ankle-r_heel l_heel-l_foot_index
    r_heel-r_foot_index l_ankle-l_foot_index r_ankle-r_foot_index""",
    "l_hip r_hip",
    "r_shoulder l_shoulder",
    "MediaPipe Pose, 33 landmarks (world landmarks; flip y so that it points up)",
    {
        "left_arm": "l_elbow l_wrist l_pinky l_index l_thumb",
        "right_arm": "r_elbow r_wrist r_pinky r_index r_thumb",
        "legs": "l_knee r_knee l_ankle r_ankle l_heel r_heel l_foot_index r_foot_index",
    },
)

K4ABT32 = _builtin(
    "k4abt32",
    # K4ABT_JOINT_PELVIS .. K4ABT_JOINT_EAR_RIGHT, in the SDK's order (k4abt_joint_id_t): the
    # Azure Kinect ROS driver's marker id is body id x 100 + this index.
    """pelvis spine_navel spine_chest neck l_clavicle l_shoulder l_elbow l_wrist l_hand
    l_hand_tip l_thumb r_clavicle r_shoulder r_elbow r_wrist r_hand r_hand_tip r_thumb
    l_hip l_knee l_ankle l_foot r_hip r_knee r_ankle r_foot head nose l_eye l_ear r_eye r_ear""",
    # The SDK's joint hierarchy, each bone as parent-child.
    """pelvis-spine_navel spine_navel-spine_chest spine_chest-neck spine_chest-l_clavicle
    l_clavicle-l_shoulder l_shoulder-l_elbow l_elbow-l_wrist l_wrist-l_hand l_hand-l_hand_tip
    l_wrist-l_thumb spine_chest-r_clavicle r_clavicle-r_shoulder r_shoulder-r_elbow
    r_elbow-r_wrist r_wrist-r_hand r_hand-r_hand_tip r_wrist-r_thumb pelvis-l_hip l_hip-l_knee
    l_knee-l_ankle l_ankle-l_foot pelvis-r_hip r_hip-r_knee r_knee-r_ankle r_ankle-r_foot
    neck-head head-nose head-l_eye head-l_ear head-r_eye head-r_ear""",
    "pelvis",
    "r_shoulder l_shoulder",
    "Azure Kinect Body Tracking SDK, 32 joints (K4ABT); the SDK and the ROS driver give them in "
    "the depth camera's optical frame (y down), hatp turns them y up as they come in "
    "(hatp.recognition.retarget.from_optical)",
    {
        "left_arm": "l_elbow l_wrist l_hand l_hand_tip l_thumb",
        "right_arm": "r_elbow r_wrist r_hand r_hand_tip r_thumb",
        "legs": "l_knee l_ankle l_foot r_knee r_ankle r_foot",
    },
)

BUILTIN_LAYOUTS: Mapping[str, Layout] = MappingProxyType(
    {lay.name: lay for lay in (COCO19, KINECT_V1, NATOPS8, MEDIAPIPE33, K4ABT32)}
)


def get_layout(name_or_path: str | Path) -> Layout:
    """A built-in layout by name, or a user layout from a ``.yaml``/``.yml`` file.

    Raises:
        ModelError: Unknown name or invalid file.
    """
    key = str(name_or_path)
    if key in BUILTIN_LAYOUTS:
        return BUILTIN_LAYOUTS[key]
    if key.endswith((".yaml", ".yml")):
        return load_layout_yaml(key)
    known = ", ".join(BUILTIN_LAYOUTS)
    raise ModelError(
        Issue(f"unknown layout {key!r} (built in: {known}; or give a YAML file)", field="layout")
    )
