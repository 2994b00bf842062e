"""Bring your own gestures: training from labelled streams, fine-tuning a model on new classes,
few-shot draws, and the commands' user errors."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from hatp.cli import app
from hatp.errors import ModelError
from hatp.recognition.data import AugmentConfig, PreprocessConfig, SkeletonDataset
from hatp.recognition.layouts import COCO19
from hatp.recognition.model import DRAPING_MODEL, BlockConfig, GestureModel, STGCNConfig
from hatp.recognition.stream import Recording, load_recording
from hatp.recognition.synthetic import Subject, synthetic_performance
from hatp.recognition.train import PER_ACTION, TrainConfig, fine_tune, select_shots, train

runner = CliRunner()

TINY = TrainConfig(
    epochs=4,
    batch_size=8,
    lr=1e-2,
    val_fraction=0.0,
    threads=1,
    model=STGCNConfig(blocks=(BlockConfig(16), BlockConfig(16, stride=2)), temporal_kernel=3),
    preprocess=PreprocessConfig(length=16),
    augment=AugmentConfig(joint_dropout=0.0),
)


def toy_set(classes: tuple[str, ...], n_per_class: int, seed: int) -> SkeletonDataset:
    """Each class moves one wrist (or none, for ``still``) up, in coco19."""
    joints = {"right up": "r_wrist", "left up": "l_wrist", "still": None, "both": "r_elbow"}
    rng = np.random.default_rng(seed)
    base = np.random.default_rng(99).normal(0, 0.3, (19, 3)).astype(np.float32)
    t = np.linspace(0, 1, 20, dtype=np.float32)
    xs, labels = [], []
    for label, name in enumerate(classes):
        for _ in range(n_per_class):
            x = np.repeat(base[None], 20, axis=0) + rng.normal(0, 0.03, (20, 19, 3))
            joint = joints[name]
            if joint is not None:
                x[:, COCO19.index(joint), 1] += 0.8 * t
            xs.append(x)
            labels.append(label)
    x = np.stack(xs).astype(np.float32)
    return SkeletonDataset(
        X=x,
        labels=np.array(labels),
        class_names=classes,
        subjects=np.zeros(len(x), dtype=np.int64),
        layout="coco19",
        mask=np.ones(x.shape[:2], bool),
    )


def backbone(model: GestureModel) -> dict[str, torch.Tensor]:
    return {k: v for k, v in model.net.state_dict().items() if not k.startswith("head.")}


def test_fine_tuning_keeps_the_backbone_and_maps_the_head_by_class_name() -> None:
    base = train(toy_set(("right up", "left up", "still"), 8, 0), COCO19, TINY, progress=False)
    new = toy_set(("both", "still"), 4, 1)
    # No step moves a weight (lr 0, batch norm frozen): what fine-tuning starts from.
    start = fine_tune(base.model, new, replace(TINY, lr=0.0, freeze_epochs=4), False).model
    for k, v in backbone(base.model).items():
        assert torch.equal(v, backbone(start)[k]), k
    assert start.class_names == ("both", "still")
    old_head, head = base.model.net.head, start.net.head
    assert torch.equal(head.weight[1], old_head.weight[2]) and head.bias[1] == old_head.bias[2]
    assert not torch.equal(head.weight[0], old_head.weight[0])
    assert start.info["reused_classes"] == ["still"]
    assert start.preprocess == base.model.preprocess
    # Frozen for every epoch: the backbone (batch-norm statistics included) stays, the head
    # learns.
    frozen = fine_tune(base.model, new, replace(TINY, freeze_epochs=4), progress=False).model
    for k, v in backbone(base.model).items():
        assert torch.equal(v, backbone(frozen)[k]), k
    assert not torch.equal(frozen.net.head.weight, head.weight)
    thawed = fine_tune(base.model, new, replace(TINY, freeze_epochs=1), progress=False).model
    assert any(not torch.equal(v, backbone(thawed)[k]) for k, v in backbone(base.model).items())
    # The base model itself is untouched.
    assert base.model.class_names == ("right up", "left up", "still")


def test_fine_tuning_refuses_another_layout() -> None:
    base = train(toy_set(("right up", "still"), 4, 0), COCO19, replace(TINY, epochs=1), False)
    natops = SkeletonDataset(
        X=np.zeros((4, 10, 8, 3), np.float32),
        labels=np.array([0, 0, 1, 1]),
        class_names=("a", "b"),
        subjects=np.zeros(4, np.int64),
        layout="natops8",
        mask=np.ones((4, 10), bool),
    )
    with pytest.raises(ModelError, match=r"natops8.*coco19.*retarget"):
        fine_tune(base.model, natops, TINY, progress=False)


def test_shots_draws_k_per_class_the_same_way_for_the_same_seed() -> None:
    labels = np.array([0] * 10 + [1] * 2 + [2] * 7)
    picked = select_shots(labels, 3, seed=5)
    assert np.bincount(labels[picked]).tolist() == [3, 2, 3]  # class 1 has only two
    assert (np.diff(picked) > 0).all()
    assert np.array_equal(picked, select_shots(labels, 3, seed=5))
    assert any(not np.array_equal(picked, select_shots(labels, 3, seed=s)) for s in range(1, 6))
    kept = select_shots(labels, 1, seed=0, keep_all=[2])
    assert np.bincount(labels[kept]).tolist() == [1, 1, 7]
    with pytest.raises(ModelError, match="--shots"):
        select_shots(labels, 0, seed=0)


# --- hatp train --streams / --init ---

GESTURES = ("Detection", "DrapeNext", "Inspection")


def performance(path: Path, subject: int, repetitions: int = 3) -> Recording:
    rng = np.random.default_rng(subject)
    script = [g for _ in range(repetitions) for g in (*GESTURES, "walking")]
    rng.shuffle(script)
    rec = synthetic_performance(script, Subject.sample(subject, rng), rng)
    rec.save(path)
    return rec


@pytest.fixture(scope="module")
def streams(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three operators' labelled streams (segments stored in the .npz) in ``train/``, a fourth
    one's in ``test/`` labelled by a CSV of action points."""
    root = tmp_path_factory.mktemp("streams")
    (root / "train").mkdir()
    (root / "test").mkdir()
    for subject in (1, 2, 3):
        performance(root / "train" / f"op{subject}.npz", subject)
    rec = performance(root / "test" / "op4.npz", 4)
    bare = Recording(rec.times, rec.joints, rec.layout)
    bare.save(root / "test" / "op4.npz")
    rows = [f"{n},{e:.2f}" for n, _, e in rec.segments if n in GESTURES]
    (root / "test" / "op4.labels.csv").write_text("label,time\n" + "\n".join(rows) + "\n")
    return root


