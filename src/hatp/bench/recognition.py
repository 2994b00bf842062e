"""Gesture recognition benchmark: accuracy per dataset next to published figures, latency, size.

Each dataset is trained from scratch with its recipe (:data:`hatp.recognition.train.RECIPES`) and
tested on its standard split, once per seed (default :data:`SEEDS`); every figure is the mean ±
sample standard deviation over the seeds, and each seed's figures are kept in the JSON. One seed's
figures are what ``hatp train --data NAME --split SPLIT --seed S`` prints. MSRC-12 is also tested
leave-one-subject-out (one fold per subject, mean ± sd over the folds). Training may be cut to a
time limit per run (wall clock, so a loaded machine trains fewer epochs; the markdown says the
limit and the load). Latency is one window through the network on one CPU thread, alone and with
preprocessing, and the streaming recogniser's cost per frame on the shipped model and the example
stream.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hatp.bench.common import markdown_table, repeat, write_results
from hatp.errors import Issue, ModelError
from hatp.recognition.data import PreprocessConfig, SplitName
from hatp.recognition.stream import StreamConfig, config_from, plain
from hatp.recognition.train import TrainConfig

if TYPE_CHECKING:
    from hatp.recognition.data import SkeletonDataset
    from hatp.recognition.events import LabelledStream
    from hatp.recognition.train import TrainResult

# From each dataset's SOURCE.md (those marked "recalled" are unverified there, and say so here).
PUBLISHED: dict[str, list[tuple[str, float]]] = {
    "synthetic": [("reference paper, own recordings, 1 held-out subject (Top-1)", 0.90)],
    "natops": [
        ("1-NN DTW-D, UEA baseline (Bagnall et al. 2018)", 0.883),
        ("deep CNNs, ResNet/InceptionTime (recalled, unverified)", 0.96),
    ],
    "msrc12": [("Deboeverie et al. 2016, leave-one-subject-out", 0.9837)],
    "msr_action3d": [
        ("Actionlet ensemble, Wang et al. 2012 (recalled, unverified)", 0.882),
        ("Lie group, Vemulapalli et al. 2014 (recalled, unverified)", 0.8948),
    ],
}
TARGETS = {"synthetic": 0.95, "natops": 0.96, "msrc12": 0.95, "msr_action3d": 0.90}
"""Top-1 targets (issue 14), on the mean over the seeds."""
LOSO_TARGET = 0.98
"""MSRC-12 leave-one-subject-out Top-1 target (issue 14), on the mean over the folds."""
SEEDS = (0, 1, 2)
"""Seeds each dataset is trained with by default."""
LOSO_TIME_LIMIT_S = 60.0
"""Default training time per leave-one-subject-out fold: 30 folds must fit a benchmark run."""
SPLITS: dict[str, SplitName] = {
    "synthetic": "subject",
    "natops": "given",
    "msrc12": "subject",
    "msr_action3d": "given",
}
PROTOCOL = {
    "synthetic": "subjects 3, 6, 9, 12 of 12 held out",
    "natops": "UEA train/test (180/180)",
    "msrc12": "subjects 3, 6, ..., 30 of 30 held out; 2 s windows at action points",
    "msr_action3d": "cross-subject, odd train / even test, 557 sequences, 20 classes",
}


def mean_sd(values: Sequence[float | None]) -> dict[str, Any]:
    """Mean and sample standard deviation of the known ``values`` (``None``/NaN left out).

    Returns:
        ``{"mean", "sd", "n"}``; ``sd`` is 0 for one value, mean and sd are ``None`` for none.
    """
    known = [float(v) for v in values if v is not None and not math.isnan(float(v))]
    if not known:
        return {"mean": None, "sd": None, "n": 0}
    sd = float(np.std(known, ddof=1)) if len(known) > 1 else 0.0
    return {"mean": round(float(np.mean(known)), 4), "sd": round(sd, 4), "n": len(known)}


def format_mean_sd(stats: dict[str, Any], digits: int = 3) -> str:
    """``0.956 ± 0.004`` (``-`` without values)."""
    if stats["mean"] is None:
        return "-"
    return f"{stats['mean']:.{digits}f} ± {stats['sd']:.{digits}f}"


def _load() -> str:
    """The machine's load averages, for the markdown: other work slows a time-limited run."""
    one, five, fifteen = os.getloadavg()
    return f"{one:.1f} / {five:.1f} / {fifteen:.1f} (1 / 5 / 15 min) on {os.cpu_count()} cores"


def _limit(seconds: float | None) -> str:
    return "no time limit" if seconds is None else f"at most {seconds:g} s of training per run"


def _percentile(samples: Sequence[float], q: float) -> float:
    return float(np.percentile(np.asarray(samples), q))


def _latency(model: Any, runs: int = 300) -> dict[str, float]:
    """Milliseconds per window on one thread: network alone, and raw window to probabilities."""
    import torch

    from hatp.recognition.train import torch_threads

    t = model.preprocess.length
    raw = np.random.default_rng(0).normal(size=(1, t, model.layout.num_joints, 3))
    raw = raw.astype(np.float32)
    x = model.inputs(raw)
    with torch_threads(1), torch.inference_mode():
        net_ms, full_ms = [], []
        repeat(lambda: model.net(x), runs=20)
        for _ in range(runs):
            t0 = time.perf_counter()
            model.net(x)
            net_ms.append((time.perf_counter() - t0) * 1e3)
            t0 = time.perf_counter()
            model.probabilities(model.inputs(raw))
            full_ms.append((time.perf_counter() - t0) * 1e3)
    # On a loaded machine the median and p99 include time other processes held the core; the
    # fastest run is the closest to what the window costs on a core of its own.
    return {
        "network_min_ms": float(np.min(net_ms)),
        "network_median_ms": float(np.median(net_ms)),
        "network_p99_ms": _percentile(net_ms, 99),
        "window_min_ms": float(np.min(full_ms)),
        "window_median_ms": float(np.median(full_ms)),
        "window_p99_ms": _percentile(full_ms, 99),
    }


