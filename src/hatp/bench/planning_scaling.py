"""Planning benchmarks: solver scaling, HRC line-balancing instances, Otto's 1000-task graphs.

Each function returns ``(data, markdown)``: a JSON-ready dict and a report, to be written with
:func:`hatp.bench.common.write_results`. ``quick=True`` runs a few small instances with small
budgets (a smoke test); the defaults are the full runs. Times are wall-clock milliseconds: the
median over repeated runs with min and max for the scaling runs (one run when a solve takes over
a second), and over instances for the data sets. Every plan is checked by
:func:`plan_problems` (each task once, durations, release and ready times, precedence, one task
at a time per agent) and counted as valid only when it passes within the budget.
"""

from __future__ import annotations

import itertools
import statistics
import tempfile
import time
from collections.abc import Iterable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from rich.progress import Progress, TaskID

from hatp.bench.common import markdown_table, summarize
from hatp.bench.instances import (
    derive_hrc_alb,
    draping_instance,
    hrc_alb_base_ids,
    hrc_alb_files,
    layered_instance,
    load_hrc_alb,
    load_otto,
    otto_files,
    shared_dir,
)
from hatp.planning.objective import Objective, ObjectiveKind
from hatp.planning.plan import Plan, ProofStatus
from hatp.planning.problem import SchedulingProblem
from hatp.planning.solvers.base import SolveOptions
from hatp.planning.solvers.registry import get_solver

SOLVERS = ("greedy", "exact", "cpsat", "auto")
"""The solvers compared (enumerate has its own series)."""

_EPS = 1e-6


def plan_problems(problem: SchedulingProblem, plan: Plan) -> list[str]:
    """What is wrong with ``plan`` as a schedule of ``problem`` (empty: valid)."""
    issues: list[str] = []
    names = sorted(t.task for t in plan.tasks)
    if names != sorted(t.name for t in problem.tasks):
        return ["the plan does not list every task exactly once"]
    entry = {t.task: t for t in plan.tasks}
    for k, node in enumerate(problem.tasks):
        e = entry[node.name]
        if e.mode not in node.modes:
            issues.append(f"{node.name}: mode {e.mode.value} not allowed")
            continue
        if abs(e.duration - node.option(e.mode).duration) > _EPS:
            issues.append(f"{node.name}: wrong duration")
        earliest = max([node.release, *(problem.ready_time(a) for a in e.mode.agents)])
        if e.start < earliest - _EPS:
            issues.append(f"{node.name}: starts before its release or its agents are ready")
        for p in problem.predecessors[k]:
            if entry[problem.tasks[p].name].end > e.start + _EPS:
                issues.append(f"{node.name}: starts before {problem.tasks[p].name} ends")
    for agent in ("human", "robot"):
        lane = [t for t in plan.tasks if agent in (a.value for a in t.agents)]
        for a, b in itertools.pairwise(lane):
            if a.end > b.start + _EPS:
                issues.append(f"{agent} does {a.task} and {b.task} at once")
    return issues


def _run(
    problem: SchedulingProblem,
    solver: str,
    options: SolveOptions,
    runs: int = 1,
) -> dict[str, Any]:
    """Solve ``runs`` times (once when a solve takes over a second); the last plan's figures."""
    samples: list[float] = []
    plan: Plan | None = None
    for _ in range(max(1, runs)):
        t0 = time.perf_counter()
        plan = get_solver(solver).solve(problem, options)
        samples.append(time.perf_counter() - t0)
        if samples[-1] > 1.0:
            break
    assert plan is not None and plan.terms is not None
    timing = summarize(samples)
    valid = not plan_problems(problem, plan)
    return {
        "solver": solver,
        "status": plan.status.value,
        "cost": plan.cost,
        "bound": plan.bound,
        "gap": plan.gap,
        "makespan": plan.terms.makespan,
        "effort": plan.terms.effort,
        "human_time": plan.terms.human_time,
        "time_ms": timing.as_dict(),
        "valid": valid,
        "within_budget": timing.maximum <= options.time_limit * 1.1 + 0.05,
        "info": {k: v for k, v in plan.info.items() if isinstance(v, int | float | str | bool)},
    }


class _Ticker:
    """Advances one rich progress bar (or nothing)."""

    def __init__(self, progress: Progress | None, label: str, total: int) -> None:
        self.progress = progress
        self.task: TaskID | None = (
            progress.add_task(label, total=total) if progress is not None else None
        )

    def step(self, what: str) -> None:
        if self.progress is not None and self.task is not None:
            self.progress.update(self.task, advance=1, description=what)


