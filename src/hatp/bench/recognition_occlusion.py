"""Occlusion benchmark: accuracy and event F1 with a body part hidden, trained with and without
occlusion augmentation.

A pose node publishes the joints it does not see as missing (NaN). This measures what that costs
the recogniser: each data set's model is trained twice on the same budget, without and with
occlusion augmentation (:class:`hatp.recognition.occlusion.OcclusionConfig`: with probability
:data:`OCCLUSION_P` a training sequence loses one of the layout's body parts and up to
:data:`OCCLUSION_EXTRA_JOINTS` other joints), then tested with nothing hidden and with each body
part (left arm, right arm, legs) hidden in every frame of the test data, as raw joints before
preprocessing.

- MSRC-12 (real Kinect v1 skeletons, 30 people): Top-1 on the 2 s windows at the action points
  of the held-out subjects (every third, as ``hatp train --data msrc12 --split subject``), and
  event F1 of the streaming recogniser on held-out subjects' continuous streams, with the
  detection model of :func:`hatp.bench.recognition.msrc12_detection`.
- Synthetic draping gestures: Top-1 on the held-out subjects' windows (``--split subject``), and
  event F1 on synthetic streams of performers no training set has.

Training is short (:data:`EPOCHS` epochs of each recipe, one thread, each model), so the figures
are those of short runs: they compare the two trainings, not the recipes' full results. Epochs,
not a time limit: on a loaded machine a time limit gives the training that runs in a quieter
moment more epochs, and the comparison would measure the load.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from hatp.bench.common import markdown_table, write_results
from hatp.errors import ModelError
from hatp.recognition.data import AugmentConfig, SkeletonDataset
from hatp.recognition.events import Action, LabelledStream
from hatp.recognition.layouts import Layout
from hatp.recognition.occlusion import OcclusionConfig, hide_in_dataset, hide_in_stream
from hatp.recognition.train import TrainConfig

EPOCHS = 5
"""Epochs of every model (the recipes' own: synthetic 30, MSRC-12 20, MSRC-12 detection 6)."""
OCCLUSION_P = 0.4
"""Share of training sequences with a body part hidden."""
OCCLUSION_EXTRA_JOINTS = 2
"""Most other joints hidden with the part."""
HIDDEN: tuple[str | None, ...] = (None, "left_arm", "right_arm", "legs")
"""What is hidden at test time: nothing, then each body part."""
SYNTHETIC_STREAMS = 4
"""Synthetic test streams (every gesture once, and the unknown motions, each)."""
MSRC12_STREAMS = 4
"""MSRC-12 held-out streams for event F1: the streaming recogniser runs over each once per hidden
part and training, the benchmark's largest cost."""


def _label(part: str | None) -> str:
    return "nothing" if part is None else part


def occlusion_config(layout: Layout) -> AugmentConfig:
    """The default augmentation plus occlusion of ``layout``'s parts."""
    return AugmentConfig(
        occlusion=OcclusionConfig.for_layout(layout, OCCLUSION_P, OCCLUSION_EXTRA_JOINTS)
    )


def occluded_top1(
    model: Any, test: SkeletonDataset, layout: Layout, hidden: Sequence[str | None] = HIDDEN
) -> dict[str, float]:
    """Top-1 of ``model`` on ``test`` with each of ``hidden`` hidden (``nothing``: as is).

    Raises:
        ModelError: the layout has not such a part, or does not fit the data.
    """
    from hatp.recognition.evaluate import evaluate
    from hatp.recognition.train import torch_threads

    with torch_threads(1):
        return {
            _label(p): round(evaluate(model, hide_in_dataset(test, layout, p)).top1, 4)
            for p in hidden
        }


def occluded_events(
    model: Any,
    streams: Sequence[Any],
    layout: Layout,
    config: Any = None,
    hidden: Sequence[str | None] = HIDDEN,
) -> dict[str, dict[str, float]]:
    """Event F1, precision, recall and false events per minute of the streaming recogniser over
    labelled ``streams`` (:class:`hatp.recognition.events.LabelledStream`) with each of
    ``hidden`` hidden in every frame."""
    from hatp.recognition.events import detect

    out: dict[str, dict[str, float]] = {}
    for part in hidden:
        occluded = [
            replace(
                s,
                recording=replace(
                    s.recording, joints=hide_in_stream(s.recording.joints, layout, part)
                ),
            )
            for s in streams
        ]
        report = detect(model, occluded, config)
        o = report.overall
        out[_label(part)] = {
            "f1": round(o.f1, 4),
            "precision": round(o.precision, 4),
            "recall": round(o.recall, 4),
            "false_per_minute": round(report.false_per_minute, 3),
        }
    return out


def _train(
    ds: SkeletonDataset,
    layout: Layout,
    base: TrainConfig,
    occlusion: bool,
    epochs: int,
    seed: int,
    info: dict[str, object],
) -> tuple[Any, dict[str, Any]]:
    from hatp.recognition.train import train

    augment = occlusion_config(layout) if occlusion else AugmentConfig()
    cfg = replace(base, augment=augment, seed=seed, threads=1, epochs=epochs, time_limit_s=None)
    result = train(ds, layout, cfg, progress=False, info=info)
    return result.model, {
        "train_seconds": round(result.seconds, 1),
        "epochs_run": len(result.history),
        "best_epoch": result.best_epoch,
    }


def msrc12_occlusion(
    epochs: int, max_test_streams: int, seed: int = 0, root: Path | None = None
) -> dict[str, Any]:
    """MSRC-12: Top-1 on held-out subjects' windows, event F1 on their streams.

    Raises:
        ModelError: The dataset is absent.
    """
    from hatp.bench.recognition import (
        STREAM_CONFIG,
        STREAM_RECIPE,
        STREAM_WINDOW_S,
        detection_windows,
    )
    from hatp.recognition.data import load_msrc12, split_indices
    from hatp.recognition.events import msrc12_streams
    from hatp.recognition.layouts import KINECT_V1
    from hatp.recognition.train import RECIPES

    ds = replace(load_msrc12(root), fps=30.0)
    fit_idx, test_idx, held = split_indices(ds, "subject")
    streams = msrc12_streams(root)
    fit_streams = [s for s in streams if s.subject not in held]
    test_streams = [s for s in streams if s.subject in held][:max_test_streams]
    windows = detection_windows(fit_streams, seed)
    runs: dict[str, Any] = {}
    for occlusion in (False, True):
        name = "occlusion" if occlusion else "plain"
        seg_model, seg_facts = _train(
            ds.subset(fit_idx),
            KINECT_V1,
            RECIPES["msrc12"],
            occlusion,
            epochs,
            seed,
            {"dataset": "msrc12", "window_s": ds.window_s(), "fps": 30.0},
        )
        det_model, det_facts = _train(
            windows,
            KINECT_V1,
            STREAM_RECIPE,
            occlusion,
            epochs,
            seed,
            {"dataset": "msrc12 streams", "window_s": STREAM_WINDOW_S, "fps": 30.0},
        )
        t0 = time.perf_counter()
        events = occluded_events(det_model, test_streams, KINECT_V1, STREAM_CONFIG)
        runs[name] = {
            "top1": occluded_top1(seg_model, ds.subset(test_idx), KINECT_V1),
            "events": events,
            "segments_training": seg_facts,
            "detection_training": det_facts,
            "detect_seconds": round(time.perf_counter() - t0, 1),
        }
    minutes = sum(s.seconds for s in test_streams) / 60
    return {
        "protocol": f"subjects {list(held)} of 30 held out: Top-1 on their {len(test_idx)} "
        f"windows; event F1 on the first {len(test_streams)} of their streams "
        f"({minutes:.0f} min)",
        "runs": runs,
    }


def synthetic_streams(count: int = SYNTHETIC_STREAMS) -> list[LabelledStream]:
    """``count`` synthetic streams of new performers (seeds 1000, 1001, ...), each performing
    every gesture and unknown motion once, in a different order."""
    from hatp.recognition.synthetic import GESTURES, UNKNOWN_MOTIONS, example_recording

    script = (*GESTURES, *UNKNOWN_MOTIONS)
    streams = []
    for k in range(count):
        # A different order each time, so no gesture always follows the same one.
        order = [script[(i * 5 + k) % len(script)] for i in range(len(script))]
        rec = example_recording(order, 1000 + k)
        actions = tuple(Action(n, s, e) for n, s, e in rec.segments)
        streams.append(LabelledStream(f"synthetic-{k}", rec, actions))
    return streams


def synthetic_occlusion(
    epochs: int, seed: int = 0, streams: int = SYNTHETIC_STREAMS
) -> dict[str, Any]:
    """The synthetic draping gestures: Top-1 on held-out subjects, event F1 on ``streams``
    streams of new performers (:func:`synthetic_streams`)."""
    from hatp.recognition.data import split_indices
    from hatp.recognition.datasets import load_dataset
    from hatp.recognition.layouts import COCO19
    from hatp.recognition.train import RECIPES

    ds = load_dataset("synthetic")
    fit_idx, test_idx, held = split_indices(ds, "subject")
    labelled = synthetic_streams(streams)
    runs: dict[str, Any] = {}
    for occlusion in (False, True):
        name = "occlusion" if occlusion else "plain"
        model, facts = _train(
            ds.subset(fit_idx),
            COCO19,
            RECIPES["synthetic"],
            occlusion,
            epochs,
            seed,
            {"dataset": "synthetic", "window_s": ds.window_s(), "fps": ds.fps},
        )
        runs[name] = {
            "top1": occluded_top1(model, ds.subset(test_idx), COCO19),
            "events": occluded_events(model, labelled, COCO19),
            "training": facts,
        }
    minutes = sum(s.seconds for s in labelled) / 60
    return {
        "protocol": f"subjects {list(held)} of 12 held out: Top-1 on their {len(test_idx)} "
        f"windows; event F1 on {len(labelled)} streams of new performers ({minutes:.0f} min, "
        "every gesture and unknown motion once each)",
        "runs": runs,
    }


def run_occlusion_benchmark(
    out_dir: Path,
    epochs: int = EPOCHS,
    max_test_streams: int = MSRC12_STREAMS,
    seed: int = 0,
    streams: int = SYNTHETIC_STREAMS,
) -> Path:
    """Both data sets; writes ``recognition_occlusion.{json,md}`` (MSRC-12 skipped, with the
    reason, when it is absent).

    Args:
        out_dir: Results folder.
        epochs: Epochs of each model (six), on one thread.
        max_test_streams: MSRC-12 held-out streams for event F1.
        seed: Training seed.
        streams: Synthetic streams for event F1.
    """
    t0 = time.perf_counter()
    data: dict[str, Any] = {
        "occlusion": {
            "p": OCCLUSION_P,
            "extra_joints": OCCLUSION_EXTRA_JOINTS,
            "parts": "the layout's: left_arm, right_arm, legs",
        },
        "epochs": epochs,
        "train_threads": 1,
        "seed": seed,
    }
    try:
        data["msrc12"] = msrc12_occlusion(epochs, max_test_streams, seed)
    except ModelError as exc:
        data["msrc12"] = {"skipped": str(exc)}
    data["synthetic"] = synthetic_occlusion(epochs, seed, streams)
    data["total_seconds"] = round(time.perf_counter() - t0, 1)
    return write_results(out_dir, "recognition_occlusion", data, occlusion_markdown(data))


def occlusion_markdown(data: dict[str, Any]) -> str:
    """The result as markdown: one table per data set, hidden part by training."""
    lines = [
        "# Recognition with body parts hidden (occlusion)",
        "",
        f"Each model trained for {data['epochs']} epochs on one thread "
        f"(seed {data['seed']}), without (plain) and with occlusion augmentation (p = "
        f"{data['occlusion']['p']}, up to {data['occlusion']['extra_joints']} extra joints). "
        "Hidden: the part's joints missing in every test frame.",
    ]
    for name, title in (("msrc12", "MSRC-12 (Kinect v1)"), ("synthetic", "Synthetic draping")):
        r = data.get(name)
        if r is None:
            continue
        lines += ["", f"## {title}", ""]
        if "skipped" in r:
            lines.append(f"skipped: {r['skipped']}")
            continue
        lines += [f"Protocol: {r['protocol']}.", ""]
        rows = []
        for part in (_label(p) for p in HIDDEN):
            row: list[object] = [part]
            for run in ("plain", "occlusion"):
                row += [r["runs"][run]["top1"][part], r["runs"][run]["events"][part]["f1"]]
            rows.append(row)
        lines.append(
            markdown_table(
                [
                    "hidden",
                    "Top-1 plain",
                    "event F1 plain",
                    "Top-1 occlusion",
                    "event F1 occlusion",
                ],
                rows,
            )
        )
    lines += ["", f"Total {data['total_seconds']:g} s."]
    return "\n".join(lines)
