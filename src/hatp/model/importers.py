"""Cells from task tables: scheduling-only cells (no PDDL) written from CSV files.

A scheduling-only cell is one ``process.yaml`` whose tasks carry their own agents, durations and
efforts, with precedence and optional transitions (see :mod:`hatp.model.cell`). Two sources:

* the HRC line-balancing CSV of Weckenborg et al. / Sikora and Weckenborg
  (``../shared/benchmarks/hrc_alb``), read by :func:`hatp.bench.instances.load_hrc_alb`: human,
  robot and collaboration times become the modes human, robot and both, with the benchmark's
  effort convention (the human's busy seconds);
* a generic CSV (:func:`read_task_csv`), documented there.

A task id made only of digits (``17``) is written ``t17``: task names start with a letter.
"""

from __future__ import annotations

import csv
import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from hatp.common import Agent, Mode
from hatp.errors import Issue, ModelError
from hatp.model.actions import Cost, quantity
from hatp.model.refs import parse_ref

if TYPE_CHECKING:
    from hatp.planning.problem import SchedulingProblem


@dataclass(frozen=True)
class TaskRow:
    """One task of a table: its allowed modes with their costs, and its predecessors.

    Attributes:
        name: Task name, as the cell will call it.
        costs: Mode -> duration and effort, in the order written.
        predecessors: Names of the tasks that must end before it starts.
    """

    name: str
    costs: Mapping[Mode, Cost]
    predecessors: tuple[str, ...] = ()


@dataclass(frozen=True)
class TaskTable:
    """The tasks of a scheduling-only cell, with its name and transitions.

    Attributes:
        name: Process name.
        tasks: The tasks, in order.
        transitions: ``(agent, from task or None for the start, to task) -> effort``.
        description: Where it came from (written at the top of ``process.yaml``).
    """

    name: str
    tasks: tuple[TaskRow, ...]
    transitions: Mapping[tuple[Agent, str | None, str], float] = field(default_factory=dict)
    description: str = ""


def task_id(raw: str) -> str:
    """A table's task id as a task name: ``17`` -> ``t17``; others unchanged."""
    raw = raw.strip()
    return f"t{raw}" if raw.isdigit() else raw


def _number(value: float) -> str:
    """``value`` as YAML reads it back exactly (YAML 1.1 reads ``1e-05`` as text)."""
    if value.is_integer():
        return str(int(value))
    text = repr(value)
    return text if "e" not in text else f"{value:.17f}".rstrip("0")


def _costs_yaml(costs: Mapping[Mode, Cost], what: str) -> str:
    parts = (f"{m.value}: {_number(getattr(c, what))}" for m, c in costs.items())
    return "{" + ", ".join(parts) + "}"


def write_cell(table: TaskTable, out: Path) -> Path:
    """Write ``table`` as a scheduling-only cell: ``out/process.yaml``.

    Returns:
        The file written.

    Raises:
        ModelError: ``out`` already holds a cell file (nothing is overwritten).
    """
    out.mkdir(parents=True, exist_ok=True)
    for existing in ("process.yaml", "domain.pddl", "actions.yaml"):
        if (out / existing).exists():
            raise ModelError(Issue("already exists: refusing to overwrite", out / existing))
    lines = [f"# {line}" for line in table.description.splitlines()]
    lines += [f"name: {json.dumps(table.name)}", "tasks:"]
    for t in table.tasks:
        lines.append(
            f"  - {{task: {json.dumps(t.name)}, duration: {_costs_yaml(t.costs, 'duration')}, "
            f"effort: {_costs_yaml(t.costs, 'effort')}}}"
        )
    arcs = [(p, t.name) for t in table.tasks for p in t.predecessors]
    if arcs:
        lines.append("precedence:")
        lines += [f"  - [{json.dumps(a)}, {json.dumps(b)}]" for a, b in arcs]
    if table.transitions:
        lines.append("transitions:")
        for agent in dict.fromkeys(a for a, _, _ in table.transitions):
            entries = [(s, d, e) for (a, s, d), e in table.transitions.items() if a == agent]
            if entries:
                lines.append(f"  {agent.value}:")
                lines += [
                    f"    - {{from: {json.dumps(s or 'start')}, to: {json.dumps(d)}, "
                    f"effort: {_number(e)}}}"
                    for s, d, e in entries
                ]
    path = out / "process.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def table_of(problem: SchedulingProblem, description: str = "") -> TaskTable:
    """A scheduling problem's tasks, precedence and transitions as a table (the problem's task
    names, with its modes and costs in its order)."""
    names = [t.name for t in problem.tasks]
    preds: list[list[str]] = [[] for _ in names]
    for i, j in problem.precedence:
        preds[j].append(names[i])
    rows = tuple(
        TaskRow(
            task_id(t.name),
            {o.mode: Cost(o.duration, o.effort) for o in t.options},
            tuple(task_id(p) for p in preds[k]),
        )
        for k, t in enumerate(problem.tasks)
    )
    transitions = {
        (a, None if i < 0 else task_id(names[i]), task_id(names[j])): e
        for (a, i, j), e in problem.transitions.items()
    }
    return TaskTable(problem.name, rows, transitions, description)