def test_train_from_streams_gives_a_model_whose_events_on_a_held_out_stream_are_right(
    streams: Path, tmp_path: Path
) -> None:
    model = tmp_path / "mine.pt"
    args = [
        "train",
        "--streams",
        str(streams / "train"),
        "--test-streams",
        str(streams / "test"),
        "--background",
        "walking",
        "--epochs",
        "12",
        "--threads",
        "1",
        "--out",
        str(model),
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    gm = GestureModel.load(model)
    assert gm.class_names == (*GESTURES, "unknown")
    assert gm.window_s is not None and 1.0 < gm.window_s < 4.0
    assert gm.fps == pytest.approx(30.0, abs=0.5)
    assert "held-out windows" in result.output and "confusion" in result.output
    out = tmp_path / "events.json"
    evaluate = ["evaluate", str(model), "--streams", str(streams / "test"), "--json", str(out)]
    assert runner.invoke(app, evaluate).exit_code == 0
    report = json.loads(out.read_text())
    assert report["overall"]["actions"] == 9
    assert report["overall"]["f1"] >= 0.8, report


def test_train_tune_folds_stores_a_rule_tuned_on_the_training_streams_alone(
    streams: Path, tmp_path: Path
) -> None:
    from hatp.recognition.stream import configured

    model = tmp_path / "tuned.pt"
    args = ["train", "--streams", str(streams / "train"), "--test-streams", str(streams / "test")]
    args += ["--background", "walking", "--epochs", "1", "--threads", "1", "--out", str(model)]
    tuning = ["--tune-folds", "3", "--max-false-rate", "2", "--tune-classes"]
    result = runner.invoke(app, [*args, *tuning])
    assert result.exit_code == 0, result.output
    assert "settings tried (each gesture's own threshold too)" in result.output
    # Each training stream is classified by a model trained on the other two.
    for k, name in enumerate(("op1", "op2", "op3"), 1):
        assert f"rule tuning, part {k} of 3 (stream {name}.npz): a model trained on the " in (
            result.output
        )
    assert "other 2 streams classifies its 1" in result.output
    gm = GestureModel.load(model)
    facts = gm.info["stream_tuning"]
    # The held-out stream (op4) is not tuned on.
    assert facts["streams"] == 3 and facts["max_false_per_minute"] == 2
    assert facts["tuned_on"].startswith("3 parts of the training streams")
    assert "decision rule (3 parts, " in result.output
    assert "s): tuned on 3 streams" in result.output
    assert "events on the held-out streams (streaming recogniser, the tuned rule)" in result.output
    # What train reported on the held-out stream is what the stored rule gives there.
    out = tmp_path / "events.json"
    evaluate = ["evaluate", str(model), "--streams", str(streams / "test"), "--json", str(out)]
    check = runner.invoke(app, evaluate)
    assert check.exit_code == 0 and "decision rule: the model's rule, tuned on 3" in check.output
    table = check.output.split("decision rule:")[0].strip()
    assert table in result.output
    assert configured(gm).threshold == gm.info["stream"]["threshold"]


def test_init_fine_tunes_the_shipped_model_on_a_new_class_list(
    streams: Path, tmp_path: Path
) -> None:
    # The operator's own name for raising one hand, and two of the shipped gestures.
    mine = tmp_path / "mine"
    mine.mkdir()
    for subject in (1, 2, 3):
        rec = load_recording(streams / "train" / f"op{subject}.npz")
        rows = [
            f"{'RaiseHand' if n == 'Inspection' else n},{s:.2f},{e:.2f}"
            for n, s, e in rec.segments
            if n in GESTURES
        ]
        Recording(rec.times, rec.joints, rec.layout).save(mine / f"op{subject}.npz")
        (mine / f"op{subject}.labels.csv").write_text("label,start,end\n" + "\n".join(rows))
    model = tmp_path / "ft.pt"
    args = [
        "train",
        "--streams",
        str(mine),
        "--init",
        str(DRAPING_MODEL),
        "--shots",
        "3",
        "--classes",
        "RaiseHand,DrapeNext,Detection",
        "--test-fraction",
        "0",
        "--epochs",
        "12",
        "--threads",
        "1",
        "--out",
        str(model),
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "held out: none" in result.output
    gm, shipped = GestureModel.load(model), GestureModel.load(DRAPING_MODEL)
    assert gm.class_names == ("RaiseHand", "DrapeNext", "Detection", "unknown")
    assert gm.info["reused_classes"] == ["DrapeNext", "Detection", "unknown"]
    assert gm.info["shots"] == 3 and gm.window_s == shipped.window_s
    # 3 actions per gesture, PER_ACTION windows each; every unknown window
    each = 3 * PER_ACTION
    assert f"RaiseHand {each}, DrapeNext {each}, Detection {each}, unknown " in result.output
    test = load_recording(streams / "test" / "op4.npz")
    labels = (streams / "test" / "op4.labels.csv").read_text().replace("Inspection", "RaiseHand")
    held = tmp_path / "held"
    held.mkdir()
    test.save(held / "op4.npz")
    (held / "op4.labels.csv").write_text(labels)
    out = tmp_path / "ft.json"
    evaluate = ["evaluate", str(model), "--streams", str(held), "--json", str(out)]
    assert runner.invoke(app, evaluate).exit_code == 0
    report = json.loads(out.read_text())
    assert report["per_class"]["RaiseHand"]["hits"] >= 2, report
    assert report["overall"]["f1"] >= 0.8, report


def test_train_streams_user_errors_are_one_line_and_exit_2(streams: Path, tmp_path: Path) -> None:
    def fails(args: list[str], *needles: str) -> None:
        result = runner.invoke(app, ["train", *args, "--epochs", "1", "--threads", "1"])
        assert result.exit_code == 2, result.output
        assert "Traceback" not in result.output
        lines = [line for line in result.output.splitlines() if line.strip()]
        assert len(lines) == 1, result.output
        for needle in needles:
            assert needle in result.output, result.output

    empty = tmp_path / "empty"
    empty.mkdir()
    fails(["--streams", str(empty)], "no .npz streams")
    bare = tmp_path / "bare"
    bare.mkdir()
    rec = load_recording(streams / "test" / "op4.npz")
    rec.save(bare / "a.npz")
    fails(["--streams", str(bare)], "no labelled stream", "labels.csv")
    fails(
        ["--streams", str(streams / "train"), "--classes", "Detection,DrapeNext"],
        "op1.npz",
        "unknown label",
    )
    fails(
        [
            "--streams",
            str(streams / "train"),
            "--classes",
            "Detection,Waving",
            "--background",
            "walking,Inspection,DrapeNext",
        ],
        "no labelled example of Waving",
    )
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    (mixed / "b.labels.csv").write_text("label,time\nwave,1.0\n")
    rec.save(mixed / "a.npz")
    (mixed / "a.labels.csv").write_text("label,time\nwave,1.0\n")
    natops = Recording(rec.times, rec.joints[:, :8], "natops8")
    natops.save(mixed / "b.npz")
    fails(["--streams", str(mixed)], "b.npz", "layout")
    fails(["--streams", str(streams / "train"), "--data", "x.npz"], "either --data or --streams")
    fails(["--streams", str(streams / "train"), "--freeze-epochs", "2"], "--init")
    fails(["--streams", str(streams / "train"), "--fps", "30"], "--fps: only with --data")
    fails(["--data", "synthetic", "--classes", "a,b"], "--classes: only with --streams")
    fails(["--streams", str(streams / "train"), "--init", str(tmp_path / "none.pt")], "none.pt")
    fails(["--streams", str(mixed / "b.npz"), "--init", str(DRAPING_MODEL)], "b.npz")
    # 3 streams, one held out: 2 to tune on.
    fails(["--streams", str(streams / "train"), "--tune-folds", "3"], "--tune-folds", "2 to 2")
    fails(["--data", "synthetic", "--tune-folds", "2"], "--tune-folds: only with --streams")
    fails(["--data", "synthetic", "--tune-classes"], "--tune-classes: only with --streams")
    fails(["--streams", str(streams / "train"), "--tune-classes"], "--tune-classes", "--tune-folds")


def test_init_with_data_fine_tunes_on_k_shots_of_a_dataset(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    labels = np.arange(48) % 2
    x = rng.normal(0, 0.3, (48, 12, 8, 3)).astype(np.float32)
    x[labels == 1, :, 1, 1] += np.linspace(0, 2, 12, dtype=np.float32)  # "raise" lifts a hand
    data = tmp_path / "toy.npz"
    SkeletonDataset(
        X=x,
        labels=labels,
        class_names=("still", "raise"),
        subjects=np.arange(48) % 6 + 1,
        layout="natops8",
        mask=np.ones((48, 12), bool),
    ).save(data)
    base = tmp_path / "base.pt"
    common = ["--epochs", "1", "--threads", "1", "--data", str(data)]
    assert runner.invoke(app, ["train", *common, "--out", str(base)]).exit_code == 0
    tuned = tmp_path / "tuned.pt"
    args = ["train", *common, "--init", str(base), "--shots", "2", "--out", str(tuned)]
    result = runner.invoke(app, [*args, "--freeze-epochs", "1"])
    assert result.exit_code == 0, result.output
    assert "4 train / 16 test sequences" in result.output  # 2 per class; subjects 3 and 6
    gm = GestureModel.load(tuned)
    assert gm.info["shots"] == 2 and gm.info["freeze_epochs"] == 1
    assert gm.info["reused_classes"] == ["still", "raise"]
    # Another layout than the model's, which no retargeting gives: one line, exit 2.
    coco = GestureModel.load(DRAPING_MODEL)
    coco.save(tmp_path / "coco.pt")
    result = runner.invoke(app, ["train", *common, "--init", str(tmp_path / "coco.pt")])
    assert result.exit_code == 2 and "natops8" in result.output and "coco19" in result.output
