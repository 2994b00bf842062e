"""Event-level evaluation of the streaming recogniser on labelled continuous recordings.

Labels of a stream
------------------
A recorded stream ``NAME.npz`` is labelled by a CSV file beside it, ``NAME.labels.csv``, or, where
there is none, by the segments stored in the ``.npz`` (``segment_names``, ``segment_start``,
``segment_end``: what ``hatp synth-stream`` writes). The CSV has a header naming its columns, in
any order: ``label`` and ``time`` (action points: the moment a gesture should be recognised),
``label``, ``start`` and ``end`` (segments: the gesture was performed from ``start`` to ``end``),
or all four, where each row fills either ``time`` or ``start`` and ``end``. Times are seconds on
the stream's clock (its ``times`` array). Blank lines and lines starting with ``#`` are skipped::

    label,time
    DrapeNext,4.20
    Inspection,9.85

Matching rule
-------------
An action accepts events of its own label inside its window: ``[time - before, time + after]``
for an action point, ``[start - tolerance, end + tolerance]`` for a segment. Events are taken in
time order; each one is matched to the unmatched action of its label whose window contains it and
closes first (so an early event never takes the slot of a later action that only it could fill).
An action is matched at most once: a second event for it, an event of the wrong label and an
event outside every window are false events. Unmatched actions are misses.

Detection latency is the event's time minus the action point, or minus the segment's end
(negative: the gesture was recognised before it was over).
"""

from __future__ import annotations

import csv
import io
import lzma
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hatp.errors import Issue, ModelError
from hatp.recognition.stream import RecognisedGesture, Recording, StreamConfig

LABELS_SUFFIX = ".labels.csv"
"""A stream ``NAME.npz`` is labelled by ``NAME.labels.csv`` beside it."""


@dataclass(frozen=True)
class Action:
    """A labelled gesture in a stream: an action point (``start == end``) or a segment.

    Attributes:
        label: Class name.
        start: Segment start, or the action point, seconds.
        end: Segment end, or the action point, seconds.
        is_point: An action point (matched within ``before``/``after``) rather than a segment.
    """

    label: str
    start: float
    end: float
    is_point: bool = False

    @classmethod
    def point(cls, label: str, time: float) -> Action:
        """An action point at ``time``."""
        return cls(label, time, time, True)


@dataclass(frozen=True)
class MatchRule:
    """How far from an action its event may be (module docstring: the rule).

    Attributes:
        before_s: An event this long before an action point still counts.
        after_s: An event this long after an action point still counts.
        tolerance_s: An event this long before a segment's start or after its end still counts.
    """

    before_s: float = 1.0
    after_s: float = 1.0
    tolerance_s: float = 0.5

    def window(self, action: Action) -> tuple[float, float]:
        """Times ``(first, last)`` at which an event can match ``action``."""
        if action.is_point:
            return action.start - self.before_s, action.end + self.after_s
        return action.start - self.tolerance_s, action.end + self.tolerance_s


@dataclass(frozen=True)
class Matching:
    """Events of one stream matched to its actions.

    Attributes:
        hits: ``(event, action)`` pairs.
        false_events: Events that matched no action.
        misses: Actions that no event matched.
    """

    hits: tuple[tuple[RecognisedGesture, Action], ...]
    false_events: tuple[RecognisedGesture, ...]
    misses: tuple[Action, ...]


def match_events(
    events: Iterable[RecognisedGesture], actions: Iterable[Action], rule: MatchRule | None = None
) -> Matching:
    """Match emitted events to labelled actions with the module's rule."""
    rule = rule or MatchRule()
    pending = sorted(actions, key=lambda a: (rule.window(a)[1], a.start))
    taken = [False] * len(pending)
    hits: list[tuple[RecognisedGesture, Action]] = []
    false_events: list[RecognisedGesture] = []
    for event in sorted(events, key=lambda e: e.time):
        for k, action in enumerate(pending):
            first, last = rule.window(action)
            if not taken[k] and action.label == event.label and first <= event.time <= last:
                taken[k] = True
                hits.append((event, action))
                break
        else:
            false_events.append(event)
    misses = tuple(a for a, t in zip(pending, taken, strict=True) if not t)
    return Matching(tuple(hits), tuple(false_events), tuple(sorted(misses, key=lambda a: a.start)))


