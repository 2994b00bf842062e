"""Tuning the streaming recogniser's decision rule on labelled streams.

The decision rule (:class:`~hatp.recognition.stream.Decider`) sees only the class probabilities
of the classified windows, so each stream is classified once (:func:`trace`) and the rule is
replayed on those probabilities for every setting tried (:func:`replay`): a grid that would take
hours through the network takes seconds. :func:`tune` searches one setting at a time (coordinate
ascent on event F1, fewer false events breaking ties) from a starting configuration, until no
single change improves it. Tune on streams the model was not trained on, and report on others.
"""

from __future__ import annotations

import shlex
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hatp.errors import Issue, ModelError
from hatp.recognition.events import (
    EventReport,
    LabelledStream,
    MatchRule,
    labelled,
    match_events,
    score,
)
from hatp.recognition.stream import (
    SETTINGS,
    Decider,
    RecognisedGesture,
    StreamConfig,
    StreamingRecogniser,
    class_thresholds,
    configured,
    plain,
    settings,
)

WINDOW_SETTINGS = ("window_s", "hop_s", "min_coverage", "max_gap_s")
"""The settings that decide which windows are classified (a trace is made with them)."""

DECISION_KNOBS = tuple(k for k in SETTINGS if k not in WINDOW_SETTINGS)
"""The settings that act on the probabilities alone: smoothing, threshold, release,
refractory_s, margin, rearm_drop, repeat_s, class_thresholds."""

DEFAULT_GRID: Mapping[str, tuple[Any, ...]] = {
    "threshold": (0.4, 0.5, 0.6, 0.7, 0.8, 0.9),
    "rearm_drop": (None, 0.05, 0.1, 0.2, 0.3),
    "repeat_s": (None, 0.6, 0.8, 1.0, 1.2, 1.6, 2.0, 3.0),
    "smoothing": (1, 2, 3, 5),
    "release": (0.2, 0.3, 0.4, 0.5),
    "refractory_s": (0.3, 0.6, 1.0, 1.5),
    "margin": (0.0, 0.1, 0.2),
}
"""What :func:`tune` searches by default (``hatp evaluate --tune``, ``hatp train
--tune-folds``, the benchmark): every decision setting shared by all classes, each an option
of the commands (:func:`flags`). Classes' own thresholds are searched only when asked
(:data:`CLASS_THRESHOLD_GRID`, ``--tune-classes``); otherwise they are the user's
(``--class-threshold``), and the search keeps them (:func:`defaults_at`)."""

CLASS_THRESHOLD_GRID: tuple[float, ...] = DEFAULT_GRID["threshold"]
"""The values :func:`tune` tries as each gesture's own threshold when asked to (``--tune-classes``,
the MSRC-12 benchmark's rule): those of the shared threshold."""


@dataclass(frozen=True)
class WindowTrace:
    """What the decision rule saw on one stream.

    Attributes:
        times: End time of each classified window.
        probs: ``(windows, classes)`` probabilities of each classified window.
        gap_before: Whether windows were skipped (too little coverage) just before this one.
        actions: The stream's labelled actions, of the model's classes only.
        seconds: The stream's duration.
    """

    times: NDArray[np.float64]
    probs: NDArray[np.float32]
    gap_before: NDArray[np.bool_]
    actions: tuple[Any, ...]
    seconds: float


class _Tracer(Decider):
    """A decision rule that fires nothing and keeps what it is given."""

    def __init__(self, class_names: tuple[str, ...], config: StreamConfig) -> None:
        super().__init__(class_names, config)
        self.times: list[float] = []
        self.probs: list[NDArray[np.float32]] = []
        self.gaps: list[bool] = []
        self._gap = False

    def gap(self) -> None:
        self._gap = True

    def update(self, probs: NDArray[np.float32], now: float) -> RecognisedGesture | None:
        self.times.append(now)
        self.probs.append(probs)
        self.gaps.append(self._gap)
        self._gap = False
        return None


def trace(model: Any, stream: LabelledStream, config: StreamConfig | None = None) -> WindowTrace:
    """Classify every window of ``stream`` once, as the streaming recogniser does with
    ``config``'s window settings (``window_s``, ``hop_s``, ``min_coverage``, ``max_gap_s``).

    ``model`` is a :class:`~hatp.recognition.model.GestureModel`; the caller sets the threads.
    """
    cfg = config or configured(model)
    recogniser = StreamingRecogniser(model, cfg)
    tracer = _Tracer(tuple(model.class_names), cfg)
    recogniser.decider = tracer
    for _ in recogniser.run(stream.recording.frames()):
        pass
    classes = set(model.class_names) - {cfg.unknown_label}
    width = len(model.class_names)
    return WindowTrace(
        np.asarray(tracer.times, dtype=np.float64),
        np.asarray(tracer.probs, dtype=np.float32).reshape(-1, width),
        np.asarray(tracer.gaps, dtype=bool),
        tuple(a for a in stream.actions if a.label in classes),
        stream.seconds,
    )


