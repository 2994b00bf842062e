"""Skeleton datasets: one on-disk format, loaders, preprocessing, augmentation.

On-disk format (``.npz``, written by :meth:`SkeletonDataset.save`, no pickled objects):

========== ================== ==========================================================
key        shape / dtype      meaning
========== ================== ==========================================================
X          (N, T, V, 3) f4    joint positions; NaN where a joint is missing
labels     (N,) i8            class index into ``class_names``
class_names (C,) str          class names
subjects   (N,) i8            performer id, -1 where unknown
layout     () str             layout name (built in) or path of a layout YAML file
mask       (N, T) bool        True on real frames; sequences shorter than T are padded
lengths    (N,) int           instead of ``mask``: real frames of each sequence (the first ones)
split      (N,) str, optional ``train`` / ``test`` for datasets with a given split
fps        () float, optional frames per second (gives a model its streaming window)
========== ================== ==========================================================

A layout YAML path in ``layout`` is read relative to the ``.npz``'s folder (where it is not
absolute), so the two travel together.

The public datasets are read in place from ``$HATP_SHARED/datasets/skeleton`` (default: the
``shared`` folder beside the repository); they are research-only and never copied.
"""

from __future__ import annotations

import csv
import io
import lzma
import math
import os
import tarfile
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from numpy.typing import NDArray

from hatp.errors import Issue, ModelError
from hatp.recognition.layouts import Layout
from hatp.recognition.occlusion import OcclusionConfig, occlude

FloatArray = NDArray[np.float32]
SplitName = Literal["subject", "given"]


@dataclass(frozen=True)
class SkeletonDataset:
    """Skeleton sequences with labels, in the documented ``.npz`` format (see module docstring)."""

    X: FloatArray
    labels: NDArray[np.int64]
    class_names: tuple[str, ...]
    subjects: NDArray[np.int64]
    layout: str
    mask: NDArray[np.bool_]
    split: NDArray[np.str_] | None = None
    fps: float | None = None

    def __len__(self) -> int:
        return int(self.X.shape[0])

    def subset(self, index: NDArray[np.int64]) -> SkeletonDataset:
        """The sequences at ``index``."""
        return SkeletonDataset(
            X=self.X[index],
            labels=self.labels[index],
            class_names=self.class_names,
            subjects=self.subjects[index],
            layout=self.layout,
            mask=self.mask[index],
            split=None if self.split is None else self.split[index],
            fps=self.fps,
        )

    def window_s(self) -> float | None:
        """Median duration of a sequence, seconds (``None`` without a frame rate): the window a
        model trained on these sequences classifies in a stream."""
        if self.fps is None or not len(self):
            return None
        return round(float(np.median(self.mask.sum(axis=1))) / self.fps, 3)

    def save(self, path: Path | str) -> None:
        """Write the dataset as a compressed ``.npz``."""
        arrays: dict[str, NDArray[np.generic]] = {
            "X": self.X.astype(np.float32),
            "labels": self.labels.astype(np.int64),
            "class_names": np.array(self.class_names, dtype=np.str_),
            "subjects": self.subjects.astype(np.int64),
            "layout": np.array(self.layout, dtype=np.str_),
            "mask": self.mask.astype(bool),
        }
        if self.split is not None:
            arrays["split"] = self.split.astype(np.str_)
        if self.fps is not None:
            arrays["fps"] = np.array(self.fps, dtype=np.float64)
        np.savez_compressed(Path(path), **arrays)  # type: ignore[arg-type]


MAX_COORDINATE = 100.0
"""Largest joint coordinate accepted, in absolute value. Joint positions are metres (MediaPipe
world landmarks, Kinect, the synthetic generator) or normalised image coordinates (0..1); a value
beyond 100 is millimetres, pixels or garbage, and would make the recogniser see gestures that
nobody made."""
MAX_DATASET_BYTES = 2**30
"""Most bytes the arrays of a dataset file may take once decompressed (checked on the headers,
before anything is decompressed)."""

_NPY_MAGIC = b"\x93NUMPY"