def latency(event: RecognisedGesture, action: Action) -> float:
    """Event time minus the action point or the segment's end, seconds."""
    return event.time - action.end


@dataclass(frozen=True)
class ClassScore:
    """Event counts and latencies of one class (or of all: ``label == "all"``).

    Attributes:
        label: Class name.
        actions: Labelled actions.
        events: Emitted events.
        hits: Events matched to an action.
        latencies: Latency of every hit, seconds.
    """

    label: str
    actions: int
    events: int
    hits: int
    latencies: tuple[float, ...] = field(default=())

    @property
    def precision(self) -> float:
        """Hits per event (NaN without events)."""
        return self.hits / self.events if self.events else math.nan

    @property
    def recall(self) -> float:
        """Hits per action (NaN without actions)."""
        return self.hits / self.actions if self.actions else math.nan

    @property
    def f1(self) -> float:
        """Harmonic mean of precision and recall (0 when nothing matched)."""
        total = self.events + self.actions
        return 2 * self.hits / total if total else math.nan

    @property
    def median_latency(self) -> float:
        """Median latency of the hits, seconds (NaN without hits)."""
        return float(np.median(self.latencies)) if self.latencies else math.nan

    def as_dict(self) -> dict[str, Any]:
        """Plain data for JSON (NaN as ``None``)."""

        def num(x: float) -> float | None:
            return None if math.isnan(x) else round(x, 4)

        return {
            "actions": self.actions,
            "events": self.events,
            "hits": self.hits,
            "precision": num(self.precision),
            "recall": num(self.recall),
            "f1": num(self.f1),
            "median_latency_s": num(self.median_latency),
        }


def false_rate(score: ClassScore, minutes: float) -> float:
    """False events (events that matched no action) of ``score`` per minute of ``minutes``."""
    return (score.events - score.hits) / minutes if minutes else math.nan


@dataclass(frozen=True)
class PerformerScore:
    """All classes together on the streams of one performer (a stream's ``subject``).

    Attributes:
        subject: The performer's id.
        streams: Their streams.
        minutes: Their streams' total duration.
        overall: Their actions, events and hits, all classes together.
    """

    subject: int
    streams: int
    minutes: float
    overall: ClassScore

    @property
    def false_per_minute(self) -> float:
        """False events per minute of the performer's streams."""
        return false_rate(self.overall, self.minutes)

    def as_dict(self) -> dict[str, Any]:
        """Plain data for JSON."""
        return {
            "streams": self.streams,
            "minutes": round(self.minutes, 2),
            **self.overall.as_dict(),
            "false_events_per_minute": round(self.false_per_minute, 3),
        }


@dataclass(frozen=True)
class EventReport:
    """Event-level figures over a set of streams.

    Attributes:
        per_class: One score per class, in the model's class order.
        overall: All classes together (micro-averaged).
        streams: Number of streams.
        minutes: Their total duration.
        rule: The matching rule used.
        background: Labels of the streams that are not classes of the model, taken as
            unlabelled time.
        per_subject: One score per performer, by id, where streams carry their performer's
            id (streams without one are in no row); empty where none does.
    """

    per_class: tuple[ClassScore, ...]
    overall: ClassScore
    streams: int
    minutes: float
    rule: MatchRule
    background: tuple[str, ...] = ()
    per_subject: tuple[PerformerScore, ...] = ()

    @property
    def false_per_minute(self) -> float:
        """False events per minute of stream."""
        return false_rate(self.overall, self.minutes)

    def as_dict(self) -> dict[str, Any]:
        """Plain data for JSON."""
        return {
            "streams": self.streams,
            "minutes": round(self.minutes, 2),
            "rule": {
                "before_s": self.rule.before_s,
                "after_s": self.rule.after_s,
                "tolerance_s": self.rule.tolerance_s,
            },
            "overall": self.overall.as_dict(),
            "false_events_per_minute": round(self.false_per_minute, 3),
            "background_labels": list(self.background),
            "per_class": {c.label: c.as_dict() for c in self.per_class},
            "per_subject": {str(p.subject): p.as_dict() for p in self.per_subject},
        }

    def table(self) -> str:
        """Plain-text table: one row per class, then the overall row and the false-event rate."""
        width = max([len(c.label) for c in self.per_class] + [len("class")])
        head = f"{'class':<{width}}  actions  events  hits  precision  recall     F1  latency s"
        lines = [head]
        for c in (*self.per_class, self.overall):
            lines.append(
                f"{c.label:<{width}}  {c.actions:7d}  {c.events:6d}  {c.hits:4d}  "
                f"{c.precision:9.3f}  {c.recall:6.3f}  {c.f1:5.3f}  {c.median_latency:9.2f}"
            )
        lines.append(
            f"{self.streams} streams, {self.minutes:.1f} min: "
            f"{self.overall.events - self.overall.hits} false events, "
            f"{self.false_per_minute:.2f} per minute"
        )
        if self.background:
            lines.append(
                "not classes of the model, taken as unlabelled time: " + ", ".join(self.background)
            )
        if len(self.per_subject) > 1:
            # Operators differ more than classes do: the one the model fails is named here.
            lines.append("per performer (the streams' subject):")
            lines.append("subject  streams    min  actions  events  hits     F1  false/min")
            for p in self.per_subject:
                c = p.overall
                lines.append(
                    f"{p.subject:7d}  {p.streams:7d}  {p.minutes:5.1f}  {c.actions:7d}  "
                    f"{c.events:6d}  {c.hits:4d}  {c.f1:5.3f}  {p.false_per_minute:9.2f}"
                )
        return "\n".join(lines)