def replay(
    window_trace: WindowTrace, class_names: Sequence[str], config: StreamConfig
) -> list[RecognisedGesture]:
    """The events the decision rule of ``config`` fires on a traced stream: the same as the
    streaming recogniser's with ``config`` (given the same window settings)."""
    decider = Decider(tuple(class_names), config)
    events = []
    for t, p, gap in zip(
        window_trace.times, window_trace.probs, window_trace.gap_before, strict=True
    ):
        if gap:
            decider.gap()
        event = decider.update(p, float(t))
        if event is not None:
            events.append(event)
    return events


def report(
    traces: Sequence[WindowTrace],
    class_names: Sequence[str],
    config: StreamConfig,
    rule: MatchRule | None = None,
) -> EventReport:
    """Event figures of ``config``'s decision rule over traced streams."""
    rule = rule or MatchRule()
    matchings = [match_events(replay(t, class_names, config), t.actions, rule) for t in traces]
    return score(matchings, sum(t.seconds for t in traces), class_names, rule)


@dataclass(frozen=True)
class Tuning:
    """The result of :func:`tune`.

    Attributes:
        config: The best configuration found.
        report: Its figures on the tuning streams.
        start: The configuration the search started from.
        before: The starting configuration's figures on the same streams.
        tried: Configurations evaluated.
        changes: ``(setting, value, F1)`` of each step that improved the result, in order.
        class_values: The values tried as each gesture's own threshold (none: not searched).
    """

    config: StreamConfig
    report: EventReport
    start: StreamConfig
    before: EventReport
    tried: int
    changes: tuple[tuple[str, Any, float], ...]
    class_values: tuple[float, ...] = ()

    def summary(self) -> str:
        """Before and after, and the settings that changed."""
        moved = [
            describe(k, getattr(self.config, k))
            for k in DECISION_KNOBS
            if getattr(self.config, k) != getattr(self.start, k)
        ]
        return (
            f"tuned on {self.report.streams} streams ({self.report.minutes:.1f} min), "
            f"{self.tried} settings tried"
            + (" (each gesture's own threshold too)" if self.class_values else "")
            + f": F1 {self.before.overall.f1:.3f} -> "
            f"{self.report.overall.f1:.3f}, false events per minute "
            f"{self.before.false_per_minute:.2f} -> {self.report.false_per_minute:.2f}"
            + (f"; changed: {', '.join(moved)}" if moved else "; no change improved it")
        )


def describe(setting: str, value: Any) -> str:
    """A decision setting and its value in words (``class_thresholds`` as ``label=value``
    pairs; none: ``class_thresholds none``)."""
    if setting == "class_thresholds":
        pairs = ", ".join(f"{label}={v:g}" for label, v in value)
        return f"{setting} {pairs or 'none'}"
    return f"{setting} {value!r}"


def rank(r: EventReport, max_false_per_minute: float | None = None) -> tuple[bool, float, float]:
    """How :func:`tune` orders rules' figures (greater is better): within the false-event budget
    first (when there is one), then event F1, then fewer false events."""
    within = max_false_per_minute is None or r.false_per_minute <= max_false_per_minute
    return (within, round(r.overall.f1, 6), -r.false_per_minute)


