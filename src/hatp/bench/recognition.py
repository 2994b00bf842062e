"""Gesture recognition benchmark: accuracy per dataset next to published figures, latency, size.

Each dataset is trained from scratch with its recipe (:data:`hatp.recognition.train.RECIPES`) and
tested on its standard split; the figures are what ``hatp train --data NAME --split SPLIT`` prints.
Latency is one window through the network on one CPU thread, alone and with preprocessing, and
the streaming recogniser's cost per frame on the shipped model and the example stream.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from hatp.bench.common import markdown_table, repeat, write_results
from hatp.errors import ModelError
from hatp.recognition.data import PreprocessConfig, SplitName
from hatp.recognition.stream import StreamConfig
from hatp.recognition.train import TrainConfig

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
TARGETS = {"synthetic": 0.95, "natops": 0.95, "msrc12": 0.95, "msr_action3d": 0.85}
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
    return {
        "network_median_ms": float(np.median(net_ms)),
        "network_p99_ms": _percentile(net_ms, 99),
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
# Short enough to train in a few minutes on one thread: a shorter input and few epochs.
STREAM_RECIPE = TrainConfig(
    epochs=6, batch_size=64, preprocess=PreprocessConfig(length=32), patience=3
)
# Unknown windows right up to the matching windows (no margin): "wind it up" repeats 1.6-2.4 s
# apart, which leaves no unlabelled time 0.25 s clear of them.
STREAM_BACKGROUND_EVERY_S = 1.0
STREAM_BACKGROUND_MARGIN_S = 0.0
# Repetitions can follow 0.8-2.3 s apart (1st-10th percentile): a shorter refractory time.
STREAM_CONFIG = StreamConfig(refractory_s=1.0)


def msrc12_detection(
    root: Path | None = None,
    epochs: int | None = None,
    seed: int = 0,
    threads: int = 1,
    max_test_streams: int | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """MSRC-12 continuous detection: train on two thirds of the subjects, detect on the rest.

    The model learns the 12 gestures from one window per action point of the training streams
    and an ``unknown`` class from their unlabelled time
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

    Raises:
        ModelError: The dataset is absent.
    """
    from hatp.recognition.data import MSRC12_CLASSES
    from hatp.recognition.events import detect, msrc12_streams, training_windows
    from hatp.recognition.layouts import get_layout
    from hatp.recognition.train import train

    streams = msrc12_streams(root)
    subjects = sorted({s.subject for s in streams})
    held = set(subjects[2::3])
    fit = [s for s in streams if s.subject not in held]
    test = [s for s in streams if s.subject in held][:max_test_streams]
    ds = training_windows(
        fit,
        MSRC12_CLASSES,
        STREAM_WINDOW_S,
        "kinect_v1",
        seed=seed,
        background_every_s=STREAM_BACKGROUND_EVERY_S,
        margin_s=STREAM_BACKGROUND_MARGIN_S,
    )
    cfg = replace(STREAM_RECIPE, seed=seed, threads=threads, epochs=epochs or STREAM_RECIPE.epochs)
    info = {"dataset": "msrc12 streams", "window_s": STREAM_WINDOW_S, "fps": 30.0, "seed": seed}
    result = train(ds, get_layout("kinect_v1"), cfg, progress=progress, info=info)
    t0 = time.perf_counter()
    report = detect(result.model, test, STREAM_CONFIG)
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
        "epochs_run": len(result.history),
        "detect_seconds": round(detect_s, 1),
        "seed": seed,
        "stream_config": asdict(STREAM_CONFIG),
        "background_every_s": STREAM_BACKGROUND_EVERY_S,
        "background_margin_s": STREAM_BACKGROUND_MARGIN_S,
        **report.as_dict(),
        "targets": STREAM_TARGETS,
        "meets": {
            "f1": figures["f1"] >= STREAM_TARGETS["f1"],
            "median_latency_s": figures["median_latency_s"] <= STREAM_TARGETS["median_latency_s"],
            "false_per_minute": figures["false_per_minute"] <= STREAM_TARGETS["false_per_minute"],
        },
        "table": report.table(),
    }


def stream_markdown(r: dict[str, Any]) -> str:
    """The MSRC-12 continuous-detection result as markdown."""
    o = r["overall"]

    def verdict(key: str) -> str:
        return "met" if r["meets"][key] else "missed"

    return "\n".join(
        [
            "# MSRC-12 continuous detection (streaming recogniser, event level)",
            "",
            f"Protocol: {r['protocol']}; training {r['train_windows']} windows "
            f"({r['train_seconds']} s, {r['train_threads']} thread(s), {r['epochs_run']} "
            f"epochs, seed {r['seed']}); detection {r['detect_seconds']} s on one thread.",
            "",
            markdown_table(
                ["figure", "value", "target", ""],
                [
                    ["event F1", o["f1"], f">= {STREAM_TARGETS['f1']}", verdict("f1")],
                    ["precision", o["precision"], "", ""],
                    ["recall", o["recall"], "", ""],
                    [
                        "median latency s (event - action point)",
                        o["median_latency_s"],
                        f"<= {STREAM_TARGETS['median_latency_s']}",
                        verdict("median_latency_s"),
                    ],
                    [
                        "false events / min",
                        r["false_events_per_minute"],
                        f"<= {STREAM_TARGETS['false_per_minute']}",
                        verdict("false_per_minute"),
                    ],
                ],
            ),
            "",
            "```",
            r["table"],
            "```",
        ]
    )


def run_stream_benchmark(out_dir: Path, threads: int = 1, epochs: int | None = None) -> Path:
    """MSRC-12 continuous detection; writes ``recognition_streams.{json,md}`` (skipped, with
    the reason, when the dataset is absent)."""
    try:
        data = msrc12_detection(epochs=epochs, threads=threads, progress=True)
    except ModelError as exc:
        skipped = {"skipped": str(exc)}
        return write_results(out_dir, "recognition_streams", skipped, f"skipped: {exc}")
    return write_results(out_dir, "recognition_streams", data, stream_markdown(data))


def run_benchmark(datasets: Sequence[str], out_dir: Path, threads: int = 2) -> Path:
    """Train and test on every dataset in ``datasets``; write ``recognition.{json,md}``.

    A dataset whose files are absent is reported as skipped, not failed.
    """
    from hatp.recognition.train import run_experiment

    results: dict[str, Any] = {}
    latency: dict[str, Any] = {}
    for name in datasets:
        if name not in SPLITS:
            raise ModelError(f"unknown benchmark dataset {name!r}; one of {', '.join(SPLITS)}")
        try:
            exp = run_experiment(name, SPLITS[name], threads=threads, progress=False)
        except ModelError as exc:
            results[name] = {"skipped": str(exc)}
            continue
        e = exp.evaluation
        results[name] = {
            "split": exp.split,
            "protocol": PROTOCOL[name],
            "classes": len(e.class_names),
            "train": exp.train_count,
            "test": e.count,
            "top1": round(e.top1, 4),
            "top3": round(e.top3, 4),
            "target_top1": TARGETS[name],
            "meets_target": e.top1 >= TARGETS[name],
            "published": PUBLISHED[name],
            "train_seconds": round(exp.seconds, 1),
            "train_threads": threads,
            "epochs_run": exp.epochs_run,
            "best_epoch": exp.best_epoch,
            "per_class": e.as_dict()["per_class"],
        }
        latency[name] = {**_latency(exp.model), **_size(exp.model)}
    stream = _stream_cost()
    data = {"datasets": results, "latency": latency, "stream": stream}
    return write_results(out_dir, "recognition", data, _markdown(data))


def _markdown(data: dict[str, Any]) -> str:
    rows = []
    for name, r in data["datasets"].items():
        if "skipped" in r:
            rows.append([name, "skipped", r["skipped"], "", "", "", "", "", ""])
            continue
        published = "; ".join(f"{p} {a:.3f}" for p, a in r["published"])
        rows.append(
            [
                name,
                r["protocol"],
                f"{r['train']}/{r['test']}",
                r["top1"],
                r["top3"],
                f">= {r['target_top1']}" + ("" if r["meets_target"] else " (missed)"),
                published,
                r["train_seconds"],
                r["epochs_run"],
            ]
        )
    parts = [
        "# Gesture recognition (ST-GCN, CPU)",
        "",
        markdown_table(
            [
                "dataset",
                "protocol",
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
        "Latency per window, one thread (ms); network alone and raw window to probabilities:",
        "",
    ]
    lat_rows = [
        [
            n,
            r["parameters"],
            r["file_kb"],
            r["network_median_ms"],
            r["network_p99_ms"],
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
                "net median",
                "net p99",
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