def score(
    matchings: Sequence[Matching],
    seconds: float,
    class_names: Sequence[str] = (),
    rule: MatchRule | None = None,
    background: tuple[str, ...] = (),
    performers: Sequence[tuple[int, float]] = (),
) -> EventReport:
    """Per-class and overall figures of ``matchings`` over ``seconds`` of stream.

    Classes are ``class_names`` (the model's, less its ``unknown`` class) and any other label
    that occurs; ``background`` names the labels taken as unlabelled time. ``performers``, where
    given, has one ``(subject, seconds)`` per matching, its stream's performer (-1: unknown)
    and duration, for the per-performer rows.
    """
    if performers and len(performers) != len(matchings):
        raise ValueError("one (subject, seconds) per matching")
    per_subject = []
    for subject in sorted({p for p, _ in performers if p >= 0}):
        mine = [(m, t) for m, (p, t) in zip(matchings, performers, strict=True) if p == subject]
        minutes = sum(t for _, t in mine) / 60.0
        per_subject.append(PerformerScore(subject, len(mine), minutes, tally(m for m, _ in mine)))
    labels = [c for c in class_names if c != StreamConfig().unknown_label]
    seen = {a.label for m in matchings for _, a in m.hits}
    seen |= {e.label for m in matchings for e in m.false_events}
    seen |= {a.label for m in matchings for a in m.misses}
    labels += [name for name in sorted(seen) if name not in labels]
    return EventReport(
        tuple(tally(matchings, c) for c in labels),
        tally(matchings),
        len(matchings),
        seconds / 60.0,
        rule or MatchRule(),
        background,
        tuple(per_subject),
    )


def tally(matchings: Iterable[Matching], label: str | None = None) -> ClassScore:
    """The actions, events, hits and latencies of ``matchings`` of class ``label`` (all
    classes together, named ``all``, where ``None``)."""
    hits, n_false, n_missed = [], 0, 0
    for m in matchings:
        hits += [(e, a) for e, a in m.hits if label is None or a.label == label]
        n_false += sum(1 for e in m.false_events if label is None or e.label == label)
        n_missed += sum(1 for a in m.misses if label is None or a.label == label)
    return ClassScore(
        label or "all",
        actions=len(hits) + n_missed,
        events=len(hits) + n_false,
        hits=len(hits),
        latencies=tuple(latency(e, a) for e, a in hits),
    )


# --- labels files ------------------------------------------------------------------------------


