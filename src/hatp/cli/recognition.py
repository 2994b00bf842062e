"""``hatp train``, ``hatp evaluate``, ``hatp synth-stream`` and ``hatp recognise``: the gesture
recognition part.

torch is imported inside the commands, so ``hatp --help`` stays fast.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from hatp.cli.common import console, err_console, output

if TYPE_CHECKING:
    from hatp.recognition.evaluate import Evaluation
    from hatp.recognition.model import GestureModel
    from hatp.recognition.stream import StreamConfig
    from hatp.recognition.train import TrainConfig

LONG_STREAM_FRAMES = 9_000
"""Progress is printed every this many frames (5 minutes at 30 fps)."""


STREAM_DEFAULTS: dict[str, float | int | None] = {
    "window": None,
    "hop": 0.2,
    "threshold": 0.6,
    "min_coverage": 0.6,
    "max_gap": 0.5,
    "rearm_drop": None,
    "repeat": None,
    "smoothing": 3,
    "release": 0.3,
    "refractory": 1.5,
    "margin": 0.0,
}
""":class:`hatp.recognition.stream.StreamConfig`'s defaults by option name, repeated here so that
the commands' help needs no torch (a test holds them equal)."""

CONFIG_NAMES = {
    "window": "window_s",
    "hop": "hop_s",
    "max_gap": "max_gap_s",
    "repeat": "repeat_s",
    "refractory": "refractory_s",
}
"""Option names whose ``StreamConfig`` field is named otherwise."""

_OFF_AT_ZERO = ("rearm_drop", "repeat")


@dataclass(frozen=True)
class StreamOptions:
    """The streaming recogniser's settings a user gives (``hatp recognise``, ``hatp evaluate``,
    ``hatp node recogniser``, ``hatp up``); ``None``: not given, so the model's own (a rule
    stored in its file by ``hatp evaluate --tune --out``), else the default
    (:data:`STREAM_DEFAULTS`).

    Attributes:
        window: Seconds classified at once (default: the model's training window).
        hop: Seconds between two classifications.
        threshold: Smoothed probability a gesture needs to fire.
        min_coverage: Share of a window its frames must cover.
        max_gap: Longest gap between two frames that still counts as covered, seconds.
        rearm_drop: A gesture that fired fires again after its probability dipped this far
            (and rose again); 0: only after it fell below the release level.
        repeat: A gesture that fired may fire again this many seconds later (a cyclic gesture
            repeated without a dip); 0: never while it stays high.
        smoothing: Consecutive windows whose probabilities are averaged.
        release: A gesture that fired fires again once it fell below this.
        refractory: Seconds after an event during which no other event fires.
        margin: The lead over the runner-up a gesture needs to fire.
        class_threshold: ``LABEL=P`` texts: a class's own threshold, over the model's own per-class
            thresholds (the other classes keep theirs).
    """

    window: float | None = None
    hop: float | None = None
    threshold: float | None = None
    min_coverage: float | None = None
    max_gap: float | None = None
    rearm_drop: float | None = None
    repeat: float | None = None
    smoothing: int | None = None
    release: float | None = None
    refractory: float | None = None
    margin: float | None = None
    class_threshold: tuple[str, ...] = ()

    def given(self) -> dict[str, Any]:
        """The settings given, by ``StreamConfig`` name (``rearm_drop`` or ``repeat`` 0: off;
        ``class_thresholds`` a label -> threshold mapping).

        Raises:
            ModelError: A ``--class-threshold`` that is not ``LABEL=P`` with ``P`` >= 0.
        """
        out: dict[str, Any] = {}
        for name in STREAM_DEFAULTS:
            value = getattr(self, name)
            if value is not None:
                off = name in _OFF_AT_ZERO and value == 0
                out[CONFIG_NAMES.get(name, name)] = None if off else value
        if self.class_threshold:
            out["class_thresholds"] = dict(_class_threshold(t) for t in self.class_threshold)
        return out

    def args(self) -> list[str]:
        """The settings given as ``hatp node recogniser`` options (what ``hatp up`` passes on;
        the others the node takes from the model, as here)."""
        return [
            part
            for name in STREAM_DEFAULTS
            if getattr(self, name) is not None
            for part in (f"--{name.replace('_', '-')}", repr(getattr(self, name)))
        ] + [part for text in self.class_threshold for part in ("--class-threshold", text)]

    def config(self, model: GestureModel | None = None) -> StreamConfig:
        """The recogniser's configuration: the settings given over ``model``'s own
        (:func:`hatp.recognition.stream.configured`), or over the defaults (imports torch).

        Raises:
            ModelError: A value out of range.
        """
        from hatp.recognition.stream import config_from, configured

        if model is None:
            return config_from(self.given())
        return configured(model, self.given())