def _size(model: Any) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.pt"
        model.save(path)
        size = path.stat().st_size
    return {
        "parameters": sum(p.numel() for p in model.net.parameters()),
        "file_kb": round(size / 1024, 1),
    }


def _stream_cost() -> dict[str, Any] | None:
    """Per-frame cost of the streaming recogniser: shipped model over the example stream."""
    from hatp.recognition.model import DRAPING_MODEL, GestureModel
    from hatp.recognition.stream import StreamingRecogniser, load_recording
    from hatp.recognition.train import torch_threads

    example = Path(__file__).resolve().parents[3] / "examples/draping/skeletons"
    files = sorted(example.glob("*.npz"))
    if not DRAPING_MODEL.exists() or not files:
        return None
    rec = load_recording(files[0])
    recogniser = StreamingRecogniser(GestureModel.load(DRAPING_MODEL))
    costs, events = [], []
    with torch_threads(1):
        for t, x in rec.frames():
            t0 = time.perf_counter()
            events += recogniser.push(t, x)
            costs.append((time.perf_counter() - t0) * 1e3)
    duration = float(rec.times[-1] - rec.times[0])
    return {
        "stream": files[0].name,
        "frames": len(costs),
        "seconds": round(duration, 1),
        "per_frame_median_ms": float(np.median(costs)),
        "per_frame_p99_ms": _percentile(costs, 99),
        "per_frame_max_ms": float(np.max(costs)),
        "realtime_factor": round(duration / (sum(costs) / 1e3), 1),
        "events": [(e.label, round(e.time, 2), round(e.confidence, 3)) for e in events],
        "performed": [list(s) for s in rec.segments],
    }


STREAM_TARGETS = {"f1": 0.90, "median_latency_s": 0.5, "false_per_minute": 1.0}
"""Issue 14's targets for MSRC-12 continuous detection on held-out subjects."""
STREAM_WINDOW_S = 2.0
"""Seconds the MSRC-12 detector classifies at once (the dataset's usual 60-frame window)."""
# About 25 minutes on one thread: a shorter input, and 12 epochs (on a validation fold of 5
# training subjects, with the previous rule, 6 epochs gave event F1 0.907, 10 gave 0.911 and
# 12 gave 0.917).
STREAM_RECIPE = TrainConfig(
    epochs=12, batch_size=64, preprocess=PreprocessConfig(length=32), patience=3
)
# Unknown windows right up to the matching windows (no margin): "wind it up" repeats 1.6-2.4 s
# apart, which leaves no unlabelled time 0.25 s clear of them.
STREAM_BACKGROUND_EVERY_S = 1.0
STREAM_BACKGROUND_MARGIN_S = 0.0
# Chosen by tune_stream_rule (recognition_stream_tuning.md): on the streams of all 20 training
# subjects, each classified by a model trained on the other 15 (4 parts), the rule with the best
# event F1 among those with at most 1 false event a minute (coordinate ascent over DEFAULT_GRID
# and each gesture's own threshold over CLASS_THRESHOLD_GRID, from the previous rule and from
# the recogniser's defaults). The shared settings were chosen first (validation F1 0.925 and
# 0.82 false events a minute, against 0.921 and 0.74 for the rule before, chosen on 4
# subjects); searching the gestures' own thresholds from them then raised "goggles" and "had
# enough" from 0.4 to 0.5 (gestures confused with each other and with "lift outstretched arms":
# validation F1 0.922 -> 0.924, false events 0.83 -> 0.74 a minute on the detectors of commit
# d7de736). Tuned on 5 or 10 subjects the same search overfits (README, --tune-classes).
STREAM_CONFIG = StreamConfig(
    smoothing=5,
    threshold=0.4,
    release=0.2,
    refractory_s=0.3,
    margin=0.1,
    rearm_drop=0.1,
    repeat_s=1.6,
    class_thresholds=(("goggles", 0.5), ("had enough", 0.5)),
)


def detection_windows(streams: Sequence[LabelledStream], seed: int) -> SkeletonDataset:
    """The MSRC-12 detector's training windows of ``streams``:
    :data:`~hatp.recognition.train.PER_ACTION` per action point of the 12 gestures (as ``hatp
    train --streams`` cuts them), and ``unknown`` windows from their unlabelled time
    (:func:`~hatp.recognition.events.training_windows` with the benchmarks' settings)."""
    from hatp.recognition.data import MSRC12_CLASSES
    from hatp.recognition.events import training_windows
    from hatp.recognition.train import PER_ACTION

    windows: SkeletonDataset = training_windows(
        streams,
        MSRC12_CLASSES,
        STREAM_WINDOW_S,
        "kinect_v1",
        seed=seed,
        background_every_s=STREAM_BACKGROUND_EVERY_S,
        margin_s=STREAM_BACKGROUND_MARGIN_S,
        per_action=PER_ACTION,
    )
    return windows


def _train_detector(
    ds: SkeletonDataset,
    seed: int,
    threads: int,
    epochs: int | None,
    time_limit_s: float | None,
    progress: bool = False,
) -> TrainResult:
    """The MSRC-12 detector (:data:`STREAM_RECIPE`) trained on ``ds``."""
    from hatp.recognition.layouts import get_layout
    from hatp.recognition.train import train

    cfg = replace(
        STREAM_RECIPE,
        seed=seed,
        threads=threads,
        epochs=epochs or STREAM_RECIPE.epochs,
        time_limit_s=time_limit_s,
    )
    info = {"dataset": "msrc12 streams", "window_s": STREAM_WINDOW_S, "fps": 30.0, "seed": seed}
    return train(ds, get_layout("kinect_v1"), cfg, progress=progress, info=info)


