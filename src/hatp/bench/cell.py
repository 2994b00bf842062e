"""``hatp bench cell``: the central node on the simulated draping cell.

- Table III protocol in execution: 20 trials of 5 plies with operator commands at random times;
  first-plan time, mean replan time per trial, validity of every plan.
- Randomised trials with faults, rates up to 0.3 and up to 1.0 in turn: share reaching the goal,
  share ending in a safe stop (with the reasons), primitives dispatched with unmet preconditions,
  invalid plans, events lost from the journal and runs past their retry or replan budget (each
  must be 0).
- The HRC plan against the manual process (the same cell, the human does everything): process
  time and operator effort, as the DrapeBot evaluations report them.
"""

from __future__ import annotations

import random
import sqlite3
import statistics
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from hatp.bench.common import markdown_table, span, summarize
from hatp.bench.table3 import PAPER
from hatp.bench.variation import vary
from hatp.execution.commands import Scenario, random_scenario
from hatp.execution.events import EventKind
from hatp.execution.runner import RunConfig, run_cell
from hatp.execution.sim import Faults
from hatp.model.cell import Cell
from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.problem import Agent, Mode
from hatp.planning.solvers.registry import get_solver

_GESTURES = ("DrapeNext", "Inspection", "TakePicture", "Transport", "Detection")


def _random_commands(rng: random.Random, horizon: float, count: int) -> Scenario:
    return random_scenario(rng.randrange(2**31), _GESTURES, count, horizon)


def protocol(
    cell: Cell, solver: str, trials: int, progress: Callable[[], None] | None = None
) -> dict[str, Any]:
    """Table III in execution: commands at random times, every plan validated."""
    rows = []
    for trial in range(1, trials + 1):
        rng = random.Random(trial)
        varied = vary(cell, trial)
        config = RunConfig(
            get_solver(solver),
            Objective(ObjectiveKind.LEXICOGRAPHIC),
            seed=trial,
            faults=Faults(),
            scenario=_random_commands(rng, 600.0, 3),
        )
        result = run_cell(varied, config)
        ms = result.planning_ms
        rows.append(
            {
                "trial": trial,
                "first_plan_ms": ms[0] if ms else float("nan"),
                "replan_ms": statistics.mean(ms[1:]) if len(ms) > 1 else float("nan"),
                "replans": len(ms) - 1,
                "valid": result.invalid_plans == 0 and result.reached_goal,
                "commands": result.count(EventKind.COMMAND),
                "refused_requests": result.refused_requests,
            }
        )
        if progress:
            progress()
    firsts = [r["first_plan_ms"] for r in rows]
    replans = [r["replan_ms"] for r in rows if r["replans"]]
    return {
        "trials": rows,
        "summary": {
            "first_plan_ms": summarize(firsts).as_dict(1.0),
            "replan_ms": summarize(replans).as_dict(1.0) if replans else None,
            "valid": f"{sum(r['valid'] for r in rows)}/{len(rows)}",
        },
    }


_REGIMES = ("rates up to 0.3", "rates up to 1.0")
"""The two fault regimes, taking turns trial by trial: the cell as it usually fails, and faults
up to always (a grasp that never holds, a detection that never finds, an executor that never
answers), where only the retry and replan budgets end the run."""


def _trial_faults(rng: random.Random, high: bool) -> Faults:
    # Upper bounds of the grasp, detection, slow-human and timeout draws of each regime.
    grasp, detect, slow, timeout = (1.0, 1.0, 4.0, 1.0) if high else (0.3, 0.3, 1.5, 0.02)
    return Faults(
        grasp=rng.uniform(0, grasp),
        detect=rng.uniform(0, detect),
        human_slow=rng.uniform(1.0, slow),
        timeout=rng.uniform(0, timeout),
        spread=None,
    )


def _reason_kind(reason: str) -> str:
    """A safe stop's reason without the task it names (what the table groups by)."""
    for kind in ("retry budget", "replan budget"):
        if kind in reason:
            return f"{kind} used up"
    return reason.split(":")[0]


