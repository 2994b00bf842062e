"""Training: augmentation, AdamW with a one-cycle schedule, early stopping on a validation part.

Also the per-dataset recipes and the train-then-test experiment behind ``hatp train``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Literal

import numpy as np
import torch
from numpy.typing import NDArray
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from torch import nn

from hatp.errors import Issue, ModelError
from hatp.recognition.data import (
    AugmentConfig,
    PreprocessConfig,
    SkeletonDataset,
    SplitName,
    augment,
    preprocess,
    split_indices,
)
from hatp.recognition.datasets import load_dataset
from hatp.recognition.evaluate import Evaluation, evaluate
from hatp.recognition.layouts import COCO19, Layout, get_layout
from hatp.recognition.model import STGCN, Ensemble, GestureModel, STGCNConfig
from hatp.recognition.model import torch_threads as torch_threads  # its former home
from hatp.recognition.occlusion import OcclusionConfig
from hatp.recognition.synthetic import SyntheticConfig

if TYPE_CHECKING:
    from hatp.recognition.events import EventReport, LabelledStream
    from hatp.recognition.stream import StreamConfig
    from hatp.recognition.tuning import Tuning


@dataclass(frozen=True)
class TrainConfig:
    """Everything that decides a training run.

    Attributes:
        epochs: Most epochs.
        batch_size: Sequences per step.
        lr: Peak learning rate (cosine decay to zero over ``epochs``).
        weight_decay: AdamW weight decay.
        label_smoothing: Cross-entropy label smoothing.
        patience: Stop after this many epochs without a better validation score.
        val_fraction: Part of the training sequences (stratified by class) kept for early
            stopping; 0 trains on all of them for ``epochs``.
        seed: Seeds initialisation, shuffling, augmentation and the validation draw.
        threads: torch CPU threads during training.
        time_limit_s: Seconds training may take; ``None``: no limit. After the first epoch the
            run is cut to the epochs that fit (the learning rate schedule restarts over them,
            so it still decays to zero), and it stops at the limit whatever happens.
        model: Network shape.
        preprocess: Input preprocessing (stored in the model file).
        augment: Training augmentation; ``None`` for none.
        freeze_epochs: Train only the classifier head for this many first epochs (fine-tuning:
            a new head learns on the kept backbone before the backbone moves).
        members: Networks to train, each as a run of its own with seed ``seed + i *``
            :data:`MEMBER_SEED_STRIDE` (member 0 is the single network ``seed`` gives), whose
            probabilities the model averages; the time limit is shared equally among them.
    """

    epochs: int = 60
    batch_size: int = 32
    lr: float = 3e-3
    weight_decay: float = 5e-4
    label_smoothing: float = 0.1
    patience: int = 15
    val_fraction: float = 0.1
    seed: int = 0
    threads: int = 2
    time_limit_s: float | None = None
    model: STGCNConfig = field(default_factory=STGCNConfig)
    preprocess: PreprocessConfig = field(default_factory=PreprocessConfig)
    augment: AugmentConfig | None = field(default_factory=AugmentConfig)
    freeze_epochs: int = 0
    members: int = 1

    def __post_init__(self) -> None:
        if self.members < 1:
            raise ModelError(Issue(f"must be 1 or more, not {self.members}", field="members"))


MEMBER_SEED_STRIDE = 1000
"""Member ``i`` of an ensemble trains with ``seed + i * MEMBER_SEED_STRIDE``: runs with seeds 0, 1,
2 share no member."""


@dataclass(frozen=True)
class EpochLog:
    """One epoch's figures."""

    epoch: int
    train_loss: float
    val_accuracy: float | None
    val_loss: float | None


@dataclass(frozen=True)
class TrainResult:
    """A trained model and how it got there."""

    model: GestureModel
    history: tuple[EpochLog, ...]
    """Every epoch run (an ensemble's members one after the other)."""
    best_epoch: int
    """The epoch whose weights were kept (an ensemble: its first member's)."""
    seconds: float
    member_epochs: tuple[tuple[int, int], ...] = ()
    """An ensemble's epochs run and best epoch, member by member (empty: one network)."""

    @property
    def epochs_text(self) -> str:
        """Epochs in words: ``47 epochs, best 32``, or an ensemble's member by member."""
        if not self.member_epochs:
            return f"{len(self.history)} epochs, best {self.best_epoch}"
        run = "/".join(str(r) for r, _ in self.member_epochs)
        best = "/".join(str(b) for _, b in self.member_epochs)
        return f"{len(self.member_epochs)} networks: {run} epochs, best {best}"


