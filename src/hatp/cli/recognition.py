"""CLI of the recognition part: ``hatp train``, ``evaluate``, ``synth-stream``, ``recognise``,
``bench recognition``.

torch is imported inside the commands, so ``hatp --help`` stays fast.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console

console = Console()


class Split(StrEnum):
    """Train/test split of ``hatp train``."""

    subject = "subject"
    given = "given"


def _subjects(text: str | None) -> tuple[int, ...] | None:
    from hatp.errors import Issue, ModelError

    if not text:
        return None
    try:
        return tuple(int(s) for s in text.split(","))
    except ValueError:
        raise ModelError(
            Issue(f"not a comma-separated list of ids: {text!r}", field="--test-subjects")
        ) from None


def register(app: typer.Typer, bench_app: typer.Typer, user_errors: Callable[[Any], Any]) -> None:
    """Add this part's commands to the ``hatp`` app and its ``bench`` sub-app."""

    @app.command("train")
    @user_errors
    def train_cmd(
        data: Annotated[
            str, typer.Option(help="A .npz file, or natops, msrc12, msr_action3d, synthetic.")
        ],
        split: Annotated[
            Split, typer.Option(help="subject: hold out subjects; given: the dataset's own split.")
        ] = Split.subject,
        layout: Annotated[
            str | None, typer.Option(help="Layout name or YAML file (default: the dataset's).")
        ] = None,
        epochs: Annotated[
            int | None, typer.Option(help="Most epochs (default: the recipe's).")
        ] = None,
        out: Annotated[Path | None, typer.Option(help="Model file to write.")] = None,
        test_subjects: Annotated[
            str | None, typer.Option(help="Held-out subject ids, comma separated.")
        ] = None,
        seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
        threads: Annotated[int, typer.Option(help="torch CPU threads.")] = 2,
        confusion: Annotated[
            Path | None, typer.Option(help="Also write the test confusion matrix PNG here.")
        ] = None,
    ) -> None:
        """Train an ST-GCN gesture model, report its test accuracy and save one model file."""
        from hatp.recognition.train import run_experiment

        result = run_experiment(
            data,
            split.value,
            layout=layout,
            epochs=epochs,
            seed=seed,
            threads=threads,
            test_subjects=_subjects(test_subjects),
            progress=True,
        )
        path = out or Path(f"{Path(data).stem}.pt")
        result.model.save(path)
        e = result.evaluation
        console.print(
            f"{result.dataset}: {result.train_count} train / {e.count} test sequences, "
            f"{result.seconds:.0f} s training "
            f"({result.epochs_run} epochs, best {result.best_epoch})"
        )
        console.print(f"test Top-1 [bold]{e.top1:.3f}[/bold]  Top-3 {e.top3:.3f}  -> {path}")
        if confusion is not None:
            from hatp.recognition.evaluate import save_confusion_png

            save_confusion_png(e, confusion, title=f"{result.dataset} ({split.value} split)")

    @app.command("evaluate")
    @user_errors
    def evaluate_cmd(
        model: Annotated[Path, typer.Argument(help="Model file from hatp train.")],
        data: Annotated[str, typer.Option(help="A .npz file or a dataset name.")],
        split: Annotated[
            str | None,
            typer.Option(help="subject, given or all (default: the model's training split)."),
        ] = None,
        confusion: Annotated[Path | None, typer.Option(help="Confusion matrix PNG.")] = None,
        per_class: Annotated[bool, typer.Option(help="Print per-class accuracy.")] = True,
    ) -> None:
        """Top-1, Top-3 and per-class accuracy of MODEL on the test part of a dataset."""
        from hatp.recognition.evaluate import evaluate, save_confusion_png
        from hatp.recognition.model import GestureModel
        from hatp.recognition.train import test_part

        gm = GestureModel.load(model)
        test = test_part(data, gm, split)
        e = evaluate(gm, test)
        console.print(f"{e.count} sequences: Top-1 [bold]{e.top1:.3f}[/bold]  Top-3 {e.top3:.3f}")
        if per_class:
            for name, acc in zip(e.class_names, e.per_class, strict=True):
                console.print(f"  {name:<24} {acc:.3f}")
        if confusion is not None:
            save_confusion_png(e, confusion)
            console.print(f"confusion matrix -> {confusion}")

    @app.command("synth-stream")
    @user_errors
    def synth_stream_cmd(
        out: Annotated[Path, typer.Argument(help="Recorded stream (.npz) to write.")],
        script: Annotated[str, typer.Option(help="Comma-separated movements to perform.")] = (
            "Detection,standing,DrapeNext,walking,Inspection,reaching,TakePicture"
        ),
        seed: Annotated[int, typer.Option(help="Random seed (also picks the subject).")] = 7,
    ) -> None:
        """Write a synthetic recorded skeleton stream (coco19 layout) performing SCRIPT."""
        from hatp.recognition.synthetic import example_recording

        rec = example_recording(tuple(s.strip() for s in script.split(",")), seed)
        out.parent.mkdir(parents=True, exist_ok=True)
        rec.save(out)
        console.print(f"{len(rec.times)} frames, {rec.times[-1]:.1f} s -> {out}")

    @app.command("recognise")
    @user_errors
    def recognise_cmd(
        stream: Annotated[Path, typer.Argument(help="Recorded skeleton stream (.npz).")],
        model: Annotated[
            Path | None,
            typer.Option(help="Model file (default: the shipped synthetic draping model)."),
        ] = None,
        threshold: Annotated[float, typer.Option(help="Confidence to fire.")] = 0.6,
    ) -> None:
        """Run the streaming recogniser over a recorded stream and print the gesture events."""
        from hatp.recognition.model import DRAPING_MODEL, GestureModel
        from hatp.recognition.stream import StreamConfig, StreamingRecogniser, load_recording

        rec = load_recording(stream)
        gm = GestureModel.load(model or DRAPING_MODEL)
        recogniser = StreamingRecogniser(gm, StreamConfig(threshold=threshold))
        for ev in recogniser.run(rec.frames()):
            console.print(f"{ev.time:7.2f} s  {ev.label:<12} {ev.confidence:.2f}")
        if rec.segments:
            console.print(
                "performed: " + ", ".join(f"{n} {a:.1f}-{b:.1f} s" for n, a, b in rec.segments)
            )

    @bench_app.command("recognition")
    @user_errors
    def bench_cmd(
        datasets: Annotated[str, typer.Option(help="Comma-separated datasets.")] = (
            "synthetic,natops,msrc12,msr_action3d"
        ),
        out: Annotated[Path, typer.Option(help="Results folder.")] = Path("benchmarks/results"),
        threads: Annotated[int, typer.Option(help="torch threads for training.")] = 2,
    ) -> None:
        """Train and test on each dataset; accuracy vs published figures, latency, size, time."""
        from hatp.bench.recognition import run_benchmark

        path = run_benchmark(tuple(d.strip() for d in datasets.split(",")), out, threads)
        console.print(f"results -> {path} and {path.with_suffix('.md')}")