def _class_threshold(text: str) -> tuple[str, float]:
    """``LABEL=P`` (the label may hold spaces and ``=``: the last ``=`` splits) -> ``(LABEL, P)``.

    Raises:
        ModelError: No ``=``, no label, or ``P`` not a number >= 0 (the option named).
    """
    from hatp.errors import Issue, ModelError

    label, sep, value = text.rpartition("=")
    try:
        threshold = float(value)
    except ValueError:
        threshold = -1.0
    if not sep or not label.strip() or not threshold >= 0:
        raise ModelError(
            Issue(
                f"{text!r}: expected LABEL=P, a class and its threshold (a number >= 0)",
                field="--class-threshold",
            )
        )
    return label.strip(), threshold


def _default(name: str) -> str:
    """How an option's help names its default."""
    value = STREAM_DEFAULTS[name]
    fallback = "off" if value is None else f"{value:g}"
    return f"default: the model's, else {fallback}"


WindowOpt = Annotated[
    float | None,
    typer.Option(
        min=0.05,
        help="Seconds classified at once (default: the model's rule, else its training window).",
    ),
]
HopOpt = Annotated[
    float | None,
    typer.Option(min=0.001, help=f"Seconds between two classifications ({_default('hop')})."),
]
ThresholdOpt = Annotated[
    float | None,
    typer.Option(min=0.0, help=f"Confidence a gesture needs to fire ({_default('threshold')})."),
]
MinCoverageOpt = Annotated[
    float | None,
    typer.Option(
        min=0.0,
        max=1.0,
        help="Share of a window its frames must cover to be classified "
        f"({_default('min_coverage')}).",
    ),
]
MaxGapOpt = Annotated[
    float | None,
    typer.Option(
        min=0.001,
        help="Longest gap between two frames that still counts as covered, seconds "
        f"({_default('max_gap')}).",
    ),
]
RearmDropOpt = Annotated[
    float | None,
    typer.Option(
        min=0.0,
        max=1.0,
        help="A gesture fires again after its probability dipped this far and rose again "
        "(repetitions of one gesture; 0: only after it fell below the release level; "
        f"{_default('rearm_drop')}).",
    ),
]
RepeatOpt = Annotated[
    float | None,
    typer.Option(
        min=0.0,
        help="Seconds after which a gesture that fired may fire again while it stays high "
        f"(a cyclic gesture; 0: never; {_default('repeat')}).",
    ),
]
SmoothingOpt = Annotated[
    int | None,
    typer.Option(
        min=1,
        help=f"Consecutive windows whose probabilities are averaged ({_default('smoothing')}).",
    ),
]
ReleaseOpt = Annotated[
    float | None,
    typer.Option(
        min=0.0,
        help=f"A gesture that fired fires again once it fell below this ({_default('release')}).",
    ),
]
RefractoryOpt = Annotated[
    float | None,
    typer.Option(
        min=0.0,
        help="Seconds after an event during which no other event fires "
        f"({_default('refractory')}).",
    ),
]
MarginOpt = Annotated[
    float | None,
    typer.Option(
        min=0.0,
        max=1.0,
        help="Lead over the runner-up's probability a gesture needs to fire "
        f"({_default('margin')}).",
    ),
]
ClassThresholdOpt = Annotated[
    list[str] | None,
    typer.Option(
        metavar="LABEL=P",
        help="One class's own threshold, instead of --threshold (repeat for more classes; "
        "default: the model's own, else none).",
    ),
]
InferenceThreadsOpt = Annotated[
    int,
    typer.Option(
        min=1,
        help="torch CPU threads for inference (one: beside other processes on a small "
        "machine, more made it slower).",
    ),
]