def _stratified_holdout(
    labels: NDArray[np.int64], fraction: float, rng: np.random.Generator
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    fit, val = [], []
    for c in np.unique(labels):
        idx = rng.permutation(np.flatnonzero(labels == c))
        k = round(fraction * len(idx)) if len(idx) > 1 else 0
        val.append(idx[:k])
        fit.append(idx[k:])
    return np.sort(np.concatenate(fit)), np.sort(np.concatenate(val))


def train(
    ds: SkeletonDataset,
    layout: Layout,
    config: TrainConfig,
    progress: bool = True,
    info: dict[str, object] | None = None,
) -> TrainResult:
    """Train an ST-GCN on all of ``ds`` (pass the training part of a split).

    Args:
        ds: Training sequences.
        layout: Their skeleton layout.
        config: The run's settings.
        progress: Show a rich progress bar.
        info: Extra plain data to store in the model file (dataset name, split, ...).

    Raises:
        ModelError: Empty dataset, or the layout does not match the data.
    """
    if len(ds) == 0:
        raise ModelError("no training sequences")
    if ds.X.shape[2] != layout.num_joints:
        raise ModelError(
            f"data has {ds.X.shape[2]} joints, layout {layout.name!r} has {layout.num_joints}"
        )
    start = time.perf_counter()
    runs: list[tuple[STGCN, list[EpochLog], int]] = []
    with torch_threads(config.threads):
        inputs = torch.from_numpy(preprocess(ds, layout, config.preprocess))
        labels = torch.from_numpy(ds.labels)
        share = None if config.time_limit_s is None else config.time_limit_s / config.members
        seeds = [config.seed + i * MEMBER_SEED_STRIDE for i in range(config.members)]
        for i, seed in enumerate(seeds):
            member = replace(config, seed=seed, time_limit_s=share)
            rng = np.random.default_rng(seed)
            generator = torch.Generator().manual_seed(seed)
            torch.manual_seed(seed)
            fit, val = _stratified_holdout(ds.labels, config.val_fraction, rng)
            net = STGCN(layout, len(ds.class_names), config.model)
            one = GestureModel(net, layout, ds.class_names, config.preprocess)
            label = "training" if config.members == 1 else f"network {i + 1}/{config.members}"
            history, best = _fit(one, inputs, labels, fit, val, member, generator, progress, label)
            runs.append((net, history, best))
    if config.members == 1:
        net, history, best_epoch = runs[0]
        model = GestureModel(net, layout, ds.class_names, config.preprocess, dict(info or {}))
        return _finished(model, history, best_epoch, start, len(ds), config)
    ensemble = Ensemble([net for net, _, _ in runs])
    model = GestureModel(ensemble, layout, ds.class_names, config.preprocess, dict(info or {}))
    per_member = tuple((len(history), best) for _, history, best in runs)
    done = _finished(
        model,
        [log for _, history, _ in runs for log in history],
        runs[0][2],
        start,
        len(ds),
        config,
        members=config.members,
        member_seeds=seeds,
        member_epochs=[list(run) for run in per_member],
    )
    return replace(done, member_epochs=per_member)


def _finished(
    model: GestureModel,
    history: list[EpochLog],
    best_epoch: int,
    start: float,
    sequences: int,
    config: TrainConfig,
    **facts: object,
) -> TrainResult:
    """The trained model in eval mode, with how it was trained in its file's info."""
    model.net.eval()
    seconds = time.perf_counter() - start
    model.info.update(
        {
            "train_seconds": round(seconds, 1),
            "epochs_run": len(history),
            "best_epoch": best_epoch,
            "train_sequences": sequences,
            **facts,
            "torch": str(torch.__version__),
        }
    )
    if config.time_limit_s is not None:
        model.info["time_limit_s"] = config.time_limit_s
    return TrainResult(model, tuple(history), best_epoch, seconds)


def batches(order: torch.Tensor, batch_size: int) -> tuple[torch.Tensor, ...]:
    """``order`` cut into as many batches as ``batch_size`` gives, of equal size (within one):
    at most ``batch_size`` sequences each, and at least half of it (rounded down) where there
    are more.

    Not ``batch_size`` then a remainder: a remainder of 3 sequences (227 with batches of 32)
    gave batch norm the statistics of 3 sequences at the end of every epoch, and the trained
    network kept them. The number of steps is the same.
    """
    return torch.tensor_split(order, max(1, -(-len(order) // batch_size)))


def _fit(
    model: GestureModel,
    inputs: torch.Tensor,
    labels: torch.Tensor,
    fit: NDArray[np.int64],
    val: NDArray[np.int64],
    config: TrainConfig,
    generator: torch.Generator,
    progress: bool,
    label: str = "training",
) -> tuple[list[EpochLog], int]:
    net = model.net
    if not isinstance(net, STGCN):
        raise TypeError("trains one network at a time")
    # Fixed edge weights (no edge importance) stay fixed when the backbone thaws.
    trainable = {name: param.requires_grad for name, param in net.named_parameters()}
    opt = torch.optim.AdamW(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    steps_per_epoch = max(1, -(-len(fit) // config.batch_size))

    def one_cycle(epochs: int) -> torch.optim.lr_scheduler.OneCycleLR:
        total = epochs * steps_per_epoch
        # torch divides by the warm-up's length in steps, pct_start * total - 1: zero at exactly
        # 10 steps (one epoch of 10 batches) for the usual 10 %.
        pct = 0.15 if math.isclose(0.1 * total, 1.0) else 0.1
        return torch.optim.lr_scheduler.OneCycleLR(
            opt, max_lr=config.lr, total_steps=total, pct_start=pct
        )

    schedule = one_cycle(config.epochs)
    epochs = config.epochs
    start = time.perf_counter()
    limit = math.inf if config.time_limit_s is None else config.time_limit_s
    loss_fn = nn.CrossEntropyLoss(label_smoothing=config.label_smoothing)
    fit_t = torch.from_numpy(fit)
    history: list[EpochLog] = []
    best: tuple[float, float] | None = None
    best_state = {k: v.clone() for k, v in net.state_dict().items()}
    best_epoch, stale = 0, 0
    bar = Progress(
        TextColumn(f"[bold]{label}[/bold]"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TextColumn("{task.fields[status]}"),
        TimeElapsedColumn(),
        disable=not progress,
    )
    with bar:
        task = bar.add_task("train", total=epochs, status="")
        epoch = 0
        while epoch < epochs:
            epoch += 1
            net.train()
            frozen = epoch <= config.freeze_epochs
            for name, param in net.named_parameters():
                param.requires_grad_(trainable[name] and (not frozen or name.startswith("head.")))
            if frozen:
                # The kept backbone's batch-norm statistics stay as learnt while the head starts.
                for module in (net.data_bn, net.blocks):
                    module.eval()
            order = fit_t[torch.randperm(len(fit_t), generator=generator)]
            total, count = 0.0, 0
            for idx in batches(order, config.batch_size):
                if len(idx) < 2:  # batch norm needs two samples
                    continue
                if time.perf_counter() - start > limit:
                    epochs = epoch  # out of time: this epoch is the last, cut short
                    break
                x = inputs[idx]
                if config.augment is not None:
                    x = augment(x, config.augment, model.layout.vertical, generator)
                loss = loss_fn(net(x), labels[idx])
                opt.zero_grad()
                loss.backward()
                opt.step()
                schedule.step()
                total += loss.item() * len(idx)
                count += len(idx)
            train_loss = total / max(count, 1)
            if len(val):
                probs = model.probabilities(inputs[val])
                val_acc = float((probs.argmax(1) == labels[val]).float().mean())
                val_loss = float(nn.functional.nll_loss(probs.clamp_min(1e-8).log(), labels[val]))
                score = (val_acc, -val_loss)
                if best is None or score > best:
                    best, best_epoch, stale = score, epoch, 0
                    best_state = {k: v.clone() for k, v in net.state_dict().items()}
                else:
                    stale += 1
                status = f"loss {train_loss:.3f}  val acc {val_acc:.3f}"
                history.append(EpochLog(epoch, train_loss, val_acc, val_loss))
            else:
                best_epoch = epoch
                status = f"loss {train_loss:.3f}"
                history.append(EpochLog(epoch, train_loss, None, None))
            bar.update(task, advance=1, status=status)
            if stale >= config.patience:
                break
            if epoch == 1 and limit < math.inf:
                fits = max(1, int(limit / (time.perf_counter() - start)))
                if fits < epochs:
                    epochs = fits
                    bar.update(task, total=epochs)
                    if epochs > 1:
                        schedule = one_cycle(epochs - 1)
    for name, param in net.named_parameters():
        param.requires_grad_(trainable[name])
    if len(val):
        net.load_state_dict(best_state)
    return history, best_epoch


def select_shots(
    labels: NDArray[np.int64], shots: int, seed: int, keep_all: Sequence[int] = ()
) -> NDArray[np.int64]:
    """Indices of ``shots`` examples per class (all of a class that has fewer), drawn with
    ``seed``, in increasing order: the few-shot training part.

    Args:
        labels: Class of every example.
        shots: Examples per class.
        seed: The draw's seed (the same seed gives the same examples).
        keep_all: Classes kept whole (``unknown``: unlabelled time costs the user nothing).

    Raises:
        ModelError: ``shots`` below 1.
    """
    if shots < 1:
        raise ModelError(Issue(f"{shots}: must be at least 1 example per class", field="--shots"))
    rng = np.random.default_rng(seed)
    picked = []
    for c in np.unique(labels):
        idx = np.flatnonzero(labels == c)
        picked.append(idx if c in keep_all else rng.permutation(idx)[:shots])
    return np.sort(np.concatenate(picked)) if picked else np.zeros(0, dtype=np.int64)


def retarget_dataset(ds: SkeletonDataset, target: Layout) -> SkeletonDataset:
    """``ds`` in ``target``'s layout (the same dataset where it already is), as
    :func:`hatp.recognition.retarget.retarget_recording` does for a stream.

    Raises:
        ModelError: The dataset's joints cannot give ``target``'s (the joints named).
    """
    from hatp.recognition.retarget import reorient, retarget, retarget_map

    source = get_layout(ds.layout)
    if source == target:
        return ds
    x = reorient(retarget(ds.X, retarget_map(source, target)), source, target)
    return replace(ds, X=x, layout=target.name)


# Fine-tuning on a few examples: a lower peak rate than training from scratch, the head alone
# for the first epochs, every example trained on (no validation part: from 10 examples a class
# one held out is noise), and stronger augmentation, since each example is seen many times.
FINE_TUNE = TrainConfig(
    epochs=40,
    batch_size=16,
    lr=1e-3,
    val_fraction=0.0,
    freeze_epochs=8,
    augment=AugmentConfig(
        yaw_deg=40.0, tilt_deg=12.0, scale=0.2, crop=0.25, warp=0.3, joint_dropout=0.1
    ),
)
FINE_TUNE_VALIDATION_FROM = 20
"""Examples in the smallest class from which fine-tuning keeps a validation part (when its
configuration asks for one)."""


def fine_tune(
    base: GestureModel,
    ds: SkeletonDataset,
    config: TrainConfig = FINE_TUNE,
    progress: bool = True,
    info: dict[str, object] | None = None,
) -> TrainResult:
    """Train ``base``'s network further on ``ds``, whose classes may differ from ``base``'s.

    The ST-GCN blocks (and the input batch norm) keep ``base``'s weights; the classifier head
    gets one row per class of ``ds``: the row of ``base``'s class of that name where it has
    one, a new random row otherwise. ``config.freeze_epochs`` first epochs train the head alone.
    The network shape and the input preprocessing are ``base``'s (``config.model`` and
    ``config.preprocess`` are not used); ``ds`` must be in ``base``'s layout
    (:func:`retarget_dataset`).

    Args:
        base: The model to start from (not changed).
        ds: The new training examples.
        config: The run's settings; :data:`FINE_TUNE` suits a few examples per class.
        progress: Show a progress bar.
        info: Extra plain data for the model file; ``base``'s ``window_s`` and ``fps`` are
            kept unless given here.

    Raises:
        ModelError: Empty data, or data in another layout than ``base``'s.
    """
    if len(ds) == 0:
        raise ModelError("no training sequences")
    if not isinstance(base.net, STGCN):
        raise ModelError(
            Issue(
                f"it averages {base.members} networks; fine-tuning starts from one "
                "(train it with --members 1)",
                field="--init",
            )
        )
    layout = base.layout
    if ds.X.shape[2] != layout.num_joints or get_layout(ds.layout).joints != layout.joints:
        raise ModelError(
            Issue(
                f"data in layout {ds.layout!r} ({ds.X.shape[2]} joints), the model's is "
                f"{layout.name!r} ({layout.num_joints} joints): retarget it first",
                field="layout",
            )
        )
    counts = np.bincount(ds.labels, minlength=len(ds.class_names))
    if counts[counts > 0].min() < FINE_TUNE_VALIDATION_FROM:
        config = replace(config, val_fraction=0.0)
    rng = np.random.default_rng(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    torch.manual_seed(config.seed)
    start = time.perf_counter()
    with torch_threads(config.threads):
        net = STGCN(layout, len(ds.class_names), base.net.config)
        old = base.net.state_dict()
        net.load_state_dict(
            {k: v.clone() for k, v in old.items() if not k.startswith("head.")}, strict=False
        )
        with torch.no_grad():
            for k, name in enumerate(ds.class_names):
                if name in base.class_names:
                    row = base.class_names.index(name)
                    net.head.weight[k] = old["head.weight"][row]
                    net.head.bias[k] = old["head.bias"][row]
        facts: dict[str, object] = {k: base.info[k] for k in ("window_s", "fps") if k in base.info}
        reused = [c for c in ds.class_names if c in base.class_names]
        origin = {"dataset": base.info.get("dataset"), "class_names": list(base.class_names)}
        facts |= {"fine_tuned_from": origin, "reused_classes": reused}
        model = GestureModel(net, layout, ds.class_names, base.preprocess, facts | dict(info or {}))
        inputs = torch.from_numpy(preprocess(ds, layout, base.preprocess))
        labels = torch.from_numpy(ds.labels)
        fit, val = _stratified_holdout(ds.labels, config.val_fraction, rng)
        history, best_epoch = _fit(model, inputs, labels, fit, val, config, generator, progress)
    return _finished(
        model, history, best_epoch, start, len(ds), config, freeze_epochs=config.freeze_epochs
    )


# Per-dataset settings used by ``hatp train --data NAME`` and the benchmark. The network is the
# same everywhere; what differs is how long to train and what the data needs.
SMALL_SET = TrainConfig(epochs=60, batch_size=16, val_fraction=0.0)
"""A few hundred training sequences: every one trained on, in batches of 16 (NATOPS, MSR
Action3D)."""

RECIPES: Mapping[str, TrainConfig] = MappingProxyType(
    {
        # The shipped model feeds on the pose node, which publishes unseen joints as missing:
        # 4 sequences in 10 lose an arm or the legs (and up to 2 joints) in training.
        "synthetic": TrainConfig(
            epochs=30,
            augment=AugmentConfig(occlusion=OcclusionConfig.for_layout(COCO19, 0.4, 2)),
        ),
        # 180 training sequences: a 10 % validation part is too noisy to stop on. Batches of
        # 16 give 12 steps an epoch, not 6: 5-fold cross-validation on the training part
        # (`hatp train --data natops --split given --cv 5 --seed S --threads 1`), seeds 0-4,
        # 0.978 ± 0.013 against 0.970 ± 0.005 with 32 (the test part unseen). Two networks
        # (--members 2) fit the 5 ms a window may take (3.4-4.1 ms against 1.8-1.9) but gained
        # nothing measurable on the test part, seeds 0-2: 0.957 ± 0.006 against 0.956 ± 0.011.
        "natops": SMALL_SET,
        "msrc12": TrainConfig(epochs=20, batch_size=64),
        # Like NATOPS, for 100 epochs. 5-fold cross-validation of the training part (`hatp
        # train --data msr_action3d --split given --cv 5 --seed S --threads 1`: subjects 1, 3,
        # 5, 7 and 9 held out in turn), seeds 0 and 1: 0.937 and 0.933; NATOPS's 60 epochs
        # 0.919 and 0.912; dropout 0.2, 0.930 and 0.877 (with 100 epochs 0.954 and 0.905); the
        # earlier recipe (four blocks, batches of 32, a 10 % validation part) 0.873 and 0.891
        # (with seed 0, three blocks alone give 0.909, batches of 16 and no validation part
        # alone 0.901). The test part, seeds 0-2, then gave 0.882 ± 0.020 (60 epochs: 0.892 ±
        # 0.006): within the seeds' spread, and the cross-validation decides. Two networks
        # (--members 2) take 5.3-5.4 ms a window (median, one thread), over the 5 ms budget.
        "msr_action3d": replace(SMALL_SET, epochs=100),
    }
)


def for_run(
    base: TrainConfig,
    seed: int,
    threads: int,
    epochs: int | None,
    time_limit_s: float | None,
    members: int | None = None,
) -> TrainConfig:
    """``base`` with a command's seed and threads, and its epochs, time limit and networks
    where given."""
    return replace(
        base,
        seed=seed,
        threads=threads,
        epochs=epochs or base.epochs,
        time_limit_s=time_limit_s if time_limit_s is not None else base.time_limit_s,
        members=members or base.members,
    )


@dataclass(frozen=True)
class Experiment:
    """A dataset trained on and tested, as ``hatp train`` reports it."""

    dataset: str
    split: str
    model: GestureModel
    evaluation: Evaluation
    train_count: int
    seconds: float
    epochs_run: int
    best_epoch: int
    epochs_text: str
    """How many epochs, in words (:attr:`TrainResult.epochs_text`)."""


def _open(data: str, fps: float | None = None) -> tuple[str, SkeletonDataset, dict[str, object]]:
    """Dataset name for reports, the dataset (at frame rate ``fps`` where given), and facts to
    keep in the model file: the streaming recogniser reads its window and frame rate there."""
    ds = load_dataset(data)
    if fps is not None:
        ds = replace(ds, fps=fps)
    facts: dict[str, object] = {}
    if ds.fps is not None:
        facts = {"window_s": ds.window_s(), "fps": ds.fps}
    if data == "synthetic":
        facts["synthetic"] = asdict(SyntheticConfig())
    return Path(data).stem if data.endswith(".npz") else data, ds, facts


def run_experiment(
    data: str,
    split: SplitName,
    layout: str | None = None,
    epochs: int | None = None,
    seed: int = 0,
    threads: int = 2,
    test_subjects: tuple[int, ...] | None = None,
    progress: bool = True,
    config: TrainConfig | None = None,
    fps: float | None = None,
    time_limit_s: float | None = None,
    init: GestureModel | None = None,
    shots: int | None = None,
    members: int | None = None,
) -> Experiment:
    """Load ``data``, split it, train with the dataset's recipe, and test on the held-out part.

    With ``init``, the model is fine-tuned from that one (:func:`fine_tune`, recipe
    :data:`FINE_TUNE`) on the data retargeted to its layout; ``shots`` keeps that many training
    examples per class (:func:`select_shots`, drawn with ``seed``).

    Args:
        data: A dataset name or a ``.npz`` file.
        split: ``subject`` (hold out subjects) or ``given`` (the dataset's split).
        layout: Layout name or YAML file; default the dataset's.
        epochs: Overrides the recipe's epochs.
        seed: Random seed.
        threads: torch threads.
        test_subjects: Held-out subjects for ``subject`` (default: every third).
        progress: Show the progress bar.
        config: Full training settings, instead of the recipe.
        fps: The data's frame rate, where the dataset does not say it (or says it wrong).
        time_limit_s: Seconds training may take (:class:`TrainConfig`).
        init: A model to fine-tune instead of training from scratch.
        shots: Training examples per class.
        members: Networks to train and average (:class:`TrainConfig`); default the recipe's.

    Raises:
        ModelError: Unknown data or layout, impossible split, a layout that cannot be
            retargeted to ``init``'s, ``members`` with ``init``.
    """
    if init is not None and members is not None:
        raise ModelError(
            Issue("not with --init (fine-tuning gives one network)", field="--members")
        )
    name, ds, facts = _open(data, fps)
    if init is not None:
        if layout is not None and get_layout(layout).joints != init.layout.joints:
            raise ModelError(
                Issue(
                    f"the model to fine-tune has layout {init.layout.name!r}, not {layout!r}",
                    field="--layout",
                )
            )
        ds = retarget_dataset(ds, init.layout)
    lay = init.layout if init is not None else get_layout(layout or ds.layout)
    base = config or (FINE_TUNE if init is not None else RECIPES.get(name, TrainConfig()))
    cfg = for_run(base, seed, threads, epochs, time_limit_s, members)
    train_idx, test_idx, held = split_indices(ds, split, test_subjects)
    if len(test_idx) == 0:
        raise ModelError(Issue("the split leaves no test sequences", field="split"))
    if shots is not None:
        train_idx = train_idx[select_shots(ds.labels[train_idx], shots, seed)]
    info = {"dataset": name, "split": split, "test_subjects": list(held), "seed": seed, **facts}
    if shots is not None:
        info["shots"] = shots
    if init is not None:
        result = fine_tune(init, ds.subset(train_idx), cfg, progress=progress, info=info)
    else:
        result = train(ds.subset(train_idx), lay, cfg, progress=progress, info=info)
    with torch_threads(threads):
        evaluation = evaluate(result.model, ds.subset(test_idx))
    result.model.info["test"] = {
        "top1": round(evaluation.top1, 4),
        "top3": round(evaluation.top3, 4),
        "count": evaluation.count,
    }
    return Experiment(
        name,
        split,
        result.model,
        evaluation,
        len(train_idx),
        result.seconds,
        len(result.history),
        result.best_epoch,
        result.epochs_text,
    )


FOLD_SEED_OFFSET = 100
"""Stratified folds are drawn with ``seed + FOLD_SEED_OFFSET``: their own stream, not the one a
training with ``seed`` draws its validation part from."""


@dataclass(frozen=True)
class Fold:
    """One fold of a cross-validation: what was held out and how the model trained without it
    did on it."""

    held_out: tuple[int, ...]
    """The held-out subjects (empty for a stratified fold)."""
    train_count: int
    evaluation: Evaluation
    seconds: float
    epochs_run: int


@dataclass(frozen=True)
class CrossValidation:
    """A split's training part in folds, each held out of a model trained on the others
    (:func:`cross_validate`); the test part is not used."""

    dataset: str
    by: Literal["subject", "stratified"]
    """``subject`` (whole subjects held out) or ``stratified`` (each class dealt evenly)."""
    folds: tuple[Fold, ...]
    pooled: Evaluation
    """Every training sequence, scored by the model of the fold that held it out."""

    @property
    def mean_sd(self) -> tuple[float, float]:
        """Mean and sample standard deviation of the folds' Top-1."""
        top1 = [f.evaluation.top1 for f in self.folds]
        sd = float(np.std(top1, ddof=1)) if len(top1) > 1 else 0.0
        return float(np.mean(top1)), sd


def cross_validate(
    data: str,
    split: SplitName,
    folds: int,
    layout: str | None = None,
    epochs: int | None = None,
    seed: int = 0,
    threads: int = 2,
    test_subjects: tuple[int, ...] | None = None,
    progress: bool = False,
    config: TrainConfig | None = None,
    fps: float | None = None,
    time_limit_s: float | None = None,
    on_fold: Callable[[int, Fold], None] | None = None,
    on_start: Callable[[str], None] | None = None,
    members: int | None = None,
) -> CrossValidation:
    """``folds``-fold cross-validation of a training recipe on the training part of ``split``:
    what to compare settings on without looking at the test part.

    The folds hold out whole subjects where every training sequence has one and there are two
    or more (every ``folds``-th subject in sorted order; as many folds as subjects is
    leave-one-subject-out), else each class's sequences are dealt evenly over the folds in a
    seeded order (:data:`FOLD_SEED_OFFSET`). Each fold trains as
    :func:`run_experiment` would (the dataset's recipe, or ``config``) on the other folds.

    Args:
        data: A dataset name or a ``.npz`` file.
        split: ``subject`` or ``given``; its test part is left out.
        folds: Number of folds, 2 or more.
        layout, epochs, seed, threads, test_subjects, progress, config, fps, time_limit_s: As
            for :func:`run_experiment`; the time limit is per fold.
        on_fold: Called with each fold's number (from 1) and figures as it ends.
        on_start: Called once the folds are made, before the first training, with what they
            are in words.
        members: Networks each fold trains and averages; default the recipe's.

    Raises:
        ModelError: As :func:`run_experiment`; fewer than two folds, more folds than subjects,
            or (without subjects) more folds than a class has training sequences.
    """
    from hatp.recognition.evaluate import scores
    from hatp.recognition.tuning import tuning_folds

    name, ds, facts = _open(data, fps)
    lay = get_layout(layout or ds.layout)
    base = config or RECIPES.get(name, TrainConfig())
    cfg = for_run(base, seed, threads, epochs, time_limit_s, members)
    train_idx, _test_idx, _held = split_indices(ds, split, test_subjects)
    if folds < 2:
        raise ModelError(Issue(f"must be 2 or more, not {folds}", field="folds"))
    subjects = ds.subjects[train_idx]
    known = sorted(set(subjects.tolist()))
    by_subject = bool((subjects >= 0).all()) and len(known) >= 2
    if by_subject and len(known) < folds:
        # Folds that split a subject's sequences would score people the model has seen.
        raise ModelError(
            Issue(
                f"the training part has {len(known)} subjects: at most {len(known)} folds "
                "(each holds out whole subjects)",
                field="folds",
            )
        )
    assignment = np.zeros(len(train_idx), dtype=np.int64)
    groups: list[tuple[int, ...]] = [() for _ in range(folds)]
    if by_subject:
        groups = [tuple(int(g) for g in group) for group in tuning_folds(known, folds)]
        for k, group in enumerate(groups):
            assignment[np.isin(subjects, group)] = k
    else:
        labels = ds.labels[train_idx]
        fewest = int(np.bincount(labels)[np.unique(labels)].min()) if len(labels) else 0
        if fewest < folds:
            raise ModelError(
                Issue(
                    f"a class has {fewest} training sequences, fewer than {folds} folds",
                    field="folds",
                )
            )
        rng = np.random.default_rng(seed + FOLD_SEED_OFFSET)
        for c in np.unique(labels):
            dealt = rng.permutation(np.flatnonzero(labels == c))
            assignment[dealt] = np.arange(len(dealt)) % folds
    if on_start is not None:
        how = "whole subjects held out" if by_subject else "each class dealt evenly"
        on_start(f"{folds} folds of the {len(train_idx)} training sequences ({how})")
    done: list[Fold] = []
    probabilities: list[NDArray[np.float32]] = []
    truth: list[NDArray[np.int64]] = []
    for k in range(folds):
        fit, held = train_idx[assignment != k], train_idx[assignment == k]
        info = {"dataset": name, "split": split, "seed": seed, "cv_fold": k + 1, **facts}
        result = train(ds.subset(fit), lay, cfg, progress=progress, info=info)
        part = ds.subset(held)
        with torch_threads(threads):
            probs = result.model.probabilities(result.model.inputs(part.X, part.mask)).numpy()
        fold = Fold(
            groups[k],
            len(fit),
            scores(probs, part.labels, result.model.class_names),
            result.seconds,
            len(result.history),
        )
        done.append(fold)
        probabilities.append(probs)
        truth.append(part.labels)
        if on_fold is not None:
            on_fold(k + 1, fold)
    pooled = scores(np.concatenate(probabilities), np.concatenate(truth), tuple(ds.class_names))
    return CrossValidation(name, "subject" if by_subject else "stratified", tuple(done), pooled)


def test_part(data: str, model: GestureModel, split: str | None = None) -> SkeletonDataset:
    """The part of ``data`` to test ``model`` on: its training split's held-out part by default.

    ``split`` may be ``subject`` (the model's held-out subjects), ``given`` or ``all``.

    Raises:
        ModelError: Unknown split, or the split cannot be rebuilt from the model file.
    """
    _, ds, _ = _open(data)
    chosen = split or str(model.info.get("split", "all"))
    if chosen == "all":
        return ds
    if chosen not in ("subject", "given"):
        raise ModelError(Issue(f"unknown split {chosen!r} (subject, given or all)", field="split"))
    held = model.info.get("test_subjects") or None
    _, test_idx, _ = split_indices(ds, "subject" if chosen == "subject" else "given", held)
    return ds.subset(test_idx)


# --- training from labelled streams -------------------------------------------------------------

DEFAULT_STREAM_WINDOW_S = 2.0
"""Seconds a model trained from action points classifies at once, where no segment or model
says better (the MSRC-12 convention: a gesture takes 1-2 s)."""


STREAM_TRAIN = TrainConfig(
    epochs=30, batch_size=16, val_fraction=0.0, preprocess=PreprocessConfig(length=32)
)
"""Training from a user's streams: a few hundred windows at most, so small batches (enough
steps per epoch) and no validation part; the 32-frame input of the MSRC-12 detector."""


PER_ACTION = 3
"""Training windows per labelled action of a stream, each ending at another random moment just
after it: the streaming recogniser sees a gesture at every hop, and with one window per action
a class learnt from a few performances often never fired on a held-out stream."""


@dataclass(frozen=True)
class StreamData:
    """What ``hatp train --streams`` learns from, and what it holds out.

    Attributes:
        streams: A folder of ``.npz`` streams or one file.
        test_streams: Held-out streams; ``None``: held out from ``streams`` (by subject where
            the streams carry at least three, else ``test_fraction`` of them).
        classes: Gesture classes, in order; ``None``: every label of the training streams.
        background: Labels whose time is unlabelled time (what the ``unknown`` class learns).
        unknown: Learn an ``unknown`` class from the unlabelled time (the streaming recogniser
            then stays quiet between gestures).
        window_s: Seconds per window; ``None``: the model to fine-tune's window, else the
            median labelled segment (rounded up to 0.1 s), else
            :data:`DEFAULT_STREAM_WINDOW_S`.
        test_subjects: Held-out subject ids (default every third).
        test_fraction: Part of the streams held out where they carry no subjects.
    """

    streams: Path
    test_streams: Path | None = None
    classes: tuple[str, ...] | None = None
    background: tuple[str, ...] = ()
    unknown: bool = True
    window_s: float | None = None
    test_subjects: tuple[int, ...] | None = None
    test_fraction: float = 0.25


@dataclass(frozen=True)
class StreamExperiment:
    """A model trained from labelled streams, and its figures on the held-out ones.

    Attributes:
        model: The trained model (its info holds ``window_s`` and ``fps``).
        train_streams: Names of the streams trained on.
        test_streams: Names of the held-out streams (empty: none).
        held_out: How the held-out streams were chosen, in words.
        train_count: Training windows.
        class_counts: Training windows per class, in the model's class order.
        evaluation: Window-level figures on the held-out streams' windows (``None``: none).
        events: The streaming recogniser's event figures on the held-out streams.
        unlabelled: Streams left out for want of labels.
        seconds: Training time.
        epochs_run: Epochs trained.
        best_epoch: The epoch whose weights were kept.
        tuning: The decision rule's tuning on the training streams (``tune_folds``), stored in
            the model and used for ``events``; ``None``: not tuned.
        tuning_parts: The training streams' names in each part of the tuning.
        tuning_seconds: Time the tuning took (its models' training included).
    """

    model: GestureModel
    train_streams: tuple[str, ...]
    test_streams: tuple[str, ...]
    held_out: str
    train_count: int
    class_counts: tuple[int, ...]
    evaluation: Evaluation | None
    events: EventReport | None
    unlabelled: tuple[str, ...]
    seconds: float
    epochs_run: int
    best_epoch: int
    tuning: Tuning | None = None
    tuning_parts: tuple[tuple[str, ...], ...] = ()
    tuning_seconds: float = 0.0


def _frame_rate(streams: Sequence[LabelledStream]) -> float:
    steps = np.concatenate([np.diff(s.recording.times) for s in streams])
    steps = steps[steps > 0]
    # Streams of one frame each say nothing: take a camera's usual rate.
    return round(1.0 / float(np.median(steps)), 2) if len(steps) else 30.0


def _window_of(
    data: StreamData,
    init: GestureModel | None,
    fit: Sequence[LabelledStream],
    names: Sequence[str],
) -> float:
    if data.window_s is not None:
        return data.window_s
    if init is not None and init.window_s is not None:
        return init.window_s
    spans = [a.end - a.start for s in fit for a in s.actions if not a.is_point and a.label in names]
    if spans:
        return math.ceil(10 * float(np.median(spans))) / 10
    return DEFAULT_STREAM_WINDOW_S


def _hold_out(
    streams: Sequence[LabelledStream], data: StreamData, seed: int
) -> tuple[list[LabelledStream], list[LabelledStream], str]:
    """Training and held-out streams of one set, and how they were chosen."""
    known = sorted({s.subject for s in streams if s.subject >= 0})
    if data.test_subjects is not None or len(known) >= 3:
        held = data.test_subjects if data.test_subjects is not None else tuple(known[2::3])
        missing = set(held) - set(known)
        if missing:
            raise ModelError(
                Issue(f"no stream of subjects {sorted(missing)}", field="--test-subjects")
            )
        fit = [s for s in streams if s.subject not in held]
        test = [s for s in streams if s.subject in held]
        return fit, test, f"subjects {', '.join(map(str, held))} held out"
    k = 0
    if data.test_fraction > 0 and len(streams) > 1:
        # At least one stream each side.
        k = min(max(round(data.test_fraction * len(streams)), 1), len(streams) - 1)
    order = np.random.default_rng(seed).permutation(len(streams))
    test_idx = set(order[:k].tolist())
    fit = [s for i, s in enumerate(streams) if i not in test_idx]
    test = [s for i, s in enumerate(streams) if i in test_idx]
    how = f"{k} of {len(streams)} streams held out (drawn with seed {seed})" if k else "none"
    return fit, test, how


def _draw(
    streams: Sequence[LabelledStream], names: Sequence[str], shots: int, seed: int
) -> list[LabelledStream]:
    """The streams with ``shots`` actions per class drawn (:func:`select_shots`) and the others
    relabelled as no class: they give no window, and their time no ``unknown`` window."""
    from hatp.recognition.events import Action, LabelledStream

    where = [(i, j) for i, s in enumerate(streams) for j, a in enumerate(s.actions)]
    labels = [streams[i].actions[j].label for i, j in where]
    classes = np.array([names.index(n) if n in names else -1 for n in labels], dtype=np.int64)
    drawn = {where[k] for k in select_shots(classes, shots, seed, keep_all=[-1])}
    return [
        LabelledStream(
            s.name,
            s.recording,
            tuple(
                a if (i, j) in drawn else Action(NOT_DRAWN, a.start, a.end, a.is_point)
                for j, a in enumerate(s.actions)
            ),
            s.subject,
        )
        for i, s in enumerate(streams)
    ]


NOT_DRAWN = ""
"""The label of an action left out of a few-shot draw (no labels file can give it: an empty
label is refused)."""


def run_stream_experiment(
    data: StreamData,
    init: GestureModel | None = None,
    shots: int | None = None,
    config: TrainConfig | None = None,
    epochs: int | None = None,
    seed: int = 0,
    threads: int = 2,
    time_limit_s: float | None = None,
    progress: bool = True,
    stream_config: StreamConfig | None = None,
    tune_folds: int | None = None,
    max_false_per_minute: float | None = None,
    on_part: Callable[[str], None] | None = None,
    class_values: Sequence[float] = (),
) -> StreamExperiment:
    """Train (or, with ``init``, fine-tune) a model from labelled streams and test it on the
    held-out ones: per-class figures on their windows, and the streaming recogniser's events
    matched to their labels (:func:`hatp.recognition.events.detect`).

    Windows come from :func:`hatp.recognition.events.training_windows`: one per action point
    or segment, and ``unknown`` windows from the unlabelled time. The model stores its window
    and the streams' frame rate for the streaming recogniser.

    Args:
        data: The streams and how to use them.
        init: A model to fine-tune (the streams are retargeted to its layout).
        shots: Labelled actions per gesture class to train on (drawn with ``seed``; the
            ``unknown`` windows of the unlabelled time are all kept).
        config: Training settings (default: :data:`FINE_TUNE` with ``init``, else
            :data:`STREAM_TRAIN`).
        epochs: Overrides the settings' epochs.
        seed: Seeds the held-out draw, the windows, the shots and training.
        threads: torch threads for training (detection runs on one).
        time_limit_s: Seconds training may take (each training, with ``tune_folds``).
        progress: Show the progress bar.
        stream_config: The streaming recogniser's settings for the event figures (default: the
            model's, so the tuned rule with ``tune_folds``).
        tune_folds: Also tune the decision rule on the training streams: cut them into this
            many parts (by subject where they carry subjects, else by stream;
            :func:`~hatp.recognition.tuning.tuning_folds`), train a model on the others for each
            part and classify its streams, search the rule on them all
            (:func:`~hatp.recognition.tuning.tune_from`, from ``stream_config``'s settings, else
            the defaults) and store it in the model (:func:`~hatp.recognition.tuning.rule_info`).
            No held-out stream is used.
        max_false_per_minute: With ``tune_folds``: prefer rules with at most this many false
            events a minute.
        on_part: Told, in words, each part of the tuning as it starts.
        class_values: With ``tune_folds``: also search each gesture's own threshold over
            these values (:func:`~hatp.recognition.tuning.tune`).

    Raises:
        ModelError: No labelled streams, streams of different layouts, an unknown label, a
            class without examples (also outside a part of the tuning), no window.
    """
    from hatp.recognition.events import (
        detect,
        for_training,
        labelled_streams,
        stream_classes,
        training_windows,
    )

    target = init.layout if init is not None else None
    found = labelled_streams(data.streams, target)
    if data.test_streams is not None:
        held = labelled_streams(data.test_streams, target)
        if target is None and held.layout != found.layout:
            raise ModelError(
                Issue(
                    f"layout {held.layout!r}, the training streams' is {found.layout!r}",
                    file=data.test_streams,
                    field="layout",
                )
            )
        fit, test = list(found.streams), list(held.streams)
        how = f"--test-streams {data.test_streams}"
    else:
        fit, test, how = _hold_out(found.streams, data, seed)
    names = stream_classes(fit, data.classes, data.background)
    window = _window_of(data, init, fit, names)
    fps = _frame_rate(fit)
    layout = target or get_layout(found.layout)
    base = config or (FINE_TUNE if init is not None else STREAM_TRAIN)
    cfg = for_run(base, seed, threads, epochs, time_limit_s)
    frames = (init.preprocess if init is not None else cfg.preprocess).length

    def windows(
        streams: Sequence[LabelledStream], draw: int, shots: int | None = None
    ) -> SkeletonDataset:
        kept = for_training(streams, names, data.unknown)
        if shots is not None:
            kept = _draw(kept, names, shots, draw)
        ds: SkeletonDataset = training_windows(
            kept,
            names,
            window,
            layout.name,
            frames=frames,
            seed=draw,
            unknown=data.unknown,
            per_action=PER_ACTION,
        )
        return replace(ds, fps=fps)

    ds = windows(fit, seed, shots)
    info: dict[str, object] = {
        "dataset": f"streams {data.streams}",
        "window_s": window,
        "fps": fps,
        "seed": seed,
        "train_streams": [s.name for s in fit],
        "test_streams": [s.name for s in test],
        "held_out": how,
    }
    if shots is not None:
        info["shots"] = shots

    def fit_model(ds: SkeletonDataset, extra: dict[str, object]) -> TrainResult:
        facts = {**info, **extra}
        if init is not None:
            return fine_tune(init, ds, cfg, progress=progress, info=facts)
        return train(ds, layout, cfg, progress=progress, info=facts)

    tuning: Tuning | None = None
    parts: list[list[LabelledStream]] = []
    tuning_s = 0.0
    if tune_folds is not None:
        t0 = time.perf_counter()
        tuning, parts = _tune_on_parts(
            fit, tune_folds, lambda kept: windows(kept, seed, shots), fit_model,
            stream_config, max_false_per_minute, on_part, class_values,
        )  # fmt: skip
        tuning_s = time.perf_counter() - t0
    result = fit_model(ds, {})
    if tuning is not None:
        from hatp.recognition.tuning import rule_info

        where = f"{len(parts)} parts of the training streams, each classified by a model "
        result.model.info.update(
            rule_info(tuning, where + "trained on the others", max_false_per_minute)
        )
    evaluation, events = None, None
    if test:
        with torch_threads(threads):
            evaluation = evaluate(result.model, windows(test, seed + 1))
        events = detect(result.model, test, stream_config)
        result.model.info["test"] = {
            "top1": round(evaluation.top1, 4),
            "event_f1": round(events.overall.f1, 4),
            "streams": len(test),
        }
    return StreamExperiment(
        result.model,
        tuple(s.name for s in fit),
        tuple(s.name for s in test),
        how,
        len(ds),
        tuple(int(n) for n in np.bincount(ds.labels, minlength=len(ds.class_names))),
        evaluation,
        events,
        found.unlabelled,
        result.seconds,
        len(result.history),
        result.best_epoch,
        tuning,
        tuple(tuple(s.name for s in part) for part in parts),
        tuning_s,
    )


def _tune_on_parts(
    fit: Sequence[LabelledStream],
    folds: int,
    windows: Callable[[Sequence[LabelledStream]], SkeletonDataset],
    fit_model: Callable[[SkeletonDataset, dict[str, object]], TrainResult],
    start: StreamConfig | None,
    max_false_per_minute: float | None,
    on_part: Callable[[str], None] | None,
    class_values: Sequence[float],
) -> tuple[Tuning, list[list[LabelledStream]]]:
    """The decision rule tuned on ``fit``'s streams in ``folds`` parts, each classified by a
    model trained on the other parts (:func:`run_stream_experiment`'s ``tune_folds``)."""
    from hatp.recognition.stream import StreamConfig
    from hatp.recognition.tuning import WindowTrace, trace, tune_from, tuning_folds

    by_subject = all(s.subject >= 0 for s in fit) and len({s.subject for s in fit}) >= folds
    what = "subject" if by_subject else "stream"
    keys: Sequence[object] = (
        sorted({s.subject for s in fit}) if by_subject else [s.name for s in fit]
    )
    try:
        groups = tuning_folds(keys, folds, what)
    except ModelError as exc:
        raise ModelError(Issue(exc.issues[0].message, field="--tune-folds")) from None
    cfg = start or StreamConfig()
    traces: list[WindowTrace] = []
    parts: list[list[LabelledStream]] = []
    class_names: tuple[str, ...] = ()
    for k, group in enumerate(groups, 1):
        part = [s for s in fit if (s.subject if by_subject else s.name) in group]
        others = [s for s in fit if s not in part]
        ds = windows(others)
        counts = np.bincount(ds.labels, minlength=len(ds.class_names))
        missing = [n for n, c in zip(ds.class_names, counts, strict=True) if c == 0]
        if missing:
            raise ModelError(
                Issue(
                    f"part {k} of {folds}: no example of {', '.join(missing)} in the other "
                    "parts' streams (give fewer parts)",
                    field="--tune-folds",
                )
            )
        if on_part is not None:
            names = ", ".join(map(str, group))
            on_part(
                f"rule tuning, part {k} of {folds} ({what} {names}): a model trained on the "
                f"other {len(others)} streams classifies its {len(part)}"
            )
        model = fit_model(ds, {"tuning_part": k}).model
        with torch_threads(1):
            traces += [trace(model, s, cfg) for s in part]
        parts.append(part)
        class_names = model.class_names
    _, searches = tune_from(
        traces,
        class_names,
        {"start": cfg},
        max_false_per_minute=max_false_per_minute,
        class_values=class_values,
    )
    return searches["start"], parts
