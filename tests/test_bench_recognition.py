"""Recognition benchmark: mean ± sd over seeds, leave-one-subject-out, and the runs end to end on
a tiny budget (the public datasets are skipped without the shared folder)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hatp.bench.recognition import (
    STREAM_CONFIG,
    STREAM_TARGETS,
    detection_windows,
    format_mean_sd,
    kept_folds,
    leave_one_subject_out,
    mean_sd,
    run_benchmark,
    run_stream_benchmark,
    stream_summary,
    tune_stream_rule,
)
from hatp.errors import ModelError
from hatp.recognition.data import skeleton_root
from hatp.recognition.layouts import get_layout
from hatp.recognition.model import STGCN, STGCNConfig
from hatp.recognition.stream import StreamConfig, plain
from hatp.recognition.synthetic import SyntheticConfig, synthetic_dataset
from hatp.recognition.tuning import tuning_folds


def needs(name: str) -> pytest.MarkDecorator:
    return pytest.mark.skipif(
        not (skeleton_root() / name).is_dir(),
        reason=f"{name} not found under {skeleton_root()} (set HATP_SHARED)",
    )


def test_mean_and_sample_sd_leave_out_what_is_unknown() -> None:
    stats = mean_sd([0.90, 0.92, 0.94, None, math.nan])
    assert stats == {"mean": 0.92, "sd": 0.02, "n": 3}
    assert format_mean_sd(stats) == "0.920 ± 0.020"
    assert format_mean_sd(mean_sd([0.5]), 2) == "0.50 ± 0.00"
    assert mean_sd([None]) == {"mean": None, "sd": None, "n": 0}
    assert format_mean_sd(mean_sd([])) == "-"


def detection_run(
    seed: int, f1: float, latency: float | None, false_per_min: float
) -> dict[str, Any]:
    return {
        "seed": seed,
        "overall": {"f1": f1, "precision": f1, "recall": f1, "median_latency_s": latency},
        "false_events_per_minute": false_per_min,
        "train_seconds": 10.0 * (seed + 1),
        "epochs_run": 6,
        "detect_seconds": 5.0,
    }


def test_stream_figures_aggregate_over_seeds_and_the_targets_apply_to_the_means() -> None:
    runs = [detection_run(0, 0.88, 0.1, 0.5), detection_run(1, 0.92, None, 1.5)]
    out = stream_summary(runs)
    summary = out["summary"]
    assert summary["f1"] == {"mean": 0.9, "sd": pytest.approx(0.0283, abs=1e-4), "n": 2}
    assert summary["median_latency_s"] == {"mean": 0.1, "sd": 0.0, "n": 1}  # no hits: left out
    assert summary["false_per_minute"]["mean"] == 1.0
    assert summary["train_seconds"]["mean"] == 15.0
    assert out["meets"] == {"f1": True, "median_latency_s": True, "false_per_minute": True}
    worse = stream_summary([detection_run(0, 0.8, 0.7, 2.0)])["meets"]
    assert worse == {"f1": False, "median_latency_s": False, "false_per_minute": False}
    assert set(worse) == set(STREAM_TARGETS)


def test_leave_one_subject_out_tests_each_subject_alone() -> None:
    ds = synthetic_dataset(SyntheticConfig(subjects=3, repetitions=2, unknown_repetitions=1))
    r = leave_one_subject_out(ds, "synthetic", seed=0, threads=1, time_limit_s=1.0)
    assert r["folds"] == 3 and [f["test_subjects"] for f in r["runs"]] == [[1], [2], [3]]
    per_subject = len(ds) // 3
    assert all(f["test"] == per_subject and f["train"] == len(ds) - per_subject for f in r["runs"])
    assert r["top1"]["n"] == 3 and 0.0 <= r["top1"]["mean"] <= 1.0
    assert "leave-one-subject-out, 3 folds" in r["protocol"] and "at most 1 s" in r["protocol"]
    assert leave_one_subject_out(ds, "synthetic", time_limit_s=1.0, folds=1)["folds"] == 1


def test_leave_one_subject_out_in_parallel_gives_the_folds_one_at_a_time_give() -> None:
    # No time limit: a fold's figures then depend on its seed alone, not on the wall clock.
    ds = synthetic_dataset(SyntheticConfig(subjects=2, repetitions=1, unknown_repetitions=0))
    rows: list[dict[str, Any]] = []
    alone = leave_one_subject_out(ds, "synthetic", seed=0, threads=1, time_limit_s=None)
    together = leave_one_subject_out(
        ds, "synthetic", seed=0, threads=1, time_limit_s=None, jobs=2, on_fold=rows.append
    )
    keys = ("test_subjects", "train", "test", "top1", "top3", "epochs_run", "best_epoch")
    assert [[f[k] for k in keys] for f in together["runs"]] == [
        [f[k] for k in keys] for f in alone["runs"]
    ]
    assert together["top1"] == alone["top1"] and together["jobs"] == 2
    assert "2 folds at a time" in together["protocol"]
    # Each fold's end hands over the row so far, its folds in subject order.
    assert [r["folds"] for r in rows] == [1, 2]
    assert all(
        [f["test_subjects"] for f in r["runs"]] == sorted(f["test_subjects"] for f in r["runs"])
        for r in rows
    )
    with pytest.raises(ModelError, match="jobs"):
        leave_one_subject_out(ds, "synthetic", jobs=0)


def test_leave_one_subject_out_keeps_the_folds_it_is_given_and_trains_the_rest() -> None:
    ds = synthetic_dataset(SyntheticConfig(subjects=3, repetitions=1, unknown_repetitions=0))
    first = leave_one_subject_out(ds, "synthetic", seed=0, threads=1, time_limit_s=1.0, folds=1)
    rows: list[dict[str, Any]] = []
    rest = leave_one_subject_out(
        ds,
        "synthetic",
        seed=0,
        threads=1,
        time_limit_s=1.0,
        on_fold=rows.append,
        kept=first["runs"],
    )
    # Subject 1 is not trained again: its figures, training time included, are the kept ones.
    assert rest["runs"][0] == first["runs"][0] and rest["folds"] == 3
    assert [r["folds"] for r in rows] == [2, 3]
    assert [f["test_subjects"] for f in rest["runs"]] == [[1], [2], [3]]
    # A kept fold outside the subjects asked for is left out.
    assert leave_one_subject_out(ds, "synthetic", folds=1, kept=rest["runs"])["runs"] == [
        first["runs"][0]
    ]


def loso_file(tmp_path: Path, row: Any) -> Path:
    path = tmp_path / "recognition.json"
    path.write_text(json.dumps({"datasets": {"msrc12 loso": row}}))
    return path


FOLD = {"test_subjects": [4], "train": 10, "test": 2, "top1": 0.5, "top3": 1.0}
FOLD |= {"train_seconds": 3.5, "epochs_run": 2}
ROW = {"seeds": [0], "time_limit_s": 600.0, "train_threads": 1, "runs": [FOLD]}


def test_kept_folds_are_read_only_from_a_run_with_the_same_settings(tmp_path: Path) -> None:
    assert kept_folds(tmp_path / "absent.json", 0, 600.0, 1) == []
    assert kept_folds(loso_file(tmp_path, ROW), 0, 600.0, 1) == [FOLD]
    with pytest.raises(ModelError, match=r"msrc12 loso.time_limit_s: the folds were trained"):
        kept_folds(loso_file(tmp_path, ROW), 0, 60.0, 1)
    with pytest.raises(ModelError, match=r"msrc12 loso.seeds"):
        kept_folds(loso_file(tmp_path, ROW), 1, 600.0, 1)
    twice = {**ROW, "runs": [FOLD, FOLD]}
    with pytest.raises(ModelError, match=r"runs\[1\]: test_subjects"):
        kept_folds(loso_file(tmp_path, twice), 0, 600.0, 1)
    bad = {**ROW, "runs": [{**FOLD, "top1": "0.5"}]}
    with pytest.raises(ModelError, match=r"runs\[0\]: top1: not a finite number"):
        kept_folds(loso_file(tmp_path, bad), 0, 600.0, 1)
    (tmp_path / "deep.json").write_text("[" * 100_000)
    with pytest.raises(ModelError, match=r"deep\.json: cannot be read to resume"):
        kept_folds(tmp_path / "deep.json", 0, 600.0, 1)
    (tmp_path / "cut.json").write_text('{"datasets": {"msrc12 lo')
    with pytest.raises(ModelError, match=r"cut\.json: cannot be read to resume"):
        kept_folds(tmp_path / "cut.json", 0, 600.0, 1)


JSONISH = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=10,
)


@settings(max_examples=60, deadline=None)
@given(
    row=st.fixed_dictionaries(
        {},
        optional={k: JSONISH for k in ROW}
        | {
            "runs": st.lists(
                st.fixed_dictionaries({}, optional={k: JSONISH for k in FOLD}) | JSONISH, max_size=3
            )
        },
    )
    | JSONISH
)
def test_kept_folds_reader_gives_checked_folds_or_a_model_error(row: Any) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        try:
            runs = kept_folds(loso_file(Path(folder), row), 0, 600.0, 1)
        except ModelError:
            return
    assert all(type(f["test_subjects"][0]) is int for f in runs)
    assert all(math.isfinite(f[k]) for f in runs for k in ("top1", "train_seconds"))


@needs("natops")
def test_benchmark_runs_every_seed_and_reports_mean_sd(tmp_path: Path) -> None:
    path = run_benchmark(["natops"], tmp_path, threads=1, seeds=(0, 1), time_limit_s=1.0)
    data = json.loads(path.read_text())
    natops = data["datasets"]["natops"]
    assert [r["seed"] for r in natops["runs"]] == [0, 1]
    assert natops["top1"]["n"] == 2 and natops["time_limit_s"] == 1.0
    assert natops["top1"]["mean"] == pytest.approx(
        sum(r["top1"] for r in natops["runs"]) / 2, abs=1e-4
    )
    md = path.with_suffix(".md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| natops"))
    assert "| 0, 1 |" in row and "±" in row and "UEA train/test" in row and "(limit 1)" in row
    assert "Machine load" in md and "at most 1 s of training per run" in md
    assert data["latency"]["natops"]["window_median_ms"] > 0
    assert natops["networks"] == 1 and "networks averaged" not in row


@needs("natops")
def test_benchmark_members_trains_and_times_that_many_networks(tmp_path: Path) -> None:
    path = run_benchmark(["natops"], tmp_path, threads=1, seeds=(0,), time_limit_s=1.0, members=2)
    data = json.loads(path.read_text())
    natops = data["datasets"]["natops"]
    assert natops["networks"] == 2 and natops["runs"][0]["networks"] == 2
    md = path.with_suffix(".md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| natops"))
    assert "2 networks averaged" in row
    # The latency is the ensemble's: twice the weights of one network of the recipe's shape.
    one = STGCN(get_layout("natops8"), len(natops["runs"][0]["per_class"]), STGCNConfig())
    assert data["latency"]["natops"]["parameters"] == 2 * sum(p.numel() for p in one.parameters())


@needs("msrc12")
def test_bench_recognition_trains_leave_one_subject_out_folds_at_once_and_resumes(
    tmp_path: Path,
) -> None:
    from typer.testing import CliRunner

    from hatp.cli import app

    def bench(folds: int, *more: str) -> Any:
        args = f"--datasets msrc12 --seeds 0 --threads 1 --time-limit 1 --loso-folds {folds}"
        args += " --loso-jobs 2 --loso-time-limit 1 --no-streams --no-few-shot --no-occlusion"
        cli = ["bench", "recognition", *args.split(), *more, "--out", str(tmp_path)]
        return CliRunner().invoke(app, cli)

    result = bench(2)
    assert result.exit_code == 0, result.output
    assert "msrc12 leave-one-subject-out: 2 of 2 folds done" in result.output
    loso = json.loads((tmp_path / "recognition.json").read_text())["datasets"]["msrc12 loso"]
    assert loso["jobs"] == 2 and [f["test_subjects"] for f in loso["runs"]] == [[1], [2]]
    md = (tmp_path / "recognition.md").read_text()
    assert "leave-one-subject-out, 2 folds (mean ± sd over folds), seed 0" in md
    assert "2 folds at a time" in md
    # Resumed with one more fold: the two done are kept (their training times are the same),
    # subject 3 alone is trained.
    result = bench(3, "--loso-resume")
    assert result.exit_code == 0, result.output
    assert "2 folds kept" in result.output and "3 of 3 folds done" in result.output
    again = json.loads((tmp_path / "recognition.json").read_text())["datasets"]["msrc12 loso"]
    assert again["runs"][:2] == loso["runs"] and again["runs"][2]["test_subjects"] == [3]
    # Other settings do not mix with the folds kept: one line, exit 2.
    result = bench(3, "--loso-resume", "--loso-time-limit", "2")
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "msrc12 loso.time_limit_s: the folds were trained with 1.0" in result.output


@needs("msrc12")
def test_stream_benchmark_runs_every_seed_on_a_few_streams(tmp_path: Path) -> None:
    path = run_stream_benchmark(
        tmp_path, seeds=(0, 1), time_limit_s=1.0, max_train_streams=4, max_test_streams=2
    )
    data = json.loads(path.read_text())
    assert [r["seed"] for r in data["runs"]] == [0, 1]
    assert all(r["streams"] == 2 and r["time_limit_s"] == 1.0 for r in data["runs"])
    assert data["summary"]["f1"]["n"] == 2
    assert data["stream_config"]["rearm_drop"] == STREAM_CONFIG.rearm_drop
    md = path.with_suffix(".md").read_text()
    assert "seeds 0, 1" in md and "event F1" in md and "±" in md and "Machine load" in md
    assert "never on the held-out subjects" in md


@needs("msrc12")
def test_the_detector_learns_per_action_windows_as_train_streams_does() -> None:
    from hatp.recognition.events import msrc12_streams
    from hatp.recognition.train import PER_ACTION

    streams = msrc12_streams()[:2]
    ds = detection_windows(streams, seed=0)
    gestures = int((ds.labels != ds.class_names.index("unknown")).sum())
    actions = sum(len(s.actions) for s in streams)
    # A window whose joints are mostly untracked is left out, so a few may be missing.
    assert PER_ACTION > 1 and actions * (PER_ACTION - 1) < gestures <= actions * PER_ACTION


def test_the_tuning_folds_spread_over_the_subjects_and_cover_each_once() -> None:
    training = [s for s in range(1, 31) if s % 3]
    parts = tuning_folds(training, 4)
    assert parts[0] == (1, 7, 13, 19, 25) and parts[3] == (5, 11, 17, 23, 29)
    assert sorted(s for p in parts for s in p) == training
    assert tuning_folds([4, 2, 9], 3) == [(2,), (4,), (9,)]
    for bad in (1, 4):
        with pytest.raises(ModelError, match="folds must be 2 to 3"):
            tuning_folds([4, 2, 9], bad)


@pytest.fixture(scope="module")
def stream_tuning(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tuning run on a tiny budget (one per module: both tests read it): the benchmark's four
    parts, one stream each to train on and one to classify."""
    return tune_stream_rule(tmp_path_factory.mktemp("tuning"), time_limit_s=1.0, max_streams=1)