class Split(StrEnum):
    """Train/test split of ``hatp train``."""

    subject = "subject"
    """Hold out whole subjects (none of their sequences is trained on)."""
    given = "given"
    """The dataset's own train/test split."""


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


def _names(text: str | None) -> tuple[str, ...] | None:
    """A comma-separated list of class names (``None`` where not given)."""
    if text is None:
        return None
    return tuple(n.strip() for n in text.split(",") if n.strip())


def train(
    data: Annotated[
        str | None,
        typer.Option(help="A .npz file, or natops, msrc12, msr_action3d, synthetic."),
    ] = None,
    streams: Annotated[
        Path | None,
        typer.Option(
            help="Labelled recorded streams instead (.npz folder or file, each with "
            "NAME.labels.csv or stored segments)."
        ),
    ] = None,
    split: Annotated[
        Split, typer.Option(help="subject: hold out subjects; given: the dataset's own split.")
    ] = Split.subject,
    layout: Annotated[
        str | None, typer.Option(help="Layout name or YAML file (default: the dataset's).")
    ] = None,
    epochs: Annotated[int | None, typer.Option(help="Most epochs (default: the recipe's).")] = None,
    out: Annotated[
        Path | None,
        typer.Option(help="Model file to write (default: out/DATA.pt or out/STREAMS.pt)."),
    ] = None,
    test_subjects: Annotated[
        str | None, typer.Option(help="Held-out subject ids, comma separated.")
    ] = None,
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
    threads: Annotated[int, typer.Option(help="torch CPU threads.")] = 2,
    fps: Annotated[
        float | None,
        typer.Option(
            min=0.1,
            help="Frames per second of the data, where it does not say (a .npz without fps): "
            "gives the model the window the streaming recogniser uses.",
        ),
    ] = None,
    time_limit: Annotated[
        float | None,
        typer.Option(
            min=1.0,
            help="Seconds training may take: the epochs are cut to what fits after the first.",
        ),
    ] = None,
    confusion: Annotated[
        Path | None, typer.Option(help="Also write the test confusion matrix PNG here.")
    ] = None,
    init: Annotated[
        Path | None,
        typer.Option(
            help="Fine-tune this model file (its backbone kept, a head for the new classes) "
            "instead of training from scratch."
        ),
    ] = None,
    shots: Annotated[
        int | None,
        typer.Option(min=1, help="Train on this many examples per class (seeded draw)."),
    ] = None,
    freeze_epochs: Annotated[
        int | None,
        typer.Option(min=0, help="With --init: epochs that train the new head alone (default 8)."),
    ] = None,
    test_streams: Annotated[
        Path | None,
        typer.Option(
            help="With --streams: held-out streams (default: every third subject where the "
            "streams carry subjects, else --test-fraction of them)."
        ),
    ] = None,
    test_fraction: Annotated[
        float,
        typer.Option(
            min=0.0, max=0.9, help="With --streams: part of the streams held out (0: none)."
        ),
    ] = 0.25,
    classes: Annotated[
        str | None,
        typer.Option(
            help="With --streams: gesture classes, comma separated (default: every label); "
            "any other label is an error."
        ),
    ] = None,
    background: Annotated[
        str | None,
        typer.Option(
            help="With --streams: labels whose time is unlabelled time (walking,standing)."
        ),
    ] = None,
    unknown: Annotated[
        bool,
        typer.Option(
            help="With --streams: learn an 'unknown' class from the unlabelled time, so the "
            "recogniser stays quiet between gestures."
        ),
    ] = True,
    window: Annotated[
        float | None,
        typer.Option(
            min=0.1,
            help="With --streams: seconds per window (default: --init's window, else the "
            "median segment, else 2).",
        ),
    ] = None,
    tune_folds: Annotated[
        int | None,
        typer.Option(
            min=2,
            help="With --streams: also tune the decision rule on the training streams and store "
            "it in the model: cut them into this many parts (by subject, else by stream), each "
            "classified by a model trained on the others (this many more trainings).",
        ),
    ] = None,
    max_false_rate: Annotated[
        float | None,
        typer.Option(
            min=0.0,
            help="With --tune-folds: prefer rules with at most this many false events a minute.",
        ),
    ] = None,
    tune_classes: Annotated[
        bool,
        typer.Option(
            help="With --tune-folds: also search each gesture's own threshold "
            "(--class-threshold), one gesture at a time, over the shared threshold's values.",
        ),
    ] = False,
    members: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="With --data: train this many networks, each with its own seed, and average "
            "their probabilities (default: the recipe's; each window costs as many networks).",
        ),
    ] = None,
    cv: Annotated[
        int | None,
        typer.Option(
            min=2,
            help="With --data: cross-validate the recipe in this many folds of the training part "
            "instead (whole subjects held out where the sequences have subjects, else each class "
            "dealt evenly; the test part unused); writes no model.",
        ),
    ] = None,
) -> None:
    """Train an ST-GCN gesture model (from a dataset, or from labelled streams), report its test
    accuracy and save one model file; --init fine-tunes an existing model on new classes; --cv
    compares settings on the training part alone."""
    from dataclasses import replace

    from hatp.errors import Issue, ModelError
    from hatp.recognition.model import GestureModel
    from hatp.recognition.train import FINE_TUNE

    if (data is None) == (streams is None):
        raise ModelError(Issue("give either --data or --streams", field="--data"))
    only = (
        {"--fps": fps, "--layout": layout, "--cv": cv, "--members": members}
        if streams is not None
        else {
            "--test-streams": test_streams,
            "--classes": classes,
            "--background": background,
            "--window": window,
            "--tune-folds": tune_folds,
            "--max-false-rate": max_false_rate,
            "--tune-classes": tune_classes or None,
        }
    )
    for option, value in only.items():
        if value is not None:
            other = "--data" if streams is not None else "--streams"
            raise ModelError(Issue(f"only with {other}", field=option))
    if cv is not None:
        for option, given in {"--init": init, "--shots": shots, "--out": out}.items():
            if given is not None:
                raise ModelError(Issue("not with --cv (it writes no model)", field=option))
        assert data is not None
        _cross_validate(
            data,
            split,
            cv,
            layout,
            epochs,
            seed,
            threads,
            _subjects(test_subjects),
            fps,
            time_limit,
            confusion,
            members,
        )
        return
    base = GestureModel.load(init) if init is not None else None
    config = None
    if freeze_epochs is not None:
        if base is None:
            raise ModelError(Issue("only with --init", field="--freeze-epochs"))
        config = replace(FINE_TUNE, freeze_epochs=freeze_epochs)
    if streams is not None:
        _train_streams(
            streams,
            out,
            base,
            shots,
            config,
            epochs,
            seed,
            threads,
            time_limit,
            confusion,
            test_streams,
            test_fraction,
            classes,
            background,
            unknown,
            window,
            _subjects(test_subjects),
            tune_folds,
            max_false_rate,
            tune_classes,
        )
        return
    assert data is not None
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
        fps=fps,
        time_limit_s=time_limit,
        init=base,
        shots=shots,
        config=config,
        members=members,
    )
    path = output(out or Path("out") / f"{Path(data).stem}.pt")
    result.model.save(path)
    e = result.evaluation
    console.print(
        f"{result.dataset}: {result.train_count} train / {e.count} test sequences, "
        f"{result.seconds:.0f} s training "
        f"({result.epochs_text})",
        soft_wrap=True,
    )
    console.print(f"test Top-1 [bold]{e.top1:.3f}[/bold]  Top-3 {e.top3:.3f}  -> {path}")
    _print_window(result.model.window_s, result.model.fps)
    print_evaluation(e)
    if confusion is not None:
        from hatp.recognition.evaluate import save_confusion_png

        save_confusion_png(e, output(confusion), title=f"{result.dataset} ({split.value} split)")