def read_npz(
    path: Path, what: str, max_bytes: int, hint: str = ""
) -> dict[str, NDArray[np.generic]]:
    """The arrays of an ``.npz`` archive, refused before decompression when they would take more
    than ``max_bytes`` (``hint`` says what that means for the file) or hold Python objects.

    Raises:
        ModelError: unreadable, empty, a lone ``.npy``, not an archive, too large, corrupt.
    """
    import zipfile
    import zlib

    try:
        with path.open("rb") as f:
            head = f.read(len(_NPY_MAGIC))
    except OSError as exc:
        raise ModelError(Issue(f"cannot read {what}: {exc.strerror}", file=path)) from None
    if not head:
        raise ModelError(Issue(f"empty file: not a {what}", file=path))
    if head == _NPY_MAGIC:
        raise ModelError(
            Issue(
                f"a single .npy array, not an .npz archive of named arrays: not a {what}",
                file=path,
            )
        )
    try:
        with zipfile.ZipFile(path) as zf:
            total = 0
            for info in zf.infolist():
                with zf.open(info) as member:
                    version = np.lib.format.read_magic(member)
                    if version == (1, 0):
                        shape, _, dtype = np.lib.format.read_array_header_1_0(member)
                    else:
                        shape, _, dtype = np.lib.format.read_array_header_2_0(member)
                key = info.filename.removesuffix(".npy")
                if dtype.hasobject:
                    raise ModelError(Issue("holds Python objects: refused", file=path, field=key))
                total += math.prod(shape) * dtype.itemsize
                if total > max_bytes:
                    raise ModelError(
                        Issue(
                            f"arrays larger than {max_bytes // 2**20} MiB once decompressed: "
                            f"refused{'; ' + hint if hint else ''}",
                            file=path,
                            field=key,
                        )
                    )
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        raise ModelError(Issue(f"cannot read {what}: {exc}", file=path)) from None


def check_joints(x: NDArray[np.generic], path: Path, key: str) -> None:
    """Refuse joint positions that are not floats, hold infinities, or exceed
    :data:`MAX_COORDINATE` (NaN stays: a missing joint).

    Raises:
        ModelError: naming the file, the array and the unit.
    """
    if not np.issubdtype(x.dtype, np.floating):
        raise ModelError(
            Issue(
                f"joint positions of type {x.dtype}: expected floats, metres "
                "(or normalised image coordinates), NaN for a missing joint",
                file=path,
                field=key,
            )
        )
    if np.isinf(x).any():
        raise ModelError(Issue("joint positions include infinity", file=path, field=key))
    largest = float(np.nanmax(np.abs(x))) if np.isfinite(x).any() else 0.0
    if largest > MAX_COORDINATE:
        raise ModelError(
            Issue(
                f"joint positions up to {largest:.3g}: expected metres (or normalised image "
                f"coordinates), at most {MAX_COORDINATE:g} in absolute value "
                "(millimetres or pixels?)",
                file=path,
                field=key,
            )
        )


def check_layout(name: str, joints: int, path: Path, key: str) -> None:
    """Refuse a built-in layout label that does not match the file's joint count (a layout YAML
    file named by path is checked where it is loaded).

    Raises:
        ModelError: the label, its joint count and the file's.
    """
    from hatp.recognition.layouts import BUILTIN_LAYOUTS

    layout = BUILTIN_LAYOUTS.get(name)
    if layout is None and not name.endswith((".yaml", ".yml")):
        known = ", ".join(BUILTIN_LAYOUTS)
        raise ModelError(
            Issue(
                f"unknown layout {name!r} (built in: {known}; or a YAML file)",
                file=path,
                field="layout",
            )
        )
    if layout is not None and layout.num_joints != joints:
        raise ModelError(
            Issue(
                f"layout {name!r} has {layout.num_joints} joints, the file's {key} have {joints}",
                file=path,
                field="layout",
            )
        )