def _ms(run: dict[str, Any]) -> str:
    t = run["time_ms"]
    return f"{t['median']:.3g} ({t['min']:.3g}-{t['max']:.3g})"


def _gap(run: dict[str, Any]) -> str:
    return "-" if run["gap"] is None else f"{100 * run['gap']:.2f}%"


# --- scaling ------------------------------------------------------------------------------------


def scaling_benchmark(
    quick: bool = False,
    progress: Progress | None = None,
    time_limit: float | None = None,
    enumerate_limit: float | None = None,
    runs: int | None = None,
    threads: int | None = None,
) -> tuple[dict[str, Any], str]:
    """Solver time, proof status and gap against instance size.

    Instances: draping cells of 2 to 100 plies (5 tasks per ply, see
    :func:`~hatp.bench.instances.draping_instance`) and random layered DAGs up to 500 tasks, for
    the effort and makespan objectives. A separate series runs enumerate (the paper's method) on
    growing layered DAGs and the draping cell until it no longer finishes within
    ``enumerate_limit``, with exact on the same instance in the same run.

    Args:
        quick: Small sizes and budgets.
        progress: A rich progress display to report to.
        time_limit: Budget per solve (default 5 s, quick 1 s).
        enumerate_limit: Budget per enumerate run (default 60 s, quick 5 s).
        runs: Repetitions per measurement (default 5, quick 1).
        threads: Solver worker threads (None: each solver's default).
    """
    budget = time_limit if time_limit is not None else (1.0 if quick else 5.0)
    enum_budget = enumerate_limit if enumerate_limit is not None else (5.0 if quick else 60.0)
    repeats = runs if runs is not None else (1 if quick else 5)
    plies = [2, 3] if quick else [2, 3, 4, 5, 10, 20, 50, 100]
    layered = [20, 40] if quick else [10, 20, 50, 100, 200, 500]
    objectives = [Objective(ObjectiveKind.EFFORT), Objective(ObjectiveKind.MAKESPAN)]
    instances = [("draping", p, draping_instance(p)) for p in plies]
    instances += [("layered", n, layered_instance(n, width=5, seed=n)) for n in layered]
    ticker = _Ticker(progress, "planning scaling", len(instances) * len(objectives) * len(SOLVERS))
    rows: list[dict[str, Any]] = []
    for family, size, problem in instances:
        for objective in objectives:
            options = SolveOptions(objective=objective, time_limit=budget, threads=threads)
            for solver in SOLVERS:
                ticker.step(f"{family} {size} {objective.kind.value} {solver}")
                run = _run(problem, solver, options, repeats)
                rows.append(
                    {
                        "family": family,
                        "size": size,
                        "tasks": len(problem),
                        "objective": objective.kind.value,
                        **run,
                    }
                )
    enum_rows = _enumerate_series(quick, enum_budget, repeats, progress)
    data = {
        "config": {
            "time_limit_s": budget,
            "enumerate_limit_s": enum_budget,
            "runs": repeats,
            "quick": quick,
            "threads": threads,
        },
        "runs": rows,
        "enumerate": enum_rows,
    }
    return data, scaling_markdown(data)


def scaling_markdown(data: dict[str, Any]) -> str:
    """The report of :func:`scaling_benchmark`'s data."""
    budget = data["config"]["time_limit_s"]
    enum_budget = data["config"]["enumerate_limit_s"]
    repeats = data["config"]["runs"]
    rows, enum_rows = data["runs"], data["enumerate"]
    md = [
        "# Planning: solver scaling",
        "",
        f"Budget {budget:g} s per solve; time in ms, median (min-max) of up to {repeats} runs.",
        "",
    ]
    if "rerun" in data["config"]:
        md += [f"Rerun: {data['config']['rerun']}.", ""]
    md.append(
        markdown_table(
            ["instance", "tasks", "objective", "solver", "status", "time ms", "cost", "gap"],
            [
                [
                    f"{r['family']}-{r['size']}",
                    r["tasks"],
                    r["objective"],
                    r["solver"],
                    r["status"],
                    _ms(r),
                    r["cost"],
                    _gap(r),
                ]
                for r in rows
            ],
        )
    )
    md += ["", f"## enumerate (the paper's method) against exact, budget {enum_budget:g} s", ""]
    md.append(
        markdown_table(
            [
                "instance",
                "tasks",
                "objective",
                "enumerate ms",
                "complete",
                "exact ms",
                "ratio",
                "same cost",
            ],
            [
                [
                    r["instance"],
                    r["tasks"],
                    r["objective"],
                    _ms(r["enumerate"]),
                    r["enumerate"]["status"] == "optimal",
                    _ms(r["exact"]),
                    f"{r['ratio']:.3g}",
                    r["same_cost"],
                ]
                for r in enum_rows
            ],
        )
    )
    return "\n".join(md)