def _cross_validate(
    data: str,
    split: Split,
    folds: int,
    layout: str | None,
    epochs: int | None,
    seed: int,
    threads: int,
    test_subjects: tuple[int, ...] | None,
    fps: float | None,
    time_limit: float | None,
    confusion: Path | None,
    members: int | None,
) -> None:
    """``hatp train --cv``: each fold's figures as it ends, then the pooled ones."""
    from dataclasses import replace

    from hatp.errors import ModelError
    from hatp.recognition.train import Fold, cross_validate

    def start(what: str) -> None:
        console.print(
            f"cross-validation on the {split.value} split's training part, the test part "
            f"unused: {what}",
            highlight=False,
            soft_wrap=True,
        )

    def report(k: int, fold: Fold) -> None:
        held = ", ".join(map(str, fold.held_out)) if fold.held_out else "a share of each class"
        console.print(
            f"fold {k}/{folds}: held out {held} ({fold.evaluation.count} sequences): Top-1 "
            f"{fold.evaluation.top1:.3f}, trained on {fold.train_count} in "
            f"{fold.seconds:.0f} s ({fold.epochs_run} epochs)",
            highlight=False,
            soft_wrap=True,
        )

    try:
        result = cross_validate(
            data,
            split.value,
            folds,
            layout=layout,
            epochs=epochs,
            seed=seed,
            threads=threads,
            test_subjects=test_subjects,
            fps=fps,
            time_limit_s=time_limit,
            progress=True,
            on_fold=report,
            on_start=start,
            members=members,
        )
    except ModelError as exc:
        issues = [replace(i, field="--cv") if i.field == "folds" else i for i in exc.issues]
        raise ModelError(issues) from None
    mean, sd = result.mean_sd
    e = result.pooled
    right = int(e.confusion.trace())
    how = "whole subjects held out" if result.by == "subject" else "each class dealt evenly"
    console.print(
        f"{result.dataset}: cross-validated Top-1 [bold]{e.top1:.3f}[/bold] ({right}/{e.count}; "
        f"{how}; over the folds {mean:.3f} ± {sd:.3f})  Top-3 {e.top3:.3f}",
        soft_wrap=True,
    )
    print_evaluation(e)
    if confusion is not None:
        from hatp.recognition.evaluate import save_confusion_png

        title = f"{result.dataset}, {folds}-fold cross-validation"
        save_confusion_png(e, output(confusion), title=title)
    console.print("no model written (train without --cv for one)", highlight=False)


