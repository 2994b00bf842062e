"""``hatp train``, ``hatp evaluate``, ``hatp synth-stream``: outputs, files, user errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hatp.cli import app
from hatp.recognition.data import SkeletonDataset
from hatp.recognition.model import GestureModel
from hatp.recognition.stream import load_recording

runner = CliRunner()


def toy_npz(path: Path, subjects: bool = True) -> Path:
    rng = np.random.default_rng(0)
    n = 48
    x = rng.normal(0, 0.3, (n, 12, 8, 3)).astype(np.float32)
    labels = np.arange(n) % 2
    x[labels == 1, :, 1, 1] += np.linspace(0, 2, 12, dtype=np.float32)  # class 1 raises a hand
    SkeletonDataset(
        X=x,
        labels=labels,
        class_names=("still", "raise"),
        subjects=(np.arange(n) % 6 + 1) if subjects else np.full(n, -1),
        layout="natops8",
        mask=np.ones((n, 12), bool),
        split=np.array(["train", "test"] * (n // 2)),
    ).save(path)
    return path


def test_help_does_not_import_torch() -> None:
    code = "import sys, hatp.cli; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_train_then_evaluate(tmp_path: Path) -> None:
    data = toy_npz(tmp_path / "toy.npz")
    model = tmp_path / "toy.pt"
    png = tmp_path / "cm.png"
    args = [
        "train",
        "--data",
        str(data),
        "--split",
        "subject",
        "--epochs",
        "2",
        "--out",
        str(model),
        "--threads",
        "1",
        "--confusion",
        str(png),
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "Top-1" in result.output
    gm = GestureModel.load(model)
    assert gm.info["split"] == "subject"
    assert gm.info["test_subjects"] == [3, 6]
    assert gm.class_names == ("still", "raise")
    assert png.exists()
    result = runner.invoke(app, ["evaluate", str(model), "--data", str(data)])
    assert result.exit_code == 0, result.output
    assert "16 sequences" in result.output  # the held-out subjects 3 and 6, 8 each
    assert "raise" in result.output


def test_user_errors_are_one_line_and_exit_2(tmp_path: Path) -> None:
    result = runner.invoke(app, ["train", "--data", str(tmp_path / "none.npz")])
    assert result.exit_code == 2
    assert "error:" in result.output and "none.npz" in result.output
    assert "Traceback" not in result.output
    data = toy_npz(tmp_path / "nosub.npz", subjects=False)
    result = runner.invoke(app, ["train", "--data", str(data), "--split", "subject"])
    assert result.exit_code == 2
    assert "no subject ids" in result.output
    result = runner.invoke(app, ["train", "--data", str(data), "--layout", "nolayout"])
    assert result.exit_code == 2
    assert "unknown layout" in result.output
    result = runner.invoke(app, ["evaluate", str(tmp_path / "none.pt"), "--data", str(data)])
    assert result.exit_code == 2


def test_synth_stream_writes_a_recording(tmp_path: Path) -> None:
    out = tmp_path / "s.npz"
    result = runner.invoke(app, ["synth-stream", str(out), "--script", "DrapeNext,walking"])
    assert result.exit_code == 0, result.output
    rec = load_recording(out)
    assert [s[0] for s in rec.segments] == ["DrapeNext", "walking"]
    assert rec.joints.shape[1:] == (19, 3)
    result = runner.invoke(app, ["synth-stream", str(out), "--script", "juggling"])
    assert result.exit_code == 2


def test_train_writes_its_model_under_out_by_default(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    data = toy_npz(tmp_path / "toy.npz")
    monkeypatch.chdir(tmp_path)
    args = ["train", "--data", str(data), "--epochs", "1", "--threads", "1"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert (tmp_path / "out" / "toy.pt").exists()
    assert not (tmp_path / "toy.pt").exists()


EXAMPLE = Path(__file__).resolve().parents[1] / "examples/draping/skeletons/synthetic_stream.npz"


def test_recognise_options_reach_the_recogniser_and_a_hopeless_stream_is_explained(
    tmp_path: Path,
) -> None:
    from hatp.recognition.stream import Recording

    rec = load_recording(EXAMPLE)
    slow = tmp_path / "slow.npz"
    Recording(rec.times[::5], rec.joints[::5], rec.layout, rec.segments).save(slow)  # 6 fps
    result = runner.invoke(app, ["recognise", str(slow)])
    assert result.exit_code == 0, result.output
    gestures = [n for n, _, _ in rec.segments if n[0].isupper()]
    assert [line.split()[2] for line in result.output.splitlines() if " s  " in line] == gestures
    assert "warning" not in result.output
    # gaps of 0.17 s are holes with --max-gap 0.1: nothing, and the reason, once
    result = runner.invoke(app, ["recognise", str(slow), "--max-gap", "0.1", "--hop", "0.5"])
    assert result.exit_code == 0, result.output
    assert result.output.count("warning:") == 1
    assert "6.0 frames/s" in result.output and "--min-coverage is 60%" in result.output
    result = runner.invoke(app, ["recognise", str(slow), "--window", "100"])
    assert "shorter than the model's 100 s window" in result.output
    result = runner.invoke(app, ["recognise", str(slow), "--min-coverage", "2"])
    assert result.exit_code == 2


def test_stream_option_defaults_are_the_recognisers() -> None:
    from dataclasses import fields

    from hatp.cli.recognition import CONFIG_NAMES, STREAM_DEFAULTS, StreamOptions
    from hatp.recognition.stream import SETTINGS, StreamConfig

    config, options = StreamConfig(), StreamOptions()
    assert options.config() == config and options.given() == {} and options.args() == []
    # Every setting is an option; a class's own threshold is the one that takes a list.
    assert {*STREAM_DEFAULTS, "class_threshold"} == {f.name for f in fields(StreamOptions)}
    assert {CONFIG_NAMES.get(n, n) for n in STREAM_DEFAULTS} | {"class_thresholds"} == set(SETTINGS)
    for name, value in STREAM_DEFAULTS.items():
        assert value == getattr(config, CONFIG_NAMES.get(name, name))
    # The help names the defaults, and 0 turns the optional re-arming rules off.
    result = runner.invoke(app, ["recognise", "--help"], env={"COLUMNS": "400"})
    assert "default: the model's, else 0.6)" in result.output
    assert "0: never; default: the model's, else off" in result.output
    off = StreamOptions(rearm_drop=0, repeat=0, threshold=0.7)
    assert off.given() == {"rearm_drop": None, "repeat_s": None, "threshold": 0.7}


def test_train_and_evaluate_print_the_per_class_table_and_confusion_matrix(
    tmp_path: Path,
) -> None:
    data = toy_npz(tmp_path / "toy.npz")
    model = tmp_path / "toy.pt"
    args = ["train", "--data", str(data), "--epochs", "2", "--threads", "1", "--out", str(model)]
    for result in (
        runner.invoke(app, args),
        runner.invoke(app, ["evaluate", str(model), "--data", str(data)]),
    ):
        assert result.exit_code == 0, result.output
        lines = result.output.splitlines()
        head = next(i for i, line in enumerate(lines) if line.split()[:2] == ["#", "class"])
        rows = [line.split() for line in lines[head + 1 : head + 3]]
        assert [r[:3] for r in rows] == [["0", "still", "8"], ["1", "raise", "8"]]
        k = lines.index("confusion (rows true, columns predicted):")
        assert lines[k + 1].split() == ["0", "1"]
        matrix = [[0 if v == "." else int(v) for v in line.split()[1:]] for line in lines[k + 2 :]]
        gm = GestureModel.load(model)
        from hatp.recognition.evaluate import evaluate
        from hatp.recognition.train import test_part

        assert matrix == evaluate(gm, test_part(str(data), gm)).confusion.tolist()
        assert not list(tmp_path.glob("*.png"))


def test_train_takes_fps_and_a_time_limit_and_the_node_takes_the_stream_options(
    tmp_path: Path,
) -> None:
    data = toy_npz(tmp_path / "toy.npz")
    model = tmp_path / "toy.pt"
    args = ["train", "--data", str(data), "--epochs", "3", "--threads", "1", "--out", str(model)]
    result = runner.invoke(app, [*args, "--fps", "24", "--time-limit", "60"])
    assert result.exit_code == 0, result.output
    assert "streaming window 0.5 s at 24 fps" in result.output  # 12 frames
    gm = GestureModel.load(model)
    assert (gm.window_s, gm.fps, gm.info["time_limit_s"]) == (0.5, 24.0, 60.0)
    result = runner.invoke(app, [*args, "--fps", "0"])
    assert result.exit_code == 2
    result = runner.invoke(app, ["node", "recogniser", "--help"], env={"COLUMNS": "200"})
    for option in ("--window", "--hop", "--threshold", "--min-coverage", "--max-gap", "--threads"):
        assert option in result.output


def test_train_cv_reports_folds_and_writes_no_model(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    data = toy_npz(tmp_path / "toy.npz")
    monkeypatch.chdir(tmp_path)
    png = tmp_path / "cv.png"
    args = ["train", "--data", str(data), "--cv", "2", "--epochs", "1", "--threads", "1"]
    result = runner.invoke(app, [*args, "--confusion", str(png)])
    assert result.exit_code == 0, result.output
    # Subjects 3 and 6 are the test part; 1, 2, 4, 5 are cut in two folds of 16 sequences.
    assert "training part, the test part unused: 2 folds of the 32 training" in result.output
    assert "fold 1/2: held out 1, 4 (16 sequences)" in result.output
    assert "fold 2/2: held out 2, 5 (16 sequences)" in result.output
    assert "cross-validated Top-1" in result.output and "/32;" in result.output
    assert "confusion (rows true" in result.output
    assert "no model written" in result.output
    assert png.exists() and not (tmp_path / "out").exists()
    for bad, message in (
        (["--out", "m.pt"], "--out: not with --cv"),
        (["--shots", "2"], "--shots: not with --cv"),
    ):
        result = runner.invoke(app, [*args, *bad])
        assert result.exit_code == 2, result.output
        assert message in result.output and "Traceback" not in result.output
    result = runner.invoke(app, ["train", "--data", str(data), "--cv", "5"])  # 4 subjects
    assert result.exit_code == 2, result.output
    assert result.output.strip().splitlines() == [
        "error: --cv: the training part has 4 subjects: at most 4 folds (each holds out whole "
        "subjects)"
    ]
    result = runner.invoke(app, ["train", "--streams", str(tmp_path), "--cv", "2"])
    assert result.exit_code == 2 and "only with --data" in result.output


def test_train_members_writes_an_ensemble_the_other_commands_use(tmp_path: Path) -> None:
    data = toy_npz(tmp_path / "toy.npz")
    model = tmp_path / "two.pt"
    args = ["train", "--data", str(data), "--epochs", "2", "--threads", "1", "--members", "2"]
    result = runner.invoke(app, [*args, "--out", str(model)])
    assert result.exit_code == 0, result.output
    assert "(2 networks: 2/2 epochs, best" in result.output, result.output
    gm = GestureModel.load(model)
    assert gm.members == 2 and gm.info["member_seeds"] == [0, 1000]
    # evaluate and recognise take it as any model.
    result = runner.invoke(app, ["evaluate", str(model), "--data", str(data)])
    assert result.exit_code == 0 and "16 sequences" in result.output, result.output
    result = runner.invoke(app, [*args[:-2], "--cv", "2", "--members", "2"])
    assert result.exit_code == 0, result.output
    assert "fold 1/2" in result.output and "(4 epochs)" in result.output  # 2 networks x 2
    for bad, message in (
        (["--init", str(model)], "--init: it averages 2 networks; fine-tuning starts from one"),
        (["--members", "0"], "--members"),
    ):
        result = runner.invoke(app, ["train", "--data", str(data), "--epochs", "1", *bad])
        assert result.exit_code == 2, result.output
        assert message in result.output and "Traceback" not in result.output
    one = tmp_path / "one.pt"
    assert runner.invoke(app, [*args[:-2], "--out", str(one)]).exit_code == 0
    result = runner.invoke(app, [*args, "--init", str(one)])
    assert result.exit_code == 2
    assert "--members: not with --init" in result.output
    result = runner.invoke(app, ["train", "--streams", str(tmp_path), "--members", "2"])
    assert result.exit_code == 2 and "--members: only with --data" in result.output