def _enumerate_series(
    quick: bool, budget: float, repeats: int, progress: Progress | None
) -> list[dict[str, Any]]:
    """Enumerate and exact on growing instances until enumerate stops finishing."""
    layered_sizes = [4, 5, 6] if quick else list(range(4, 16))
    series: list[tuple[str, list[SchedulingProblem]]] = [
        ("layered", [layered_instance(n, width=3, seed=n) for n in layered_sizes]),
        ("draping", [draping_instance(p) for p in ([1] if quick else [1, 2, 3])]),
    ]
    objectives = [Objective(ObjectiveKind.EFFORT), Objective(ObjectiveKind.MAKESPAN)]
    ticker = _Ticker(progress, "enumerate vs exact", sum(len(s) for _, s in series) * 2)
    out: list[dict[str, Any]] = []
    for objective in objectives:
        for _, problems in series:
            for problem in problems:
                ticker.step(f"enumerate {problem.name} {objective.kind.value}")
                options = SolveOptions(
                    objective=objective, time_limit=budget, max_tasks=len(problem)
                )
                enum = _run(problem, "enumerate", options, repeats)
                exact = _run(problem, "exact", replace(options, time_limit=budget), repeats)
                finished = enum["status"] == ProofStatus.OPTIMAL.value
                out.append(
                    {
                        "instance": problem.name,
                        "tasks": len(problem),
                        "objective": objective.kind.value,
                        "enumerate": enum,
                        "exact": exact,
                        "ratio": exact["time_ms"]["median"] / max(enum["time_ms"]["median"], 1e-9),
                        "same_cost": finished and abs(enum["cost"] - exact["cost"]) <= _EPS,
                    }
                )
                if not finished:
                    break  # larger instances of the series will not finish either
    return out


# --- HRC line balancing ---------------------------------------------------------------------------


_DEFAULT_TASK_SETS = {50: 10, 100: 20}
"""Task sets per size by default (all of the other sizes)."""


def hrc_alb_benchmark(
    quick: bool = False,
    progress: Progress | None = None,
    root: Path | str | None = None,
    sizes: Sequence[int] = (20, 50),
    max_instances: int | None = None,
    time_limits: dict[int, float] | None = None,
    solvers: Sequence[str] = SOLVERS,
    threads: int | None = None,
) -> tuple[dict[str, Any], str]:
    """The HRC line-balancing instances as one-human-one-robot cells.

    For each size, each distinct task set (see :func:`~hatp.bench.instances.hrc_alb_files`) is
    planned for the makespan and the lexicographic (effort, then makespan) objective; effort is
    the human's busy time (:mod:`hatp.bench.instances`). Reported per size, objective and solver:
    the share proven optimal within the budget, time, mean makespan and human effort, and the
    mean gap of the plans not proven.

    Args:
        quick: Two n=20 instances with a 0.5 s budget.
        progress: A rich progress display to report to.
        root: The shared benchmark folder (:func:`~hatp.bench.instances.shared_dir`).
        sizes: Instance sizes (20, 50, 100).
        max_instances: At most this many task sets per size (default all 100 for n=20 and the
            first 10 of n=50 and 20 of n=100, whose 10 s budgets add up; quick 2).
        time_limits: Budget per solve by size (default 1 s for n=20, 10 s for n=50 and 100).
        solvers: The solvers to run.
        threads: Solver worker threads (None: each solver's default).

    Without the data folder the result only says it was skipped and why.
    """
    folder = shared_dir(root) / "hrc_alb" / "instances"
    if not folder.is_dir():
        return _skipped("HRC line-balancing instances", f"data not found at {folder}")
    if quick:
        sizes, max_instances = (20,), 2
    limits = {20: 1.0, 50: 10.0, 100: 10.0} | (time_limits or {})
    if quick:
        limits = dict.fromkeys(limits, 0.5)
    cap = {n: max_instances or _DEFAULT_TASK_SETS.get(n) for n in sizes}
    files = {n: hrc_alb_files(n, root)[: cap[n]] for n in sizes}
    with tempfile.TemporaryDirectory(prefix="hatp-hrc-alb-") as tmp:
        # a size whose published files are not here is derived from its Otto graphs when they
        # are (said so in the report), else said "not run", never left out in silence
        derived = {n: _derived_hrc_alb(n, root, Path(tmp), cap[n]) for n in sizes if not files[n]}
        files |= {n: f for n, f in derived.items() if f}
        missing = [n for n, f in files.items() if not f]
        data, md = _hrc_alb_runs(files, limits, solvers, threads, progress)
    data["config"] = {
        "sizes": list(sizes),
        "time_limits_s": limits,
        "quick": quick,
        "max_instances": max_instances,
        "threads": threads,
        "missing_sizes": missing,
        "derived_sizes": [n for n, f in derived.items() if f],
    }
    head = [
        "# Planning: HRC line-balancing instances (one human + one robot)",
        "",
        "Effort = the human's busy seconds (human time in human mode, collaborative time in "
        "joint mode, 0 for the robot).",
        "",
    ]
    if missing:
        head += [
            "No instances of size "
            + ", ".join(f"n={n}" for n in missing)
            + f" in {folder}: not run.",
            "",
        ]
    for n, f in derived.items():
        if f:
            head += [
                f"n={n}: the published files are not in {folder}, so {len(f)} task sets were "
                f"derived from the Otto n={n} graphs of the published base ids with the "
                "published rules, their robot and collaborative task sets drawn with seed 0 "
                "(`hatp.bench.instances.derive_hrc_alb`): instances of the same kind, not the "
                "published ones.",
                "",
            ]
    return data, "\n".join(head + md)