def load_npz(path: Path | str) -> SkeletonDataset:
    """Read and check a dataset file in the documented format.

    Raises:
        ModelError: Unreadable file, missing key, inconsistent shapes, a layout that does not
            fit the joints, joint values out of range (file and key named).
    """
    path = Path(path)
    arrays = read_npz(path, "skeleton dataset", MAX_DATASET_BYTES)

    def need(key: str) -> NDArray[np.generic]:
        if key not in arrays:
            raise ModelError(Issue("missing array", file=path, field=key))
        return arrays[key]

    x, labels, names = need("X"), need("labels"), need("class_names")
    subjects, layout = need("subjects"), need("layout")
    if x.ndim != 4 or x.shape[3] != 3:
        raise ModelError(Issue(f"shape {x.shape} is not (N, T, V, 3)", file=path, field="X"))
    n, t = x.shape[:2]
    mask = _mask(arrays, n, t, path)
    for key, arr, shape in (
        ("labels", labels, (n,)),
        ("subjects", subjects, (n,)),
    ):
        if arr.shape != shape:
            raise ModelError(Issue(f"shape {arr.shape}, expected {shape}", file=path, field=key))
    if layout.ndim != 0 or not np.issubdtype(layout.dtype, np.str_):
        raise ModelError(Issue("expected one string", file=path, field="layout"))
    layout_name = layout_path(str(layout), path)
    check_layout(layout_name, x.shape[2], path, "X")
    check_joints(x, path, "X")
    if not np.issubdtype(labels.dtype, np.integer):
        raise ModelError(Issue(f"expected integers, got {labels.dtype}", file=path, field="labels"))
    if n and (labels.min() < 0 or labels.max() >= len(names)):
        raise ModelError(Issue("label outside class_names", file=path, field="labels"))
    split = arrays.get("split")
    if split is not None and (split.shape != (n,) or not set(split.tolist()) <= {"train", "test"}):
        raise ModelError(Issue("must be (N,) of 'train'/'test'", file=path, field="split"))
    return SkeletonDataset(
        X=x.astype(np.float32),
        labels=labels.astype(np.int64),
        class_names=tuple(str(c) for c in names.tolist()),
        subjects=subjects.astype(np.int64),
        layout=layout_name,
        mask=mask.astype(bool),
        split=None if split is None else split.astype(np.str_),
        fps=_fps(arrays, path),
    )


def layout_path(name: str, path: Path) -> str:
    """A file's layout label, with a relative YAML path made relative to the file's folder.

    Raises:
        ModelError: the YAML file is not there.
    """
    if not name.endswith((".yaml", ".yml")):
        return name
    resolved = path.parent / name
    if not resolved.is_file():
        raise ModelError(
            Issue(
                f"layout file {resolved} not found (a layout path is read relative to the "
                "folder of the file that names it)",
                file=path,
                field="layout",
            )
        )
    return str(resolved)


def _mask(arrays: dict[str, NDArray[np.generic]], n: int, t: int, path: Path) -> NDArray[np.bool_]:
    """The frame mask, given as ``mask`` or as ``lengths``."""
    if ("mask" in arrays) == ("lengths" in arrays):
        raise ModelError(
            Issue(
                "give either mask (N, T) or lengths (N,), not "
                + ("both" if "mask" in arrays else "neither"),
                file=path,
                field="mask",
            )
        )
    if "mask" in arrays:
        mask = arrays["mask"]
        if mask.shape != (n, t):
            raise ModelError(
                Issue(f"shape {mask.shape}, expected {(n, t)}", file=path, field="mask")
            )
        return mask.astype(bool)
    lengths = arrays["lengths"]
    if lengths.shape != (n,) or not np.issubdtype(lengths.dtype, np.integer):
        raise ModelError(
            Issue(
                f"expected {n} integers, got {lengths.dtype} {lengths.shape}",
                file=path,
                field="lengths",
            )
        )
    if n and (lengths.min() < 1 or lengths.max() > t):
        raise ModelError(
            Issue(f"each length must be 1..{t} (the frames of X)", file=path, field="lengths")
        )
    lengths_mask: NDArray[np.bool_] = np.arange(t)[None, :] < lengths.astype(np.int64)[:, None]
    return lengths_mask


