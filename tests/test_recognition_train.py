"""A tiny training run learns a separable toy set; evaluation figures are right."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from hatp.errors import ModelError
from hatp.recognition.data import AugmentConfig, PreprocessConfig, SkeletonDataset
from hatp.recognition.evaluate import evaluate, save_confusion_png, scores
from hatp.recognition.layouts import COCO19
from hatp.recognition.model import BlockConfig, Ensemble, GestureModel, STGCNConfig
from hatp.recognition.train import (
    MEMBER_SEED_STRIDE,
    TrainConfig,
    batches,
    cross_validate,
    fine_tune,
    train,
)

TINY = TrainConfig(
    epochs=15,
    batch_size=8,
    lr=1e-2,
    patience=50,
    val_fraction=0.0,
    threads=1,
    model=STGCNConfig(blocks=(BlockConfig(16), BlockConfig(16, stride=2)), temporal_kernel=3),
    preprocess=PreprocessConfig(length=16),
    augment=AugmentConfig(joint_dropout=0.0),
)


def toy_set(n_per_class: int, seed: int) -> SkeletonDataset:
    """Three classes: right wrist goes up, left wrist goes up, nothing moves."""
    rng = np.random.default_rng(seed)
    base = np.random.default_rng(99).normal(0, 0.3, (19, 3)).astype(np.float32)
    t = np.linspace(0, 1, 20, dtype=np.float32)
    xs, labels = [], []
    for label, joint in enumerate(("r_wrist", "l_wrist", None)):
        for _ in range(n_per_class):
            x = np.repeat(base[None], 20, axis=0) + rng.normal(0, 0.03, (20, 19, 3))
            if joint is not None:
                x[:, COCO19.index(joint), 1] += 0.8 * t
            xs.append(x)
            labels.append(label)
    x = np.stack(xs).astype(np.float32)
    return SkeletonDataset(
        X=x,
        labels=np.array(labels),
        class_names=("right up", "left up", "still"),
        subjects=np.zeros(len(x), dtype=np.int64),
        layout="coco19",
        mask=np.ones(x.shape[:2], bool),
    )


def test_tiny_training_run_learns_a_separable_toy_set() -> None:
    result = train(toy_set(24, seed=0), COCO19, TINY, progress=False)
    ev = evaluate(result.model, toy_set(10, seed=1))
    assert ev.top1 >= 0.9
    assert result.model.info["epochs_run"] == 15
    assert len(result.history) == 15
    assert result.history[-1].train_loss < result.history[0].train_loss


def test_any_number_of_steps_trains() -> None:
    # One epoch of 10 batches (75 sequences, 8 a batch) once made torch's one-cycle schedule
    # divide by zero (a warm-up of 10 % = 1 step); 1, 9 and 11 batches beside it.
    for n_per_class in (1, 24, 25, 27):
        ds = toy_set(n_per_class, seed=3)
        cfg = TrainConfig(**{**TINY.__dict__, "epochs": 1})
        assert len(train(ds, COCO19, cfg, progress=False).history) == 1


@given(st.integers(0, 300), st.integers(1, 64))
def test_batches_are_equal_and_none_is_a_short_remainder(n: int, batch_size: int) -> None:
    order = torch.randperm(n)
    parts = batches(order, batch_size)
    sizes = [len(p) for p in parts]
    assert torch.equal(torch.cat(parts), order)  # every sequence once, in the shuffled order
    assert max(sizes) - min(sizes) <= 1 and max(sizes) <= max(batch_size, n == 0)
    assert min(sizes) >= batch_size // 2 or len(parts) == 1  # no short remainder
    assert len(parts) == max(1, -(-n // batch_size))  # the steps of batch_size and a remainder


def test_early_stopping_keeps_the_best_epoch() -> None:
    cfg = TrainConfig(**{**TINY.__dict__, "epochs": 30, "patience": 2, "val_fraction": 0.25})
    result = train(toy_set(16, seed=2), COCO19, cfg, progress=False)
    assert len(result.history) < 30 or result.best_epoch <= 30
    assert result.history[result.best_epoch - 1].val_accuracy == max(
        h.val_accuracy or 0.0 for h in result.history
    )


def test_scores_top1_top3_per_class_and_confusion(tmp_path: Path) -> None:
    probs = np.array(
        [
            [0.7, 0.2, 0.1, 0.0],  # right (0)
            [0.1, 0.2, 0.3, 0.4],  # true 1, predicted 3, second choice 2, third 1
            [0.4, 0.3, 0.2, 0.1],  # true 3, not in top 3
            [0.0, 0.1, 0.9, 0.0],  # right (2)
        ],
        dtype=np.float32,
    )
    ev = scores(probs, np.array([0, 1, 3, 2]), ("a", "b", "c", "d"))
    assert ev.top1 == 0.5
    assert ev.top3 == 0.75
    assert ev.per_class == (1.0, 0.0, 1.0, 0.0)
    assert ev.confusion[1, 3] == 1 and ev.confusion[3, 0] == 1 and ev.count == 4
    png = tmp_path / "cm.png"
    save_confusion_png(ev, png)
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_a_time_limit_cuts_the_epochs_and_is_recorded() -> None:
    cfg = TrainConfig(**{**TINY.__dict__, "epochs": 100_000, "time_limit_s": 1.0})
    result = train(toy_set(8, seed=3), COCO19, cfg, progress=False)
    # an epoch of 24 tiny sequences cannot take 10 microseconds
    assert 1 <= len(result.history) < 100_000
    assert result.model.info["time_limit_s"] == 1.0
    assert result.model.info["epochs_run"] == len(result.history)


def test_the_model_stores_the_datas_frame_rate_and_window(tmp_path: Path) -> None:
    from dataclasses import replace

    from hatp.recognition.train import run_experiment

    ds = toy_set(4, seed=4)
    ds = replace(ds, subjects=np.arange(len(ds)) % 3 + 1)
    path = tmp_path / "toy.npz"
    ds.save(path)  # no frame rate in the file
    quick = TrainConfig(**{**TINY.__dict__, "epochs": 1})
    unknown = run_experiment(str(path), "subject", config=quick, threads=1, progress=False)
    assert unknown.model.window_s is None and unknown.model.fps is None
    given = run_experiment(str(path), "subject", config=quick, threads=1, progress=False, fps=10)
    assert given.model.fps == 10.0 and given.model.window_s == 2.0  # 20 frames
    replace(ds, fps=20.0).save(path)
    stored = run_experiment(str(path), "subject", config=quick, threads=1, progress=False)
    assert stored.model.fps == 20.0 and stored.model.window_s == 1.0
    stored.model.save(tmp_path / "m.pt")
    from hatp.recognition.model import GestureModel

    assert GestureModel.load(tmp_path / "m.pt").window_s == 1.0


def test_cross_validation_holds_whole_training_subjects_out_and_never_the_test_part(
    tmp_path: Path,
) -> None:
    ds = toy_set(8, seed=0)  # 24 sequences, subjects 1-6 (each class 4 times each)
    path = tmp_path / "toy.npz"
    replace(ds, subjects=np.arange(len(ds.X)) % 6 + 1).save(path)
    cv = cross_validate(str(path), "subject", 2, config=TINY, threads=1)
    # The test part is every third subject (3, 6); subjects 1, 2, 4, 5 are cut in two folds.
    assert cv.by == "subject"
    assert [f.held_out for f in cv.folds] == [(1, 4), (2, 5)]
    assert [(f.train_count, f.evaluation.count) for f in cv.folds] == [(8, 8), (8, 8)]
    # Each training sequence is scored once, by the model that did not train on it.
    assert cv.pooled.count == 16
    np.testing.assert_array_equal(
        cv.pooled.confusion, sum(f.evaluation.confusion for f in cv.folds)
    )
    mean, sd = cv.mean_sd
    assert mean == pytest.approx(cv.pooled.top1)  # folds of equal size
    assert sd >= 0.0
    # More folds than subjects would split a subject's sequences over folds: refused.
    with pytest.raises(ModelError, match="4 subjects: at most 4 folds"):
        cross_validate(str(path), "subject", 5, config=TINY, threads=1)


def test_cross_validation_deals_each_class_evenly_without_subjects(tmp_path: Path) -> None:
    ds = toy_set(10, seed=0)  # 30 sequences, one subject: no subject folds
    split = np.array(["train", "train", "test"] * 10)
    path = tmp_path / "toy.npz"
    replace(ds, split=split).save(path)
    seen: list[int] = []
    cv = cross_validate(
        str(path), "given", 4, config=TINY, threads=1, on_fold=lambda k, _f: seen.append(k)
    )
    assert cv.by == "stratified" and seen == [1, 2, 3, 4]
    assert cv.pooled.count == 20  # the 20 training sequences, each once
    for fold in cv.folds:
        assert fold.held_out == ()
        assert fold.train_count == 20 - fold.evaluation.count
        per_class = fold.evaluation.confusion.sum(axis=1)
        assert per_class.max() - per_class.min() <= 1
    again = cross_validate(str(path), "given", 4, config=TINY, threads=1)
    assert [f.evaluation.count for f in again.folds] == [f.evaluation.count for f in cv.folds]
    np.testing.assert_array_equal(again.pooled.confusion, cv.pooled.confusion)
    with pytest.raises(ModelError, match="fewer than 7 folds"):
        cross_validate(str(path), "given", 7, config=TINY, threads=1)


def test_members_train_with_their_own_seeds_and_the_model_averages_them(tmp_path: Path) -> None:
    ds = toy_set(8, seed=0)
    one = train(ds, COCO19, replace(TINY, epochs=3), progress=False)
    result = train(ds, COCO19, replace(TINY, epochs=3, members=2), progress=False)
    model = result.model
    assert isinstance(model.net, Ensemble) and model.members == 2
    # Member 0 is the network the seed gives alone; member 1 trained with its own seed.
    first, second = model.net.members
    for key, value in one.model.net.state_dict().items():
        torch.testing.assert_close(first.state_dict()[key], value)
    assert not torch.equal(first.state_dict()["head.weight"], second.state_dict()["head.weight"])
    assert model.info["member_seeds"] == [0, MEMBER_SEED_STRIDE]
    assert model.info["members"] == 2 and model.info["epochs_run"] == 6
    assert result.member_epochs == ((3, 3), (3, 3))
    assert result.epochs_text == "2 networks: 3/3 epochs, best 3/3"
    raw = toy_set(2, seed=5).X
    inputs = model.inputs(raw)
    with torch.no_grad():
        mean = torch.stack([m(inputs).softmax(-1) for m in (first, second)]).mean(0)
    torch.testing.assert_close(model.probabilities(inputs), mean)
    path = tmp_path / "e.pt"
    model.save(path)
    torch.testing.assert_close(GestureModel.load(path).probabilities(inputs), mean)
    # Fine-tuning starts from one network.
    with pytest.raises(ModelError, match="--init: it averages 2 networks"):
        fine_tune(model, ds, replace(TINY, epochs=1), progress=False)
    with pytest.raises(ModelError, match="members: must be 1 or more"):
        replace(TINY, members=0)


def test_members_share_the_time_limit() -> None:
    cfg = replace(TINY, epochs=100_000, time_limit_s=1.0, members=2)
    result = train(toy_set(8, seed=3), COCO19, cfg, progress=False)
    # Each member is cut to its half of the limit, not the first taking it all.
    assert [1 <= run < 100_000 for run, _ in result.member_epochs] == [True, True]
    assert result.model.info["time_limit_s"] == 1.0
