"""Occlusion: body parts hidden in training give the network what a hidden part looks like."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from hatp.errors import ModelError
from hatp.recognition.data import (
    AugmentConfig,
    PreprocessConfig,
    SkeletonDataset,
    augment,
    preprocess,
)
from hatp.recognition.layouts import COCO19, load_layout_yaml
from hatp.recognition.occlusion import (
    OcclusionConfig,
    hide_in_dataset,
    hide_in_stream,
    occlude,
)
from hatp.recognition.synthetic import SyntheticConfig, synthetic_dataset


@pytest.fixture(scope="module")
def small() -> SkeletonDataset:
    return synthetic_dataset(SyntheticConfig(subjects=2, repetitions=1, unknown_repetitions=1))


def generator(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def test_a_part_hidden_in_training_is_what_preprocessing_makes_of_a_hidden_part(
    small: SkeletonDataset,
) -> None:
    inputs = preprocess(small, COCO19, PreprocessConfig())
    for part in COCO19.part_names:
        # Hidden in the raw frames, as a pose node publishes them, then preprocessed ...
        tested = preprocess(hide_in_dataset(small, COCO19, part), COCO19, PreprocessConfig())
        # ... is the training input with the part occluded: the same joints missing in every
        # frame, and the same scale (hiding long leg bones changes the median bone length).
        config = OcclusionConfig.for_layout(COCO19, 1.0, parts=(part,))
        trained = occlude(torch.from_numpy(inputs), config, generator()).numpy()
        assert (np.isnan(trained) == np.isnan(tested)).all()
        assert np.isnan(tested[:, :, list(COCO19.part(part))]).all()
        np.testing.assert_allclose(trained, tested, atol=1e-5, equal_nan=True)
    legs = COCO19.part("legs")
    hidden = preprocess(hide_in_dataset(small, COCO19, "legs"), COCO19, PreprocessConfig())
    kept = [j for j in range(COCO19.num_joints) if j not in legs]
    assert not np.allclose(hidden[:, :, kept], inputs[:, :, kept], atol=1e-2)


def test_each_occluded_sequence_loses_one_part_and_a_few_joints() -> None:
    x = torch.randn(400, 8, COCO19.num_joints, 3)
    config = OcclusionConfig.for_layout(COCO19, 0.5, extra_joints=2)
    out = occlude(x, config, generator(1))
    gone = torch.isnan(out).all(dim=(1, 3))  # (N, V)
    assert (torch.isnan(out).any(dim=(1, 3)) == gone).all()  # a joint is gone in every frame
    parts = [set(COCO19.part(n)) for n in COCO19.part_names]
    hit = gone.any(dim=1)
    assert 0.4 < float(hit.float().mean()) < 0.6
    seen_parts = set()
    for row in gone[hit]:
        joints = set(torch.nonzero(row).flatten().tolist())
        whole = [k for k, part in enumerate(parts) if part <= joints]
        assert whole, joints
        seen_parts.update(whole)
        assert len(joints - parts[whole[0]]) <= 2
    assert seen_parts == {0, 1, 2}
    # An untouched sequence is the same numbers.
    assert torch.equal(out[~hit], x[~hit])


def test_occlusion_is_off_by_default_and_leaves_the_other_changes_as_they_were() -> None:
    x = torch.randn(16, 12, COCO19.num_joints, 3)
    assert AugmentConfig().occlusion is None
    plain = augment(x, AugmentConfig(), 1, generator(3))
    off = AugmentConfig(occlusion=OcclusionConfig.for_layout(COCO19, 0.0))
    assert torch_equal(augment(x, off, 1, generator(3)), plain)
    occluding = AugmentConfig(occlusion=OcclusionConfig.for_layout(COCO19, 1.0))
    on = augment(x, occluding, 1, generator(3))
    assert torch.isnan(on).all(dim=(1, 3)).any(dim=1).all()  # every sequence lost a joint
    # Drawn after the rotation, crop, warp and dropout: where a joint stays, it is where it was,
    # up to the sequence's new scale.
    for before, after in zip(plain, on, strict=True):
        kept = torch.isfinite(after)
        assert torch.isfinite(before[kept]).all()
        a, b = before[kept], after[kept]
        scale = float((a @ b) / (b @ b))
        torch.testing.assert_close(a, scale * b, rtol=1e-4, atol=1e-4)


def torch_equal(a: torch.Tensor, b: torch.Tensor) -> bool:
    """Equal, NaN where NaN."""
    return bool(torch.equal(a.isnan(), b.isnan()) and torch.equal(a.nan_to_num(), b.nan_to_num()))


def test_a_part_hidden_in_a_stream_is_missing_throughout() -> None:
    frames = np.random.default_rng(0).normal(size=(30, COCO19.num_joints, 3)).astype(np.float32)
    out = hide_in_stream(frames, COCO19, "right_arm")
    arm = list(COCO19.part("right_arm"))
    assert np.isnan(out[:, arm]).all()
    assert np.array_equal(np.delete(out, arm, axis=1), np.delete(frames, arm, axis=1))
    assert np.array_equal(hide_in_stream(frames, COCO19, None), frames)
    assert np.isfinite(frames).all()  # a copy
    with pytest.raises(ModelError, match="no body part 'tail'"):
        hide_in_stream(frames, COCO19, "tail")
    with pytest.raises(ModelError, match="19"):
        hide_in_stream(frames[:, :10], COCO19, "legs")


def test_bad_occlusion_settings_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match=r"occlusion.p: must be in \[0, 1\]"):
        OcclusionConfig.for_layout(COCO19, 1.5)
    with pytest.raises(ModelError, match=r"occlusion\.extra_joints"):
        OcclusionConfig.for_layout(COCO19, 0.5, extra_joints=-1)
    path = tmp_path / "tiny.yaml"
    path.write_text(
        "name: tiny\njoints: [pelvis, neck, hand]\nbones: [[pelvis, neck], [neck, hand]]\n"
        "centre: pelvis\n"
    )
    with pytest.raises(ModelError, match="'tiny' names no body parts"):
        OcclusionConfig.for_layout(load_layout_yaml(path), 0.5)
    config = OcclusionConfig.for_layout(COCO19, 0.5)
    with pytest.raises(ModelError, match="batch has 20 joints"):
        occlude(torch.zeros(2, 4, 20, 3), config, generator())
    with pytest.raises(ModelError, match="outside layout"):
        replace(config, parts=((0, 40),))


def test_the_benchmark_scores_each_hidden_part_and_tabulates_them(small: SkeletonDataset) -> None:
    from hatp.bench.recognition_occlusion import HIDDEN, occluded_top1, occlusion_markdown
    from hatp.recognition.model import STGCN, GestureModel, STGCNConfig

    torch.manual_seed(0)
    net = STGCN(COCO19, len(small.class_names), STGCNConfig()).eval()
    model = GestureModel(net, COCO19, small.class_names, PreprocessConfig())
    top1 = occluded_top1(model, small, COCO19)
    assert list(top1) == ["nothing", "left_arm", "right_arm", "legs"]
    assert all(0.0 <= v <= 1.0 for v in top1.values())
    events = {p: {"f1": 0.5} for p in top1}
    run = {"top1": top1, "events": events}
    data = {
        "epochs": 5,
        "seed": 0,
        "occlusion": {"p": 0.4, "extra_joints": 2},
        "msrc12": {"skipped": "dataset folder not found"},
        "synthetic": {"protocol": "p", "runs": {"plain": run, "occlusion": run}},
        "total_seconds": 1.0,
    }
    text = occlusion_markdown(data)
    assert "skipped: dataset folder not found" in text
    rows = [line for line in text.splitlines() if line.startswith("| ") and "0.5" in line]
    assert [r.split("|")[1].strip() for r in rows] == [
        "nothing" if p is None else p for p in HIDDEN
    ]