def import_hrc_alb(path: Path) -> TaskTable:
    """One HRC line-balancing CSV as a one-human-one-robot table.

    Raises:
        ModelError: the file cannot be read as that format (file and, where known, line).
    """
    from hatp.bench.instances import load_hrc_alb

    try:
        problem = load_hrc_alb(path)
    except (OSError, ValueError, IndexError, KeyError) as exc:
        what = f"unknown predecessor {exc}" if isinstance(exc, KeyError) else str(exc)
        raise ModelError(
            Issue(f"not an HRC line-balancing CSV (hrc_alb format): {what}", path)
        ) from None
    return table_of(
        problem,
        f"Imported from {path.name} (HRC line balancing, Weckenborg et al. 2020 / Sikora and "
        "Weckenborg 2022)\none human and one robot; effort = the human's busy seconds (human "
        "time in human mode, collaboration time in mode both, 0 for the robot)",
    )


_MODES = (Mode.HUMAN, Mode.ROBOT, Mode.BOTH)
"""The generic CSV's columns: the default crew's modes."""
_PRED_SPLIT = re.compile(r"[\s,;]+")


def read_task_csv(path: Path) -> TaskTable:
    """Read a generic task CSV.

    Format: a header row, then one row per task. Columns (any order, names case-insensitive):

    * ``task``: the task name (a letter first; a number ``17`` becomes ``t17``);
    * ``<agent>_duration`` and ``<agent>_effort`` for the agents ``human``, ``robot`` and
      ``both`` (the two together): seconds and effort points; a task allows an agent when its
      duration cell is filled, and then needs its effort too; columns of an agent no task
      uses may be left out;
    * ``predecessors`` (optional): the tasks that must end first, separated by spaces, ``;`` or
      commas (a quoted field for commas).

    Lines starting with ``#`` are comments.

    Raises:
        ModelError: every issue, each with its line and column.
    """
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelError(Issue(f"cannot read: {exc}", path)) from None
    numbered = [
        (k, line)
        for k, line in enumerate(text.splitlines(), 1)
        if not line.lstrip().startswith("#")
    ]
    rows = list(csv.reader([line for _, line in numbered]))
    lines = [k for k, _ in numbered]
    issues: list[Issue] = []
    if not rows:
        raise ModelError(Issue("empty: expected a header row (task, human_duration, ...)", path))
    header = [h.strip().lower() for h in rows[0]]
    col = {h: k for k, h in enumerate(header)}
    known = {"task", "predecessors"} | {
        f"{m.value}_{w}" for m in _MODES for w in ("duration", "effort")
    }
    for h in header:
        if h not in known:
            issues.append(
                Issue(
                    f"unknown column {h!r} (known: {', '.join(sorted(known))})", path, lines[0], h
                )
            )
    if "task" not in col:
        issues.append(Issue("missing column 'task'", path, lines[0]))
    if not any(f"{m.value}_duration" in col for m in _MODES):
        issues.append(
            Issue(
                "no duration column (human_duration, robot_duration, both_duration)", path, lines[0]
            )
        )
    if issues:
        raise ModelError(issues)

    def cell(row: Sequence[str], name: str) -> str:
        k = col.get(name)
        return row[k].strip() if k is not None and k < len(row) else ""

    tasks: list[TaskRow] = []
    seen: dict[str, int] = {}
    for row, line in zip(rows[1:], lines[1:], strict=True):
        if not any(x.strip() for x in row):
            continue
        name = task_id(cell(row, "task"))
        ref = parse_ref(name)
        if ref is None or ref.args or "(" in name:
            issues.append(
                Issue(
                    f"task {name!r} is not a name (a letter, then letters, digits, '-' or '_')",
                    path,
                    line,
                    "task",
                )
            )
            continue
        if name in seen:
            issues.append(
                Issue(f"duplicate task {name!r} (first at line {seen[name]})", path, line, "task")
            )
            continue
        seen[name] = line
        costs: dict[Mode, Cost] = {}
        for m in _MODES:
            raw_d, raw_e = cell(row, f"{m.value}_duration"), cell(row, f"{m.value}_effort")
            if not raw_d:
                if raw_e:
                    issues.append(
                        Issue(
                            f"an effort for {m.value} without a duration",
                            path,
                            line,
                            f"{m.value}_effort",
                        )
                    )
                continue
            values: list[float] = []
            for what, raw in (("duration", raw_d), ("effort", raw_e)):
                if not raw:
                    issues.append(
                        Issue(
                            f"{m.value} has a duration but no effort",
                            path,
                            line,
                            f"{m.value}_effort",
                        )
                    )
                    continue
                try:
                    number: float | str = quantity(float(raw), what)
                except ValueError:
                    number = f"expected a number, got {raw!r}"
                if isinstance(number, str):
                    issues.append(Issue(number, path, line, f"{m.value}_{what}"))
                else:
                    values.append(number)
            if len(values) == 2:
                costs[m] = Cost(values[0], values[1])
        if not costs and not any(i.line == line for i in issues):
            issues.append(Issue(f"task {name} has no agent: fill a duration", path, line, "task"))
        preds = tuple(task_id(p) for p in _PRED_SPLIT.split(cell(row, "predecessors")) if p)
        tasks.append(TaskRow(name, costs, preds))
    names = {t.name for t in tasks}
    for t in tasks:
        for p in t.predecessors:
            if p not in names:
                issues.append(
                    Issue(f"unknown predecessor {p!r}", path, seen[t.name], "predecessors")
                )
    if not tasks and not issues:
        issues.append(Issue("no tasks", path, lines[-1]))
    if issues:
        raise ModelError(issues)
    return TaskTable(path.stem, tuple(tasks), {}, f"Imported from {path.name} (generic task CSV)")
