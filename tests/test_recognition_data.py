"""Dataset format, preprocessing (NaN frames, resampling, centring) and augmentation."""

from __future__ import annotations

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
    fill_gaps,
    from_sequences,
    load_npz,
    preprocess,
    preprocess_sequence,
    resample,
    split_indices,
)
from hatp.recognition.layouts import COCO19, KINECT_V1


def _walk(t: int, v: int = 19, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(0, 0.01, (t, v, 3)), axis=0).astype(np.float32) + 1.0


def test_from_sequences_pads_with_a_mask_and_round_trips(tmp_path: Path) -> None:
    seqs = [_walk(10), _walk(25, seed=1), _walk(4, seed=2)]
    ds = from_sequences(seqs, [0, 1, 0], ("a", "b"), [1, 2, 3], "coco19", split=["train"] * 3)
    assert ds.X.shape == (3, 25, 19, 3)
    assert ds.X.dtype == np.float32
    assert ds.mask.sum(axis=1).tolist() == [10, 25, 4]
    assert np.isnan(ds.X[0, 10:]).all()
    path = tmp_path / "d.npz"
    ds.save(path)
    back = load_npz(path)
    np.testing.assert_array_equal(back.X, ds.X)
    assert back.class_names == ("a", "b")
    assert back.layout == "coco19"
    assert back.split is not None and back.split.tolist() == ["train"] * 3
    assert back.subjects.tolist() == [1, 2, 3]


def test_bad_npz_names_the_missing_key(tmp_path: Path) -> None:
    path = tmp_path / "bad.npz"
    np.savez(path, X=np.zeros((2, 5, 19, 3), np.float32), labels=np.zeros(2, np.int64))
    with pytest.raises(ModelError) as err:
        load_npz(path)
    assert err.value.issues[0].field == "class_names"
    assert err.value.issues[0].file == path


def test_resample_is_linear_in_time() -> None:
    x = np.arange(5, dtype=np.float32)[:, None, None] * np.ones((1, 2, 3), np.float32)
    y = resample(x, 9)
    np.testing.assert_allclose(y[:, 0, 0], np.linspace(0, 4, 9), atol=1e-6)
    assert resample(x[:1], 4).shape == (4, 2, 3)


def test_fill_gaps_interpolates_missing_joint_frames() -> None:
    x = np.zeros((5, 2, 3), np.float32)
    x[:, 0, 0] = [0, 1, np.nan, 3, 4]
    x[:, 1] = np.nan  # never seen: stays missing
    y = fill_gaps(x)
    assert y[2, 0, 0] == pytest.approx(2.0)
    assert np.isnan(y[:, 1]).all()


def test_preprocess_drops_nan_frames_and_padding_and_resamples() -> None:
    x = _walk(30)
    x[5] = np.nan  # a lost frame
    x[10:12, 3] = np.nan  # an occluded joint
    mask = np.ones(30, bool)
    mask[25:] = False  # padding
    x[25:] = 1e6  # must be ignored because of the mask
    cfg = PreprocessConfig(length=16)
    y = preprocess_sequence(x, mask, COCO19, cfg)
    assert y.shape == (16, 19, 3)
    assert np.isfinite(y).all()
    assert np.abs(y).max() < 100
    # centred: the pelvis averages to the origin
    np.testing.assert_allclose(y[:, COCO19.index("pelvis")].mean(axis=0), 0.0, atol=1e-5)


def test_preprocess_scales_out_body_size() -> None:
    x = _walk(20)
    cfg = PreprocessConfig(length=20)
    small = preprocess_sequence(x, None, COCO19, cfg)
    big = preprocess_sequence(2.5 * x, None, COCO19, cfg)
    np.testing.assert_allclose(small, big, atol=1e-4)


def test_preprocess_never_crashes_on_empty_input() -> None:
    x = np.full((12, 20, 3), np.nan, np.float32)
    y = preprocess_sequence(x, None, KINECT_V1, PreprocessConfig(length=8, view=True))
    assert y.shape == (8, 20, 3)
    assert np.isnan(y).all()
    ds = SkeletonDataset(
        X=np.stack([x, _walk(12, v=20)]),
        labels=np.array([0, 1]),
        class_names=("a", "b"),
        subjects=np.array([1, 2]),
        layout="kinect_v1",
        mask=np.ones((2, 12), bool),
    )
    assert preprocess(ds, KINECT_V1, PreprocessConfig(length=8)).shape == (2, 8, 20, 3)


def test_view_normalisation_turns_the_shoulders_onto_x() -> None:
    x = _walk(10)
    r, left = COCO19.lateral or (0, 0)
    x[:, r] = [0.0, 1.5, 0.0]
    x[:, left] = [0.0, 1.5, 0.4]  # shoulders along z: the person faces sideways
    y = preprocess_sequence(x, None, COCO19, PreprocessConfig(length=10, scale=False, view=True))
    axis = (y[:, left] - y[:, r]).mean(axis=0)
    assert axis[0] == pytest.approx(0.4, abs=1e-4)
    assert axis[2] == pytest.approx(0.0, abs=1e-4)


def test_augment_keeps_shape_and_missing_joints_and_is_seeded() -> None:
    x = torch.from_numpy(np.stack([_walk(16, seed=s) for s in range(4)]))
    x[0, :, 5] = float("nan")
    cfg = AugmentConfig(joint_dropout=0.2)
    a = augment(x, cfg, 1, torch.Generator().manual_seed(3))
    b = augment(x, cfg, 1, torch.Generator().manual_seed(3))
    assert a.shape == x.shape
    assert torch.isnan(a[0, :, 5]).all()
    torch.testing.assert_close(a, b, equal_nan=True)
    assert not torch.allclose(torch.nan_to_num(a), torch.nan_to_num(x))
    # rotation and scaling keep bone lengths within the scale range
    none = AugmentConfig(crop=0, warp=0, joint_dropout=0, scale=0)
    c = augment(x, none, 1, torch.Generator().manual_seed(0))
    torch.testing.assert_close(c[1:].norm(dim=-1), x[1:].norm(dim=-1), rtol=1e-4, atol=1e-4)