def _print_window(window: float | None, fps: float | None) -> None:
    if window is None:
        console.print(
            "no frame rate known (the data has no fps; give --fps): streams need --window",
            highlight=False,
        )
    else:
        console.print(f"streaming window {window:g} s at {fps:g} fps")


def _train_streams(
    streams: Path,
    out: Path | None,
    base: GestureModel | None,
    shots: int | None,
    config: TrainConfig | None,
    epochs: int | None,
    seed: int,
    threads: int,
    time_limit: float | None,
    confusion: Path | None,
    test_streams: Path | None,
    test_fraction: float,
    classes: str | None,
    background: str | None,
    unknown: bool,
    window: float | None,
    test_subjects: tuple[int, ...] | None,
    tune_folds: int | None,
    max_false_rate: float | None,
    tune_classes: bool,
) -> None:
    """``hatp train --streams``: train (and with ``tune_folds`` tune the decision rule), save,
    and print the held-out figures."""
    from hatp.errors import Issue, ModelError
    from hatp.recognition.train import StreamData, run_stream_experiment
    from hatp.recognition.tuning import CLASS_THRESHOLD_GRID

    if tune_classes and tune_folds is None:
        raise ModelError(
            Issue("give --tune-folds (the rule is tuned there)", field="--tune-classes")
        )

    data = StreamData(
        streams,
        test_streams=test_streams,
        classes=_names(classes),
        background=_names(background) or (),
        unknown=unknown,
        window_s=window,
        test_subjects=test_subjects,
        test_fraction=test_fraction,
    )
    result = run_stream_experiment(
        data,
        init=base,
        shots=shots,
        config=config,
        epochs=epochs,
        seed=seed,
        threads=threads,
        time_limit_s=time_limit,
        tune_folds=tune_folds,
        max_false_per_minute=max_false_rate,
        on_part=lambda text: err_console.print(text, highlight=False, soft_wrap=True),
        class_values=CLASS_THRESHOLD_GRID if tune_classes else (),
    )
    path = output(out or Path("out") / f"{streams.stem}.pt")
    result.model.save(path)
    if result.unlabelled:
        console.print(
            f"left out, no labels: {', '.join(result.unlabelled)}", markup=False, highlight=False
        )
    origin = "fine-tuned" if base is not None else "trained"
    counts = ", ".join(
        f"{n} {c}" for n, c in zip(result.model.class_names, result.class_counts, strict=True)
    )
    console.print(
        f"{origin} on {len(result.train_streams)} streams ({result.train_count} windows: "
        f"{counts}), {result.seconds:.0f} s ({result.epochs_run} epochs, best "
        f"{result.best_epoch}) -> {path}",
        markup=False,
        highlight=False,
        soft_wrap=True,
    )
    _print_window(result.model.window_s, result.model.fps)
    if result.tuning is not None:
        from hatp.recognition.tuning import flags

        console.print(
            f"decision rule ({len(result.tuning_parts)} parts, {result.tuning_seconds:.0f} s): "
            f"{result.tuning.summary()}; stored in the model: {flags(result.tuning.config)}",
            markup=False,
            highlight=False,
            soft_wrap=True,
        )
    e = result.evaluation
    if e is None or result.events is None:
        console.print("held out: none (no figures; give --test-streams)", highlight=False)
        return
    console.print(
        f"held out: {result.held_out}: {len(result.test_streams)} streams", highlight=False
    )
    console.print(f"held-out windows: {e.count}, Top-1 [bold]{e.top1:.3f}[/bold]")
    print_evaluation(e)
    rule = ", the tuned rule" if result.tuning is not None else ""
    console.print(f"events on the held-out streams (streaming recogniser{rule}):")
    console.print(result.events.table(), markup=False, highlight=False, soft_wrap=True)
    if confusion is not None:
        from hatp.recognition.evaluate import save_confusion_png

        save_confusion_png(e, output(confusion), title=f"{streams.name} (held-out windows)")