def msrc12_detection(
    root: Path | None = None,
    epochs: int | None = None,
    seed: int = 0,
    threads: int = 1,
    max_test_streams: int | None = None,
    progress: bool = False,
    streams: Sequence[LabelledStream] | None = None,
    time_limit_s: float | None = None,
    max_train_streams: int | None = None,
    config: StreamConfig = STREAM_CONFIG,
) -> dict[str, Any]:
    """MSRC-12 continuous detection: train on two thirds of the subjects, detect on the rest.

    The model learns the 12 gestures from :data:`~hatp.recognition.train.PER_ACTION` windows per
    action point of the training streams and an ``unknown`` class from their unlabelled time
    (:func:`~hatp.recognition.events.training_windows`); the streaming recogniser then runs over
    every stream of the held-out subjects (every third, as ``--split subject``), and its events
    are matched to the action points (:mod:`hatp.recognition.events`: within 1 s before to 1 s
    after).

    Args:
        root: Skeleton dataset root (default the shared folder).
        epochs: Overrides :data:`STREAM_RECIPE`'s.
        seed: Training seed.
        threads: torch threads for training (detection runs on one).
        max_test_streams: Detect on only the first this many held-out streams (smoke tests).
        progress: Show the training progress bar.
        streams: The MSRC-12 streams, where already read (several seeds read them once).
        time_limit_s: Seconds the training may take (:class:`~hatp.recognition.train.TrainConfig`).
        max_train_streams: Train on only the first this many training streams (smoke tests).
        config: The streaming recogniser's settings.

    Raises:
        ModelError: The dataset is absent.
    """
    from hatp.recognition.events import detect, msrc12_streams

    streams = msrc12_streams(root) if streams is None else streams
    subjects = sorted({s.subject for s in streams})
    held = set(subjects[2::3])
    fit = [s for s in streams if s.subject not in held][:max_train_streams]
    test = [s for s in streams if s.subject in held][:max_test_streams]
    ds = detection_windows(fit, seed)
    result = _train_detector(ds, seed, threads, epochs, time_limit_s, progress)
    t0 = time.perf_counter()
    report = detect(result.model, test, config)
    detect_s = time.perf_counter() - t0
    overall = report.overall
    figures = {
        "f1": overall.f1,
        "median_latency_s": overall.median_latency,
        "false_per_minute": report.false_per_minute,
    }
    return {
        "protocol": f"train on {len(subjects) - len(held)} subjects' streams, detect on "
        f"subjects {sorted(held)} ({len(test)} streams, {report.minutes:.0f} min)",
        "train_windows": len(ds),
        "train_seconds": round(result.seconds, 1),
        "train_threads": threads,
        "time_limit_s": time_limit_s,
        "epochs_run": len(result.history),
        "detect_seconds": round(detect_s, 1),
        "seed": seed,
        "stream_config": plain(config),
        "background_every_s": STREAM_BACKGROUND_EVERY_S,
        "background_margin_s": STREAM_BACKGROUND_MARGIN_S,
        **report.as_dict(),
        "targets": STREAM_TARGETS,
        "meets": _stream_meets(figures),
        "table": report.table(),
    }


def _stream_meets(figures: dict[str, Any]) -> dict[str, bool]:
    def known(key: str) -> float:
        value = figures[key]
        return math.nan if value is None else float(value)

    return {
        "f1": known("f1") >= STREAM_TARGETS["f1"],
        "median_latency_s": known("median_latency_s") <= STREAM_TARGETS["median_latency_s"],
        "false_per_minute": known("false_per_minute") <= STREAM_TARGETS["false_per_minute"],
    }


STREAM_FIGURES = ("f1", "precision", "recall", "median_latency_s", "false_per_minute")
"""The detection figures aggregated over seeds."""


