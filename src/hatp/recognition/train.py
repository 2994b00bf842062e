"""Training: augmentation, AdamW with a one-cycle schedule, early stopping on a validation part.

Also the per-dataset recipes and the train-then-test experiment behind ``hatp train``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from types import MappingProxyType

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
from hatp.recognition.layouts import Layout, get_layout
from hatp.recognition.model import STGCN, BlockConfig, GestureModel, STGCNConfig
from hatp.recognition.model import torch_threads as torch_threads  # its former home
from hatp.recognition.synthetic import SyntheticConfig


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
    best_epoch: int
    seconds: float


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
    rng = np.random.default_rng(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    torch.manual_seed(config.seed)
    start = time.perf_counter()
    with torch_threads(config.threads):
        inputs = torch.from_numpy(preprocess(ds, layout, config.preprocess))
        labels = torch.from_numpy(ds.labels)
        fit, val = _stratified_holdout(ds.labels, config.val_fraction, rng)
        net = STGCN(layout, len(ds.class_names), config.model)
        model = GestureModel(net, layout, ds.class_names, config.preprocess, dict(info or {}))
        history, best_epoch = _fit(model, inputs, labels, fit, val, config, generator, progress)
    model.net.eval()
    seconds = time.perf_counter() - start
    model.info.update(
        {
            "train_seconds": round(seconds, 1),
            "epochs_run": len(history),
            "best_epoch": best_epoch,
            "train_sequences": len(ds),
            "torch": str(torch.__version__),
        }
    )
    if config.time_limit_s is not None:
        model.info["time_limit_s"] = config.time_limit_s
    return TrainResult(model, tuple(history), best_epoch, seconds)


def _fit(
    model: GestureModel,
    inputs: torch.Tensor,
    labels: torch.Tensor,
    fit: NDArray[np.int64],
    val: NDArray[np.int64],
    config: TrainConfig,
    generator: torch.Generator,
    progress: bool,
) -> tuple[list[EpochLog], int]:
    net = model.net
    opt = torch.optim.AdamW(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    steps_per_epoch = max(1, -(-len(fit) // config.batch_size))

    def one_cycle(epochs: int) -> torch.optim.lr_scheduler.OneCycleLR:
        return torch.optim.lr_scheduler.OneCycleLR(
            opt, max_lr=config.lr, total_steps=epochs * steps_per_epoch, pct_start=0.1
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
        TextColumn("[bold]training[/bold]"),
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
            order = fit_t[torch.randperm(len(fit_t), generator=generator)]
            total, count = 0.0, 0
            for i in range(0, len(order), config.batch_size):
                idx = order[i : i + config.batch_size]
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
    if len(val):
        net.load_state_dict(best_state)
    return history, best_epoch


DEEPER = STGCNConfig(
    blocks=(BlockConfig(32), BlockConfig(32), BlockConfig(64, stride=2), BlockConfig(64)),
    dropout=0.1,
)

# Per-dataset settings used by ``hatp train --data NAME`` and the benchmark. The network is the
# same everywhere; what differs is how long to train and what the data needs.
RECIPES: Mapping[str, TrainConfig] = MappingProxyType(
    {
        "synthetic": TrainConfig(epochs=30),
        # 180 training sequences: a 10 % validation part is too noisy to stop on.
        "natops": TrainConfig(epochs=60, val_fraction=0.0),
        "msrc12": TrainConfig(epochs=20, batch_size=64),
        # Small enough (284 sequences) to afford a deeper network.
        "msr_action3d": TrainConfig(epochs=60, model=DEEPER),
    }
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
) -> Experiment:
    """Load ``data``, split it, train with the dataset's recipe, and test on the held-out part.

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

    Raises:
        ModelError: Unknown data or layout, impossible split.
    """
    name, ds, facts = _open(data, fps)
    lay = get_layout(layout or ds.layout)
    base = config or RECIPES.get(name, TrainConfig())
    cfg = replace(
        base,
        seed=seed,
        threads=threads,
        epochs=epochs or base.epochs,
        time_limit_s=time_limit_s if time_limit_s is not None else base.time_limit_s,
    )
    train_idx, test_idx, held = split_indices(ds, split, test_subjects)
    if len(test_idx) == 0:
        raise ModelError(Issue("the split leaves no test sequences", field="split"))
    info = {"dataset": name, "split": split, "test_subjects": list(held), "seed": seed, **facts}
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
    )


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