@needs("msrc12")
def test_the_rule_is_tuned_on_training_subjects_only(stream_tuning: Path) -> None:
    path = stream_tuning
    data = json.loads(path.read_text())
    held = {3, 6, 9, 12, 15, 18, 21, 24, 27, 30}
    training = sorted(set(range(1, 31)) - held)
    assert data["held_out_subjects"] == sorted(held) and data["tuning_subjects"] == training
    parts = data["folds"]
    assert len(parts) == 4 and sorted(s for f in parts for s in f["subjects"]) == training
    for f in parts:
        # Each part is classified by a model that saw neither it nor a held-out subject.
        assert f["train_subjects"] and set(f["train_subjects"]) <= set(training)
        assert not set(f["train_subjects"]) & (held | set(f["subjects"]))
    assert data["tuning_streams"] == sum(f["streams"] for f in parts) == 4 and data["tried"] > 1
    assert data["after"]["overall"]["f1"] >= data["before"]["overall"]["f1"]
    assert isinstance(data["is_stream_config"], bool)
    md = path.with_suffix(".md").read_text()
    assert "Chosen:" in md and "coordinate ascent" in md and "--tune-streams" in md
    # Each gesture's own threshold is searched too, and said so.
    assert data["class_threshold_grid"] == [0.4, 0.5, 0.6, 0.7, 0.8, 0.9]
    assert "settings tried (each gesture's own threshold too)" in md