def stream_summary(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Mean ± sd over the seeds' :func:`msrc12_detection` results, and whether the means meet
    :data:`STREAM_TARGETS`."""

    def figure(run: dict[str, Any], key: str) -> float | None:
        value = run["false_events_per_minute"] if key == "false_per_minute" else run["overall"][key]
        return None if value is None else float(value)

    summary = {key: mean_sd([figure(r, key) for r in runs]) for key in STREAM_FIGURES}
    summary["train_seconds"] = mean_sd([r["train_seconds"] for r in runs])
    summary["epochs_run"] = mean_sd([r["epochs_run"] for r in runs])
    summary["detect_seconds"] = mean_sd([r["detect_seconds"] for r in runs])
    meets = _stream_meets({k: summary[k]["mean"] for k in STREAM_TARGETS})
    return {"summary": summary, "meets": meets}


def stream_markdown(r: dict[str, Any]) -> str:
    """The MSRC-12 continuous-detection results (mean ± sd over the seeds) as markdown."""
    m, meets = r["summary"], r["meets"]
    first = r["runs"][0]

    def verdict(key: str) -> str:
        return "met" if meets[key] else "missed"

    seeds = ", ".join(str(x["seed"]) for x in r["runs"])
    per_seed = [
        [
            x["seed"],
            x["overall"]["f1"],
            x["overall"]["precision"],
            x["overall"]["recall"],
            x["overall"]["median_latency_s"],
            x["false_events_per_minute"],
            x["train_seconds"],
            x["epochs_run"],
        ]
        for x in r["runs"]
    ]
    return "\n".join(
        [
            "# MSRC-12 continuous detection (streaming recogniser, event level)",
            "",
            f"Protocol: {first['protocol']}; seeds {seeds} (mean ± sample sd over the seeds); "
            f"training {first['train_windows']} windows on {first['train_threads']} thread(s), "
            f"{_limit(r['time_limit_s'])}; detection on one thread.",
            f"Machine load (other processes were running) at the start {r['load_start']}, at "
            f"the end {r['load_end']}: times are wall clock, so a time-limited run trained fewer "
            "epochs than on a quiet machine.",
            f"Decision rule: {_rule(r['stream_config'])}; {r['tuning']}",
            "",
            markdown_table(
                ["figure", "mean ± sd", "target", ""],
                [
                    [
                        "event F1",
                        format_mean_sd(m["f1"]),
                        f">= {STREAM_TARGETS['f1']}",
                        verdict("f1"),
                    ],
                    ["precision", format_mean_sd(m["precision"]), "", ""],
                    ["recall", format_mean_sd(m["recall"]), "", ""],
                    [
                        "median latency s (event - action point)",
                        format_mean_sd(m["median_latency_s"], 2),
                        f"<= {STREAM_TARGETS['median_latency_s']}",
                        verdict("median_latency_s"),
                    ],
                    [
                        "false events / min",
                        format_mean_sd(m["false_per_minute"], 2),
                        f"<= {STREAM_TARGETS['false_per_minute']}",
                        verdict("false_per_minute"),
                    ],
                    ["train s", format_mean_sd(m["train_seconds"], 0), "", ""],
                    ["detect s", format_mean_sd(m["detect_seconds"], 0), "", ""],
                ],
            ),
            "",
            "Per seed:",
            "",
            markdown_table(
                [
                    "seed",
                    "F1",
                    "precision",
                    "recall",
                    "latency s",
                    "false/min",
                    "train s",
                    "epochs",
                ],
                per_seed,
            ),
            "",
            f"Per class, seed {first['seed']}:",
            "",
            "```",
            first["table"],
            "```",
        ]
    )


STREAM_TUNING = (
    "chosen on the streams of the 20 training subjects, never on the held-out subjects: each of "
    "4 parts classified by a model trained on the other 15, the best event F1 with at most 1 "
    "false event a minute over all of them (`hatp bench recognition --tune-streams`, "
    "recognition_stream_tuning.md)"
)
"""How :data:`STREAM_CONFIG` was chosen, for the markdown."""


STREAM_TUNING_FOLDS = 4
"""Parts of the training subjects (every fourth, in sorted order) that :func:`tune_stream_rule`
classifies in turn, each with a model trained on the other training subjects: the rule is tuned
on the streams of all of them, none classified by a model that saw its subject."""


def tune_stream_rule(
    out_dir: Path,
    seed: int = 0,
    time_limit_s: float | None = None,
    root: Path | None = None,
    max_streams: int | None = None,
    folds: int = STREAM_TUNING_FOLDS,
) -> Path:
    """Choose the MSRC-12 decision rule without the held-out subjects; writes
    ``recognition_stream_tuning.{json,md}``.

    The training subjects are cut into ``folds`` parts
    (:func:`~hatp.recognition.tuning.tuning_folds`). For each part a
    detection model (:data:`STREAM_RECIPE`) is trained on the other training subjects and
    classifies the part's streams once; the decision rule is then searched on all those streams
    together over :data:`~hatp.recognition.tuning.DEFAULT_GRID`
    (:func:`~hatp.recognition.tuning.tune`) twice: from :data:`STREAM_CONFIG`, the rule the
    detection benchmark uses, and from the recogniser's defaults. Coordinate ascent stops at a
    local best, so one start can end below the other; the better end is chosen (on a tie, the
    search from :data:`STREAM_CONFIG`, so the rule only moves for a gain). The result says
    whether it is :data:`STREAM_CONFIG`.

    Args:
        out_dir: Results folder.
        seed: Training seed.
        time_limit_s: Seconds the training may take.
        root: Skeleton dataset root (default the shared folder).
        max_streams: Train and tune on only the first this many streams of each part (tests).
        folds: Parts of the training subjects (one model trained per part).

    Raises:
        ModelError: The dataset is absent, or ``folds`` does not fit the subjects.
    """
    from hatp.recognition.events import msrc12_streams
    from hatp.recognition.model import torch_threads
    from hatp.recognition.tuning import (
        CLASS_THRESHOLD_GRID,
        DEFAULT_GRID,
        WindowTrace,
        describe,
        trace,
        tune_from,
        tuning_folds,
    )

    load_start = _load()
    streams = msrc12_streams(root)
    subjects = sorted({s.subject for s in streams})
    held = set(subjects[2::3])
    training = [s for s in subjects if s not in held]
    # The recogniser's defaults at the benchmark's hop: how streams are classified (the window
    # settings), and the second start of the search.
    defaults = StreamConfig(hop_s=STREAM_CONFIG.hop_s)
    traces: list[WindowTrace] = []
    parts: list[dict[str, Any]] = []
    class_names: tuple[str, ...] = ()
    for part in tuning_folds(training, folds):
        others = set(training) - set(part)
        fit = [s for s in streams if s.subject in others][:max_streams]
        check = [s for s in streams if s.subject in part][:max_streams]
        ds = detection_windows(fit, seed)
        t0 = time.perf_counter()
        model = _train_detector(ds, seed, 1, None, time_limit_s).model
        train_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        with torch_threads(1):
            traces += [trace(model, s, defaults) for s in check]
        class_names = model.class_names
        parts.append(
            {
                "subjects": list(part),
                "train_subjects": sorted({s.subject for s in fit}),
                "train_windows": len(ds),
                "streams": len(check),
                "train_seconds": round(train_s, 1),
                "trace_seconds": round(time.perf_counter() - t0, 1),
            }
        )
    t0 = time.perf_counter()
    cap = STREAM_TARGETS["false_per_minute"]
    starts = {"benchmark": STREAM_CONFIG, "defaults": defaults}
    start_names = {"benchmark": "the benchmark's rule", "defaults": "the recogniser's defaults"}
    # The benchmark's rule first: of equal ends, it is kept.
    picked, searches = tune_from(
        traces, class_names, starts, DEFAULT_GRID, cap, class_values=CLASS_THRESHOLD_GRID
    )
    search_s = time.perf_counter() - t0
    result = searches[picked]
    # The benchmark's rule on the same streams, for comparison.
    current = searches["benchmark"].before
    chosen = plain(result.config)
    data = {
        "seed": seed,
        "held_out_subjects": sorted(held),
        "tuning_subjects": training,
        "tuning_streams": len(traces),
        "folds": parts,
        "grid": {k: list(v) for k, v in DEFAULT_GRID.items()},
        "class_threshold_grid": list(CLASS_THRESHOLD_GRID),
        "tried": sum(r.tried for r in searches.values()),
        "searches": {
            name: {
                "start": plain(r.start),
                "changes": [list(c) for c in r.changes],
                "tried": r.tried,
                "end": plain(r.config),
                # Rounded as the reports' figures are.
                "f1": round(r.report.overall.f1, 4),
                "false_per_minute": round(r.report.false_per_minute, 3),
            }
            for name, r in searches.items()
        },
        "chosen_search": picked,
        "changes": [list(c) for c in result.changes],
        "config": chosen,
        "is_stream_config": result.config == STREAM_CONFIG,
        "before": result.before.as_dict(),
        "after": result.report.as_dict(),
        "max_false_per_minute": STREAM_TARGETS["false_per_minute"],
        "stream_config_here": current.as_dict(),
        "search_seconds": round(search_s, 1),
        "load_start": load_start,
        "load_end": _load(),
    }
    same = (
        "the benchmark's rule"
        if data["is_stream_config"]
        else (f"not the benchmark's rule ({_rule(plain(STREAM_CONFIG))})")
    )
    md = "\n".join(
        [
            "# MSRC-12: choosing the streaming decision rule (no held-out subject)",
            "",
            f"Tuned on the {len(traces)} streams of the {len(training)} training subjects "
            f"({result.report.minutes:.1f} min; the held-out subjects {sorted(held)} are not "
            f"used). They are cut into {folds} parts; each part's streams are classified once "
            "by a model trained on the other training subjects "
            f"(seed {seed}, {STREAM_RECIPE.epochs} epochs at most), so no stream is classified "
            f"by a model that saw its subject. {data['tried']} rules replayed ({search_s:.0f} "
            f"s). Load at the start {load_start}, at the end {data['load_end']}.",
            "",
            "| part | subjects | model trained on | windows | streams | train s | classify s |",
            "|---|---|---|---|---|---|---|",
            *(
                f"| {k + 1} | {', '.join(map(str, f['subjects']))} | "
                f"{len(f['train_subjects'])} subjects | {f['train_windows']} | {f['streams']} | "
                f"{f['train_seconds']:.0f} | {f['trace_seconds']:.0f} |"
                for k, f in enumerate(parts)
            ),
            "",
            "Search: coordinate ascent on event F1, among rules with at most "
            f"{cap:g} false events a minute where any, over "
            + "; ".join(f"{k} {list(v)}" for k, v in DEFAULT_GRID.items())
            + f"; then each gesture's own threshold over {list(CLASS_THRESHOLD_GRID)}, one "
            "gesture at a time, in every round; from the benchmark's rule and from the "
            "recogniser's defaults, the better end kept (on a tie, the benchmark's).",
            "",
            *(
                f"- from {start_names[name]}: steps "
                + (", ".join(f"{describe(k, v)} (F1 {f:.3f})" for k, v, f in r.changes) or "none")
                + f"; ends at F1 {r.report.overall.f1:.3f}, "
                f"{r.report.false_per_minute:.2f} false events a minute"
                + (" (chosen)" if name == picked else "")
                for name, r in searches.items()
            ),
            "",
            f"Chosen: {_rule(chosen)}: {same}. The benchmark's rule on the same streams: "
            f"F1 {current.overall.f1:.3f}, {current.false_per_minute:.2f} false events a "
            "minute.",
            "",
            result.summary(),
            "",
            "```",
            result.report.table(),
            "```",
            "",
            f"Command: `hatp bench recognition --datasets '' --tune-streams --no-streams "
            f"--no-few-shot --no-occlusion --seeds {seed}`",
        ]
    )
    return write_results(out_dir, "recognition_stream_tuning", data, md)


def _rule(cfg: dict[str, Any]) -> str:
    """A rule's decision settings and hop in words (``cfg``: :func:`plain`'s form)."""
    from hatp.recognition.tuning import DECISION_KNOBS, describe

    config = config_from(cfg)
    return ", ".join(describe(k, getattr(config, k)) for k in (*DECISION_KNOBS, "hop_s"))


def run_stream_benchmark(
    out_dir: Path,
    threads: int = 1,
    epochs: int | None = None,
    seeds: Sequence[int] = SEEDS,
    time_limit_s: float | None = None,
    root: Path | None = None,
    max_train_streams: int | None = None,
    max_test_streams: int | None = None,
) -> Path:
    """MSRC-12 continuous detection once per seed; writes ``recognition_streams.{json,md}``
    (skipped, with the reason, when the dataset is absent). The ``max_*`` arguments cut the
    streams for smoke tests.

    Raises:
        ModelError: No seed.
    """
    from hatp.recognition.events import msrc12_streams

    if not seeds:
        raise ModelError("give at least one seed")
    load_start = _load()
    try:
        streams = msrc12_streams(root)
    except ModelError as exc:
        skipped = {"skipped": str(exc)}
        return write_results(out_dir, "recognition_streams", skipped, f"skipped: {exc}")
    runs: list[dict[str, Any]] = []
    path = out_dir / "recognition_streams.json"
    for seed in seeds:
        runs.append(
            msrc12_detection(
                epochs=epochs,
                seed=seed,
                threads=threads,
                progress=False,
                streams=streams,
                time_limit_s=time_limit_s,
                max_train_streams=max_train_streams,
                max_test_streams=max_test_streams,
            )
        )
        data = {
            "seeds": [r["seed"] for r in runs],
            "time_limit_s": time_limit_s,
            "load_start": load_start,
            "load_end": _load(),
            "stream_config": plain(STREAM_CONFIG),
            "tuning": STREAM_TUNING,
            "targets": STREAM_TARGETS,
            **stream_summary(runs),
            "runs": runs,
        }
        # Written after every seed: a run cut short (a budget) keeps the seeds it finished.
        path = write_results(out_dir, "recognition_streams", data, stream_markdown(data))
    return path


def _experiment(
    ds: SkeletonDataset,
    name: str,
    split: SplitName,
    seed: int,
    threads: int,
    time_limit_s: float | None,
    test_subjects: tuple[int, ...] | None = None,
    members: int | None = None,
) -> tuple[dict[str, Any], Any]:
    """Train ``ds``'s training part with ``name``'s recipe and test on the rest, as
    :func:`~hatp.recognition.train.run_experiment` does on a dataset already loaded (seeds and
    folds read it once), with ``members`` networks where given. Returns the figures and the
    model."""
    from hatp.recognition.data import split_indices
    from hatp.recognition.evaluate import evaluate
    from hatp.recognition.layouts import get_layout
    from hatp.recognition.train import RECIPES, for_run, torch_threads, train

    cfg = for_run(RECIPES.get(name, TrainConfig()), seed, threads, None, time_limit_s, members)
    train_idx, test_idx, held = split_indices(ds, split, test_subjects)
    if len(test_idx) == 0:
        raise ModelError(f"{name}: the split leaves no test sequences")
    info: dict[str, object] = {"dataset": name, "split": split, "test_subjects": list(held)}
    if ds.fps is not None:
        info |= {"window_s": ds.window_s(), "fps": ds.fps}
    result = train(ds.subset(train_idx), get_layout(ds.layout), cfg, progress=False, info=info)
    with torch_threads(threads):
        e = evaluate(result.model, ds.subset(test_idx))
    figures = {
        "seed": seed,
        "test_subjects": list(held),
        "train": len(train_idx),
        "test": e.count,
        "top1": round(e.top1, 4),
        "top3": round(e.top3, 4),
        "train_seconds": round(result.seconds, 1),
        "epochs_run": len(result.history),
        "best_epoch": result.best_epoch,
        "networks": result.model.members,
        "per_class": e.as_dict()["per_class"],
    }
    return figures, result.model


def _networks(count: int) -> str:
    """A row's protocol addendum for an ensemble: its training time and epochs are the sum."""
    return "" if count == 1 else f"; {count} networks averaged (train s and epochs: all of them)"