def _seconds(text: str, path: Path, line: int, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ModelError(
            Issue(f"{text!r} is not a number of seconds", file=path, line=line, field=column)
        ) from None
    if not math.isfinite(value):
        raise ModelError(Issue("must be finite seconds", file=path, line=line, field=column))
    return value


def load_labels(path: Path | str) -> tuple[Action, ...]:
    """Read a labels CSV (module docstring: the format).

    Raises:
        ModelError: Unreadable file, a header without ``label`` and ``time`` or ``start``/``end``,
            a row with an empty label, a time that is not a number, a row with neither a time
            nor a segment (or both), a segment that ends before it starts (file, line, column).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelError(Issue(f"cannot read labels: {exc}", file=path)) from None
    rows = [
        (n, r)
        for n, r in enumerate(csv.reader(text.splitlines()), 1)
        if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")
    ]
    if not rows:
        raise ModelError(Issue("no header: expected label,time or label,start,end", file=path))
    header_line, header = rows[0]
    columns = [c.strip().lower() for c in header]
    has_point = "time" in columns
    has_segment = "start" in columns and "end" in columns
    if "label" not in columns or not (has_point or has_segment):
        raise ModelError(
            Issue(
                f"header {','.join(columns)!r} needs label and time, or label, start and end",
                file=path,
                line=header_line,
            )
        )
    actions = []
    for line, row in rows[1:]:
        if len(row) != len(columns):
            raise ModelError(
                Issue(f"{len(row)} fields, the header has {len(columns)}", file=path, line=line)
            )
        cell = {c: v.strip() for c, v in zip(columns, row, strict=True)}
        label = cell["label"]
        if not label:
            raise ModelError(Issue("empty label", file=path, line=line, field="label"))
        point = cell.get("time", "")
        segment = cell.get("start", ""), cell.get("end", "")
        if point and any(segment):
            raise ModelError(
                Issue("give either time or start and end, not both", file=path, line=line)
            )
        if point:
            actions.append(Action.point(label, _seconds(point, path, line, "time")))
            continue
        for column, value in zip(("start", "end"), segment, strict=True):
            if not value:
                what = "time, or start and end" if has_point else column
                raise ModelError(Issue(f"missing {what}", file=path, line=line, field=column))
        start = _seconds(segment[0], path, line, "start")
        end = _seconds(segment[1], path, line, "end")
        if end < start:
            raise ModelError(
                Issue(
                    f"ends at {end} s, before its start {start} s",
                    file=path,
                    line=line,
                    field="end",
                )
            )
        actions.append(Action(label, start, end))
    return tuple(actions)


def stream_actions(path: Path, recording: Recording) -> tuple[Action, ...]:
    """The labelled actions of the stream at ``path``: its ``.labels.csv``, else its segments.

    Raises:
        ModelError: The labels file is invalid, or the stream has no labels at all.
    """
    labels = path.with_name(path.name.removesuffix(".npz") + LABELS_SUFFIX)
    if labels.exists():
        return load_labels(labels)
    if recording.segments:
        return tuple(Action(n, s, e) for n, s, e in recording.segments)
    raise ModelError(
        Issue(
            f"no labels: write {labels.name} beside it (label,time or label,start,end) or store "
            "segment_names, segment_start and segment_end in the .npz",
            file=path,
        )
    )


# --- running the recogniser over labelled streams -----------------------------------------------


@dataclass(frozen=True)
class LabelledStream:
    """A recorded stream and what was performed in it.

    Attributes:
        name: File name or sequence name, for reports.
        recording: The frames.
        actions: The labelled actions.
        subject: Performer id, -1 where unknown.
    """

    name: str
    recording: Recording
    actions: tuple[Action, ...]
    subject: int = -1

    @property
    def seconds(self) -> float:
        """Duration, first to last frame."""
        return float(self.recording.times[-1] - self.recording.times[0])


def stream_files(path: Path) -> list[Path]:
    """The ``.npz`` streams of a folder (sorted), or the one file ``path``.

    Raises:
        ModelError: The path does not exist, or the folder has no ``.npz``.
    """
    if path.is_dir():
        files = sorted(path.glob("*.npz"))
        if not files:
            raise ModelError(Issue("no .npz streams in this folder", file=path))
        return files
    if not path.exists():
        raise ModelError(Issue("no such stream file or folder", file=path))
    return [path]


def detect(
    model: Any,
    streams: Iterable[LabelledStream],
    config: StreamConfig | None = None,
    rule: MatchRule | None = None,
) -> EventReport:
    """Run the streaming recogniser over each stream and score its events against the actions.

    Actions whose label is none of the model's classes (the synthetic scripts' ``walking``, what
    the model calls ``unknown``) are unlabelled time: nothing should fire there. The report names
    them, so that a misspelt label is seen.

    ``model`` is a :class:`~hatp.recognition.model.GestureModel`; inference runs on one thread,
    as in the recogniser node.
    """
    from hatp.recognition.model import torch_threads
    from hatp.recognition.stream import StreamingRecogniser

    rule = rule or MatchRule()
    classes = set(model.class_names) - {(config or StreamConfig()).unknown_label}
    matchings, performers, background = [], [], set()
    with torch_threads(1):
        for s in streams:
            events = StreamingRecogniser(model, config).run(s.recording.frames())
            actions = [a for a in s.actions if a.label in classes]
            background |= {a.label for a in s.actions} - classes
            matchings.append(match_events(events, actions, rule))
            performers.append((s.subject, s.seconds))
    seconds = sum(t for _, t in performers)
    return score(matchings, seconds, model.class_names, rule, tuple(sorted(background)), performers)


def labelled(path: Path, model: Any) -> Iterator[LabelledStream]:
    """The labelled streams of ``path`` (a folder of ``.npz`` or one file), each retargeted to
    ``model``'s layout, read one at a time."""
    from hatp.recognition.retarget import retarget_recording
    from hatp.recognition.stream import load_recording

    for file in stream_files(path):
        rec = retarget_recording(load_recording(file), model.layout)
        yield LabelledStream(file.name, rec, stream_actions(file, rec), _subject(file))