@needs("msrc12")
def test_the_tuned_rule_is_never_worse_than_the_benchmarks_own(stream_tuning: Path) -> None:
    # One search from the recogniser's defaults can stop at a local best below the rule the
    # benchmark already uses; the search from that rule keeps the tuning from proposing worse.
    data = json.loads(stream_tuning.read_text())
    searches = data["searches"]
    assert searches["benchmark"]["start"] == plain(STREAM_CONFIG)
    assert searches["defaults"]["start"] == plain(StreamConfig(hop_s=STREAM_CONFIG.hop_s))
    assert data["config"] == searches[data["chosen_search"]]["end"]
    assert data["tried"] == searches["benchmark"]["tried"] + searches["defaults"]["tried"]

    def ranked(f1: float, fpm: float) -> tuple[bool, float, float]:
        # tuning.rank's order, on the JSON's figures.
        return (fpm <= STREAM_TARGETS["false_per_minute"], f1, -fpm)

    def of(figures: dict[str, Any]) -> tuple[bool, float, float]:
        return ranked(figures["overall"]["f1"], figures["false_events_per_minute"])

    assert of(data["after"]) >= of(data["stream_config_here"])
    for search in searches.values():
        assert of(data["after"]) >= ranked(search["f1"], search["false_per_minute"])
    md = stream_tuning.with_suffix(".md").read_text()
    assert "from the benchmark's rule: steps" in md and "from the recogniser's defaults" in md