def evaluate(
    model: Annotated[Path, typer.Argument(help="Model file from hatp train.")],
    data: Annotated[str | None, typer.Option(help="A .npz file or a dataset name.")] = None,
    split: Annotated[
        str | None,
        typer.Option(help="subject, given or all (default: the model's training split)."),
    ] = None,
    confusion: Annotated[Path | None, typer.Option(help="Confusion matrix PNG.")] = None,
    streams: Annotated[
        Path | None,
        typer.Option(help="Labelled streams (.npz folder or file): event-level figures instead."),
    ] = None,
    json_out: Annotated[
        Path | None, typer.Option("--json", help="With --streams: also write the figures here.")
    ] = None,
    window: WindowOpt = None,
    hop: HopOpt = None,
    threshold: ThresholdOpt = None,
    min_coverage: MinCoverageOpt = None,
    max_gap: MaxGapOpt = None,
    rearm_drop: RearmDropOpt = None,
    repeat: RepeatOpt = None,
    smoothing: SmoothingOpt = None,
    release: ReleaseOpt = None,
    refractory: RefractoryOpt = None,
    margin: MarginOpt = None,
    class_threshold: ClassThresholdOpt = None,
    tune: Annotated[
        bool,
        typer.Option(
            help="With --streams: search the decision settings (--threshold, --smoothing, "
            "--release, --refractory, --margin, --rearm-drop, --repeat; each --class-threshold "
            "given is kept, unless --tune-classes) for the best event F1 on "
            "these streams, from the rule in use and from the defaults, and print the options "
            "to use (--out: store them in the model)."
        ),
    ] = False,
    max_false_rate: Annotated[
        float | None,
        typer.Option(
            min=0.0,
            help="With --tune: prefer settings with at most this many false events a minute.",
        ),
    ] = None,
    tune_classes: Annotated[
        bool,
        typer.Option(
            help="With --tune: also search each gesture's own threshold (--class-threshold), "
            "one gesture at a time, over the shared threshold's values.",
        ),
    ] = False,
    out: Annotated[
        Path | None,
        typer.Option(
            help="With --tune: write the model here with the tuned rule in its file, which the "
            "recogniser then uses by default (MODEL itself: update it).",
        ),
    ] = None,
) -> None:
    """Top-1, Top-3, per-class figures and confusion matrix of MODEL on the test part of a
    dataset, or with --streams its events' precision, recall, F1 and latency on labelled
    recorded streams, with the streaming recogniser's settings (as for ``hatp recognise``)."""
    if tune and streams is None:
        console.print("[red]--tune: give --streams (labelled streams to tune on)[/red]")
        raise typer.Exit(2)
    if out is not None and not tune:
        console.print("[red]--out: give --tune (the model is written with the tuned rule)[/red]")
        raise typer.Exit(2)
    if tune_classes and not tune:
        console.print("[red]--tune-classes: give --tune (the search it widens)[/red]")
        raise typer.Exit(2)
    if streams is not None or data is None:
        options = StreamOptions(
            window=window,
            hop=hop,
            threshold=threshold,
            min_coverage=min_coverage,
            max_gap=max_gap,
            rearm_drop=rearm_drop,
            repeat=repeat,
            smoothing=smoothing,
            release=release,
            refractory=refractory,
            margin=margin,
            class_threshold=tuple(class_threshold or ()),
        )
        if tune and streams is not None:
            from hatp.recognition.tuning import CLASS_THRESHOLD_GRID, report_tuning

            rule_out = output(out) if out is not None else None
            grid = CLASS_THRESHOLD_GRID if tune_classes else ()
            table = report_tuning(
                model, streams, options.given(), json_out, max_false_rate, rule_out, grid
            )
        else:
            from hatp.recognition.events import report_streams

            table = report_streams(model, streams, json_out, options.given())
        console.print(table, markup=False, highlight=False, soft_wrap=True)
        return
    from hatp.recognition.evaluate import evaluate as evaluate_model
    from hatp.recognition.evaluate import save_confusion_png
    from hatp.recognition.model import GestureModel
    from hatp.recognition.train import test_part

    gm = GestureModel.load(model)
    test = test_part(data, gm, split)
    e = evaluate_model(gm, test)
    console.print(f"{e.count} sequences: Top-1 [bold]{e.top1:.3f}[/bold]  Top-3 {e.top3:.3f}")
    print_evaluation(e)
    if confusion is not None:
        save_confusion_png(e, output(confusion))
        console.print(f"confusion matrix -> {confusion}")