def _subject(file: Path) -> int:
    """The ``subject`` array of a stream file (one integer), -1 where it has none."""
    with np.load(file, allow_pickle=False) as z:
        if "subject" not in z.files:
            return -1
        value = z["subject"]
    if value.shape != () or not np.issubdtype(value.dtype, np.integer):
        raise ModelError(
            Issue("expected one integer, the performer's id", file=file, field="subject")
        )
    return int(value)


@dataclass(frozen=True)
class StreamSet:
    """The labelled streams of a folder (or one file), as ``hatp train --streams`` reads them.

    Attributes:
        streams: Every stream with labels, in file order.
        layout: Their (shared) layout as recorded, before any retargeting.
        unlabelled: File names of the streams without labels, left out.
    """

    streams: tuple[LabelledStream, ...]
    layout: str
    unlabelled: tuple[str, ...] = ()


def labelled_streams(path: Path, target: Any = None) -> StreamSet:
    """The labelled streams at ``path`` (a folder of ``.npz`` or one file) for training.

    A stream is labelled by its ``.labels.csv`` or the segments in its ``.npz``; streams with
    neither are left out (and named). A stream may carry its performer's id as a ``subject``
    array (one integer), which lets training hold out whole people. All streams must share one
    layout; with ``target`` (a :class:`~hatp.recognition.layouts.Layout`) they are retargeted
    to it, as ``hatp recognise`` does.

    Raises:
        ModelError: No stream, no labelled stream, a stream in another layout than the first
            (the file named), an invalid labels file or stream.
    """
    from hatp.recognition.retarget import retarget_recording
    from hatp.recognition.stream import load_recording

    streams, unlabelled = [], []
    layout: str | None = None
    for file in stream_files(path):
        rec = load_recording(file)
        if layout is None:
            layout = rec.layout
        elif rec.layout != layout:
            raise ModelError(
                Issue(
                    f"layout {rec.layout!r}, the streams before it have {layout!r}: the "
                    "streams trained on together must share one layout",
                    file=file,
                    field="layout",
                )
            )
        labels = file.with_name(file.name.removesuffix(".npz") + LABELS_SUFFIX)
        if not labels.exists() and not rec.segments:
            unlabelled.append(file.name)
            continue
        actions = stream_actions(file, rec)
        if target is not None:
            try:
                rec = retarget_recording(rec, target)
            except ModelError as exc:
                issue = exc.issues[0]
                raise ModelError(Issue(issue.message, file=file, field="layout")) from None
        streams.append(LabelledStream(file.name, rec, actions, _subject(file)))
    if not streams or layout is None:
        raise ModelError(
            Issue(
                f"no labelled stream: write NAME{LABELS_SUFFIX} beside NAME.npz "
                "(label,time or label,start,end)",
                file=path,
            )
        )
    return StreamSet(tuple(streams), layout, tuple(unlabelled))


