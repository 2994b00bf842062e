"""Tuning the streaming decision rule: a replay of traced probabilities fires exactly what the
live recogniser fires, the search improves event F1 from a poor start, and ``hatp evaluate
--streams --tune`` prints the options to use."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hatp.cli import app
from hatp.cli.recognition import StreamOptions
from hatp.errors import ModelError
from hatp.recognition.events import Action, LabelledStream, stream_actions
from hatp.recognition.model import DRAPING_MODEL, GestureModel
from hatp.recognition.stream import (
    StreamConfig,
    StreamingRecogniser,
    config_from,
    configured,
    load_recording,
)
from hatp.recognition.tuning import (
    DEFAULT_GRID,
    WindowTrace,
    flags,
    replay,
    report,
    trace,
    tune,
    tune_from,
)

runner = CliRunner()
STREAM = Path(__file__).resolve().parents[1] / "examples/draping/skeletons/synthetic_stream.npz"


@pytest.fixture(scope="module")
def model() -> GestureModel:
    return GestureModel.load(DRAPING_MODEL)


@pytest.fixture(scope="module")
def stream() -> LabelledStream:
    rec = load_recording(STREAM)
    return LabelledStream(STREAM.name, rec, stream_actions(STREAM, rec))


@pytest.mark.parametrize(
    "config",
    [
        StreamConfig(),
        StreamConfig(smoothing=1, threshold=0.4, release=0.5, refractory_s=0.3),
        StreamConfig(rearm_drop=0.05, repeat_s=0.8, margin=0.1),
        # Windows skipped for coverage: the replay must clear the smoothing where the live one did.
        StreamConfig(min_coverage=0.99, max_gap_s=0.02, threshold=0.5),
    ],
)
def test_a_replay_fires_what_the_live_recogniser_fires(
    model: GestureModel, stream: LabelledStream, config: StreamConfig
) -> None:
    live = list(StreamingRecogniser(model, config).run(stream.recording.frames()))
    replayed = replay(trace(model, stream, config), model.class_names, config)
    assert [(e.label, e.time, round(e.confidence, 5)) for e in replayed] == [
        (e.label, e.time, round(e.confidence, 5)) for e in live
    ]


def test_the_search_finds_a_better_rule_than_a_poor_start(
    model: GestureModel, stream: LabelledStream
) -> None:
    start = StreamConfig(threshold=0.99)
    traces = [trace(model, stream, start)]
    assert report(traces, model.class_names, start).overall.events == 0
    result = tune(traces, model.class_names, start)
    assert result.before.overall.f1 == 0.0
    assert result.report.overall.f1 >= 0.75
    assert result.config.threshold < 0.99
    assert result.changes and result.changes[0][0] == "threshold"
    assert result.tried > 1
    assert "F1 0.000 ->" in result.summary() and "threshold" in result.summary()
    # The figures it reports are those of the configuration it returns.
    again = report(traces, model.class_names, result.config)
    assert again.overall.f1 == result.report.overall.f1


def test_one_round_never_ends_worse_than_it_started(
    model: GestureModel, stream: LabelledStream
) -> None:
    traces = [trace(model, stream)]
    before = report(traces, model.class_names, StreamConfig())
    result = tune(traces, model.class_names, grid=DEFAULT_GRID, rounds=1)
    assert result.report.overall.f1 >= before.overall.f1


def test_a_false_event_budget_wins_over_f1(model: GestureModel, stream: LabelledStream) -> None:
    traces = [trace(model, stream)]
    free = tune(traces, model.class_names, StreamConfig(threshold=0.3, smoothing=1))
    # No rule is allowed a false event: the search ends at one with none, whatever its F1.
    strict = tune(
        traces, model.class_names, StreamConfig(threshold=0.3, smoothing=1), max_false_per_minute=0
    )
    assert strict.report.false_per_minute == 0.0
    assert free.report.overall.f1 >= strict.report.overall.f1


def test_searching_from_several_starts_keeps_the_best_end(
    model: GestureModel, stream: LabelledStream
) -> None:
    traces = [trace(model, stream)]
    poor, good = StreamConfig(threshold=0.99), StreamConfig()
    # No step (0 rounds): each search ends where it starts, so the choice alone is tested.
    picked, searches = tune_from(traces, model.class_names, {"poor": poor, "good": good}, rounds=0)
    assert searches["poor"].report.overall.f1 == 0.0 < searches["good"].report.overall.f1
    assert picked == "good" and searches[picked].config == good
    # Of equal ends, the first start is kept (the rule in use, where a caller puts it first).
    picked, _ = tune_from(traces, model.class_names, {"a": good, "b": good}, rounds=0)
    assert picked == "a"
    with pytest.raises(ModelError, match="no configuration to start"):
        tune_from(traces, model.class_names, {})


def test_only_decision_settings_are_tuned(model: GestureModel, stream: LabelledStream) -> None:
    with pytest.raises(ModelError, match="not decision settings: hop_s"):
        tune([trace(model, stream)], model.class_names, grid={"hop_s": (0.1,)})


def test_flags_name_the_options_of_the_commands() -> None:
    rule = "--smoothing 3 --release 0.3 --refractory 1.5 --margin 0"
    assert flags(StreamConfig(threshold=0.7)) == f"--threshold 0.7 {rule}"
    assert flags(StreamConfig(rearm_drop=0.1, repeat_s=1.6)) == (
        f"--threshold 0.6 {rule} --rearm-drop 0.1 --repeat 1.6"
    )


def test_the_benchmarks_rule_is_given_by_the_options_the_tuner_prints() -> None:
    from hatp.bench.recognition import STREAM_CONFIG

    options = shlex.split(flags(STREAM_CONFIG))
    pairs = list(zip(options[::2], options[1::2], strict=True))
    given = dict(pairs)
    own = tuple(value for option, value in pairs if option == "--class-threshold")
    assert own, "the benchmark's rule has gestures' own thresholds"
    parsed = StreamOptions(
        threshold=float(given["--threshold"]),
        smoothing=int(given["--smoothing"]),
        release=float(given["--release"]),
        refractory=float(given["--refractory"]),
        margin=float(given["--margin"]),
        rearm_drop=float(given["--rearm-drop"]),
        repeat=float(given["--repeat"]),
        class_threshold=own,
    )
    assert parsed.config() == STREAM_CONFIG


def test_the_readme_prints_the_benchmarks_rule_where_it_says_so() -> None:
    from hatp.bench.recognition import STREAM_CONFIG

    readme = " ".join((Path(__file__).resolve().parents[1] / "README.md").read_text().split())
    printed = readme.split("(the MSRC-12 benchmark's)")[0].rsplit("`use: ", 1)[1]
    assert printed.strip().rstrip("`") == flags(STREAM_CONFIG)


def test_evaluate_tune_prints_the_options_to_use(tmp_path: Path) -> None:
    out = tmp_path / "tuned.json"
    args = ["evaluate", str(DRAPING_MODEL), "--streams", str(STREAM), "--tune"]
    result = runner.invoke(app, [*args, "--threshold", "0.99", "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "use: --threshold" in result.output and "F1 0.000 ->" in result.output
    data = json.loads(out.read_text())
    assert data["config"]["threshold"] < 0.99
    assert data["before"]["overall"]["events"] == 0 and data["overall"]["f1"] >= 0.75
    # What it says to use gives what it reports.
    used = data["config"]
    check = tmp_path / "check.json"
    options = shlex.split(flags(config_from({**used, "window_s": None})))
    result = runner.invoke(
        app,
        ["evaluate", str(DRAPING_MODEL), "--streams", str(STREAM), *options, "--json", str(check)],
    )
    assert result.exit_code == 0, result.output
    assert json.loads(check.read_text())["overall"]["f1"] == data["overall"]["f1"]


def test_tune_without_streams_is_one_line() -> None:
    result = runner.invoke(app, ["evaluate", str(DRAPING_MODEL), "--tune"])
    assert result.exit_code == 2
    assert "--tune: give --streams" in result.output
    assert "Traceback" not in result.output


def test_a_false_event_budget_gives_up_f1_for_no_false_event() -> None:
    # Gesture "a" performed at 1 s and 5 s; a spurious 0.6 at 3 s, the second performance only
    # 0.45. Threshold 0.4 catches both with one false event (F1 0.8); above 0.6 only the first,
    # with none (F1 0.67).
    times = np.arange(1.0, 6.0)
    probs = np.array(
        [[0.9, 0.05, 0.05], [0, 0, 1], [0.6, 0.2, 0.2], [0, 0, 1], [0.45, 0.15, 0.4]],
        dtype=np.float32,
    )
    window_trace = WindowTrace(
        times,
        probs,
        np.zeros(len(times), dtype=bool),
        (Action.point("a", 1.0), Action.point("a", 5.0)),
        60.0,
    )
    classes = ("a", "b", "unknown")
    start = StreamConfig(smoothing=1, refractory_s=0.3)
    grid = {"threshold": (0.4, 0.5, 0.6, 0.7, 0.8)}
    free = tune([window_trace], classes, start, grid)
    assert free.config.threshold == 0.4 and free.report.overall.f1 == pytest.approx(0.8)
    assert free.report.false_per_minute == 1.0
    strict = tune([window_trace], classes, start, grid, max_false_per_minute=0.0)
    assert strict.config.threshold == 0.7 and strict.report.false_per_minute == 0.0
    assert strict.report.overall.f1 == pytest.approx(2 / 3)


def test_tune_keeps_a_classs_own_threshold_and_prints_it(tmp_path: Path) -> None:
    # The user's: the search tunes the shared settings around it, from both starts.
    out, tuned = tmp_path / "tuned.json", tmp_path / "tuned.pt"
    args = ["evaluate", str(DRAPING_MODEL), "--streams", str(STREAM), "--tune"]
    own = ["--class-threshold", "Detection=0.9", "--threshold", "0.99"]
    result = runner.invoke(app, [*args, *own, "--json", str(out), "--out", str(tuned)])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert {n: s["config"]["class_thresholds"] for n, s in data["searches"].items()} == {
        "given": {"Detection": 0.9},
        "defaults": {"Detection": 0.9},
    }
    assert "--class-threshold Detection=0.9 (tuned on these streams" in result.output
    assert configured(GestureModel.load(tuned)).class_thresholds == (("Detection", 0.9),)
    spaced = StreamConfig(class_thresholds=(("beat both", 0.8),))
    assert flags(spaced).endswith("--class-threshold 'beat both=0.8'")
    assert StreamOptions(class_threshold=("beat both=0.8",)).config() == spaced


def test_a_classs_own_threshold_is_searched_where_the_shared_one_cannot_serve_both() -> None:
    # "a" performed at 1 s and 13 s, the second time only reaching 0.55; "b" performed at 5 s
    # (0.8) and, on the background at 9 s, a spurious 0.6. A shared 0.5 catches all three with
    # the false "b" (F1 0.86), a shared 0.7 loses the second "a" (F1 0.8); "b" alone at 0.7
    # catches all three with no false event.
    times = np.arange(1.0, 14.0, 2.0)
    probs = np.array(
        [
            [0.9, 0.05, 0.05],
            [0, 0, 1],
            [0.05, 0.8, 0.15],
            [0, 0, 1],
            [0.05, 0.6, 0.35],
            [0, 0, 1],
            [0.55, 0.05, 0.4],
        ],
        dtype=np.float32,
    )
    actions = (Action.point("a", 1.0), Action.point("b", 5.0), Action.point("a", 13.0))
    window_trace = WindowTrace(times, probs, np.zeros(len(times), dtype=bool), actions, 60.0)
    classes = ("a", "b", "unknown")
    start = StreamConfig(smoothing=1, threshold=0.5, refractory_s=0.3)
    grid = {"threshold": (0.5, 0.7)}
    shared = tune([window_trace], classes, start, grid)
    assert shared.config.threshold == 0.5 and shared.report.overall.f1 == pytest.approx(6 / 7)
    own = tune([window_trace], classes, start, grid, class_values=(0.5, 0.7))
    assert own.config.class_thresholds == (("b", 0.7),)
    assert own.report.overall.f1 == 1.0 and own.report.false_per_minute == 0.0
    assert own.changes == (("class_thresholds", (("b", 0.7),), 1.0),)
    # The rejection class is never given a threshold of its own.
    assert all(label != "unknown" for label, _ in own.config.class_thresholds)


def test_tune_classes_searches_a_gestures_own_threshold_too(tmp_path: Path) -> None:
    # A start where "Detection" can never fire: only a search of its own threshold frees it.
    out = tmp_path / "tuned.json"
    args = ["evaluate", str(DRAPING_MODEL), "--streams", str(STREAM), "--tune", "--json", str(out)]
    own = ["--class-threshold", "Detection=2"]
    result = runner.invoke(app, [*args, *own, "--tune-classes"])
    assert result.exit_code == 0, result.output
    assert "settings tried (each gesture's own threshold too)" in result.output
    searched = json.loads(out.read_text())["searches"]["given"]["config"]["class_thresholds"]
    assert searched.get("Detection", 0.0) <= 1.0, searched
    kept = runner.invoke(app, [*args, *own])
    assert kept.exit_code == 0 and "own threshold too" not in kept.output
    assert json.loads(out.read_text())["searches"]["given"]["config"]["class_thresholds"] == {
        "Detection": 2.0
    }
    alone = runner.invoke(app, ["evaluate", str(DRAPING_MODEL), "--tune-classes"])
    assert alone.exit_code == 2 and "--tune-classes: give --tune" in alone.output