def tune(
    traces: Sequence[WindowTrace],
    class_names: Sequence[str],
    start: StreamConfig | None = None,
    grid: Mapping[str, Sequence[Any]] = DEFAULT_GRID,
    rule: MatchRule | None = None,
    rounds: int = 3,
    max_false_per_minute: float | None = None,
    class_values: Sequence[float] = (),
) -> Tuning:
    """Coordinate ascent on event F1 over ``grid`` (setting -> values), from ``start``.

    Each round tries every value of every setting with the others held, keeping a change when
    it raises F1 (or keeps F1 and lowers false events); it stops after a round with no change,
    or after ``rounds``. With ``max_false_per_minute``, a rule within that rate of false events
    beats any rule above it (and among those above it, F1 still decides). With
    ``class_values``, each round then tries each of them as each gesture's own threshold
    (``class_thresholds``), one class at a time: a class that fires on the background or on
    another gesture can need more than the shared threshold without the others paying for it.

    Raises:
        ModelError: A setting of the grid is not a decision setting, a value is out of range,
            or no stream has a labelled action.
    """
    unknown = set(grid) - set(DECISION_KNOBS)
    if unknown:
        raise ModelError(
            Issue(
                f"not decision settings: {', '.join(sorted(unknown))} (tune only "
                f"{', '.join(DECISION_KNOBS)})",
                field="grid",
            )
        )
    if not any(t.actions for t in traces):
        raise ModelError(Issue("no labelled action of the model's classes in these streams"))
    origin = best_cfg = start or StreamConfig()
    first = best = report(traces, class_names, best_cfg, rule)
    tried, changes = 1, []
    seen = {best_cfg}
    # Each step is applied to the best rule so far when its turn comes, not when the round
    # began: a step kept a moment earlier stays under the next.
    steps: list[tuple[str, Any, Callable[[StreamConfig], StreamConfig]]] = [
        (knob, value, partial(_set, knob, value))
        for knob, values in grid.items()
        for value in values
    ]
    steps += [
        ("class_thresholds", ((label, value),), partial(_own_threshold, label, value))
        for label in class_names
        if label != origin.unknown_label
        for value in class_values
    ]
    for _ in range(rounds):
        moved = False
        for knob, value, step in steps:
            candidate = step(best_cfg)
            if candidate in seen:
                continue
            seen.add(candidate)
            tried += 1
            r = report(traces, class_names, candidate, rule)
            if rank(r, max_false_per_minute) > rank(best, max_false_per_minute):
                best_cfg, best, moved = candidate, r, True
                changes.append((knob, value, r.overall.f1))
        if not moved:
            break
    return Tuning(best_cfg, best, origin, first, tried, tuple(changes), tuple(class_values))


def _set(knob: str, value: Any, config: StreamConfig) -> StreamConfig:
    return replace(config, **{knob: value})


def _own_threshold(label: str, value: float, config: StreamConfig) -> StreamConfig:
    """``config`` with ``label``'s own threshold at ``value`` (none where that is the shared
    one: the same rule, said once)."""
    own = dict(config.class_thresholds)
    own[label] = value
    if value == config.threshold:
        del own[label]
    return replace(config, class_thresholds=class_thresholds(own))


def tune_from(
    traces: Sequence[WindowTrace],
    class_names: Sequence[str],
    starts: Mapping[str, StreamConfig],
    grid: Mapping[str, Sequence[Any]] = DEFAULT_GRID,
    max_false_per_minute: float | None = None,
    rounds: int = 3,
    class_values: Sequence[float] = (),
) -> tuple[str, dict[str, Tuning]]:
    """:func:`tune` from each of ``starts`` (name -> configuration): the name of the best end
    (:func:`rank`; of equals, the first in ``starts``) and every search by name.

    Coordinate ascent stops at a local best, so a search from one start can end below another
    start; searching from the rule in use as well means the result is never worse than it.

    Raises:
        ModelError: No start, or as :func:`tune`.
    """
    if not starts:
        raise ModelError(Issue("no configuration to start the search from"))
    searches = {
        name: tune(
            traces,
            class_names,
            start,
            grid,
            rounds=rounds,
            max_false_per_minute=max_false_per_minute,
            class_values=class_values,
        )
        for name, start in starts.items()
    }
    picked = max(searches, key=lambda n: rank(searches[n].report, max_false_per_minute))
    return picked, searches


def tuning_folds(groups: Sequence[Any], folds: int, what: str = "subject") -> list[tuple[Any, ...]]:
    """``groups`` (subject ids, stream names) in ``folds`` parts: every ``folds``-th in sorted
    order, so that each part spreads over the ids. Tuning on the streams of every part, each
    classified by a model trained on the other parts, uses every stream without a model
    classifying a ``what`` it saw.

    Raises:
        ModelError: Fewer than two parts, or more parts than groups.
    """
    ordered = sorted(groups)
    if not 2 <= folds <= len(ordered):
        raise ModelError(
            Issue(
                f"folds must be 2 to {len(ordered)} (one {what} each at most), got {folds}",
                field="folds",
            )
        )
    return [tuple(ordered[k::folds]) for k in range(folds)]


def flags(config: StreamConfig) -> str:
    """The options of ``hatp recognise`` (and ``hatp evaluate``, the recogniser node,
    ``hatp up``) that give ``config``'s decision settings."""
    parts = [
        f"--threshold {config.threshold:g}",
        f"--smoothing {config.smoothing}",
        f"--release {config.release:g}",
        f"--refractory {config.refractory_s:g}",
        f"--margin {config.margin:g}",
    ]
    if config.rearm_drop is not None:
        parts.append(f"--rearm-drop {config.rearm_drop:g}")
    if config.repeat_s is not None:
        parts.append(f"--repeat {config.repeat_s:g}")
    parts += [
        f"--class-threshold {shlex.quote(f'{label}={value:g}')}"
        for label, value in config.class_thresholds
    ]
    return " ".join(parts)