def say_rule(model: GestureModel, options: StreamOptions, config: StreamConfig) -> None:
    """Say on stderr that the recogniser runs with the rule stored in ``model``'s file, the rule
    in effect (``config``) and which options given override it, where the file carries one."""
    from hatp.recognition.tuning import rule_line

    line = rule_line(model, config)
    if line is None:
        return
    given = [f"--{n.replace('_', '-')}" for n in STREAM_DEFAULTS if getattr(options, n) is not None]
    given += ["--class-threshold"] if options.class_threshold else []
    over = f" (given: {' '.join(given)})" if given else ""
    err_console.print(line + over, highlight=False, soft_wrap=True)


def print_evaluation(e: Evaluation) -> None:
    """The per-class table (test sequences, recall, precision) and the text confusion matrix
    (rows true, columns predicted by class number), as ``hatp train`` and ``hatp evaluate``
    print them."""
    cm = e.confusion
    width = max(len(n) for n in e.class_names)
    console.print(f"{'#':>3}  {'class':<{width}} {'n':>5} {'recall':>7} {'precision':>9}")
    for k, name in enumerate(e.class_names):
        n, predicted = int(cm[k].sum()), int(cm[:, k].sum())
        recall = f"{cm[k, k] / n:.3f}" if n else "-"
        precision = f"{cm[k, k] / predicted:.3f}" if predicted else "-"
        console.print(
            f"{k:>3}  {name:<{width}} {n:>5} {recall:>7} {precision:>9}",
            markup=False,
            highlight=False,
            soft_wrap=True,
        )
    cell = max(3, len(str(int(cm.max(initial=0)))) + 1)
    console.print(
        "confusion (rows true, columns predicted):\n"
        + " " * 5
        + "".join(f"{k:>{cell}}" for k in range(len(cm))),
        highlight=False,
        soft_wrap=True,
    )
    for k, row in enumerate(cm):
        cells = "".join(f"{int(v) if v else '.':>{cell}}" for v in row)
        console.print(f"{k:>3}  {cells}", highlight=False, soft_wrap=True)


