"""Export a cell to PDDL so that other planners and validators work on the same problem: the
primitive-level problem (the cell's own domain plus a problem file), and the task-level
scheduling problem (classical with action costs, or temporal with durative actions)."""

from __future__ import annotations

from hatp.model.cell import Cell
from hatp.model.conditions import And, Cond, Const, Lit, Or
from hatp.planning.problem import SchedulingProblem


def _cond(c: Cond) -> str:
    if isinstance(c, Lit):
        atom = f"({' '.join(c.atom)})"
        return atom if c.positive else f"(not {atom})"
    if isinstance(c, And):
        return "(and " + " ".join(_cond(p) for p in c.parts) + ")"
    if isinstance(c, Or):
        return "(or " + " ".join(_cond(p) for p in c.parts) + ")"
    assert isinstance(c, Const)
    return "(and)" if c.value else "(or)"


def problem_pddl(cell: Cell) -> str:
    """The PDDL problem of a cell: its process objects, initial state and goal."""
    objects = [o for o in cell.process.objects]
    by_type: dict[str, list[str]] = {}
    for o in objects:
        by_type.setdefault(cell.objects[o], []).append(o)
    obj = "\n    ".join(f"{' '.join(names)} - {t}" for t, names in sorted(by_type.items()))
    init = "\n    ".join(f"({' '.join(a)})" for a in sorted(cell.init.atoms))
    return (
        f"(define (problem {cell.name})\n"
        f"  (:domain {cell.domain.name})\n"
        f"  (:objects\n    {obj})\n"
        f"  (:init\n    {init})\n"
        f"  (:goal {_cond(cell.goal)}))\n"
    )


def _sym(name: str) -> str:
    """A PDDL-safe symbol for a task name: ``transport(ply1)`` -> ``transport_ply1``."""
    out = "".join(ch if ch.isalnum() or ch == "-" else "_" for ch in name)
    while "__" in out:
        out = out.replace("__", "_")
    return out.strip("_").lower()


def task_level_pddl(problem: SchedulingProblem, *, temporal: bool) -> tuple[str, str]:
    """The scheduling problem as PDDL at the task level: one action per task and mode.

    ``temporal=True`` gives durative actions that hold their agents (``free-human``,
    ``free-robot``: one ``free-<agent>`` per agent of the problem's crew) for the task's
    duration, so a temporal planner minimises the makespan with the agents in parallel.
    ``temporal=False`` gives classical actions with ``:action-costs`` equal to the operators'
    effort (a team with a human in it; robot-only work costs 0), for a sequential planner. An
    action is named ``<task>--<mode>`` (``transport_ply1--both``, ``transport_ply1--operator_ur10``
    for the team ``operator+ur10``).

    Returns:
        ``(domain, problem)`` texts.
    """
    names = [_sym(t.name) for t in problem.tasks]
    free = [f"(free-{a.value})" for a in problem.crew]
    preds = list(free)
    preds += [f"(pending-{n})" for n in names] + [f"(done-{n})" for n in names]
    actions = []
    for k, task in enumerate(problem.tasks):
        n = names[k]
        before = [f"(done-{names[p]})" for p in problem.predecessors[k]]
        for opt in task.options:
            agents = [f"(free-{a.value})" for a in opt.mode.agents]
            act = f"{n}--{_sym(opt.mode.value)}"
            if temporal:
                cond = " ".join(
                    [f"(at start (pending-{n}))"]
                    + [f"(at start {a})" for a in agents]
                    + [f"(at start {b})" for b in before]
                )
                eff = " ".join(
                    [f"(at start (not (pending-{n})))"]
                    + [f"(at start (not {a}))" for a in agents]
                    + [f"(at end {a})" for a in agents]
                    + [f"(at end (done-{n}))"]
                )
                actions.append(
                    f"  (:durative-action {act}\n    :parameters ()\n"
                    f"    :duration (= ?duration {max(opt.duration, 0.001):g})\n"
                    f"    :condition (and {cond})\n    :effect (and {eff}))"
                )
            else:
                cost = max(0.0, opt.effort) if problem.crew.human(opt.mode) else 0.0
                pre = " ".join([f"(pending-{n})", *before])
                actions.append(
                    f"  (:action {act}\n    :parameters ()\n    :precondition (and {pre})\n"
                    f"    :effect (and (not (pending-{n})) (done-{n}) "
                    f"(increase (total-cost) {round(cost * 1000)})))"
                )
    reqs = ":strips :durative-actions" if temporal else ":strips :action-costs"
    funcs = "" if temporal else "  (:functions (total-cost) - number)\n"
    domain = (
        f"(define (domain {_sym(problem.name)}-tasks)\n  (:requirements {reqs})\n"
        f"  (:predicates {' '.join(preds)})\n{funcs}" + "\n".join(actions) + ")\n"
    )
    init = free + [f"(pending-{n})" for n in names]
    if not temporal:
        init.append("(= (total-cost) 0)")
    goal = " ".join(f"(done-{n})" for n in names)
    metric = "" if temporal else "  (:metric minimize (total-cost))\n"
    prob = (
        f"(define (problem {_sym(problem.name)}-tasks-p)\n  (:domain {_sym(problem.name)}-tasks)\n"
        f"  (:init {' '.join(init)})\n  (:goal (and {goal}))\n{metric})\n"
    )
    return domain, prob
