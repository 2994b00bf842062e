"""Event-level evaluation: the matching rule, scores, the labels files, ``hatp evaluate --streams``
and the MSRC-12 streams (skipped without the shared folder)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hatp.cli import app
from hatp.errors import ModelError
from hatp.recognition.data import MSRC12_CLASSES, skeleton_root
from hatp.recognition.events import (
    Action,
    LabelledStream,
    MatchRule,
    load_labels,
    match_events,
    msrc12_streams,
    score,
    training_windows,
)
from hatp.recognition.model import DRAPING_MODEL
from hatp.recognition.stream import RecognisedGesture, load_recording

runner = CliRunner()
STREAM = Path(__file__).resolve().parents[1] / "examples/draping/skeletons/synthetic_stream.npz"


def ev(label: str, time: float) -> RecognisedGesture:
    return RecognisedGesture(label, 0.9, time)


# --- the matching rule ---


def test_an_event_near_its_action_point_is_a_hit_with_its_latency() -> None:
    m = match_events([ev("wave", 10.3)], [Action.point("wave", 10.0)])
    assert len(m.hits) == 1 and not m.false_events and not m.misses
    event, action = m.hits[0]
    assert event.time - action.end == pytest.approx(0.3)


def test_an_event_outside_the_window_is_false_and_the_action_missed() -> None:
    rule = MatchRule(before_s=0.5, after_s=1.0)
    m = match_events([ev("wave", 11.2), ev("wave", 9.4)], [Action.point("wave", 10.0)], rule)
    assert not m.hits
    assert [e.time for e in m.false_events] == [9.4, 11.2]
    assert m.misses == (Action.point("wave", 10.0),)


def test_an_event_at_the_window_edge_counts() -> None:
    rule = MatchRule(before_s=0.5, after_s=1.0)
    assert match_events([ev("wave", 11.0)], [Action.point("wave", 10.0)], rule).hits
    assert match_events([ev("wave", 9.5)], [Action.point("wave", 10.0)], rule).hits


def test_a_second_event_for_one_action_is_false() -> None:
    m = match_events([ev("wave", 10.1), ev("wave", 10.6)], [Action.point("wave", 10.0)])
    assert [e.time for e, _ in m.hits] == [10.1]
    assert [e.time for e in m.false_events] == [10.6]


def test_an_event_of_the_wrong_label_is_false() -> None:
    m = match_events([ev("point", 10.1)], [Action.point("wave", 10.0)])
    assert not m.hits and len(m.false_events) == 1 and len(m.misses) == 1


def test_greedy_matching_gives_each_event_the_action_that_closes_first() -> None:
    # Two repetitions 1.2 s apart: the event at 10.5 may match either; it takes the first, so
    # the one at 11.4 still finds the second.
    actions = [Action.point("wave", 11.2), Action.point("wave", 10.0)]
    m = match_events([ev("wave", 11.4), ev("wave", 10.5)], actions)
    assert [(e.time, a.end) for e, a in m.hits] == [(10.5, 10.0), (11.4, 11.2)]
    assert not m.false_events and not m.misses


def test_segments_match_within_the_tolerance_and_latency_is_from_their_end() -> None:
    seg = Action("drape", 4.0, 6.0)
    rule = MatchRule(tolerance_s=0.5)
    early = match_events([ev("drape", 3.6)], [seg], rule)
    assert early.hits and early.hits[0][0].time - seg.end == pytest.approx(-2.4)
    assert not match_events([ev("drape", 6.6)], [seg], rule).hits


def test_scores_per_class_and_overall() -> None:
    actions = [Action.point("a", 1.0), Action.point("a", 5.0), Action.point("b", 9.0)]
    events = [ev("a", 1.2), ev("a", 5.4), ev("a", 20.0), ev("b", 30.0)]
    report = score([match_events(events, actions)], 120.0, ("a", "b", "c", "unknown"))
    a, b, c = report.per_class
    assert (a.label, a.actions, a.events, a.hits) == ("a", 2, 3, 2)
    assert a.precision == pytest.approx(2 / 3) and a.recall == 1.0
    assert a.f1 == pytest.approx(0.8)
    assert a.median_latency == pytest.approx(0.3)
    assert (b.hits, b.f1) == (0, 0.0)
    assert math.isnan(c.f1)  # no actions, no events
    assert (report.overall.actions, report.overall.events, report.overall.hits) == (3, 4, 2)
    assert report.false_per_minute == pytest.approx(1.0)  # 2 false events in 2 minutes
    data = report.as_dict()
    assert data["overall"]["f1"] == pytest.approx(4 / 7, abs=1e-4)
    assert data["per_class"]["c"]["f1"] is None
    assert "unknown" not in data["per_class"]


# --- labels files ---


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.labels.csv"
    path.write_text(text)
    return path


def test_labels_points_segments_and_both(tmp_path: Path) -> None:
    assert load_labels(write(tmp_path, "# recorded 2026\nlabel,time\nwave, 1.5\n\n")) == (
        Action.point("wave", 1.5),
    )
    assert load_labels(write(tmp_path, "start,end,label\n1,2.5,drape\n")) == (
        Action("drape", 1.0, 2.5),
    )
    both = load_labels(write(tmp_path, "label,time,start,end\nwave,3,,\ndrape,,4,5\n"))
    assert both == (Action.point("wave", 3.0), Action("drape", 4.0, 5.0))


@pytest.mark.parametrize(
    ("text", "where", "message"),
    [
        ("", "s.labels.csv", "no header"),
        ("label,when\nwave,1\n", "s.labels.csv:1", "needs label and time"),
        ("label,time\nwave,soon\n", "s.labels.csv:2", "'soon' is not a number"),
        ("label,time\nwave,1\nwave,nan\n", "s.labels.csv:3", "finite"),
        ("label,time\n,1\n", "s.labels.csv:2", "empty label"),
        ("label,time\nwave,1,2\n", "s.labels.csv:2", "3 fields, the header has 2"),
        ("label,start,end\ndrape,5,4\n", "s.labels.csv:2", "before its start"),
        ("label,start,end\ndrape,5,\n", "s.labels.csv:2", "missing end"),
        ("label,time,start,end\nwave,1,2,3\n", "s.labels.csv:2", "not both"),
        ("label,time,start,end\nwave,,,\n", "s.labels.csv:2", "missing time, or start and end"),
    ],
)
def test_labels_errors_name_file_line_and_field(
    tmp_path: Path, text: str, where: str, message: str
) -> None:
    with pytest.raises(ModelError) as info:
        load_labels(write(tmp_path, text))
    assert where in str(info.value) and message in str(info.value)


def test_labels_error_names_the_column(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match=r"s\.labels\.csv:2.*end"):
        load_labels(write(tmp_path, "label,start,end\ndrape,1,later\n"))


# --- hatp evaluate --streams ---


def test_evaluate_streams_on_the_shipped_stream(tmp_path: Path) -> None:
    out = tmp_path / "events.json"
    args = ["evaluate", str(DRAPING_MODEL), "--streams", str(STREAM), "--json", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    # The script's four gestures; walking, standing and reaching are not gestures of the model.
    assert data["overall"]["actions"] == 4
    assert data["overall"]["f1"] >= 0.75
    assert data["background_labels"] == ["reaching", "standing", "walking"]
    assert "DrapeNext" in result.output and "false events" in result.output


def test_evaluate_streams_uses_the_recognisers_settings(tmp_path: Path) -> None:
    # The same options as hatp recognise: a threshold nothing reaches gives no event at all,
    # and --repeat (a held gesture fires again) gives at least the default's events.
    def events(*options: str) -> int:
        out = tmp_path / "e.json"
        args = ["evaluate", str(DRAPING_MODEL), "--streams", str(STREAM), "--json", str(out)]
        result = runner.invoke(app, [*args, *options])
        assert result.exit_code == 0, result.output
        return int(json.loads(out.read_text())["overall"]["events"])

    default = events()
    assert default >= 4
    assert events("--threshold", "1.01") == 0
    assert events("--repeat", "0.5", "--rearm-drop", "0.05") >= default


def test_a_labels_file_beside_the_stream_replaces_its_segments(tmp_path: Path) -> None:
    stream = tmp_path / "s.npz"
    shutil.copy(STREAM, stream)
    # DrapeNext really happens at 13.0-15.1 s; labelled at 40 s, the event is false and the
    # action missed.
    (tmp_path / "s.labels.csv").write_text("label,time\nDrapeNext,40.0\n")
    out = tmp_path / "e.json"
    result = runner.invoke(
        app, ["evaluate", str(DRAPING_MODEL), "--streams", str(tmp_path), "--json", str(out)]
    )
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert data["overall"]["actions"] == 1 and data["overall"]["hits"] == 0
    assert data["overall"]["events"] >= 1


def test_evaluate_streams_gives_a_row_per_performer(tmp_path: Path) -> None:
    # Three copies of the shipped stream: performer 7's as recorded, performer 9's labelled at
    # the wrong time (one miss, one false event), and one with no performer (in no row).
    with np.load(STREAM, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    np.savez(tmp_path / "a.npz", **arrays, subject=np.array(7))
    np.savez(tmp_path / "b.npz", **arrays, subject=np.array(9))
    (tmp_path / "b.labels.csv").write_text("label,time\nDrapeNext,40.0\n")
    np.savez(tmp_path / "c.npz", **arrays)
    out = tmp_path / "e.json"
    args = ["evaluate", str(DRAPING_MODEL), "--streams", str(tmp_path), "--json", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    rows = data["per_subject"]
    assert sorted(rows) == ["7", "9"] and data["streams"] == 3
    assert rows["7"]["actions"] == 4 and rows["7"]["f1"] >= 0.75
    assert rows["9"]["actions"] == 1 and rows["9"]["hits"] == 0 and rows["9"]["events"] >= 1
    assert rows["9"]["false_events_per_minute"] > rows["7"]["false_events_per_minute"]
    assert data["overall"]["actions"] == 4 + 1 + 4
    assert "per performer" in result.output
    # A performer's row is the overall figures of their streams alone.
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(tmp_path / "a.npz", alone / "a.npz")
    args = ["evaluate", str(DRAPING_MODEL), "--streams", str(alone), "--json", str(out)]
    assert runner.invoke(app, args).exit_code == 0
    one = json.loads(out.read_text())
    assert {k: one["overall"][k] for k in ("actions", "events", "hits")} == {
        k: rows["7"][k] for k in ("actions", "events", "hits")
    }
    assert list(one["per_subject"]) == ["7"]


def test_evaluate_streams_user_errors(tmp_path: Path) -> None:
    rec = load_recording(STREAM)
    bare = tmp_path / "bare.npz"
    type(rec)(rec.times, rec.joints, rec.layout).save(bare)
    result = runner.invoke(app, ["evaluate", str(DRAPING_MODEL), "--streams", str(bare)])
    assert result.exit_code == 2
    assert "bare.npz" in result.output and "bare.labels.csv" in result.output
    result = runner.invoke(app, ["evaluate", str(DRAPING_MODEL)])
    assert result.exit_code == 2 and "--streams" in result.output
    empty = tmp_path / "empty"
    empty.mkdir()
    result = runner.invoke(app, ["evaluate", str(DRAPING_MODEL), "--streams", str(empty)])
    assert result.exit_code == 2 and "no .npz streams" in result.output
    # A performer's id that is not one integer: one line naming the file and the field.
    with np.load(STREAM, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    for bad in (np.array([1, 2]), np.array("op3"), np.array(1.5)):
        np.savez(tmp_path / "who.npz", **arrays, subject=bad)
        result = runner.invoke(
            app, ["evaluate", str(DRAPING_MODEL), "--streams", str(tmp_path / "who.npz")]
        )
        assert result.exit_code == 2, result.output
        assert "who.npz" in result.output and "subject" in result.output
        assert "Traceback" not in result.output and len(result.output.strip().splitlines()) == 1


def test_training_windows_teach_gestures_and_unknown() -> None:
    rec = load_recording(STREAM)
    gestures = ("Detection", "DrapeNext", "Inspection", "TakePicture")
    actions = tuple(Action(n, s, e) for n, s, e in rec.segments if n in gestures)
    stream = LabelledStream("s", rec, actions, subject=0)
    ds = training_windows([stream], gestures, 2.6, "coco19", frames=40)
    assert ds.class_names == (*gestures, "unknown")
    assert ds.X.shape[1:] == (40, rec.joints.shape[1], 3)
    assert sorted(ds.labels[ds.labels < 4].tolist()) == [0, 1, 2, 3]  # one per action
    unknown_ends = (ds.labels == 4).sum()
    assert unknown_ends >= 5
    assert (ds.subjects == 0).all()


# --- MSRC-12 streams ---


@pytest.mark.skipif(
    not (skeleton_root() / "msrc12").is_dir(),
    reason=f"MSRC-12 not found under {skeleton_root()} (set HATP_SHARED)",
)
def test_msrc12_streams() -> None:
    streams = msrc12_streams()
    assert len(streams) == 593  # one of the 594 is missing from the snapshot (SOURCE.md)
    assert sum(len(s.actions) for s in streams) == 6243
    assert len({s.subject for s in streams}) == 30
    first = streams[0]
    assert first.name == "P1_1_10_p06" and first.subject == 6
    assert first.recording.times[0] == 0.0 and (np.diff(first.recording.times) >= 0).all()
    assert {a.label for a in first.actions} == {MSRC12_CLASSES[9]}
    assert all(a.is_point for a in first.actions)
    # Action point 1 of P1_1_10_p06 is frame 310 at 30 Hz.
    assert first.actions[0].end == pytest.approx(310 / 30, abs=0.1)
    assert np.isnan(first.recording.joints[0]).all()  # an untracked (all-zero) frame


# --- labelled streams for training ---


def test_training_windows_per_action_without_unknown_and_actions_of_no_class() -> None:
    rec = load_recording(STREAM)
    gestures = ("Detection", "DrapeNext", "Inspection", "TakePicture")
    actions = tuple(Action(n, s, e) for n, s, e in rec.segments if n in gestures)
    stream = LabelledStream("s", rec, actions, subject=0)
    ds = training_windows([stream], gestures, 2.6, "coco19", frames=20, per_action=3)
    assert np.bincount(ds.labels, minlength=5)[:4].tolist() == [3, 3, 3, 3]
    only = training_windows([stream], gestures, 2.6, "coco19", frames=20, unknown=False)
    assert only.class_names == gestures and sorted(only.labels.tolist()) == [0, 1, 2, 3]
    # An action of no class gives no window, and keeps the unknown windows off its time.
    hidden = tuple(a if a.label != "Inspection" else Action("", a.start, a.end) for a in actions)
    some = training_windows([LabelledStream("s", rec, hidden)], gestures, 2.6, "coco19", frames=20)
    full = training_windows([stream], gestures, 2.6, "coco19", frames=20)
    assert (some.labels == 2).sum() == 0
    assert (some.labels == 4).sum() == (full.labels == 4).sum()
    dropped = tuple(a for a in actions if a.label != "Inspection")
    idle = training_windows([LabelledStream("s", rec, dropped)], gestures, 2.6, "coco19", frames=20)
    assert (idle.labels == 4).sum() > (full.labels == 4).sum()  # its time became idle time


def test_labelled_streams_read_subjects_skip_unlabelled_and_agree_on_a_layout(
    tmp_path: Path,
) -> None:
    from hatp.recognition.events import labelled_streams, stream_classes
    from hatp.recognition.layouts import get_layout
    from hatp.recognition.stream import Recording

    rec = load_recording(STREAM)
    shutil.copy(STREAM, tmp_path / "a.npz")
    np.savez(tmp_path / "b.npz", times=rec.times, joints=rec.joints, layout=rec.layout, subject=7)
    (tmp_path / "b.labels.csv").write_text("label,time\nwave,3.0\nwalking,9.0\n")
    Recording(rec.times, rec.joints, rec.layout).save(tmp_path / "c.npz")  # no labels
    found = labelled_streams(tmp_path)
    assert [s.name for s in found.streams] == ["a.npz", "b.npz"]
    assert [s.subject for s in found.streams] == [-1, 7]
    assert found.unlabelled == ("c.npz",) and found.layout == "coco19"
    classes = stream_classes(found.streams, background=("walking", "standing", "reaching"))
    assert classes == ("Detection", "DrapeNext", "Inspection", "TakePicture", "wave")
    with pytest.raises(ModelError, match=r"a\.npz: label: unknown label 'walking'"):
        stream_classes(found.streams, classes=("wave", *classes[:4]), background=("standing",))
    with pytest.raises(ModelError, match="no labelled example of Transport"):
        stream_classes(found.streams, ("Transport", *classes), ("walking", "standing", "reaching"))
    mediapipe = labelled_streams(tmp_path / "a.npz", get_layout("coco19"))
    assert mediapipe.streams[0].recording.layout == "coco19"
    np.savez(tmp_path / "d.npz", times=rec.times, joints=rec.joints[:, :8], layout="natops8")
    (tmp_path / "d.labels.csv").write_text("label,time\nwave,3.0\n")
    with pytest.raises(ModelError, match=r"d\.npz: layout: layout 'natops8', the streams before"):
        labelled_streams(tmp_path)
    np.savez(tmp_path / "d.npz", times=rec.times, joints=rec.joints, layout="coco19", subject=1.5)
    with pytest.raises(ModelError, match=r"d\.npz: subject: expected one integer"):
        labelled_streams(tmp_path)
