"""Streaming gesture recognition: skeleton frames in, one :class:`RecognisedGesture` per gesture.

Frames arrive with timestamps and may miss joints (NaN) or whole frames. Every ``hop_s`` seconds the
last ``window_s`` seconds (the model's training window) are resampled *by time* onto the grid of
the model's input frames and classified, so one model serves a 6 fps sensor and a 30 fps camera
alike. A window is classified only when frames cover at least ``min_coverage`` of it, where the
time between two consecutive frames counts as covered when they are at most ``max_gap_s`` apart
(a longer gap is a hole; the same rule, per joint, decides which joints are missing from the
window). What was skipped and why is kept (:meth:`StreamingRecogniser.problem`), so a stream that
can never be classified is said, not silently ignored. Probabilities are
averaged over the last few windows, and an event is emitted when a gesture class is confident
enough (:class:`Decider`). Three rules keep one gesture to one command: the ``unknown`` class and
low confidence emit nothing, a fired class must fall below ``release`` before it can fire again,
and no event follows another within ``refractory_s``. Two optional rules sharpen them for real
performers: a class must lead the runner-up by ``margin``, and a gesture repeated back to back
(MSRC-12's "wind it up", 1.6 s apart), whose probability never falls to ``release`` between two
repetitions, re-arms when it falls ``rearm_drop`` below its peak since it fired. A class may
have a threshold of its own (``class_thresholds``): one that fires on the background needs more
confidence, one the model rarely grows sure of needs less.

Recorded streams (``.npz``): ``times`` (F,) float64 seconds, ``joints`` (F, V, 3) float32 with NaN
for missing joints, ``layout`` (str: a built-in name, or a YAML path relative to the file), and
optionally the script that produced them
(``segment_names``, ``segment_start``, ``segment_end``, seconds).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hatp.errors import Issue, ModelError
from hatp.recognition.data import (
    FloatArray,
    check_joints,
    check_layout,
    layout_path,
    present,
    read_npz,
)
from hatp.recognition.model import GestureModel


@dataclass(frozen=True)
class RecognisedGesture:
    """A recognised gesture, as the recogniser emits it (the recogniser node publishes it on the
    bus as a :class:`hatp.transport.messages.GestureEvent`).

    Attributes:
        label: Class name (``DrapeNext``).
        confidence: Smoothed probability of the class when it fired, 0..1.
        time: Timestamp (seconds, the stream's clock) of the frame that completed the decision.
    """

    label: str
    confidence: float
    time: float


@dataclass(frozen=True)
class StreamConfig:
    """Tuning of the streaming recogniser.

    Attributes:
        window_s: Seconds classified at once; ``None`` takes the model's training window.
        hop_s: Seconds between two classifications.
        smoothing: Number of consecutive windows whose probabilities are averaged.
        threshold: Smoothed probability a gesture needs to fire.
        release: A class that fired must drop below this before it can fire again.
        refractory_s: Seconds after an event during which no other event fires.
        margin: The firing class must lead the runner-up's smoothed probability by at least
            this (0: only the threshold counts); rejects windows torn between two gestures.
        rearm_drop: A class that fired also re-arms once its smoothed probability has fallen
            this far below its highest value since it fired, even if not below ``release`` (the
            dip between two repetitions of one gesture), and then fires only once it has risen
            this far again above its lowest value since (the next repetition, not the tail of
            the last one). ``None``: only ``release`` re-arms. A steady probability over one
            long gesture never dips, so it still fires once.
        repeat_s: A class that fired re-arms this many seconds later whatever its probability:
            a cyclic gesture repeated without any dip fires once per ``repeat_s``, and so does
            one gesture held longer. ``None``: never on time alone.
        min_coverage: Share of the window's time its frames must cover (module docstring).
        max_gap_s: Longest gap between two frames that still counts as covered (interpolated).
        unknown_label: The rejection class, which never fires.
        class_thresholds: ``(label, threshold)`` pairs, sorted by label: these classes need
            their own smoothed probability to fire instead of ``threshold`` (a gesture the model
            confuses with others, or one that fires on the background, may need more; one it
            rarely reaches, less). Labels that are not the model's classes are refused when the
            rule is put to a model (:class:`Decider`).

    Raises:
        ModelError: A value out of range (the field named).
    """

    window_s: float | None = None
    hop_s: float = 0.2
    smoothing: int = 3
    threshold: float = 0.6
    release: float = 0.3
    refractory_s: float = 1.5
    margin: float = 0.0
    rearm_drop: float | None = None
    repeat_s: float | None = None
    min_coverage: float = 0.6
    max_gap_s: float = 0.5
    unknown_label: str = "unknown"
    class_thresholds: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        checks = (
            ("window_s", self.window_s is None or self.window_s > 0, "seconds > 0"),
            ("hop_s", self.hop_s > 0, "seconds > 0"),
            ("smoothing", self.smoothing >= 1, "at least 1"),
            ("threshold", self.threshold >= 0, "at least 0 (above 1: never fires)"),
            ("margin", 0 <= self.margin <= 1, "between 0 and 1"),
            ("rearm_drop", self.rearm_drop is None or 0 < self.rearm_drop <= 1, "in (0, 1]"),
            ("repeat_s", self.repeat_s is None or self.repeat_s > 0, "seconds > 0"),
            ("min_coverage", 0 <= self.min_coverage <= 1, "between 0 and 1"),
            ("max_gap_s", self.max_gap_s > 0, "seconds > 0"),
        )
        for name, ok, want in checks:
            if not ok:
                raise ModelError(Issue(f"{getattr(self, name)!r}: must be {want}", field=name))
        labels = [label for label, _ in self.class_thresholds]
        if labels != sorted(set(labels)):
            raise ModelError(
                Issue(f"{labels!r}: labels must be sorted and unique", field="class_thresholds")
            )
        for label, value in self.class_thresholds:
            if not value >= 0:
                raise ModelError(
                    Issue(f"{value!r}: must be at least 0", field=f"class_thresholds.{label}")
                )

    def threshold_of(self, label: str) -> float:
        """The smoothed probability ``label`` needs to fire: its own threshold, else
        ``threshold``."""
        return dict(self.class_thresholds).get(label, self.threshold)


SETTINGS = (
    "window_s",
    "hop_s",
    "smoothing",
    "threshold",
    "release",
    "refractory_s",
    "margin",
    "rearm_drop",
    "repeat_s",
    "min_coverage",
    "max_gap_s",
    "class_thresholds",
)
"""The settings a model file may carry (``info["stream"]``): all but the rejection class's name,
which is the model's."""

_OPTIONAL = {"window_s", "rearm_drop", "repeat_s"}


def class_thresholds(values: Mapping[str, float]) -> tuple[tuple[str, float], ...]:
    """Per-class thresholds (label -> threshold) as :class:`StreamConfig` holds them."""
    return tuple(sorted((str(k), float(v)) for k, v in values.items()))


def plain(config: StreamConfig) -> dict[str, Any]:
    """``config`` as plain data (JSON), ``class_thresholds`` as a label -> threshold mapping:
    the form :func:`config_from` reads."""
    return {**asdict(config), "class_thresholds": dict(config.class_thresholds)}


def settings(config: StreamConfig) -> dict[str, Any]:
    """``config``'s :data:`SETTINGS` as plain data (:func:`plain`): what a model file stores as
    its rule."""
    values = plain(config)
    return {k: values[k] for k in SETTINGS}


def config_from(values: Mapping[str, Any]) -> StreamConfig:
    """A :class:`StreamConfig` from plain settings (:func:`settings`' form: ``class_thresholds``
    a label -> threshold mapping, or absent).

    Raises:
        ModelError: A value out of range (the field named).
    """
    fields = dict(values)
    if "class_thresholds" in fields:
        fields["class_thresholds"] = class_thresholds(fields["class_thresholds"])
    return StreamConfig(**fields)


def stored_settings(info: Mapping[str, Any], source: Path | str | None = None) -> dict[str, Any]:
    """The recogniser settings a model's ``info`` carries (``info["stream"]``, written by
    ``hatp evaluate --tune --out``), checked; empty where it carries none.

    Raises:
        ModelError: Not a mapping, an unknown setting, a value of the wrong type or out of
            range (the file and ``stream.<setting>`` named).
    """
    raw = info.get("stream")
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        raise ModelError(Issue("must be a mapping of settings", file=source, field="stream"))
    for key, value in raw.items():
        where = f"stream.{key}"
        if key not in SETTINGS:
            raise ModelError(
                Issue(f"not a setting (settings: {', '.join(SETTINGS)})", file=source, field=where)
            )
        if value is None and key in _OPTIONAL:
            continue
        if key == "class_thresholds":
            _check_class_thresholds(value, source, where)
            continue
        integer = key == "smoothing"
        kinds: tuple[type, ...] = (int,) if integer else (int, float)
        if isinstance(value, bool) or not isinstance(value, kinds):
            want = "an integer" if integer else "a number"
            none = " or null" if key in _OPTIONAL else ""
            raise ModelError(Issue(f"{value!r}: must be {want}{none}", file=source, field=where))
    try:
        config_from(raw)
    except ModelError as exc:
        issue = exc.issues[0]
        raise ModelError(Issue(issue.message, file=source, field=f"stream.{issue.field}")) from None
    return dict(raw)


def _check_class_thresholds(value: object, source: Path | str | None, where: str) -> None:
    if not isinstance(value, Mapping):
        raise ModelError(
            Issue(f"{value!r}: must be a mapping of class -> threshold", file=source, field=where)
        )
    for label, threshold in value.items():
        if not isinstance(label, str):
            raise ModelError(Issue(f"{label!r}: must be a class name", file=source, field=where))
        if isinstance(threshold, bool) or not isinstance(threshold, int | float):
            raise ModelError(
                Issue(f"{threshold!r}: must be a number", file=source, field=f"{where}.{label}")
            )


def configured(model: GestureModel, given: Mapping[str, Any] | None = None) -> StreamConfig:
    """The recogniser settings for ``model``: each as given, else as the model's file carries it
    (a rule tuned for it, :func:`stored_settings`), else :class:`StreamConfig`'s default.
    ``class_thresholds`` given (a label -> threshold mapping) set those classes' thresholds over
    the stored ones; the other classes keep theirs.

    Raises:
        ModelError: A value given is out of range, or the rule stored is invalid (the model's
            file named).
    """
    stored = stored_settings(model.info, model.source)
    values = {**stored, **(given or {})}
    own = dict(stored.get("class_thresholds", {}))
    if given and "class_thresholds" in given:
        values["class_thresholds"] = {**own, **dict(given["class_thresholds"])}
    for label in values.get("class_thresholds", {}):
        if label in own:
            _check_class(label, model.class_names, model.source, "stream.class_thresholds")
        else:
            _check_class(label, model.class_names, None, "--class-threshold")
    return config_from(values)


def _check_class(
    label: str, class_names: Sequence[str], source: Path | str | None, field: str
) -> None:
    """Refuse a class threshold for a class the model does not have."""
    if label not in class_names:
        raise ModelError(
            Issue(
                f"{label!r}: not a class of the model ({', '.join(class_names)})",
                file=source,
                field=field,
            )
        )


def rule_origin(model: GestureModel) -> str | None:
    """Where the rule a model's file carries comes from, in words; ``None``: it carries none."""
    if not model.info.get("stream"):
        return None
    facts = model.info.get("stream_tuning")
    if not isinstance(facts, dict):
        return "the model's rule"
    try:
        return (
            f"the model's rule, tuned on {int(facts['streams'])} streams of {facts['tuned_on']} "
            f"(F1 {float(facts['f1']):.3f}, {float(facts['false_per_minute']):.2f} false "
            "events a minute)"
        )
    except (KeyError, TypeError, ValueError):
        return "the model's rule"


def coverage(times: NDArray[np.float64], start: float, end: float, max_gap_s: float) -> float:
    """Share of ``[start, end]`` lying between consecutive ``times`` at most ``max_gap_s`` apart."""
    if len(times) < 2 or end <= start:
        return 0.0
    a, b = times[:-1], times[1:]
    near = b - a <= max_gap_s
    covered = np.minimum(b[near], end) - np.maximum(a[near], start)
    return float(np.clip(covered, 0.0, None).sum() / (end - start))


class Decider:
    """The decision rule of :class:`StreamingRecogniser`: window probabilities in, events out.

    Kept apart from the windowing so that the rule can be replayed, and tuned, on probabilities
    computed once (the benchmark tunes it on validation streams this way).

    Args:
        class_names: The model's classes, in its output order.
        config: The rule's knobs (``smoothing``, ``threshold``, ``release``, ``refractory_s``,
            ``margin``, ``rearm_drop``, ``repeat_s``, ``unknown_label``).
    """

    def __init__(self, class_names: tuple[str, ...] | list[str], config: StreamConfig) -> None:
        self.class_names = tuple(class_names)
        self.config = config
        for label, _ in config.class_thresholds:
            _check_class(label, self.class_names, None, "class_thresholds")
        self._threshold = np.array([config.threshold_of(c) for c in self.class_names])
        self._unknown = (
            self.class_names.index(config.unknown_label)
            if config.unknown_label in self.class_names
            else -1
        )
        self._recent: deque[NDArray[np.float32]] = deque(maxlen=config.smoothing)
        self._armed = np.ones(len(self.class_names), dtype=bool)
        self._peak = np.zeros(len(self.class_names), dtype=np.float32)
        # Lowest probability since a class re-armed on a dip; -inf: re-armed otherwise.
        self._trough = np.full(len(self.class_names), -np.inf, dtype=np.float32)
        self._fired = np.full(len(self.class_names), -np.inf)
        self._last_event = -np.inf

    def gap(self) -> None:
        """A window could not be classified: the windows before it say nothing about the next."""
        self._recent.clear()

    def update(self, probs: NDArray[np.float32], now: float) -> RecognisedGesture | None:
        """Add one window's class probabilities at time ``now``; the event it fires, if any."""
        cfg = self.config
        self._recent.append(probs)
        smoothed: NDArray[np.float32] = np.mean(self._recent, axis=0)
        released = smoothed < cfg.release
        self._armed |= released
        rise_ok = np.ones(len(smoothed), dtype=bool)
        if cfg.rearm_drop is not None:
            # Between two repetitions the probability dips without reaching `release`.
            self._peak = np.maximum(self._peak, smoothed)
            dipped = ~self._armed & (smoothed <= self._peak - cfg.rearm_drop)
            self._trough[dipped] = smoothed[dipped]
            self._armed |= dipped
            self._trough[released] = -np.inf
            self._trough = np.minimum(self._trough, smoothed)
            rise_ok = smoothed >= self._trough + cfg.rearm_drop
        if cfg.repeat_s is not None:
            self._armed |= now - self._fired >= cfg.repeat_s
        order = np.argsort(smoothed)
        best = int(order[-1])
        confidence = float(smoothed[best])
        runner_up = float(smoothed[order[-2]]) if len(order) > 1 else 0.0
        if (
            best == self._unknown
            or confidence < self._threshold[best]
            or confidence - runner_up < cfg.margin
            or not self._armed[best]
            or not rise_ok[best]
            or now - self._last_event < cfg.refractory_s
        ):
            return None
        self._armed[best] = False
        self._peak[best] = confidence
        self._trough[best] = -np.inf
        self._fired[best] = now
        self._last_event = now
        return RecognisedGesture(self.class_names[best], confidence, now)


class StreamingRecogniser:
    """Sliding-window recogniser over a timestamped skeleton stream.

    Args:
        model: A trained gesture model.
        config: Tuning; by default the model's own (:func:`configured`): a rule stored in its
            file, else the defaults, which suit the shipped draping model.
        on_event: Called with every event as it fires (besides being returned by :meth:`push`).
    """

    def __init__(
        self,
        model: GestureModel,
        config: StreamConfig | None = None,
        on_event: Callable[[RecognisedGesture], None] | None = None,
    ) -> None:
        self.model = model
        self.config = config or configured(model)
        self.on_event = on_event
        window = self.config.window_s or model.window_s
        if window is None:
            raise ModelError(
                Issue(
                    "the model does not say which window (seconds) it was trained with "
                    "(trained from data without a frame rate: hatp train --fps); "
                    "give the window (--window SECONDS)",
                    field="window_s",
                )
            )
        self.window_s = window
        self.classified = 0
        """Windows classified so far."""
        self.skipped = 0
        """Windows skipped so far for too little coverage."""
        self._best_coverage = 0.0
        self._frames_seen = 0
        self._frames_with_joints = 0
        self._first: float | None = None
        self.decider = Decider(model.class_names, self.config)
        self._times: deque[float] = deque()
        self._frames: deque[FloatArray] = deque()
        self._last_inference = -np.inf
        self._last: float | None = None

    def push(self, time: float, joints: ArrayLike) -> list[RecognisedGesture]:
        """Add one frame ``(V, 3)`` (NaN = missing joint); returns the events it triggers.

        Frames older than the newest one are ignored (a stream does not go back in time).

        Raises:
            ModelError: The frame has the wrong number of joints.
        """
        frame = np.asarray(joints, dtype=np.float32)
        v = self.model.layout.num_joints
        if frame.shape != (v, 3):
            raise ModelError(
                Issue(
                    f"frame of shape {frame.shape}, layout {self.model.layout.name!r} "
                    f"needs ({v}, 3)",
                    field="joints",
                )
            )
        if self._last is not None and time <= self._last:
            return []
        self._last = time
        self._frames_seen += 1
        if self._first is None:
            self._first = time
        if present(frame).any():
            # A frame with no joint tells nothing: it neither covers the window nor moves a joint.
            self._frames_with_joints += 1
            self._times.append(time)
            self._frames.append(frame)
        # Keep the last frame before the window, so its start is interpolated, not held.
        while len(self._times) > 1 and self._times[1] <= time - self.window_s:
            self._times.popleft()
            self._frames.popleft()
        if time - self._last_inference < self.config.hop_s:
            return []
        self._last_inference = time
        probs = self._classify(time)
        if probs is None:
            return []
        event = self.decider.update(probs, time)
        if event is None:
            return []
        if self.on_event is not None:
            self.on_event(event)
        return [event]

    def run(
        self,
        frames: Iterable[tuple[float, ArrayLike]],
        progress: Callable[[int], None] | None = None,
        every: int = 30_000,
    ) -> Iterator[RecognisedGesture]:
        """Events of a whole stream of ``(time, joints)`` frames, as they fire; ``progress`` is
        called with the number of frames done every ``every`` frames."""
        for k, (time, joints) in enumerate(frames, 1):
            yield from self.push(time, joints)
            if progress is not None and k % every == 0:
                progress(k)

    def problem(self) -> str | None:
        """Why no window of the stream so far could be classified (``None`` once one was): what
        to say once to the user."""
        if self.classified or self._first is None or self._last is None:
            return None
        elapsed = self._last - self._first
        if self._frames_with_joints == 0:
            return f"no joint in any of the stream's {self._frames_seen} frames"
        if elapsed < self.window_s:
            return (
                f"the stream lasts {elapsed:.1f} s, shorter than the model's "
                f"{self.window_s:g} s window"
            )
        rate = self._frames_with_joints / max(elapsed, 1e-9)
        return (
            f"no window reached the coverage: the stream has {rate:.1f} frames/s with joints, "
            f"the best {self.window_s:g} s window was {self._best_coverage:.0%} covered and "
            f"--min-coverage is {self.config.min_coverage:.0%} (gaps over "
            f"{self.config.max_gap_s:g} s are holes: raise --max-gap or lower --min-coverage)"
        )

    def _classify(self, now: float) -> NDArray[np.float32] | None:
        times = np.fromiter(self._times, dtype=np.float64)
        start = now - self.window_s
        covered = coverage(times, start, now, self.config.max_gap_s)
        if covered < self.config.min_coverage:
            self.decider.gap()
            self.skipped += 1
            self._best_coverage = max(self._best_coverage, covered)
            return None
        self.classified += 1
        frames = np.stack(self._frames)
        n = self.model.preprocess.length
        grid = np.linspace(start, now, n)
        window = np.full((n, frames.shape[1], 3), np.nan, dtype=np.float32)
        seen = present(frames)
        for j in range(frames.shape[1]):
            ok = seen[:, j]
            if coverage(times[ok], start, now, self.config.max_gap_s) >= self.config.min_coverage:
                for c in range(3):
                    window[:, j, c] = np.interp(grid, times[ok], frames[ok, j, c])
        probs: NDArray[np.float32] = self.model.probabilities(self.model.inputs(window[None]))[
            0
        ].numpy()
        return probs


@dataclass(frozen=True)
class Recording:
    """A recorded skeleton stream (see the module docstring for the file format).

    Attributes:
        times: Frame timestamps, seconds.
        joints: Keypoints ``(F, V, 3)``, NaN = missing.
        layout: Layout name.
        segments: ``(name, start_s, end_s)`` of what was performed, where known.
    """

    times: NDArray[np.float64]
    joints: FloatArray
    layout: str
    segments: tuple[tuple[str, float, float], ...] = ()

    def frames(self) -> Iterator[tuple[float, FloatArray]]:
        """``(time, joints)`` pairs in order, as a live source would give them."""
        for t, x in zip(self.times, self.joints, strict=True):
            yield float(t), x

    def save(self, path: Path | str) -> None:
        """Write the compressed ``.npz``."""
        np.savez_compressed(
            Path(path),
            times=self.times.astype(np.float64),
            joints=self.joints.astype(np.float32),
            layout=np.array(self.layout),
            segment_names=np.array([s[0] for s in self.segments], dtype=np.str_),
            segment_start=np.array([s[1] for s in self.segments], dtype=np.float64),
            segment_end=np.array([s[2] for s in self.segments], dtype=np.float64),
        )


MAX_STREAM_FRAMES = 432_000
"""Most frames of a recorded stream: four hours at 30 frames per second (a longer recording is
split into files)."""
MAX_STREAM_START_S = 86_400.0
"""Latest first timestamp of a recorded stream, seconds. The stream's clock is the cell's (seconds
from the start of the run): a stream stamped with wall-clock time (1.7e9 s) would put every
gesture long after the run has ended, so it is refused with the fix, not silently ignored."""


def load_recording(path: Path | str) -> Recording:
    """Read and check a recorded stream (module docstring: the format).

    Raises:
        ModelError: Unreadable file, missing/inconsistent arrays, a layout label that does not
            fit the joints, joint values out of range, timestamps that are not finite, go back,
            or start too late, more than :data:`MAX_STREAM_FRAMES` frames (file and key named).
    """
    path = Path(path)
    # float32 joints of the widest layout (33 joints) for the longest stream, plus times.
    arrays = read_npz(
        path,
        "skeleton stream",
        MAX_STREAM_FRAMES * (33 * 3 * 4 + 8) + 2**20,
        f"at most {MAX_STREAM_FRAMES} frames (4 h at 30 fps): split the recording",
    )
    for key in ("times", "joints", "layout"):
        if key not in arrays:
            raise ModelError(Issue("missing array", file=path, field=key))
    times, joints, layout = arrays["times"], arrays["joints"], arrays["layout"]
    if joints.ndim != 3 or joints.shape[2] != 3 or times.shape != (len(joints),):
        raise ModelError(
            Issue(
                f"joints {joints.shape} and times {times.shape} do not match (F, V, 3) and (F,)",
                file=path,
                field="joints",
            )
        )
    if not len(times):
        raise ModelError(Issue("no frames", file=path, field="times"))
    if len(times) > MAX_STREAM_FRAMES:
        raise ModelError(
            Issue(
                f"{len(times)} frames, more than {MAX_STREAM_FRAMES} (4 h at 30 fps): "
                "split the recording",
                file=path,
                field="times",
            )
        )
    if layout.ndim != 0 or not np.issubdtype(layout.dtype, np.str_):
        raise ModelError(Issue("expected one string", file=path, field="layout"))
    layout_name = layout_path(str(layout), path)
    check_layout(layout_name, joints.shape[1], path, "joints")
    check_joints(joints, path, "joints")
    _check_times(times, path)
    names = arrays.get("segment_names", np.array([], dtype=np.str_))
    start = arrays.get("segment_start", np.array([]))
    end = arrays.get("segment_end", np.array([]))
    try:
        segments = tuple(
            (str(n), float(s), float(e)) for n, s, e in zip(names, start, end, strict=True)
        )
    except (ValueError, TypeError):
        raise ModelError(
            Issue(
                "segment_names, segment_start and segment_end must be equally long lists "
                "of names and seconds",
                file=path,
                field="segment_names",
            )
        ) from None
    return Recording(times.astype(np.float64), joints.astype(np.float32), layout_name, segments)


def _check_times(times: NDArray[np.generic], path: Path) -> None:
    if not np.issubdtype(times.dtype, np.integer) and not np.issubdtype(times.dtype, np.floating):
        raise ModelError(
            Issue(f"timestamps of type {times.dtype}: expected seconds", file=path, field="times")
        )
    t = times.astype(np.float64)
    if not np.isfinite(t).all():
        raise ModelError(Issue("timestamps must be finite seconds", file=path, field="times"))
    if (np.diff(t) < 0).any():
        k = int(np.argmax(np.diff(t) < 0)) + 1
        raise ModelError(
            Issue(f"timestamps go back in time at frame {k}", file=path, field="times")
        )
    if abs(t[0]) > MAX_STREAM_START_S:
        raise ModelError(
            Issue(
                f"the first timestamp is {t[0]:.6g} s: a recorded stream's clock is the cell's "
                "(seconds from the start of the run); subtract the first timestamp",
                file=path,
                field="times",
            )
        )