def _subjects_ds() -> SkeletonDataset:
    n = 12
    return SkeletonDataset(
        X=np.zeros((n, 4, 19, 3), np.float32),
        labels=np.arange(n) % 2,
        class_names=("a", "b"),
        subjects=np.repeat([1, 2, 3, 4, 5, 6], 2),
        layout="coco19",
        mask=np.ones((n, 4), bool),
    )


def test_subject_split_holds_out_every_third_subject() -> None:
    train, test, held = split_indices(_subjects_ds(), "subject")
    assert held == (3, 6)
    assert set(_subjects_ds().subjects[test]) == {3, 6}
    assert not set(train) & set(test)
    _, test2, _ = split_indices(_subjects_ds(), "subject", (1,))
    assert test2.tolist() == [0, 1]


def test_given_split_needs_a_split_array() -> None:
    with pytest.raises(ModelError, match="no given"):
        split_indices(_subjects_ds(), "given")


def _arrays(n: int = 3, t: int = 6) -> dict[str, np.ndarray]:
    return {
        "X": np.zeros((n, t, 19, 3), np.float32),
        "labels": np.arange(n) % 2,
        "class_names": np.array(["a", "b"]),
        "subjects": np.arange(n),
        "layout": np.array("coco19"),
    }


def test_lengths_stand_in_for_the_mask_and_fps_is_kept(tmp_path: Path) -> None:
    path = tmp_path / "d.npz"
    np.savez(path, **_arrays(), lengths=np.array([6, 2, 4]), fps=np.array(12.0))
    ds = load_npz(path)
    assert ds.mask.sum(axis=1).tolist() == [6, 2, 4]
    assert ds.mask[1].tolist() == [True, True, False, False, False, False]
    assert ds.fps == 12.0 and ds.window_s() == round(4 / 12, 3)
    ds.save(tmp_path / "again.npz")
    back = load_npz(tmp_path / "again.npz")
    assert back.fps == 12.0 and (back.mask == ds.mask).all()
    assert ds.subset(np.array([0])).fps == 12.0
    no_rate = tmp_path / "n.npz"
    np.savez(no_rate, **_arrays(), mask=np.ones((3, 6), bool))
    assert load_npz(no_rate).fps is None and load_npz(no_rate).window_s() is None


@pytest.mark.parametrize(
    ("extra", "field", "words"),
    [
        ({}, "mask", "neither"),
        ({"mask": np.ones((3, 6), bool), "lengths": np.array([1, 1, 1])}, "mask", "both"),
        ({"lengths": np.array([1, 7, 1])}, "lengths", "1..6"),
        ({"lengths": np.array([1.0, 2.0, 3.0])}, "lengths", "integers"),
        ({"mask": np.ones((3, 5), bool)}, "mask", "expected (3, 6)"),
        ({"mask": np.ones((3, 6), bool), "fps": np.array(-30.0)}, "fps", "frame rate"),
        ({"mask": np.ones((3, 6), bool), "fps": np.array([30.0, 30.0])}, "fps", "frame rate"),
    ],
)
def test_mask_lengths_and_fps_errors_name_file_and_field(
    tmp_path: Path, extra: dict[str, np.ndarray], field: str, words: str
) -> None:
    path = tmp_path / "bad.npz"
    np.savez(path, **_arrays(), **extra)
    with pytest.raises(ModelError, match=words.replace("(", r"\(").replace(")", r"\)")) as err:
        load_npz(path)
    assert err.value.issues[0].field == field and err.value.issues[0].file == path


def test_a_layout_path_in_a_file_is_read_relative_to_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from hatp.recognition.layouts import get_layout

    folder = tmp_path / "data"
    folder.mkdir()
    (folder / "mine.yaml").write_text(
        "name: mine\njoints: [a, b]\nbones: [[a, b]]\ncenter: a\nvertical: y-down\n"
    )
    arrays = {**_arrays(), "X": np.zeros((3, 6, 2, 3), np.float32)}
    np.savez(folder / "d.npz", **{**arrays, "layout": np.array("mine.yaml")}, lengths=[6, 6, 6])
    monkeypatch.chdir(tmp_path)  # not the data's folder
    ds = load_npz(Path("data/d.npz"))
    assert Path(ds.layout) == Path("data/mine.yaml")
    assert get_layout(ds.layout).vertical_sign == -1
    np.savez(folder / "e.npz", **{**arrays, "layout": np.array("gone.yaml")}, lengths=[6, 6, 6])
    with pytest.raises(ModelError, match="relative to the folder") as err:
        load_npz(folder / "e.npz")
    assert err.value.issues[0].field == "layout"


def test_a_window_without_its_centre_joints_is_preprocessed_without_a_warning() -> None:
    import warnings

    from hatp.recognition.data import PreprocessConfig, preprocess_sequence
    from hatp.recognition.layouts import get_layout

    layout = get_layout("coco19")
    x = np.random.default_rng(0).normal(size=(40, layout.num_joints, 3)).astype(np.float32)
    x[:, list(layout.centre)] = np.nan  # the pelvis never seen
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        y = preprocess_sequence(x, None, layout, PreprocessConfig(length=32))
    assert y.shape == (32, layout.num_joints, 3)
    assert (
        np.isnan(y[:, list(layout.centre)]).all()
        and np.isfinite(np.delete(y, layout.centre, 1)).all()
    )
