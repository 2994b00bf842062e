"""Peer planners on the same draping problem (the ``[peers]`` extra): unified-planning with Fast
Downward (sequential, the task-level problem with the operator's effort as action costs) and
TAMER (temporal, makespan), each in a subprocess with a timeout (TAMER ignores its own).

The peers' plans are read back as hatp schedules: Fast Downward's sequence is decoded with its
modes (human and robot in parallel where precedence allows), TAMER's timed plan is taken as is;
both are costed with hatp's cost model, so the figures compare like with like.
"""

from __future__ import annotations

import importlib.util
import multiprocessing as mp
import tempfile
import time
from pathlib import Path
from typing import Any

from hatp.bench.common import markdown_table
from hatp.model.cell import Cell
from hatp.planning.dag import PlanDAG
from hatp.planning.export import _sym, task_level_pddl
from hatp.planning.objective import Objective, ObjectiveKind, cost_terms
from hatp.planning.plan import PlannedTask, decode
from hatp.planning.problem import Mode, SchedulingProblem
from hatp.planning.solvers.base import SolveOptions
from hatp.planning.solvers.registry import get_solver

PEERS = (
    ("fast-downward", False, "up_fast_downward"),
    ("fast-downward-opt", False, "up_fast_downward"),
    ("tamer", True, "up_tamer"),
)
"""(unified-planning engine, temporal?, the module that brings the engine)."""

NOT_INSTALLED = "not installed (pip install '.[peers]')"
"""The status of a peer whose engine is missing."""


def _worker(domain: str, problem: str, engine: str, temporal: bool, out: Any) -> None:
    from unified_planning.io import PDDLReader
    from unified_planning.shortcuts import OneshotPlanner, get_environment

    get_environment().credits_stream = None
    t0 = time.perf_counter()
    up = PDDLReader().parse_problem(domain, problem)
    with OneshotPlanner(name=engine) as planner:
        result = planner.solve(up)
    elapsed = time.perf_counter() - t0
    if result.plan is None:
        out.put({"status": str(result.status), "time_s": elapsed})
        return
    if temporal:
        steps = [(float(s), str(a.action.name), float(d)) for s, a, d in result.plan.timed_actions]
    else:
        steps = [(float(k), str(a.action.name), 0.0) for k, a in enumerate(result.plan.actions)]
    out.put({"status": str(result.status).split(".")[-1], "time_s": elapsed, "steps": steps})


def _run_peer(
    domain: Path, problem: Path, engine: str, temporal: bool, timeout: float
) -> dict[str, Any]:
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=_worker, args=(str(domain), str(problem), engine, temporal, queue))
    t0 = time.perf_counter()
    proc.start()
    proc.join(timeout)
    if proc.is_alive():
        proc.kill()
        proc.join()
        return {"status": "timeout", "time_s": time.perf_counter() - t0}
    if queue.empty():
        return {"status": f"crashed (exit {proc.exitcode})", "time_s": time.perf_counter() - t0}
    result: dict[str, Any] = queue.get()
    return result


def _schedule(
    problem: SchedulingProblem, steps: list[tuple[float, str, float]], temporal: bool
) -> list[PlannedTask]:
    by_action = {
        f"{_sym(t.name)}--{o.mode.value}": (k, o.mode)
        for k, t in enumerate(problem.tasks)
        for o in t.options
    }
    picked = [(start, by_action[name.lower()], dur) for start, name, dur in steps]
    if temporal:
        return [
            PlannedTask(problem.tasks[k].name, mode, start, start + dur)
            for start, (k, mode), dur in picked
        ]
    order = [k for _, (k, _), _ in sorted(picked)]
    modes: list[Mode] = [mode for _, (_, mode), _ in sorted(picked)]
    return decode(problem, order, modes)


def peers_benchmark(
    cell: Cell, quick: bool = False, timeout: float = 120.0
) -> tuple[dict[str, Any], str]:
    """Run the peers and hatp on the draping problem; returns JSON-ready data and markdown."""
    try:
        import unified_planning  # noqa: F401
    except ImportError:
        return {"skipped": f"unified-planning is {NOT_INSTALLED}"}, (
            "## Peers\n\nskipped: unified-planning is not installed (`pip install '.[peers]'`)\n"
        )
    problem = PlanDAG(cell).problem()
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for engine, temporal, module in PEERS:
            d, p = task_level_pddl(problem, temporal=temporal)
            dom, prob = Path(tmp) / f"d{temporal}.pddl", Path(tmp) / f"p{temporal}.pddl"
            dom.write_text(d)
            prob.write_text(p)
            res: dict[str, Any] = {"status": NOT_INSTALLED, "time_s": 0.0}
            # A missing engine would only show as the worker's crash (exit 1): name it instead.
            if importlib.util.find_spec(module) is not None:
                res = _run_peer(dom, prob, engine, temporal, 30.0 if quick else timeout)
            row: dict[str, Any] = {
                "planner": engine,
                "kind": "temporal" if temporal else "sequential",
                **res,
            }
            if "steps" in res:
                entries = _schedule(problem, res.pop("steps"), temporal)
                terms = cost_terms(problem, entries)
                row.update(
                    makespan_s=terms.makespan,
                    operator_effort=terms.human_effort + terms.joint_effort,
                    effort_eq1=terms.effort,
                )
                row.pop("steps", None)
            rows.append(row)
    for objective in (ObjectiveKind.LEXICOGRAPHIC, ObjectiveKind.MAKESPAN):
        t0 = time.perf_counter()
        plan = get_solver("auto").solve(problem, SolveOptions(Objective(objective), 10.0))
        elapsed = time.perf_counter() - t0
        assert plan.terms is not None
        rows.append(
            {
                "planner": f"hatp auto ({objective.value})",
                "kind": "two-lane schedule",
                "status": plan.status.value,
                "time_s": elapsed,
                "makespan_s": plan.terms.makespan,
                "operator_effort": plan.terms.human_effort + plan.terms.joint_effort,
                "effort_eq1": plan.terms.effort,
            }
        )
    md = "## Peers on the draping problem (task level, same DAG)\n\n" + markdown_table(
        [
            "planner",
            "kind",
            "status",
            "time (s)",
            "makespan (s)",
            "operator effort",
            "effort (Eq. 1)",
        ],
        [
            [
                r["planner"],
                r["kind"],
                r["status"],
                r["time_s"],
                r.get("makespan_s", "-"),
                r.get("operator_effort", "-"),
                r.get("effort_eq1", "-"),
            ]
            for r in rows
        ],
    )
    return {"tasks": len(problem.tasks), "rows": rows}, md + "\n"
