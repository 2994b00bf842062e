"""Few-shot fine-tuning: how many examples of a new gesture a model needs (issue 14, item 3).

Protocol (MSRC-12, read in place). The twelve gestures are split in two: the six *metaphoric*
ones (:data:`BASE_GESTURES`) train the base model, the six *iconic* ones (:data:`NEW_GESTURES`)
are the user's new gestures. MSR Action3D, the other Kinect v1 dataset, is not the base: after
hatp's joint mapping its bodies face the other way round (the left hip at +x, where MSRC-12 and
hatp's convention have it at -x: a mirror image, which no rotation undoes) and its x axis is
scaled about twice its y axis, so its backbone would learn another geometry.

Subjects: every third subject is held out (as the ``msrc12`` row of ``hatp bench recognition``);
the base model and every fine-tuning see only the other subjects. The base model learns the six
base gestures from one window per action point of the training subjects' streams, plus an
``unknown`` class from their unlabelled time (:func:`~hatp.recognition.events.training_windows`),
on one thread within a time limit. For each K in :data:`SHOTS` and each seed, K windows per new
gesture are drawn from the training subjects' streams of the new gestures, with K x 6 ``unknown``
windows from those streams' unlabelled time (what a user's recordings give between
performances); the base model is fine-tuned on them
(:func:`~hatp.recognition.train.fine_tune`: backbone kept, a new head whose ``unknown`` row is
the base model's), and a model of the same shape is trained from scratch on the same windows for
comparison.

Figures, on the held-out subjects only:

- Top-1: every held-out window of a new gesture (one per action point, as the ``msrc12`` row
  cuts them), classified among the six new gestures; ``Top-1 with unknown`` also counts an
  ``unknown`` answer as wrong.
- Event F1: the streaming recogniser over a fixed subset of the held-out subjects' streams of the
  new gestures (:data:`STREAMS_PER_GESTURE` per gesture, the first in file order, each of another
  subject where there are enough), its events matched to the action points
  (:mod:`hatp.recognition.events`).
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hatp.bench.common import markdown_table, write_results
from hatp.errors import ModelError
from hatp.recognition.data import MSRC12_CLASSES, PreprocessConfig
from hatp.recognition.train import FINE_TUNE, TrainConfig

BASE_GESTURES = (
    "lift outstretched arms",
    "push right",
    "wind it up",
    "bow",
    "had enough",
    "beat both",
)
"""The metaphoric gestures: the base model's classes (with ``unknown``)."""
NEW_GESTURES = tuple(g for g in MSRC12_CLASSES if g not in BASE_GESTURES)
"""The iconic gestures (duck, goggles, shoot, throw, change weapon, kick): the new classes."""
SHOTS = (1, 3, 5, 10)
SEEDS = (0, 1, 2)
STREAMS_PER_GESTURE = 3
TARGET = {"shots": 5, "top1": 0.90}
"""Issue 14: with 5 examples per class, at least 0.90 Top-1 on held-out subjects."""
WINDOW_S = 2.0
BASE_RECIPE = TrainConfig(
    epochs=5,
    batch_size=64,
    val_fraction=0.0,
    preprocess=PreprocessConfig(length=32),
)
"""The base model: the detection benchmark's input (32 frames); a fixed number of epochs, not
a time limit, so that a busy machine gets the same model (about 200 s on one thread)."""
SCRATCH = replace(FINE_TUNE, lr=3e-3, freeze_epochs=0)
"""From scratch on the same few windows: the fine-tuning recipe at the usual peak rate."""


def _mean_sd(values: Sequence[float]) -> dict[str, float]:
    clean = [v for v in values if not np.isnan(v)]
    if not clean:
        return {"mean": float("nan"), "sd": float("nan")}
    sd = statistics.stdev(clean) if len(clean) > 1 else 0.0
    return {"mean": round(statistics.fmean(clean), 4), "sd": round(sd, 4)}