def _derived_hrc_alb(n: int, root: Path | str | None, out: Path, cap: int | None) -> list[Path]:
    """Derived task sets of size ``n`` (both RF values of each base graph in id order, so the
    first ``cap`` are as many task sets as the published files' order gives), or none when the
    base ids or the Otto graphs are not there."""
    graphs = {p.stem: p for p in otto_files(n, root)}
    out_files: list[Path] = []
    for base in hrc_alb_base_ids(n, root):
        graph = graphs.get(f"instance_n={n}_{base}")
        if graph is None:
            return []
        out_files += derive_hrc_alb(graph, out)
        if cap is not None and len(out_files) >= cap:
            break
    return out_files[:cap]


def _hrc_alb_runs(
    files: dict[int, list[Path]],
    limits: dict[int, float],
    solvers: Sequence[str],
    threads: int | None,
    progress: Progress | None,
) -> tuple[dict[str, Any], list[str]]:
    """Plan every file for both objectives with every solver: the data (summary, runs) and the
    report's table."""
    objectives = [Objective(ObjectiveKind.MAKESPAN), Objective(ObjectiveKind.LEXICOGRAPHIC)]
    total = sum(len(f) for f in files.values()) * len(objectives) * len(solvers)
    ticker = _Ticker(progress, "HRC line balancing", total)
    runs: list[dict[str, Any]] = []
    for n, paths in files.items():
        for path in paths:
            problem = load_hrc_alb(path)
            for objective in objectives:
                options = SolveOptions(objective=objective, time_limit=limits[n], threads=threads)
                for solver in solvers:
                    ticker.step(f"{path.stem} {objective.kind.value} {solver}")
                    runs.append(
                        {
                            "instance": path.stem,
                            "n": n,
                            "objective": objective.kind.value,
                            **_run(problem, solver, options),
                        }
                    )
    summary = _summarise(runs, ("n", "objective", "solver"))
    for row in summary:
        row["time_limit_s"] = limits[row["n"]]
    md = [
        markdown_table(
            [
                "n",
                "objective",
                "solver",
                "budget s",
                "instances",
                "proven",
                "time ms median (min-max)",
                "mean makespan",
                "mean effort",
                "mean gap (not proven)",
                "valid",
            ],
            [
                [
                    r["n"],
                    r["objective"],
                    r["solver"],
                    r["time_limit_s"],
                    r["instances"],
                    f"{100 * r['proven_share']:.0f}%",
                    _ms(r),
                    r["mean_makespan"],
                    r["mean_effort"],
                    "-"
                    if r["mean_gap_unproven"] is None
                    else f"{100 * r['mean_gap_unproven']:.2f}%",
                    f"{r['valid']}/{r['instances']}",
                ]
                for r in summary
            ],
        )
    ]
    return {"summary": summary, "runs": runs}, md