def stream_classes(
    streams: Sequence[LabelledStream],
    classes: Sequence[str] | None = None,
    background: Sequence[str] = (),
) -> tuple[str, ...]:
    """The gesture classes to learn from ``streams``: ``classes`` where given, else every label
    (in sorted order) but ``background`` and ``unknown``.

    Raises:
        ModelError: A label that is neither a class nor background (a misspelling would
            otherwise teach the model a class of its own, or nothing), a class without any
            labelled example, or no class at all.
    """
    unknown = StreamConfig().unknown_label
    skip = {*background, unknown}
    found = sorted({a.label for s in streams for a in s.actions} - skip)
    if classes is None:
        if not found:
            raise ModelError(Issue("no gesture labels in the streams", field="streams"))
        return tuple(found)
    chosen = tuple(c for c in classes if c != unknown)
    for s in streams:
        for a in s.actions:
            if a.label not in chosen and a.label not in skip:
                raise ModelError(
                    Issue(
                        f"unknown label {a.label!r}: not one of the classes "
                        f"({', '.join(chosen)}); add it there or to --background",
                        file=s.name,
                        field="label",
                    )
                )
    missing = [c for c in chosen if c not in found]
    if missing:
        raise ModelError(
            Issue(f"no labelled example of {', '.join(missing)} in the streams", field="classes")
        )
    if not chosen:
        raise ModelError(Issue("no gesture class given", field="classes"))
    return chosen


def for_training(
    streams: Sequence[LabelledStream], class_names: Sequence[str], unknown: bool = True
) -> list[LabelledStream]:
    """The streams with only the actions :func:`training_windows` learns from: those of
    ``class_names`` (and ``unknown``-labelled ones while the unknown class is on); the time of
    the others (background labels) is unlabelled time."""
    keep = {*class_names, *([StreamConfig().unknown_label] if unknown else [])}
    return [
        LabelledStream(
            s.name, s.recording, tuple(a for a in s.actions if a.label in keep), s.subject
        )
        for s in streams
    ]


def evaluate_streams(
    model: Any, path: Path, config: StreamConfig | None = None, rule: MatchRule | None = None
) -> EventReport:
    """``hatp evaluate MODEL --streams PATH``: event figures of ``model`` on labelled streams
    (a folder of ``.npz`` or one file).

    Streams in another layout are retargeted to the model's, as ``hatp recognise`` does.

    Raises:
        ModelError: Missing or invalid streams or labels.
    """
    return detect(model, labelled(path, model), config, rule)


# --- training windows from labelled streams ----------------------------------------------------


def training_windows(
    streams: Sequence[LabelledStream],
    class_names: Sequence[str],
    window_s: float,
    layout: str,
    frames: int = 60,
    seed: int = 0,
    spread_s: float = 0.5,
    background_every_s: float = 1.0,
    margin_s: float = 0.25,
    rule: MatchRule | None = None,
    unknown: bool = True,
    per_action: int = 1,
) -> Any:
    """Classification windows cut from labelled streams, with an ``unknown`` class.

    Each action gives ``per_action`` windows, each ending a random ``0..spread_s`` seconds after
    its action point (or segment end), which teaches the model to fire soon after the gesture.
    The unlabelled time gives ``unknown`` windows: one ending every ``background_every_s``
    seconds wherever an event would be false (more than ``margin_s`` outside every action's
    matching window), so the recogniser learns when not to fire and its class probability falls
    between two repetitions (which re-arms it). An action whose label is not a class gives no
    window, and its matching window no ``unknown`` windows either (a gesture left out of a
    few-shot draw is not idle time; labels meant as idle time are left out of the actions).
    Each window is the ``window_s`` seconds before its end, resampled by time onto ``frames``
    frames as the streaming recogniser does; windows with under half their frames tracked are
    left out. With ``unknown`` false, the unlabelled time gives nothing and there is no
    ``unknown`` class (a model that must answer on every window).

    Returns:
        A :class:`~hatp.recognition.data.SkeletonDataset`; classes ``class_names`` then
        ``unknown``; subjects from the streams.

    Raises:
        ModelError: No window at all (every stream too short or untracked).
    """
    from hatp.recognition.data import SkeletonDataset, present

    rule = rule or MatchRule()
    names = (*class_names, StreamConfig().unknown_label) if unknown else tuple(class_names)
    index = {n: k for k, n in enumerate(names)}
    rng = np.random.default_rng(seed)
    windows, labels, subjects = [], [], []
    for s in streams:
        times, joints = s.recording.times, s.recording.joints
        seen = present(joints)
        spans = np.array([rule.window(a) for a in s.actions]).reshape(-1, 2)
        ends = [
            (a.end + rng.uniform(0.0, spread_s), index[a.label])
            for a in s.actions
            if a.label in index
            for _ in range(per_action)
        ]
        background = np.arange(times[0] + window_s, times[-1], background_every_s)
        for t in background if unknown else ():
            if not ((spans[:, 0] - margin_s <= t) & (t <= spans[:, 1] + margin_s)).any():
                ends.append((float(t), len(names) - 1))
        for t, label in ends:
            # As the streaming recogniser sees it: the last window_s seconds on a regular grid.
            grid = np.linspace(t - window_s, t, frames)
            inside = (times > t - window_s) & (times <= t)
            w = np.full((frames, joints.shape[1], 3), np.nan, dtype=np.float32)
            for j in range(joints.shape[1]):
                ok = inside & seen[:, j]
                if ok.sum() < 0.5 * inside.sum() or not ok.any():
                    continue
                for c in range(3):
                    w[:, j, c] = np.interp(grid, times[ok], joints[ok, j, c])
            if not present(w).any() or inside.sum() < 0.5 * window_s / np.median(np.diff(times)):
                continue  # mostly untracked or before the stream: nothing to learn from
            windows.append(w)
            labels.append(label)
            subjects.append(s.subject)
    if not windows:
        raise ModelError(
            Issue(
                f"no training window: every stream is shorter than the {window_s:g} s window "
                "or mostly untracked",
                field="streams",
            )
        )
    x = np.stack(windows)
    return SkeletonDataset(
        X=x,
        labels=np.array(labels, dtype=np.int64),
        class_names=names,
        subjects=np.array(subjects, dtype=np.int64),
        layout=layout,
        mask=np.asarray(present(x).any(axis=2), dtype=bool),
    )


