"""Streaming recogniser on synthetic performances with the shipped model.

One gesture gives one event, the refractory period merges gestures that follow too closely,
unknown movements and missing joints give none.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hatp.errors import ModelError
from hatp.recognition.model import DRAPING_MODEL, STGCN, Ensemble, GestureModel
from hatp.recognition.stream import (
    Decider,
    RecognisedGesture,
    Recording,
    StreamConfig,
    StreamingRecogniser,
    load_recording,
)
from hatp.recognition.synthetic import Subject, synthetic_performance

EXAMPLE = Path(__file__).resolve().parents[1] / "examples/draping/skeletons/synthetic_stream.npz"


@pytest.fixture(scope="module")
def model() -> GestureModel:
    return GestureModel.load(DRAPING_MODEL)


def perform(script: list[str], seed: int, pause: tuple[float, float] = (1.5, 2.5)) -> Recording:
    rng = np.random.default_rng(seed)
    # ids above the training set's 12: performers the model never saw
    return synthetic_performance(script, Subject.sample(100 + seed, rng), rng, pause_s=pause)


def events(model: GestureModel, rec: Recording, **cfg: Any) -> list[RecognisedGesture]:
    return list(StreamingRecogniser(model, StreamConfig(**cfg)).run(rec.frames()))


def test_shipped_model_is_small_synthetic_and_for_coco19(model: GestureModel) -> None:
    assert DRAPING_MODEL.stat().st_size < 3_000_000
    assert model.layout.name == "coco19"
    assert "unknown" in model.class_names
    assert model.info["dataset"] == "synthetic"
    assert model.info["test"]["top1"] >= 0.95


@pytest.mark.parametrize("gesture", ["DrapeNext", "Inspection", "Detection", "TakePicture"])
def test_one_gesture_gives_one_event(model: GestureModel, gesture: str) -> None:
    rec = perform([gesture], seed=1)
    got = events(model, rec)
    assert [e.label for e in got] == [gesture]
    _, start, end = rec.segments[0]
    assert start < got[0].time < end + 2.6
    assert StreamConfig().threshold <= got[0].confidence <= 1.0


def test_gestures_in_sequence_each_give_one_event(model: GestureModel) -> None:
    script = ["DrapeNext", "Inspection", "TakePicture", "DrapeNext"]
    got = events(model, perform(script, seed=2))
    assert [e.label for e in got] == script


def test_refractory_period_keeps_close_gestures_to_one_command(model: GestureModel) -> None:
    rec = perform(["Inspection", "DrapeNext"], seed=3, pause=(0.3, 0.4))
    assert [e.label for e in events(model, rec, refractory_s=1.0)] == ["Inspection", "DrapeNext"]
    # a refractory period longer than both gestures lets only the first one through
    assert [e.label for e in events(model, rec, refractory_s=8.0)] == ["Inspection"]


def test_unknown_movements_give_no_event(model: GestureModel) -> None:
    rec = perform(["walking", "standing", "reaching", "walking"], seed=4)
    assert events(model, rec) == []


def test_threshold_rejects_everything_when_unreachable(model: GestureModel) -> None:
    assert events(model, perform(["DrapeNext"], seed=5), threshold=1.01) == []


def test_missing_joints_and_frames_do_not_crash(model: GestureModel) -> None:
    rec = perform(["DrapeNext"], seed=6)
    joints = rec.joints.copy()
    joints[:, model.layout.index("l_ankle")] = np.nan  # never seen
    joints[::7] = np.nan  # frames with nothing in them
    keep = np.ones(len(joints), bool)
    keep[100:130] = False  # a second with no frames at all
    gappy = Recording(rec.times[keep], joints[keep], rec.layout)
    got = events(model, gappy)
    assert [e.label for e in got] == ["DrapeNext"]
    blind = Recording(rec.times, np.full_like(rec.joints, np.nan), rec.layout)
    assert events(model, blind) == []


def test_callback_receives_the_events_and_bad_frames_are_refused(model: GestureModel) -> None:
    seen: list[RecognisedGesture] = []
    recogniser = StreamingRecogniser(model, on_event=seen.append)
    returned = list(recogniser.run(perform(["Detection"], seed=7).frames()))
    assert seen == returned and len(seen) == 1
    with pytest.raises(ModelError, match="19, 3"):
        recogniser.push(1e9, np.zeros((20, 3)))


def test_recording_round_trip(tmp_path: Path) -> None:
    rec = perform(["Inspection"], seed=8)
    path = tmp_path / "s.npz"
    rec.save(path)
    back = load_recording(path)
    np.testing.assert_array_equal(back.joints, rec.joints)
    np.testing.assert_array_equal(back.times, rec.times)
    assert back.segments == rec.segments
    assert back.layout == "coco19"


def test_shipped_example_stream_is_recognised(model: GestureModel) -> None:
    rec = load_recording(EXAMPLE)
    assert EXAMPLE.stat().st_size < 1_000_000
    assert rec.layout == "coco19"
    gestures = [name for name, _, _ in rec.segments if name[0].isupper()]
    assert [e.label for e in events(model, rec)] == gestures


def subsample(rec: Recording, fps: float, jitter_s: float, seed: int) -> Recording:
    """``rec`` as a slower sensor gives it: one frame every 1/fps s, each stamped up to
    ``jitter_s`` off the grid (the nearest original frame is taken)."""
    rng = np.random.default_rng(seed)
    grid = np.arange(rec.times[0], rec.times[-1], 1.0 / fps)
    stamps = np.sort(grid + rng.uniform(-jitter_s, jitter_s, len(grid)))
    idx = np.unique(np.clip(np.searchsorted(rec.times, stamps), 0, len(rec.times) - 1))
    return Recording(rec.times[idx], rec.joints[idx], rec.layout, rec.segments)


@pytest.mark.parametrize("fps", [6.0, 10.0])
def test_a_slow_jittery_sensor_gives_the_shipped_streams_gestures(
    model: GestureModel, fps: float
) -> None:
    rec = load_recording(EXAMPLE)
    slow = subsample(rec, fps, jitter_s=0.3 / fps, seed=int(fps))
    assert len(slow.times) < len(rec.times) * fps / 25  # the shipped stream is 30 fps
    gestures = [name for name, _, _ in rec.segments if name[0].isupper()]
    recogniser = StreamingRecogniser(model)
    assert [e.label for e in recogniser.run(slow.frames())] == gestures
    assert recogniser.problem() is None and recogniser.classified > 0


def test_a_stream_too_sparse_to_classify_says_why(model: GestureModel) -> None:
    rec = load_recording(EXAMPLE)
    sparse = subsample(rec, 1.5, jitter_s=0.0, seed=0)  # gaps of 0.67 s, over max_gap_s
    recogniser = StreamingRecogniser(model)
    assert list(recogniser.run(sparse.frames())) == []
    problem = recogniser.problem()
    assert problem is not None
    assert "1.5 frames/s" in problem and "0% covered" in problem and "--max-gap" in problem
    # allowing the gaps makes it classifiable
    wide = StreamingRecogniser(model, StreamConfig(max_gap_s=1.0))
    list(wide.run(sparse.frames()))
    assert wide.classified > 0 and wide.problem() is None


def test_short_blind_and_windowless_cases_are_explained(model: GestureModel) -> None:
    rec = perform(["DrapeNext"], seed=9)
    short = StreamingRecogniser(model)
    list(short.run(Recording(rec.times[:30], rec.joints[:30], rec.layout).frames()))
    assert "shorter than the model's 2.6 s window" in str(short.problem())
    blind = StreamingRecogniser(model)
    list(blind.run(Recording(rec.times, np.full_like(rec.joints, np.nan), rec.layout).frames()))
    assert f"no joint in any of the stream's {len(rec.times)} frames" == blind.problem()
    windowless = GestureModel(model.net, model.layout, model.class_names, model.preprocess, {})
    with pytest.raises(ModelError, match="--window SECONDS"):
        StreamingRecogniser(windowless)
    assert StreamingRecogniser(windowless, StreamConfig(window_s=2.0)).window_s == 2.0


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("window_s", 0.0),
        ("hop_s", -1.0),
        ("min_coverage", 1.5),
        ("max_gap_s", 0.0),
        ("margin", 1.5),
        ("rearm_drop", 0.0),
        ("repeat_s", -1.0),
    ],
)
def test_stream_settings_out_of_range_are_refused(field: str, value: float) -> None:
    with pytest.raises(ModelError, match=field):
        StreamConfig(**{field: value})


# --- the decision rule on probability sequences ------------------------------------------------
# The shipped model keeps a gesture's probability at 0.95-0.99 straight through two back-to-back
# repetitions (no dip at all), so the dip that real performers' repetitions give (MSRC-12's
# "wind it up") is written here as the probabilities the rule sees, one window every 0.2 s.

CLASSES = ("wave", "point", "unknown")


def decide(probs_of_wave: list[float], **cfg: Any) -> list[RecognisedGesture]:
    """Events of the rule over windows whose ``wave`` probability is given (``unknown`` takes
    the rest, ``point`` none), 0.2 s apart."""
    decider = Decider(CLASSES, StreamConfig(**{"smoothing": 1, "refractory_s": 1.0, **cfg}))
    fired = []
    for k, p in enumerate(probs_of_wave):
        e = decider.update(np.array([p, 0.0, 1.0 - p], dtype=np.float32), 0.2 * k)
        if e is not None:
            fired.append(e)
    return fired


# Two repetitions: the probability dips to 0.65 between them, never near `release` (0.3).
TWO_REPETITIONS = [0.1, 0.5, 0.9, 0.95, 0.9, 0.8, 0.7, 0.65, 0.7, 0.85, 0.95, 0.95, 0.9, 0.2]
# One long gesture: high all along, a little noise.
ONE_LONG = [0.1, 0.5, 0.9, *([0.93, 0.9, 0.95, 0.91, 0.94] * 4), 0.2]


def test_two_repetitions_that_keep_the_probability_high_fire_twice_with_rearm_drop() -> None:
    assert [e.time for e in decide(TWO_REPETITIONS)] == [pytest.approx(0.4)]
    got = decide(TWO_REPETITIONS, rearm_drop=0.2)
    assert [e.label for e in got] == ["wave", "wave"]
    assert [e.time for e in got] == [pytest.approx(0.4), pytest.approx(1.8)]
    # a dip shallower than rearm_drop does not re-arm
    assert len(decide(TWO_REPETITIONS, rearm_drop=0.35)) == 1


def test_one_long_gesture_fires_once_with_rearm_drop_and_per_repeat_s_with_repeat() -> None:
    assert len(decide(ONE_LONG, rearm_drop=0.2)) == 1
    assert len(decide(ONE_LONG)) == 1
    # on time alone: a gesture held 4.4 s fires at 0.4, 2.4 and 4.4 s with repeat_s 2
    assert [round(e.time, 1) for e in decide(ONE_LONG, repeat_s=2.0)] == [0.4, 2.4, 4.4]


def test_margin_rejects_a_window_torn_between_two_gestures() -> None:
    torn = np.array([0.62, 0.38, 0.0], dtype=np.float32)
    assert Decider(CLASSES, StreamConfig(smoothing=1)).update(torn, 0.0) is not None
    assert Decider(CLASSES, StreamConfig(smoothing=1, margin=0.3)).update(torn, 0.0) is None


def test_a_gap_restarts_the_smoothing() -> None:
    decider = Decider(CLASSES, StreamConfig(smoothing=3))
    low, high = np.array([0.0, 0.0, 1.0], np.float32), np.array([1.0, 0.0, 0.0], np.float32)
    assert decider.update(low, 0.0) is None and decider.update(low, 0.2) is None
    assert decider.update(high, 0.4) is None  # mean 0.33 < threshold
    decider.gap()
    assert decider.update(high, 0.6) is not None  # the low windows are forgotten


def test_the_rearm_rules_keep_the_shipped_example_streams_events(model: GestureModel) -> None:
    rec = load_recording(EXAMPLE)
    gestures = [name for name, _, _ in rec.segments if name[0].isupper()]
    assert [e.label for e in events(model, rec, rearm_drop=0.2, margin=0.2)] == gestures


def test_a_class_threshold_replaces_the_threshold_for_that_class_only() -> None:
    wave, point = np.array([0.55, 0.0, 0.45], np.float32), np.array([0.0, 0.55, 0.45], np.float32)
    shared = StreamConfig(smoothing=1, threshold=0.6)
    own = StreamConfig(smoothing=1, threshold=0.6, class_thresholds=(("wave", 0.5),))
    assert Decider(CLASSES, shared).update(wave, 0.0) is None
    fired = Decider(CLASSES, own).update(wave, 0.0)
    assert fired is not None and fired.label == "wave"
    # point keeps the shared threshold
    assert Decider(CLASSES, own).update(point, 0.0) is None
    assert own.threshold_of("wave") == 0.5 and own.threshold_of("point") == 0.6
    # a stricter class threshold silences a class the shared one lets fire
    strict = StreamConfig(smoothing=1, threshold=0.5, class_thresholds=(("wave", 0.9),))
    assert Decider(CLASSES, strict).update(wave, 0.0) is None


def test_class_thresholds_out_of_range_or_of_no_class_are_refused() -> None:
    with pytest.raises(ModelError, match=r"class_thresholds\.wave"):
        StreamConfig(class_thresholds=(("wave", -0.1),))
    with pytest.raises(ModelError, match="sorted and unique"):
        StreamConfig(class_thresholds=(("wave", 0.5), ("point", 0.5)))
    with pytest.raises(ModelError, match="'jump': not a class of the model"):
        Decider(CLASSES, StreamConfig(class_thresholds=(("jump", 0.5),)))


def test_an_ensemble_streams_its_members_mean(model: GestureModel) -> None:
    # Two copies of one network average to that network: the same events, the same confidences.
    assert isinstance(model.net, STGCN)
    twice = GestureModel(
        Ensemble([model.net, copy.deepcopy(model.net)]),
        model.layout,
        model.class_names,
        model.preprocess,
        dict(model.info),
    )
    rec = perform(["DrapeNext", "Inspection", "TakePicture"], seed=2)
    alone, both = events(model, rec), events(twice, rec)
    assert [e.label for e in alone] == ["DrapeNext", "Inspection", "TakePicture"]
    assert [(e.label, e.time) for e in both] == [(e.label, e.time) for e in alone]
    assert [e.confidence for e in both] == pytest.approx([e.confidence for e in alone], abs=1e-5)