def _fps(arrays: dict[str, NDArray[np.generic]], path: Path) -> float | None:
    if "fps" not in arrays:
        return None
    fps = arrays["fps"]
    ok = fps.shape == () and np.issubdtype(fps.dtype, np.number)
    if not ok or not (np.isfinite(fps) and 0 < float(fps) <= 10_000):
        raise ModelError(
            Issue("expected one frame rate, frames per second (> 0)", file=path, field="fps")
        )
    return float(fps)


def from_sequences(
    sequences: Sequence[FloatArray],
    labels: Sequence[int],
    class_names: Sequence[str],
    subjects: Sequence[int],
    layout: str,
    split: Sequence[str] | None = None,
) -> SkeletonDataset:
    """Pad variable-length ``(T_i, V, 3)`` sequences to the longest one, with a frame mask."""
    if not sequences:
        raise ModelError("no sequences")
    t = max(len(s) for s in sequences)
    v = sequences[0].shape[1]
    x = np.full((len(sequences), t, v, 3), np.nan, dtype=np.float32)
    mask = np.zeros((len(sequences), t), dtype=bool)
    for i, s in enumerate(sequences):
        x[i, : len(s)] = s
        mask[i, : len(s)] = True
    return SkeletonDataset(
        X=x,
        labels=np.asarray(labels, dtype=np.int64),
        class_names=tuple(class_names),
        subjects=np.asarray(subjects, dtype=np.int64),
        layout=layout,
        mask=mask,
        split=None if split is None else np.asarray(split, dtype=np.str_),
    )


# --- preprocessing ---------------------------------------------------------------------------


@dataclass(frozen=True)
class PreprocessConfig:
    """How a raw sequence becomes a network input; stored in the model file.

    Attributes:
        length: Frames after resampling (the network's T).
        centre: Subtract the body centre, averaged over the sequence (so walking stays visible).
        scale: Divide by the median bone length, so body size does not matter.
        view: Rotate about the vertical axis so the body's left-right axis is the x axis.
    """

    length: int = 48
    centre: bool = True
    scale: bool = True
    view: bool = False


def present(x: FloatArray) -> NDArray[np.bool_]:
    """Which joints of ``(..., V, 3)`` positions are there (all three coordinates finite)."""
    seen: NDArray[np.bool_] = np.all(np.isfinite(x), axis=-1)
    return seen


def fill_gaps(x: FloatArray) -> FloatArray:
    """Fill each joint's missing frames by linear interpolation in time (edges held).

    Joints never seen stay NaN.
    """
    out = x.copy()
    seen = present(x)
    for j in np.flatnonzero(~seen.all(axis=0)):
        ok = np.flatnonzero(seen[:, j])
        if ok.size == 0:
            out[:, j] = np.nan
            continue
        frames = np.arange(len(x))
        for c in range(3):
            out[:, j, c] = np.interp(frames, ok, x[ok, j, c])
    return out


def resample(x: FloatArray, length: int) -> FloatArray:
    """Linear resampling of ``(T, V, 3)`` to ``length`` frames along time."""
    t = len(x)
    if t == length:
        return x.copy()
    if t == 1:
        return np.repeat(x, length, axis=0)
    pos = np.linspace(0.0, t - 1, length)
    lo = np.floor(pos).astype(np.int64)
    hi = np.minimum(lo + 1, t - 1)
    w = (pos - lo).astype(np.float32)[:, None, None]
    return ((1 - w) * x[lo] + w * x[hi]).astype(np.float32)


