"""Loaders on the real datasets, read in place from the shared folder (skipped without it)."""

from __future__ import annotations

import numpy as np
import pytest

from hatp.recognition.data import (
    load_msr_action3d,
    load_msrc12,
    load_natops,
    skeleton_root,
    split_indices,
)

ROOT = skeleton_root()
needs_data = pytest.mark.skipif(
    not ROOT.is_dir(), reason=f"shared datasets not found at {ROOT} (set HATP_SHARED)"
)


@needs_data
def test_natops_has_the_uea_split() -> None:
    ds = load_natops()
    assert ds.X.shape == (360, 51, 8, 3)
    assert ds.layout == "natops8"
    assert np.isfinite(ds.X).all()
    train, test, _ = split_indices(ds, "given")
    assert len(train) == len(test) == 180
    assert np.bincount(ds.labels[test]).tolist() == [30] * 6


@needs_data
def test_msr_action3d_standard_557_cross_subject() -> None:
    ds = load_msr_action3d()
    assert len(ds) == 557
    assert ds.X.shape[2:] == (20, 3)
    train, test, _ = split_indices(ds, "given")
    assert (len(train), len(test)) == (284, 273)
    assert set(ds.subjects[train] % 2) == {1}
    # reordered to Kinect v1: the head is above the hip centre, feet below
    first = ds.X[0, 0]
    assert first[3, 1] > first[0, 1] > first[15, 1]
    lengths = ds.mask.sum(axis=1)
    assert lengths.min() == 13 and lengths.max() == 76


@needs_data
@pytest.mark.slow
def test_msrc12_windows_at_action_points() -> None:
    ds = load_msrc12()
    assert ds.X.shape == (6243, 60, 20, 3)
    assert len(np.unique(ds.subjects)) == 30
    assert np.bincount(ds.labels).tolist()[:3] == [508, 500, 522]
    # untracked frames are missing, not zeros
    assert not (ds.X == 0).all(axis=(2, 3)).any()
    assert ds.mask.mean() > 0.95
    head, feet = ds.X[..., 3, 1], ds.X[..., 15, 1]
    ok = np.isfinite(head) & np.isfinite(feet)
    assert (head[ok] > feet[ok]).mean() > 0.99
