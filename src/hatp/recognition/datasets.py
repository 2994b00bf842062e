"""Datasets by name: the public skeleton datasets, the synthetic draping set, or a ``.npz`` file.

This sits above :mod:`~hatp.recognition.data` (format and loaders) and
:mod:`~hatp.recognition.synthetic` (which builds on the format), so neither imports the other
back.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from hatp.errors import Issue, ModelError
from hatp.recognition.data import (
    SkeletonDataset,
    load_msr_action3d,
    load_msrc12,
    load_natops,
    load_npz,
)
from hatp.recognition.synthetic import SyntheticConfig, synthetic_dataset

DATASETS = ("natops", "msrc12", "msr_action3d", "synthetic")
"""The names :func:`load_dataset` knows."""


def load_dataset(name_or_path: str | Path, root: Path | None = None) -> SkeletonDataset:
    """A dataset by name (``natops``, ``msrc12``, ``msr_action3d``, ``synthetic``) or a ``.npz``.

    ``synthetic`` is the default synthetic draping-gesture set of :mod:`hatp.recognition.synthetic`.

    Raises:
        ModelError: Unknown name, missing folder or invalid file.
    """
    key = str(name_or_path)
    if key == "natops":
        return load_natops(root)
    if key == "msrc12":
        return load_msrc12(root)
    if key == "msr_action3d":
        return load_msr_action3d(root)
    if key == "synthetic":
        config = SyntheticConfig()
        return replace(synthetic_dataset(config), fps=config.fps)
    if key.endswith(".npz"):
        return load_npz(key)
    raise ModelError(
        Issue(
            f"unknown dataset {key!r} (one of {', '.join(DATASETS)}, or a .npz file)", field="data"
        )
    )