def faults_trials(
    cell: Cell, solver: str, trials: int, progress: Callable[[], None] | None = None
) -> dict[str, Any]:
    """Randomised faults and commands, the two regimes of ``_REGIMES`` in turn; every run
    journaled to SQLite and read back, and checked to end within its budgets."""
    unmet = lost = invalid = past_budget = unexplained = 0
    max_replans = 0
    reasons: Counter[str] = Counter()
    regimes = {r: {"trials": 0, "reached_goal": 0, "safe_stop": 0} for r in _REGIMES}
    makespans = []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for trial in range(trials):
            rng = random.Random(10_000 + trial)
            regime = _REGIMES[trial % 2]
            path = Path(tmp) / f"trial{trial}.sqlite"
            config = RunConfig(
                get_solver(solver),
                Objective(ObjectiveKind.LEXICOGRAPHIC),
                time_limit=1.0,
                seed=trial,
                faults=_trial_faults(rng, high=trial % 2 == 1),
                scenario=_random_commands(rng, 700.0, rng.randint(0, 3)),
                journal=path,
            )
            result = run_cell(cell, config)
            db = sqlite3.connect(path)
            stored = db.execute("SELECT COUNT(*) FROM events").fetchone()[0]
            db.close()
            path.unlink()
            lost += len(result.events) - int(stored)
            unmet += result.unmet_dispatches
            invalid += result.invalid_plans
            max_replans = max(max_replans, result.replans)
            failures = Counter(e.task for e in result.events if e.kind is EventKind.TASK_FAILED)
            if result.replans > config.max_replans or any(
                n > config.max_retries + 1 for n in failures.values()
            ):
                past_budget += 1
            last = result.events[-1].kind if result.events else None
            regimes[regime]["trials"] += 1
            if result.reached_goal and last is EventKind.GOAL:
                regimes[regime]["reached_goal"] += 1
                makespans.append(result.makespan)
            elif last is EventKind.SAFE_STOP and result.reason:
                regimes[regime]["safe_stop"] += 1
                reasons[_reason_kind(result.reason)] += 1
            else:
                unexplained += 1
            if progress:
                progress()
    goal = sum(r["reached_goal"] for r in regimes.values())
    safe = sum(r["safe_stop"] for r in regimes.values())
    return {
        "trials": trials,
        "wall_s": time.perf_counter() - t0,
        "reached_goal": goal / trials,
        "safe_stop": safe / trials,
        "goal_or_safe_stop_with_reason": (goal + safe) / trials,
        "ended_otherwise": unexplained,
        "safe_stop_reasons": dict(reasons),
        "regimes": regimes,
        "unmet_precondition_dispatches": unmet,
        "invalid_plans": invalid,
        "journal_events_lost": lost,
        "runs_past_budget": past_budget,
        "max_replans": max_replans,
        "makespan_s": summarize(makespans).as_dict(1.0) if makespans else None,
    }


def manual_comparison(cell: Cell, solver: str, runs: int) -> dict[str, Any]:
    """HRC plan against the manual process (every task by the human), same seeds."""
    manual_tasks = {
        n: replace(t, costs={Mode.HUMAN: t.costs[Mode.HUMAN]})
        for n, t in cell.tasks.items()
        if Mode.HUMAN in t.costs
    }
    if len(manual_tasks) != len(cell.tasks):
        raise ValueError("some task cannot be done by the human alone: no manual process")
    manual = replace(cell, tasks=manual_tasks, _cache={})
    out: dict[str, Any] = {}
    for label, c in (("hrc", cell), ("manual", manual)):
        spans, efforts, times = [], [], []
        for seed in range(runs):
            result = run_cell(c, RunConfig(get_solver(solver), seed=seed, faults=Faults()))
            spans.append(result.makespan)
            efforts.append(result.human_effort)
            lane = [e for e in result.executed.tasks if Agent.HUMAN in e.mode.agents]
            times.append(sum(e.duration for e in lane))
        out[label] = {
            "process_time_s": statistics.mean(spans),
            "human_effort": statistics.mean(efforts),
            "human_busy_s": statistics.mean(times),
        }
    out["ratio"] = {
        k: out["hrc"][k] / out["manual"][k]
        for k in ("process_time_s", "human_effort", "human_busy_s")
    }
    return out


