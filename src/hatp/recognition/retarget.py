"""Retargeting between skeleton layouts: a pose estimator's joints into the layout a gesture
model was trained on (MediaPipe's 33 landmarks into the 19 keypoints of the shipped model).

A target joint is taken by name from the source layout where it has one; the joints some
estimators lack are the mean of others (a neck between the shoulders, a pelvis between the
hips). Whatever cannot be made either way is an error naming the joints.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from hatp.errors import Issue, ModelError
from hatp.recognition.layouts import Layout

DERIVED: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "neck": ("l_shoulder", "r_shoulder"),
        "shoulder_centre": ("l_shoulder", "r_shoulder"),
        "pelvis": ("l_hip", "r_hip"),
        "hip_centre": ("l_hip", "r_hip"),
        "spine": ("l_shoulder", "r_shoulder", "l_hip", "r_hip"),
        "head": ("l_ear", "r_ear"),
        "l_hand": ("l_index", "l_pinky"),
        "r_hand": ("r_index", "r_pinky"),
        "l_foot": ("l_foot_index",),
        "r_foot": ("r_foot_index",),
        "l_hand_tip": ("l_index",),
        "r_hand_tip": ("r_index",),
    }
)
"""Joint -> the source joints whose mean stands in for it, where the source lacks it."""


def retarget_map(source: Layout, target: Layout) -> tuple[tuple[int, ...], ...]:
    """For each joint of ``target``, the indices in ``source`` whose mean gives it.

    Raises:
        ModelError: some target joints can be neither found nor derived (named).
    """
    out: list[tuple[int, ...]] = []
    missing: list[str] = []
    for joint in target.joints:
        if joint in source.joints:
            out.append((source.index(joint),))
        elif joint in DERIVED and all(j in source.joints for j in DERIVED[joint]):
            out.append(tuple(source.index(j) for j in DERIVED[joint]))
        else:
            missing.append(joint)
    if missing:
        raise ModelError(
            Issue(
                f"layout {source.name!r} cannot give {target.name!r}'s " + ", ".join(missing),
                field="layout",
            )
        )
    return tuple(out)


def retarget(
    joints: NDArray[np.floating], mapping: tuple[tuple[int, ...], ...]
) -> NDArray[np.float32]:
    """Joints ``(..., V_source, 3)`` -> ``(..., V_target, 3)`` by :func:`retarget_map`'s rows
    (a missing source joint, NaN, makes the joints derived from it missing too)."""
    return np.stack([joints[..., list(rows), :].mean(axis=-2) for rows in mapping], axis=-2).astype(
        np.float32
    )