def _spread(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    return {k: mean_sd([r[k] for r in runs]) for k in ("top1", "top3", "train_seconds")}


def run_benchmark(
    datasets: Sequence[str],
    out_dir: Path,
    threads: int = 2,
    seeds: Sequence[int] = SEEDS,
    time_limit_s: float | None = None,
    loso: bool = True,
    loso_time_limit_s: float | None = LOSO_TIME_LIMIT_S,
    loso_folds: int | None = None,
    time_limits: Mapping[str, float] | None = None,
    members: int | None = None,
    loso_jobs: int = 1,
    report: Callable[[str], None] | None = None,
    loso_resume: bool = False,
) -> Path:
    """Train and test on every dataset in ``datasets`` once per seed; with ``loso`` (and msrc12
    among them) also MSRC-12 leave-one-subject-out, seed ``seeds[0]``, the first ``loso_folds``
    subjects (all by default), ``loso_jobs`` folds at a time (:func:`leave_one_subject_out`);
    write ``recognition.{json,md}``, again as each dataset and each fold ends, and tell
    ``report`` a line as each does. With ``loso_resume``, the leave-one-subject-out folds that
    ``out_dir/recognition.json`` already holds (a run cut short, with the same seed, time limit
    and threads) are kept, not trained again. Each training run may take
    ``time_limit_s``, or ``time_limits[dataset]`` where given. Each per-dataset run trains
    ``members`` networks and averages them, where given (default: the recipe's; the
    leave-one-subject-out folds keep the recipe's).

    A dataset whose files are absent is reported as skipped, not failed.

    Raises:
        ModelError: An unknown dataset name, no seed, or (``loso_resume``) an earlier
            ``recognition.json`` that cannot be read or whose folds had other settings.
    """
    from hatp.recognition.datasets import load_dataset

    if not seeds:
        raise ModelError("give at least one seed")
    # Read before the first write replaces the file.
    kept = (
        kept_folds(out_dir / "recognition.json", seeds[0], loso_time_limit_s, threads)
        if loso_resume and loso and "msrc12" in datasets
        else []
    )
    load_start = _load()
    results: dict[str, Any] = {}
    latency: dict[str, Any] = {}
    tell = report or (lambda line: None)

    def write(stream: dict[str, Any] | None) -> Path:
        data = {
            "seeds": list(seeds),
            "time_limit_s": time_limit_s,
            "time_limits": dict(time_limits or {}),
            "load_start": load_start,
            "load_end": _load(),
            "datasets": results,
            "latency": latency,
            "stream": stream,
        }
        return write_results(out_dir, "recognition", data, _markdown(data))

    for name in datasets:
        if name not in SPLITS:
            raise ModelError(f"unknown benchmark dataset {name!r}; one of {', '.join(SPLITS)}")
        try:
            ds = load_dataset(name)
        except ModelError as exc:
            results[name] = {"skipped": str(exc)}
            continue
        runs, model = [], None
        limit = (time_limits or {}).get(name, time_limit_s)
        for seed in seeds:
            figures, trained = _experiment(
                ds, name, SPLITS[name], seed, threads, limit, members=members
            )
            runs.append(figures)
            model = model or trained
        spread = _spread(runs)
        results[name] = {
            "split": SPLITS[name],
            "protocol": PROTOCOL[name],
            "networks": runs[0]["networks"],
            "classes": len(ds.class_names),
            "train": runs[0]["train"],
            "test": runs[0]["test"],
            "seeds": list(seeds),
            "time_limit_s": limit,
            **spread,
            "target_top1": TARGETS[name],
            "meets_target": spread["top1"]["mean"] >= TARGETS[name],
            "published": PUBLISHED[name],
            "train_threads": threads,
            "runs": runs,
        }
        latency[name] = {**_latency(model), **_size(model)}
        # What is done is written at once: a run cut short (a budget) keeps it.
        write(None)
        tell(f"{name}: Top-1 {format_mean_sd(results[name]['top1'])} over seeds {list(seeds)}")
        if name == "msrc12" and loso:
            total = len(np.unique(ds.subjects)[:loso_folds])

            def fold_done(row: dict[str, Any], total: int = total) -> None:
                results["msrc12 loso"] = row
                write(None)
                tell(
                    f"msrc12 leave-one-subject-out: {row['folds']} of {total} folds done, "
                    f"Top-1 {format_mean_sd(row['top1'])} so far"
                )

            if loso_resume:
                tell(f"msrc12 leave-one-subject-out: {len(kept)} folds kept from {out_dir}")
            results["msrc12 loso"] = leave_one_subject_out(
                ds,
                name,
                seeds[0],
                threads,
                loso_time_limit_s,
                loso_folds,
                loso_jobs,
                fold_done,
                kept,
            )
            write(None)
    return write(_stream_cost())


FOLD_FIGURES = ("train", "test", "top1", "top3", "train_seconds", "epochs_run")
"""The numbers every kept leave-one-subject-out fold must have."""
RESULTS_MAX_BYTES = 16 << 20
"""A results file to resume from is read only up to this size (a 30-fold one is about 20 KB)."""


def kept_folds(
    path: Path, seed: int, time_limit_s: float | None, threads: int
) -> list[dict[str, Any]]:
    """The leave-one-subject-out folds of an earlier run's ``path`` (none where it or its row
    is absent), checked: trained with ``seed``, ``time_limit_s`` and ``threads``, and each
    with one test subject and its figures.

    Raises:
        ModelError: ``path`` cannot be read, or its folds are not what this run would train.
    """
    if not path.is_file():
        return []
    if path.stat().st_size > RESULTS_MAX_BYTES:
        raise ModelError(
            Issue(f"over {RESULTS_MAX_BYTES >> 20} MiB: not a results file", file=path)
        )
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ModelError(Issue(f"cannot be read to resume: {exc}", file=path)) from None
    datasets = data.get("datasets") if isinstance(data, dict) else None
    row = datasets.get("msrc12 loso") if isinstance(datasets, dict) else None
    if row is None:
        return []
    if not isinstance(row, dict):
        raise ModelError(Issue("not an object", file=path, field="datasets.msrc12 loso"))
    wanted = {"seeds": [seed], "time_limit_s": time_limit_s, "train_threads": threads}
    for key, value in wanted.items():
        if row.get(key) != value:
            raise ModelError(
                Issue(
                    f"the folds were trained with {row.get(key)!r}, this run's is {value!r}: "
                    "give the same settings to resume, or another --out",
                    file=path,
                    field=f"datasets.msrc12 loso.{key}",
                )
            )
    runs = row.get("runs")
    if not isinstance(runs, list):
        raise ModelError(Issue("not a list", file=path, field="datasets.msrc12 loso.runs"))
    seen: set[int] = set()
    for i, fold in enumerate(runs):
        where = f"datasets.msrc12 loso.runs[{i}]"
        subjects = fold.get("test_subjects") if isinstance(fold, dict) else None
        if (
            not isinstance(subjects, list)
            or len(subjects) != 1
            or type(subjects[0]) is not int
            or subjects[0] in seen
        ):
            raise ModelError(
                Issue("test_subjects: not one subject of its own", file=path, field=where)
            )
        seen.add(subjects[0])
        for key in FOLD_FIGURES:
            value = fold.get(key)
            if type(value) not in (int, float) or not math.isfinite(value):
                raise ModelError(Issue(f"{key}: not a finite number", file=path, field=where))
    return runs


def leave_one_subject_out(
    ds: SkeletonDataset,
    name: str,
    seed: int = 0,
    threads: int = 1,
    time_limit_s: float | None = LOSO_TIME_LIMIT_S,
    folds: int | None = None,
    jobs: int = 1,
    on_fold: Callable[[dict[str, Any]], None] | None = None,
    kept: Sequence[dict[str, Any]] = (),
) -> dict[str, Any]:
    """Leave-one-subject-out: one model per subject (``name``'s recipe), tested on that subject
    alone; the first ``folds`` subjects (all by default). Mean ± sd over the folds, and each
    fold's figures.

    Args:
        ds, name, seed, threads, time_limit_s, folds: As above; ``threads`` is each fold's.
        jobs: Folds trained at once, each in a process of its own with ``threads`` threads
            (30 folds of 600 s take 5 hours one at a time; ``jobs=2`` on two cores, half).
            A fold's figures do not depend on ``jobs`` (only on wall clock, through the limit).
        on_fold: Called with the result so far (the folds done, in subject order) as each
            fold ends, so a run cut short keeps them.
        kept: Folds already done (a cut run's ``runs``, trained with the same settings): their
            subjects are not trained again, and their figures join the result.

    Raises:
        ModelError: The dataset has fewer than two subjects, or ``jobs`` under 1.
    """
    subjects = sorted(int(x) for x in np.unique(ds.subjects))
    if len(subjects) < 2:
        raise ModelError(f"{name}: {len(subjects)} subject(s), no leave-one-subject-out")
    if jobs < 1:
        raise ModelError(f"jobs: must be 1 or more, not {jobs}")
    asked = subjects[:folds]
    done = {int(f["test_subjects"][0]): f for f in kept if int(f["test_subjects"][0]) in asked}
    chosen = [s for s in asked if s not in done]

    def finished(subject: int, figures: dict[str, Any]) -> None:
        del figures["per_class"]  # one subject's test set: too few sequences per class to tell
        done[subject] = figures
        if on_fold is not None:
            on_fold(_loso_row(ds, name, seed, threads, time_limit_s, done, jobs))

    if jobs == 1 or len(chosen) < 2:
        for s in chosen:
            finished(s, _loso_fold(ds, name, seed, threads, time_limit_s, s))
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # Spawned, not forked: torch's thread pools do not survive a fork.
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(min(jobs, len(chosen)), mp_context=context) as pool:
            pending = {
                pool.submit(_loso_fold, ds, name, seed, threads, time_limit_s, s): s for s in chosen
            }
            for future in as_completed(pending):
                finished(pending[future], future.result())
    return _loso_row(ds, name, seed, threads, time_limit_s, done, jobs)


def _loso_fold(
    ds: SkeletonDataset,
    name: str,
    seed: int,
    threads: int,
    time_limit_s: float | None,
    subject: int,
) -> dict[str, Any]:
    """One leave-one-subject-out fold's figures (a process pool's task: no model back)."""
    return _experiment(ds, name, "subject", seed, threads, time_limit_s, (subject,))[0]


def _loso_row(
    ds: SkeletonDataset,
    name: str,
    seed: int,
    threads: int,
    time_limit_s: float | None,
    done: Mapping[int, dict[str, Any]],
    jobs: int,
) -> dict[str, Any]:
    runs = [done[s] for s in sorted(done)]
    spread = _spread(runs)
    at_once = f", {jobs} folds at a time" if jobs > 1 else ""
    return {
        "split": "subject",
        "protocol": f"leave-one-subject-out, {len(runs)} folds (mean ± sd over folds), seed "
        f"{seed}, {_limit(time_limit_s)}{at_once}; 2 s windows at action points",
        "classes": len(ds.class_names),
        "train": round(float(np.mean([r["train"] for r in runs]))),
        "test": round(float(np.mean([r["test"] for r in runs]))),
        "seeds": [seed],
        "folds": len(runs),
        "time_limit_s": time_limit_s,
        **spread,
        "target_top1": LOSO_TARGET,
        "meets_target": spread["top1"]["mean"] >= LOSO_TARGET,
        "published": PUBLISHED.get(name, []),
        "train_threads": threads,
        "jobs": jobs,
        "runs": runs,
    }


def _markdown(data: dict[str, Any]) -> str:
    rows = []
    for name, r in data["datasets"].items():
        if "skipped" in r:
            rows.append([name, "skipped", r["skipped"], "", "", "", "", "", "", ""])
            continue
        published = "; ".join(f"{p} {a:.3f}" for p, a in r["published"])
        folds = r.get("folds")
        rows.append(
            [
                name,
                r["protocol"] + _networks(r.get("networks", 1)),
                f"{folds} folds" if folds else ", ".join(str(x) for x in r["seeds"]),
                f"{r['train']}/{r['test']}" + (" per fold" if folds else ""),
                format_mean_sd(r["top1"]),
                format_mean_sd(r["top3"]),
                f">= {r['target_top1']}" + ("" if r["meets_target"] else " (missed)"),
                published,
                format_mean_sd(r["train_seconds"], 0)
                + ("" if r["time_limit_s"] is None else f" (limit {r['time_limit_s']:g})"),
                "/".join(str(x["epochs_run"]) for x in r["runs"][:3])
                + ("/..." if len(r["runs"]) > 3 else ""),
            ]
        )
    parts = [
        "# Gesture recognition (ST-GCN, CPU)",
        "",
        f"Each row: mean ± sample sd over the seeds listed (MSRC-12 leave-one-subject-out: over "
        f"the folds); the target is on the mean. Training: {_limit(data['time_limit_s'])}"
        + "".join(f", {n} {s:g} s" for n, s in data["time_limits"].items())
        + " (wall clock; each row's train s says its limit), threads as in the JSON. "
        "Machine load (other processes were running) at "
        f"the start {data['load_start']}, at the end {data['load_end']}: a time-limited run "
        "trains fewer epochs than on a quiet machine, and train s are slower.",
        "",
        markdown_table(
            [
                "dataset",
                "protocol",
                "seeds",
                "train/test",
                "Top-1",
                "Top-3",
                "target",
                "published",
                "train s",
                "epochs",
            ],
            rows,
        ),
        "",
        "Latency per window, one thread (ms), model of the first seed; network alone and raw "
        "window to probabilities (target <= 5 ms). On a loaded machine the fastest of the runs "
        "(min) is the closest to the cost on a core of its own; median and p99 include waits "
        "for the core:",
        "",
    ]
    lat_rows = [
        [
            n,
            r["parameters"],
            r["file_kb"],
            r["network_min_ms"],
            r["network_median_ms"],
            r["network_p99_ms"],
            r["window_min_ms"],
            r["window_median_ms"],
            r["window_p99_ms"],
        ]
        for n, r in data["latency"].items()
    ]
    parts.append(
        markdown_table(
            [
                "model",
                "parameters",
                "file KB",
                "net min",
                "net median",
                "net p99",
                "window min",
                "window median",
                "window p99",
            ],
            lat_rows,
        )
    )
    s = data["stream"]
    if s:
        parts += [
            "",
            f"Streaming recogniser, shipped model over `{s['stream']}` ({s['frames']} frames, "
            f"{s['seconds']} s): per frame median {s['per_frame_median_ms']:.3f} ms, p99 "
            f"{s['per_frame_p99_ms']:.2f} ms, max {s['per_frame_max_ms']:.2f} ms; "
            f"{s['realtime_factor']}x faster than real time.",
            "Events: " + ", ".join(f"{lab} at {t} s ({c})" for lab, t, c in s["events"]),
            "Performed: " + ", ".join(f"{n} {a:.1f}-{b:.1f} s" for n, a, b in s["performed"]),
        ]
    return "\n".join(parts)