def cell_benchmark(
    cell: Cell,
    solver: str = "auto",
    trials: int = 20,
    fault_trials: int = 1000,
    manual_runs: int = 10,
    progress: Callable[[str, int], Callable[[], None]] | None = None,
) -> tuple[dict[str, Any], str]:
    """All three experiments; returns JSON-ready data and markdown."""
    tick = (lambda name, n: progress(name, n)) if progress else (lambda name, n: None)
    proto = protocol(cell, solver, trials, tick("Table III protocol", trials))
    faults = faults_trials(cell, solver, fault_trials, tick("fault trials", fault_trials))
    manual = manual_comparison(cell, solver, manual_runs)
    data = {"solver": solver, "protocol": proto, "faults": faults, "manual": manual, "paper": PAPER}
    s = proto["summary"]
    md = ["## Table III protocol in execution (commands at random times)", ""]
    md.append(
        markdown_table(
            ["", "first plan (ms)", "replan (ms)", "valid"],
            [
                ["paper", PAPER["first_plan_ms"], PAPER["replan_ms"], PAPER["valid"]],
                [
                    "hatp median [min, max]",
                    span(s["first_plan_ms"]),
                    span(s["replan_ms"]),
                    s["valid"],
                ],
            ],
        )
    )
    md += ["", f"## {faults['trials']} randomised trials with faults", ""]
    md.append(
        "Two regimes in turn: fault rates up to 0.3 (the cell as it usually fails) and up to "
        "1.0 (faults that always happen: only the retry and replan budgets end the run). "
        f"Fault trials took {faults['wall_s']:.0f} s."
    )
    md.append("")
    md.append(
        markdown_table(
            ["regime", "trials", "reached goal", "safe stop with a reason"],
            [
                [
                    name,
                    r["trials"],
                    f"{r['reached_goal'] / max(1, r['trials']):.1%}",
                    f"{r['safe_stop'] / max(1, r['trials']):.1%}",
                ]
                for name, r in faults["regimes"].items()
            ],
        )
    )
    md.append("")
    md.append(
        markdown_table(
            [
                "goal or safe stop with a reason",
                "safe-stop reasons",
                "unmet-precondition dispatches",
                "invalid plans",
                "journal events lost",
                "runs past the budget",
                "most replans in a run",
            ],
            [
                [
                    f"{faults['goal_or_safe_stop_with_reason']:.1%}",
                    "; ".join(f"{k} ({v})" for k, v in faults["safe_stop_reasons"].items()) or "-",
                    faults["unmet_precondition_dispatches"],
                    faults["invalid_plans"],
                    faults["journal_events_lost"],
                    faults["runs_past_budget"],
                    faults["max_replans"],
                ]
            ],
        )
    )
    md += ["", "## HRC against the manual process (same cell, human does everything)", ""]
    md.append(
        markdown_table(
            ["", "process time (s)", "operator effort", "operator busy (s)"],
            [
                [
                    "manual",
                    manual["manual"]["process_time_s"],
                    manual["manual"]["human_effort"],
                    manual["manual"]["human_busy_s"],
                ],
                [
                    "hatp HRC",
                    manual["hrc"]["process_time_s"],
                    manual["hrc"]["human_effort"],
                    manual["hrc"]["human_busy_s"],
                ],
                [
                    "ratio",
                    manual["ratio"]["process_time_s"],
                    manual["ratio"]["human_effort"],
                    manual["ratio"]["human_busy_s"],
                ],
            ],
        )
    )
    return data, "\n".join(md) + "\n"