def rule_line(model: Any, config: StreamConfig) -> str | None:
    """``decision rule: <origin>: <options>``, what a command running ``model`` (a
    :class:`~hatp.recognition.model.GestureModel`) with ``config`` says where the model's file
    carries a rule (:func:`~hatp.recognition.stream.rule_origin`); ``None`` where it carries
    none."""
    from hatp.recognition.stream import rule_origin

    origin = rule_origin(model)
    return None if origin is None else f"decision rule: {origin}: {flags(config)}"


def defaults_at(config: StreamConfig) -> StreamConfig:
    """The default decision rule with ``config``'s window settings and classes' own thresholds
    (a user's choice, which the search does not tune): the second start of
    :func:`report_tuning`'s search."""
    kept = (*WINDOW_SETTINGS, "class_thresholds")
    return replace(StreamConfig(), **{k: getattr(config, k) for k in kept})


def rule_info(tuning: Tuning, tuned_on: str, max_false_per_minute: float | None) -> dict[str, Any]:
    """What a model file stores of ``tuning``: ``stream``, the rule the recogniser then uses with
    the model unless other settings are given (:func:`~hatp.recognition.stream.configured`), and
    ``stream_tuning``, where and how well it was tuned (``tuned_on`` in words)."""
    return {
        "stream": settings(tuning.config),
        "stream_tuning": {
            "streams": tuning.report.streams,
            "minutes": round(tuning.report.minutes, 3),
            "f1": round(tuning.report.overall.f1, 6),
            "false_per_minute": round(tuning.report.false_per_minute, 6),
            "max_false_per_minute": max_false_per_minute,
            "tuned_on": tuned_on,
        },
    }


def report_tuning(
    model: Path,
    streams: Path,
    given: Mapping[str, Any] | None = None,
    json_out: Path | None = None,
    max_false_per_minute: float | None = None,
    out: Path | None = None,
    class_values: Sequence[float] = (),
) -> str:
    """``hatp evaluate MODEL --streams PATH --tune``: the decision settings (:data:`DEFAULT_GRID`)
    that give the best event F1 on the streams; their table, what changed, and the options that
    give them. The search runs from the model's settings with those ``given`` over them
    (:func:`~hatp.recognition.stream.configured`) and from the defaults (:func:`defaults_at`),
    and keeps the better end (:func:`tune_from`).

    Args:
        model: Model file.
        streams: A folder of labelled ``.npz`` streams or one file.
        given: Settings given on the command line (``StreamConfig`` names); the window settings
            among them are also those the streams are classified with.
        json_out: Also write the tuned figures and settings here.
        max_false_per_minute: Prefer rules with at most this many false events a minute.
        out: Also write the model here with the tuned rule in its file (the model itself may be
            named: it is then updated).
        class_values: Also search each gesture's own threshold over these values
            (``--tune-classes``: :data:`CLASS_THRESHOLD_GRID`).

    Raises:
        ModelError: Missing or invalid streams or labels, or no labelled action.
    """
    import json

    from hatp.recognition.model import GestureModel, torch_threads

    gm = GestureModel.load(model)
    cfg = configured(gm, given)
    with torch_threads(1):
        traces = [trace(gm, s, cfg) for s in labelled(streams, gm)]
    starts = {"given": cfg}
    second = defaults_at(cfg)
    if second != cfg:
        starts["defaults"] = second
    picked, searches = tune_from(
        traces,
        gm.class_names,
        starts,
        max_false_per_minute=max_false_per_minute,
        class_values=class_values,
    )
    result = searches[picked]
    names = {"given": "from the rule in use", "defaults": "from the defaults"}
    lines = [result.report.table()]
    lines += [f"{names[n]}: {t.summary()}" for n, t in searches.items()]
    if len(searches) > 1:
        lines.append(f"kept: the search {names[picked]}")
    lines.append(f"use: {flags(result.config)} (tuned on these streams: check on others)")
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        gm.info.update(rule_info(result, str(streams), max_false_per_minute))
        gm.save(out)
        lines.append(
            f"rule stored in {out}: the recogniser uses it with this model (hatp recognise, "
            "evaluate, node recogniser, up, run --skeletons), options given override it"
        )
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        data = {
            "config": plain(result.config),
            "before": result.before.as_dict(),
            **result.report.as_dict(),
            "tried": result.tried,
            "start": picked,
            "searches": {
                n: {
                    "config": plain(t.config),
                    "f1": t.report.overall.f1,
                    "false_per_minute": t.report.false_per_minute,
                    "tried": t.tried,
                }
                for n, t in searches.items()
            },
        }
        json_out.write_text(json.dumps(data, indent=2) + "\n")
    return "\n".join(lines)