def preprocess_sequence(
    x: FloatArray, mask: NDArray[np.bool_] | None, layout: Layout, config: PreprocessConfig
) -> FloatArray:
    """One ``(T, V, 3)`` sequence to a ``(config.length, V, 3)`` network input.

    Padding frames and frames with no joint at all are dropped, gaps are interpolated, a
    ``-down`` layout's points are turned upright (:meth:`Layout.upright`); a sequence with nothing
    in it becomes all NaN (the network sees every joint as missing) instead of failing.
    """
    frames = present(x).any(axis=1)
    if mask is not None:
        frames &= mask
    if not frames.any():
        return np.full((config.length, x.shape[1], 3), np.nan, dtype=np.float32)
    y = layout.upright(resample(fill_gaps(x[frames].astype(np.float32)), config.length))
    # A window may lack its centre joints (hidden, untracked): the mean of nothing is NaN and
    # the step is skipped below, which is what is meant; numpy would warn on every such window.
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        if config.centre:
            centre = np.nanmean(y[:, list(layout.centre)], axis=1)
            offset = np.nanmean(centre, axis=0)
            if np.isfinite(offset).all():
                y = y - offset
        if config.scale:
            a, b = np.array(layout.bones).T
            lengths = np.linalg.norm(y[:, a] - y[:, b], axis=2)
            size = np.nanmedian(lengths) if np.isfinite(lengths).any() else math.nan
            if np.isfinite(size) and size > 1e-6:
                y = y / size
        if config.view:
            y = _face_forward(y, layout)
    return y.astype(np.float32)


def _face_forward(y: FloatArray, layout: Layout) -> FloatArray:
    if layout.lateral is None:
        raise ModelError(
            Issue(
                f"layout {layout.name!r} has no lateral joints; view normalisation needs them",
                field="lateral",
            )
        )
    right, left = layout.lateral
    axis = np.nanmean(y[:, left] - y[:, right], axis=0)
    h1, h2 = [k for k in range(3) if k != layout.vertical]
    if not np.isfinite(axis).all() or math.hypot(axis[h1], axis[h2]) < 1e-6:
        return y
    angle = math.atan2(axis[h2], axis[h1])
    c, s = math.cos(angle), math.sin(angle)
    out = y.copy()
    out[..., h1] = c * y[..., h1] + s * y[..., h2]
    out[..., h2] = -s * y[..., h1] + c * y[..., h2]
    return out


def preprocess(ds: SkeletonDataset, layout: Layout, config: PreprocessConfig) -> FloatArray:
    """All sequences of ``ds`` to network inputs ``(N, config.length, V, 3)``."""
    return np.stack(
        [preprocess_sequence(x, m, layout, config) for x, m in zip(ds.X, ds.mask, strict=True)]
    )


# --- augmentation ----------------------------------------------------------------------------


@dataclass(frozen=True)
class AugmentConfig:
    """Random training-time changes, applied per sample on a batch of network inputs.

    Attributes:
        yaw_deg: Rotation about the vertical axis, uniform in +-yaw_deg (camera position).
        tilt_deg: Rotation about the two horizontal axes, +-tilt_deg (camera height, posture).
        scale: Per-axis scaling, uniform in 1 +- scale (body proportions).
        crop: Keep a random sub-interval of at least ``1 - crop`` of the time span (speed, timing).
        warp: Strength of a smooth monotone time warp, below 1/pi keeps it monotone (tempo changes).
        joint_dropout: Probability that a joint is missing over a random stretch (occlusion).
        occlusion: Body parts hidden in whole sequences (an arm behind the body, legs behind a
            table; :mod:`hatp.recognition.occlusion`); ``None``, the default, hides none. Applied
            last, and drawn from the generator only when set, so runs without it are unchanged.
    """

    yaw_deg: float = 30.0
    tilt_deg: float = 8.0
    scale: float = 0.1
    crop: float = 0.15
    warp: float = 0.2
    joint_dropout: float = 0.05
    occlusion: OcclusionConfig | None = None


