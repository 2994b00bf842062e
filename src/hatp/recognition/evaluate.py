"""Accuracy figures of a trained model: Top-1, Top-3, per class, confusion matrix (and its PNG)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hatp.errors import Issue, ModelError
from hatp.recognition.data import SkeletonDataset
from hatp.recognition.model import GestureModel


@dataclass(frozen=True)
class Evaluation:
    """Figures on one test set.

    Attributes:
        top1: Share of sequences whose most probable class is right.
        top3: Share whose right class is among the three most probable.
        per_class: Top-1 accuracy of each class (NaN where a class has no test sequence).
        confusion: Counts ``[true, predicted]``.
        class_names: Row and column names of ``confusion``.
    """

    top1: float
    top3: float
    per_class: tuple[float, ...]
    confusion: NDArray[np.int64]
    class_names: tuple[str, ...]

    @property
    def count(self) -> int:
        """Number of test sequences."""
        return int(self.confusion.sum())

    def as_dict(self) -> dict[str, Any]:
        """Plain data for JSON and model files."""
        return {
            "top1": round(self.top1, 4),
            "top3": round(self.top3, 4),
            "count": self.count,
            "per_class": {
                n: None if np.isnan(a) else round(a, 4)
                for n, a in zip(self.class_names, self.per_class, strict=True)
            },
            "confusion": self.confusion.tolist(),
        }


def scores(
    probabilities: NDArray[np.float32], labels: NDArray[np.int64], class_names: tuple[str, ...]
) -> Evaluation:
    """Figures from predicted probabilities ``(N, C)`` and true labels ``(N,)``."""
    c = len(class_names)
    top = np.argsort(-probabilities, axis=1)[:, :3]
    predicted = top[:, 0]
    confusion = np.zeros((c, c), dtype=np.int64)
    np.add.at(confusion, (labels, predicted), 1)
    support = confusion.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        per_class = np.diag(confusion) / support
    n = max(len(labels), 1)
    return Evaluation(
        top1=float((predicted == labels).sum() / n),
        top3=float((top == labels[:, None]).any(axis=1).sum() / n),
        per_class=tuple(float(a) for a in per_class),
        confusion=confusion,
        class_names=class_names,
    )


def evaluate(model: GestureModel, ds: SkeletonDataset) -> Evaluation:
    """Figures of ``model`` on all of ``ds``.

    Raises:
        ModelError: The dataset's classes or joints do not match the model's.
    """
    if tuple(ds.class_names) != model.class_names:
        raise ModelError(
            Issue(
                f"dataset classes {list(ds.class_names)} differ from the model's "
                f"{list(model.class_names)}",
                field="data",
            )
        )
    probs = model.probabilities(model.inputs(ds.X, ds.mask)).numpy()
    return scores(probs, ds.labels, model.class_names)


def save_confusion_png(evaluation: Evaluation, path: Path | str, title: str = "") -> None:
    """Row-normalised confusion matrix as a PNG (counts written in the cells)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cm = evaluation.confusion
    with np.errstate(invalid="ignore", divide="ignore"):
        rates = np.nan_to_num(cm / cm.sum(axis=1, keepdims=True))
    c = len(evaluation.class_names)
    size = 2.5 + 0.45 * c
    fig, ax = plt.subplots(figsize=(size + 1, size))
    im = ax.imshow(rates, cmap="Blues", vmin=0, vmax=1)
    ax.set_xticks(range(c), evaluation.class_names, rotation=45, ha="right")
    ax.set_yticks(range(c), evaluation.class_names)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    for i in range(c):
        for j in range(c):
            if cm[i, j]:
                colour = "white" if rates[i, j] > 0.5 else "black"
                ax.text(j, i, str(cm[i, j]), ha="center", va="center", color=colour, fontsize=8)
    ax.set_title(title or f"Top-1 {evaluation.top1:.3f}, Top-3 {evaluation.top3:.3f}")
    fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    fig.savefig(Path(path), dpi=120)
    plt.close(fig)