# --- MSRC-12 as continuous streams --------------------------------------------------------------


def msrc12_streams(root: Path | None = None) -> list[LabelledStream]:
    """The MSRC-12 sequences as labelled streams (one action point per gesture instance).

    Times are the sequences' own timestamps from their first frame; untracked (all-zero) frames
    have every joint missing. Read in place from ``msrc12/`` under the skeleton root.

    Raises:
        ModelError: The dataset folder is absent.
    """
    from hatp.recognition.data import MSRC12_CLASSES, read_msrc12

    files = read_msrc12(root)
    with lzma.open(files.folder / "msrc12_timestamps_us_int64.npy.xz") as f:
        stamps = np.load(io.BytesIO(f.read()))
    frame_of: dict[int, list[tuple[int, str]]] = {}
    for p in files.points:
        label = MSRC12_CLASSES[int(p["gesture"]) - 1]
        frame_of.setdefault(int(p["seq_index"]), []).append((int(p["frame_in_seq"]), label))
    out = []
    for k, r in files.sequences.items():
        s, n = int(r["frame_start"]), int(r["n_frames"])
        times = (stamps[s : s + n] - stamps[s]).astype(np.float64) / 1e6
        points = tuple(Action.point(lab, float(times[fr])) for fr, lab in frame_of.get(k, []))
        rec = Recording(times, files.joints(k), "kinect_v1")
        out.append(LabelledStream(r["file"], rec, points, int(r["subject"])))
    return out


def report_streams(
    model: Path,
    streams: Path | None,
    json_out: Path | None = None,
    given: Mapping[str, Any] | None = None,
) -> str:
    """``hatp evaluate MODEL --streams PATH [--json OUT]``: the table (and the JSON file), with
    the streaming recogniser's settings ``given`` (``StreamConfig`` names) over the model's own
    (:func:`~hatp.recognition.stream.configured`), and the rule's origin where the model's file
    carries one.

    Raises:
        ModelError: Neither ``--streams`` nor ``--data`` given, or what :func:`evaluate_streams`
            raises.
    """
    import json

    from hatp.recognition.model import GestureModel

    if streams is None:
        raise ModelError(
            Issue("give --data (a data set) or --streams (labelled streams)", field="--data")
        )
    from hatp.recognition.stream import configured, rule_origin

    gm = GestureModel.load(model)
    report = evaluate_streams(gm, streams, configured(gm, given))
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(report.as_dict(), indent=2) + "\n")
    origin = rule_origin(gm)
    return report.table() + (f"\ndecision rule: {origin}" if origin else "")