def _skipped(title: str, reason: str) -> tuple[dict[str, Any], str]:
    """The result of a benchmark whose data is missing."""
    return {"skipped": reason}, f"# Planning: {title}\n\nSkipped: {reason}."


def _summarise(runs: Iterable[dict[str, Any]], keys: Sequence[str]) -> list[dict[str, Any]]:
    """Per group of ``keys``: counts, proven share, time over instances, means, gaps."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in runs:
        groups.setdefault(tuple(r[k] for k in keys), []).append(r)
    out = []
    for key, rs in groups.items():
        proven = [r for r in rs if r["status"] == ProofStatus.OPTIMAL.value]
        gaps = [r["gap"] for r in rs if r not in proven and r["gap"] is not None]
        out.append(
            {
                **dict(zip(keys, key, strict=True)),
                "instances": len(rs),
                "proven": len(proven),
                "proven_share": len(proven) / len(rs),
                "time_ms": summarize([r["time_ms"]["median"] / 1e3 for r in rs]).as_dict(),
                "mean_makespan": statistics.fmean(r["makespan"] for r in rs),
                "mean_effort": statistics.fmean(r["effort"] for r in rs),
                "mean_gap_unproven": statistics.fmean(gaps) if gaps else None,
                "valid": sum(r["valid"] and r["within_budget"] for r in rs),
            }
        )
    return out


# --- Otto 1000-task graphs ----------------------------------------------------------------------


def otto_benchmark(
    quick: bool = False,
    progress: Progress | None = None,
    root: Path | str | None = None,
    n: int = 1000,
    max_instances: int | None = None,
    time_limit: float | None = None,
    solvers: Sequence[str] = ("greedy", "auto"),
    threads: int | None = None,
) -> tuple[dict[str, Any], str]:
    """Otto et al. (2013) graphs: a valid plan within the budget at 1000 tasks.

    Every task may be done by the human, by the robot in twice the time or jointly in 0.7 of it
    (:func:`~hatp.bench.instances.load_otto`); the objective is the makespan.

    Args:
        quick: One instance, 2 s budget.
        progress: A rich progress display to report to.
        root: The shared benchmark folder.
        n: Graph size (20, 50, 100, 1000).
        max_instances: At most this many graphs (default 10; quick 1).
        time_limit: Budget per solve (default 10 s; quick 2 s).
        solvers: The solvers to run.
        threads: Solver worker threads (None: each solver's default).

    Without the data folder the result only says it was skipped and why.
    """
    paths = otto_files(n, root)
    if not paths:
        return _skipped(
            f"Otto et al. (2013) graphs, n={n}", f"data not found under {shared_dir(root)}"
        )
    count = 1 if quick else (max_instances if max_instances is not None else 10)
    budget = time_limit if time_limit is not None else (2.0 if quick else 10.0)
    objective = Objective(ObjectiveKind.MAKESPAN)
    ticker = _Ticker(progress, f"Otto n={n}", count * len(solvers))
    runs: list[dict[str, Any]] = []
    for path in paths[:count]:
        problem = load_otto(path)
        for solver in solvers:
            ticker.step(f"{path.stem} {solver}")
            t0 = time.perf_counter()
            options = SolveOptions(objective=objective, time_limit=budget, threads=threads)
            run = _run(problem, solver, options)
            run["load_and_solve_s"] = time.perf_counter() - t0
            runs.append(
                {
                    "instance": path.stem,
                    "tasks": len(problem),
                    "arcs": len(problem.precedence),
                    **run,
                }
            )
    summary = _summarise(({**r, "n": n} for r in runs), ("n", "solver"))
    data = {
        "config": {
            "n": n,
            "time_limit_s": budget,
            "instances": count,
            "quick": quick,
            "threads": threads,
        },
        "summary": summary,
        "runs": runs,
    }
    md = [f"# Planning: Otto et al. (2013) graphs, n={n}, makespan, budget {budget:g} s", ""]
    md.append(
        markdown_table(
            [
                "solver",
                "instances",
                "valid within budget",
                "time ms median (min-max)",
                "mean makespan",
                "proven",
            ],
            [
                [
                    r["solver"],
                    r["instances"],
                    f"{r['valid']}/{r['instances']}",
                    _ms(r),
                    r["mean_makespan"],
                    r["proven"],
                ]
                for r in summary
            ],
        )
    )
    return data, "\n".join(md)