def few_shot(
    root: Path | None = None,
    shots: Sequence[int] = SHOTS,
    seeds: Sequence[int] = SEEDS,
    streams_per_gesture: int = STREAMS_PER_GESTURE,
    base_epochs: int | None = None,
    threads: int = 1,
    progress: bool = False,
    say: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the module's protocol; plain data for JSON.

    Args:
        root: Skeleton dataset root (default the shared folder).
        shots: Examples per new gesture.
        seeds: One fine-tuning (and one from-scratch run) per seed and K.
        streams_per_gesture: Held-out streams per new gesture the streaming recogniser runs on.
        base_epochs: Overrides :data:`BASE_RECIPE`'s epochs (smoke tests).
        threads: torch threads for training (detection runs on one).
        progress: Show training progress bars.
        say: Called with a line after the base model and after each run (a log).

    Raises:
        ModelError: MSRC-12 is absent.
    """
    import torch

    from hatp.bench.recognition import STREAM_BACKGROUND_MARGIN_S, STREAM_CONFIG
    from hatp.recognition.data import SkeletonDataset, load_msrc12
    from hatp.recognition.events import LabelledStream, detect, msrc12_streams, training_windows
    from hatp.recognition.layouts import get_layout
    from hatp.recognition.model import torch_threads
    from hatp.recognition.train import fine_tune, train

    layout = get_layout("kinect_v1")
    streams = msrc12_streams(root)
    subjects = sorted({s.subject for s in streams})
    held = set(subjects[2::3])

    def of(gestures: Sequence[str], test: bool) -> list[LabelledStream]:
        return [
            s
            for s in streams
            if (s.subject in held) == test and s.actions and s.actions[0].label in gestures
        ]

    def windows(part: list[LabelledStream], names: Sequence[str], seed: int) -> SkeletonDataset:
        ds: SkeletonDataset = training_windows(
            part,
            names,
            WINDOW_S,
            layout.name,
            frames=BASE_RECIPE.preprocess.length,
            seed=seed,
            margin_s=STREAM_BACKGROUND_MARGIN_S,
        )
        return ds

    t0 = time.perf_counter()
    base_windows = windows(of(BASE_GESTURES, False), BASE_GESTURES, 0)
    base_cfg = replace(
        BASE_RECIPE,
        threads=threads,
        epochs=base_epochs or BASE_RECIPE.epochs,
    )
    info = {"dataset": "msrc12 base gestures", "window_s": WINDOW_S, "fps": 30.0}
    base = train(base_windows, layout, base_cfg, progress=progress, info=info)
    base_s = time.perf_counter() - t0
    if say is not None:
        say(f"base model: {len(base_windows)} windows, {len(base.history)} epochs, {base_s:.0f} s")

    pool = windows(of(NEW_GESTURES, False), NEW_GESTURES, 0)
    unknown = len(NEW_GESTURES)
    # Held-out windows of the new gestures, cut as the msrc12 row cuts them.
    segments = load_msrc12(root)
    new_index = {MSRC12_CLASSES.index(g): k for k, g in enumerate(NEW_GESTURES)}
    test_idx = np.flatnonzero(
        np.isin(segments.subjects, sorted(held)) & np.isin(segments.labels, list(new_index))
    )
    test_labels = np.array([new_index[int(c)] for c in segments.labels[test_idx]])
    chosen: list[LabelledStream] = []
    for g in NEW_GESTURES:
        mine = of((g,), True)
        by_subject: dict[int, LabelledStream] = {}
        for s in mine:
            by_subject.setdefault(s.subject, s)
        firsts = list(by_subject.values())
        rest = [s for s in mine if s not in firsts]
        chosen += (firsts + rest)[:streams_per_gesture]

    def figures(model: Any) -> dict[str, float]:
        with torch_threads(threads):
            x = model.inputs(segments.X[test_idx], segments.mask[test_idx])
            probs = model.probabilities(x)
        among = probs[:, :unknown].argmax(1).numpy()
        strict = probs.argmax(1).numpy()
        # The 12-gesture detector's own thresholds were chosen for it, and "had enough" is not
        # one of these classes: the shared settings alone.
        report = detect(model, chosen, replace(STREAM_CONFIG, class_thresholds=()))
        return {
            "top1": float((among == test_labels).mean()),
            "top1_with_unknown": float((strict == test_labels).mean()),
            "event_f1": report.overall.f1,
            "false_per_minute": report.false_per_minute,
        }

    runs: list[dict[str, Any]] = []
    for k in shots:
        for seed in seeds:
            rng = np.random.default_rng(seed)
            picked = []
            for c in range(unknown):
                idx = np.flatnonzero(pool.labels == c)
                picked.append(rng.permutation(idx)[:k])
            idle = np.flatnonzero(pool.labels == unknown)
            picked.append(rng.permutation(idle)[: k * unknown])
            ds = pool.subset(np.sort(np.concatenate(picked)))
            for method in ("fine-tuned", "from scratch"):
                t1 = time.perf_counter()
                cfg = replace(FINE_TUNE if method == "fine-tuned" else SCRATCH, seed=seed)
                cfg = replace(cfg, threads=threads, model=BASE_RECIPE.model)
                cfg = replace(cfg, preprocess=BASE_RECIPE.preprocess)
                torch.manual_seed(seed)
                if method == "fine-tuned":
                    result = fine_tune(base.model, ds, cfg, progress=progress)
                else:
                    result = train(ds, layout, cfg, progress=progress, info=dict(info))
                train_s = time.perf_counter() - t1
                runs.append(
                    {
                        "shots": k,
                        "seed": seed,
                        "method": method,
                        "train_windows": len(ds),
                        "train_seconds": round(train_s, 1),
                        **{n: round(v, 4) for n, v in figures(result.model).items()},
                        "seconds": round(time.perf_counter() - t1, 1),
                    }
                )
                if say is not None:
                    say(json.dumps(runs[-1]))
    summary: list[dict[str, Any]] = []
    for k in shots:
        for method in ("fine-tuned", "from scratch"):
            group = [r for r in runs if r["shots"] == k and r["method"] == method]
            summary.append(
                {
                    "shots": k,
                    "method": method,
                    **{
                        n: _mean_sd([r[n] for r in group])
                        for n in ("top1", "top1_with_unknown", "event_f1", "false_per_minute")
                    },
                }
            )
    at_target = next(
        (s for s in summary if s["shots"] == TARGET["shots"] and s["method"] == "fine-tuned"),
        None,
    )
    minutes = sum(s.seconds for s in chosen) / 60
    return {
        "protocol": {
            "base_gestures": list(BASE_GESTURES),
            "new_gestures": list(NEW_GESTURES),
            "held_out_subjects": sorted(held),
            "base_train_windows": len(base_windows),
            "base_train_seconds": round(base.seconds, 1),
            "base_epochs_run": len(base.history),
            "base_total_seconds": round(base_s, 1),
            "test_windows": len(test_idx),
            "detection_streams": [s.name for s in chosen],
            "detection_minutes": round(minutes, 1),
            "shots": list(shots),
            "seeds": list(seeds),
            "threads": threads,
            "fine_tune": {
                "epochs": FINE_TUNE.epochs,
                "lr": FINE_TUNE.lr,
                "freeze_epochs": FINE_TUNE.freeze_epochs,
                "batch_size": FINE_TUNE.batch_size,
            },
        },
        "target": TARGET,
        "meets_target": (at_target is not None and at_target["top1"]["mean"] >= TARGET["top1"]),
        "summary": summary,
        "runs": runs,
    }


def markdown(r: dict[str, Any]) -> str:
    """The few-shot result as markdown."""
    p = r["protocol"]

    def ms(x: dict[str, float]) -> str:
        return f"{x['mean']:.3f} ± {x['sd']:.3f}"

    rows = [
        [
            s["shots"],
            s["method"],
            ms(s["top1"]),
            ms(s["top1_with_unknown"]),
            ms(s["event_f1"]),
            ms(s["false_per_minute"]),
        ]
        for s in r["summary"]
    ]
    verdict = "met" if r["meets_target"] else "missed"
    return "\n".join(
        [
            "# Few-shot fine-tuning (MSRC-12, held-out subjects)",
            "",
            f"Base model: the six metaphoric gestures ({', '.join(p['base_gestures'])}) + "
            f"unknown, {p['base_train_windows']} windows of the training subjects, "
            f"{p['base_train_seconds']} s (wall clock) on {p['threads']} thread(s) "
            f"({p['base_epochs_run']} epochs). New gestures: the six iconic ones "
            f"({', '.join(p['new_gestures'])}); K windows each from the training subjects "
            "(plus K x 6 unknown windows), fine-tuned "
            f"({p['fine_tune']['epochs']} epochs, lr {p['fine_tune']['lr']}, head alone for "
            f"{p['fine_tune']['freeze_epochs']}) or trained from scratch on the same windows. "
            f"Seeds {', '.join(map(str, p['seeds']))} (mean ± sd).",
            "",
            f"Held out: subjects {', '.join(map(str, p['held_out_subjects']))}. Top-1 over "
            f"{p['test_windows']} windows of the new gestures (among the six; 'with unknown' "
            "also counts an unknown answer wrong); event F1 over "
            f"{len(p['detection_streams'])} of their streams ({p['detection_minutes']} min).",
            "",
            markdown_table(
                [
                    "K",
                    "model",
                    "Top-1",
                    "Top-1 with unknown",
                    "event F1",
                    "false events / min",
                ],
                rows,
            ),
            "",
            f"Target: Top-1 >= {r['target']['top1']} with {r['target']['shots']} examples per "
            f"class (fine-tuned): {verdict}.",
            "",
            "Command: `hatp bench recognition --datasets '' --no-streams` (the few-shot part "
            "alone; one thread).",
        ]
    )


def run_fewshot_benchmark(out_dir: Path, threads: int = 1) -> Path:
    """The few-shot protocol; writes ``recognition_fewshot.{json,md}`` (skipped, with the
    reason, when MSRC-12 is absent). Each run's figures go to stderr as it ends."""
    import sys

    def say(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    try:
        data = few_shot(threads=threads, say=say)
    except ModelError as exc:
        skipped = {"skipped": str(exc)}
        return write_results(out_dir, "recognition_fewshot", skipped, f"skipped: {exc}")
    return write_results(out_dir, "recognition_fewshot", data, markdown(data))