def synth_stream(
    out: Annotated[Path, typer.Argument(help="Recorded stream (.npz) to write.")],
    script: Annotated[str, typer.Option(help="Comma-separated movements to perform.")] = (
        "Detection,standing,DrapeNext,walking,Inspection,reaching,TakePicture"
    ),
    seed: Annotated[int, typer.Option(help="Random seed (also picks the subject).")] = 7,
) -> None:
    """Write a synthetic recorded skeleton stream (coco19 layout) performing SCRIPT."""
    from hatp.recognition.synthetic import example_recording

    rec = example_recording(tuple(s.strip() for s in script.split(",")), seed)
    rec.save(output(out))
    console.print(f"{len(rec.times)} frames, {rec.times[-1]:.1f} s -> {out}")


def recognise(
    stream: Annotated[Path, typer.Argument(help="Recorded skeleton stream (.npz).")],
    model: Annotated[
        Path | None,
        typer.Option(help="Model file (default: the shipped synthetic draping model)."),
    ] = None,
    window: WindowOpt = None,
    hop: HopOpt = None,
    threshold: ThresholdOpt = None,
    min_coverage: MinCoverageOpt = None,
    max_gap: MaxGapOpt = None,
    rearm_drop: RearmDropOpt = None,
    repeat: RepeatOpt = None,
    smoothing: SmoothingOpt = None,
    release: ReleaseOpt = None,
    refractory: RefractoryOpt = None,
    margin: MarginOpt = None,
    class_threshold: ClassThresholdOpt = None,
    threads: InferenceThreadsOpt = 1,
) -> None:
    """Run the streaming recogniser over a recorded stream and print the gesture events."""
    from hatp.recognition.model import DRAPING_MODEL, GestureModel, torch_threads
    from hatp.recognition.retarget import retarget_recording
    from hatp.recognition.stream import StreamingRecogniser, load_recording

    gm = GestureModel.load(model or DRAPING_MODEL)
    # A stream in another layout (a K4ABT bag imported with --layout k4abt32) is retargeted.
    rec = retarget_recording(load_recording(stream), gm.layout)
    options = StreamOptions(
        window=window,
        hop=hop,
        threshold=threshold,
        min_coverage=min_coverage,
        max_gap=max_gap,
        rearm_drop=rearm_drop,
        repeat=repeat,
        smoothing=smoothing,
        release=release,
        refractory=refractory,
        margin=margin,
        class_threshold=tuple(class_threshold or ()),
    )
    recogniser = StreamingRecogniser(gm, options.config(gm))
    say_rule(gm, options, recogniser.config)
    total = len(rec.times)

    def progress(done: int) -> None:
        # On stderr, so the events on stdout stay one per line for scripts.
        err_console.print(f"recognising: {done}/{total} frames ({100 * done // total} %)")

    with torch_threads(threads):
        for ev in recogniser.run(rec.frames(), progress, every=LONG_STREAM_FRAMES):
            console.print(f"{ev.time:7.2f} s  {ev.label:<12} {ev.confidence:.2f}")
    problem = recogniser.problem()
    if problem is not None:
        err_console.print(
            f"[yellow]warning:[/yellow] {stream}: nothing could be recognised: {problem}",
            highlight=False,
            soft_wrap=True,
        )
    if rec.segments:
        console.print(
            "performed: " + ", ".join(f"{n} {a:.1f}-{b:.1f} s" for n, a, b in rec.segments)
        )