def _rotation(angles: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(N, 3, 3)`` from angles ``(N, 3)`` about x, y, z."""
    cx, cy, cz = torch.cos(angles).unbind(1)
    sx, sy, sz = torch.sin(angles).unbind(1)
    one, zero = torch.ones_like(cx), torch.zeros_like(cx)
    rx = torch.stack([one, zero, zero, zero, cx, -sx, zero, sx, cx], 1).view(-1, 3, 3)
    ry = torch.stack([cy, zero, sy, zero, one, zero, -sy, zero, cy], 1).view(-1, 3, 3)
    rz = torch.stack([cz, -sz, zero, sz, cz, zero, zero, zero, one], 1).view(-1, 3, 3)
    return rz @ ry @ rx


def augment(
    x: torch.Tensor, config: AugmentConfig, vertical: int, generator: torch.Generator
) -> torch.Tensor:
    """Augmented copy of a batch ``(N, T, V, 3)`` (NaN = missing joint, kept missing).

    Args:
        x: Preprocessed batch.
        config: What to randomise.
        vertical: Index of the up axis (yaw turns about it).
        generator: Source of randomness, so runs are reproducible.
    """
    n, t, v, _ = x.shape

    def uniform(*shape: int) -> torch.Tensor:
        return torch.rand(*shape, generator=generator) * 2 - 1

    angles = uniform(n, 3) * math.radians(config.tilt_deg)
    angles[:, vertical] = uniform(n) * math.radians(config.yaw_deg)
    transform = _rotation(angles) * (1 + config.scale * uniform(n, 1, 3))
    y = torch.einsum("ntvc,ndc->ntvd", x, transform)

    # Time: a random crop of the span, then a smooth monotone warp u + a*sin(pi*u)/pi.
    span = 1 - config.crop * torch.rand(n, 1, generator=generator)
    start = (1 - span) * torch.rand(n, 1, generator=generator)
    u = torch.linspace(0, 1, t).unsqueeze(0)
    warped = u + config.warp * uniform(n, 1) * torch.sin(math.pi * u) / math.pi
    pos = (start + span * warped).clamp(0, 1) * (t - 1)
    lo = pos.floor().long().clamp(max=t - 1)
    hi = (lo + 1).clamp(max=t - 1)
    w = (pos - lo).view(n, t, 1, 1)
    batch = torch.arange(n).unsqueeze(1)
    y = (1 - w) * y[batch, lo] + w * y[batch, hi]

    if config.joint_dropout > 0:
        dropped = torch.rand(n, 1, v, generator=generator) < config.joint_dropout
        first = torch.randint(0, t, (n, 1, v), generator=generator)
        length = torch.randint(t // 4, t + 1, (n, 1, v), generator=generator)
        frame = torch.arange(t).view(1, t, 1)
        gone = dropped & (frame >= first) & (frame < first + length)
        y = y.masked_fill(gone.unsqueeze(-1), math.nan)
    if config.occlusion is not None and config.occlusion.p > 0:
        y = occlude(y, config.occlusion, generator, reference=x)
    return y


# --- splits ----------------------------------------------------------------------------------


def split_indices(
    ds: SkeletonDataset, split: SplitName, test_subjects: Sequence[int] | None = None
) -> tuple[NDArray[np.int64], NDArray[np.int64], tuple[int, ...]]:
    """Train and test indices.

    Args:
        ds: The dataset.
        split: ``given``: the dataset's own ``split`` array; ``subject``: the sequences of
            ``test_subjects`` are the test set.
        test_subjects: Held-out subjects; default every third subject in sorted order (a third of
            them, spread over the id range).

    Returns:
        Train indices, test indices and the held-out subjects (empty for ``given``).

    Raises:
        ModelError: The dataset has no given split, or no subject ids.
    """
    if split == "given":
        if ds.split is None:
            raise ModelError(Issue("this dataset has no given train/test split", field="split"))
        return (
            np.flatnonzero(ds.split == "train"),
            np.flatnonzero(ds.split == "test"),
            (),
        )
    known = np.unique(ds.subjects[ds.subjects >= 0])
    if known.size < 2:
        raise ModelError(Issue("this dataset has no subject ids; use --split given", field="split"))
    held = tuple(int(s) for s in known[2::3]) if test_subjects is None else tuple(test_subjects)
    missing = set(held) - set(known.tolist())
    if missing:
        raise ModelError(Issue(f"no such subjects: {sorted(missing)}", field="test_subjects"))
    is_test = np.isin(ds.subjects, held)
    return np.flatnonzero(~is_test & (ds.subjects >= 0)), np.flatnonzero(is_test), held


# --- the public datasets, read in place --------------------------------------------------------


def skeleton_root() -> Path:
    """``$HATP_SHARED/datasets/skeleton``, default ``../shared`` beside the repository."""
    shared = os.environ.get("HATP_SHARED")
    base = Path(shared) if shared else Path(__file__).resolve().parents[3].parent / "shared"
    return base / "datasets" / "skeleton"


def _dataset_dir(name: str, root: Path | None) -> Path:
    path = (root or skeleton_root()) / name
    if not path.is_dir():
        raise ModelError(
            Issue(
                f"dataset folder not found: {path} (set HATP_SHARED to the shared folder)",
                field="data",
            )
        )
    return path


NATOPS_CLASSES = (
    "I have command",
    "All clear",
    "Not clear",
    "Spread wings",
    "Fold wings",
    "Lock wings",
)


def _read_natops_arff(path: Path) -> tuple[FloatArray, list[int]]:
    sequences, labels = [], []
    in_data = False
    for line in path.read_text(encoding="latin-1").splitlines():
        line = line.strip()
        if not in_data:
            in_data = line.lower() == "@data"
            continue
        if not line:
            continue
        series, label = line.rsplit(",", 1)
        dims = [np.array(d.split(","), dtype=np.float32) for d in series.strip("'").split("\\n")]
        # 24 channels = 8 points x (x, y, z), time last.
        sequences.append(np.stack(dims).reshape(8, 3, -1).transpose(2, 0, 1))
        labels.append(int(float(label)) - 1)
    return np.stack(sequences), labels


def load_natops(root: Path | None = None) -> SkeletonDataset:
    """NATOPS (UEA): 6 classes, 180 train / 180 test, T = 51, layout ``natops8``; no subjects."""
    folder = _dataset_dir("natops", root)
    x_train, y_train = _read_natops_arff(folder / "NATOPS_TRAIN.arff")
    x_test, y_test = _read_natops_arff(folder / "NATOPS_TEST.arff")
    x = np.concatenate([x_train, x_test])
    return SkeletonDataset(
        X=x,
        labels=np.array(y_train + y_test, dtype=np.int64),
        class_names=NATOPS_CLASSES,
        subjects=np.full(len(x), -1, dtype=np.int64),
        layout="natops8",
        mask=np.ones(x.shape[:2], dtype=bool),
        split=np.array(["train"] * len(x_train) + ["test"] * len(x_test)),
    )


MSRC12_CLASSES = (
    "lift outstretched arms",
    "duck",
    "push right",
    "goggles",
    "wind it up",
    "shoot",
    "bow",
    "throw",
    "had enough",
    "change weapon",
    "beat both",
    "kick",
)


@dataclass(frozen=True)
class Msrc12Files:
    """The MSRC-12 files as stored (SOURCE.md): joints as int16 millimetre deltas along all
    streams, one row per sequence, one row per action point.

    Attributes:
        folder: The dataset folder.
        deltas: (frames, 20, 3) int16 deltas; their running sum within a sequence is millimetres.
        sequences: ``msrc12_sequences.csv`` rows by ``seq_index``.
        points: ``msrc12_action_points.csv`` rows.
    """

    folder: Path
    deltas: NDArray[np.int16]
    sequences: dict[int, dict[str, str]]
    points: list[dict[str, str]]

    def joints(self, seq: int) -> FloatArray:
        """Sequence ``seq``'s joints in metres; untracked (all-zero) frames missing (NaN)."""
        r = self.sequences[seq]
        s, n = int(r["frame_start"]), int(r["n_frames"])
        mm = np.cumsum(self.deltas[s : s + n].astype(np.int32), axis=0)
        xyz = (mm / 1000.0).astype(np.float32)
        xyz[(mm == 0).all(axis=(1, 2))] = np.nan
        return xyz


def read_msrc12(root: Path | None = None) -> Msrc12Files:
    """Read MSRC-12 in place from ``msrc12/`` under the skeleton root.

    Raises:
        ModelError: The dataset folder is absent.
    """
    folder = _dataset_dir("msrc12", root)
    with lzma.open(folder / "msrc12_joints_mm_delta_int16.npy.xz") as f:
        deltas = np.load(io.BytesIO(f.read()))
    with open(folder / "msrc12_sequences.csv", newline="") as f:
        seqs = {int(r["seq_index"]): r for r in csv.DictReader(f)}
    with open(folder / "msrc12_action_points.csv", newline="") as f:
        points = list(csv.DictReader(f))
    return Msrc12Files(folder, deltas, seqs, points)


def load_msrc12(root: Path | None = None, window: int = 60, after: int = 15) -> SkeletonDataset:
    """MSRC-12: one window per action point, ``window`` frames ending ``after`` frames past it.

    The streams are continuous, so this is the segmentation the SOURCE.md describes (6,227 windows
    of 2 s at 30 Hz). Untracked (all-zero) frames become missing; windows reaching past a stream's
    start are padded and masked.
    """
    files = read_msrc12(root)
    streams: dict[int, FloatArray] = {}
    windows, labels, subjects = [], [], []
    for p in files.points:
        k = int(p["seq_index"])
        if k not in streams:
            streams[k] = files.joints(k)
        stream = streams[k]
        end = min(int(p["frame_in_seq"]) + after, len(stream))
        start = end - window
        w = np.full((window, 20, 3), np.nan, dtype=np.float32)
        w[max(0, -start) :] = stream[max(0, start) : end]
        windows.append(w)
        labels.append(int(p["gesture"]) - 1)
        subjects.append(int(p["subject"]))
    x = np.stack(windows)
    return SkeletonDataset(
        X=x,
        labels=np.array(labels, dtype=np.int64),
        class_names=MSRC12_CLASSES,
        subjects=np.array(subjects, dtype=np.int64),
        layout="kinect_v1",
        mask=np.asarray(present(x).any(axis=2), dtype=bool),
        fps=30.0,  # SOURCE.md: 30 Hz
    )


MSR_ACTION3D_CLASSES = (
    "high arm wave",
    "horizontal arm wave",
    "hammer",
    "hand catch",
    "forward punch",
    "high throw",
    "draw x",
    "draw tick",
    "draw circle",
    "hand clap",
    "two hand wave",
    "side-boxing",
    "bend",
    "forward kick",
    "side kick",
    "jogging",
    "tennis swing",
    "tennis serve",
    "golf swing",
    "pick up & throw",
)
# MSR Action3D's own joint order -> Kinect v1 order (0-based indices into the file's 20 rows).
_MSR_TO_KINECT = (6, 3, 2, 19, 1, 8, 10, 12, 0, 7, 9, 11, 5, 14, 16, 18, 4, 13, 15, 17)


def load_msr_action3d(root: Path | None = None) -> SkeletonDataset:
    """MSR Action3D, the standard 557 sequences, reordered to ``kinect_v1``.

    Given split: cross-subject, odd subjects train, even subjects test.
    """
    folder = _dataset_dir("msr_action3d", root)
    used = set((folder / "files_used_in_cvpr12_paper.txt").read_text().split())
    sequences, labels, subjects = [], [], []
    with tarfile.open(folder / "MSRAction3DSkeletonReal3D.tar.xz") as tar:
        for member in sorted(tar.getmembers(), key=lambda m: m.name):
            stem = Path(member.name).name[:11]
            if not member.isfile() or stem not in used:
                continue
            f = tar.extractfile(member)
            if f is None:
                continue
            raw = np.loadtxt(f, dtype=np.float32).reshape(-1, 20, 4)[:, _MSR_TO_KINECT, :3]
            raw[(raw == 0).all(axis=(1, 2))] = np.nan
            sequences.append(raw)
            labels.append(int(stem[1:3]) - 1)
            subjects.append(int(stem[5:7]))
    split = ["train" if s % 2 else "test" for s in subjects]
    ds = from_sequences(sequences, labels, MSR_ACTION3D_CLASSES, subjects, "kinect_v1", split=split)
    # The rate the dataset is commonly described with (SOURCE.md: not verified).
    return replace(ds, fps=15.0)
