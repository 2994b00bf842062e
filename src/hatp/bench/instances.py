"""Benchmark instances: generated draping cells and layered DAGs, and published data sets.

Generated instances are deterministic in their seed. The published sets are read in place from
the shared data folder (never copied into the repository): ``$HATP_SHARED/benchmarks`` when
``HATP_SHARED`` is set (the shared folder, as for the skeleton datasets of
:mod:`hatp.recognition.data`), else ``../shared/benchmarks`` next to the repository root.

Effort convention for the published sets, which only give times: a task's effort is the time the
human spends on it, i.e. its human time in human mode, its collaborative time in joint mode and
0 in robot mode. Eq. (1) (human + joint - robot) is then the human's busy time, the "human
effort" measure of the HRC line-balancing literature.
"""

from __future__ import annotations

import csv
import itertools
import math
import os
import random
import re
from pathlib import Path

from hatp.planning.problem import Agent, Mode, ModeOption, SchedulingProblem, TaskNode

_REPO_ROOT = Path(__file__).resolve().parents[3]


def shared_dir(path: Path | str | None = None) -> Path:
    """The shared benchmark folder: ``path``, else ``$HATP_SHARED/benchmarks``, else
    ``../shared/benchmarks`` relative to the repository root. It may not exist; callers check."""
    if path is not None:
        return Path(path)
    env = os.environ.get("HATP_SHARED")
    if env:
        return Path(env) / "benchmarks"
    return _REPO_ROOT.parent / "shared" / "benchmarks"


# --- generated instances ------------------------------------------------------------------------

_PLY_STEPS = ("fetch", "transport", "drape", "inspect", "debulk")
"""The tasks per ply of the draping cell, in chain order."""


def draping_instance(plies: int, seed: int = 0, walk_effort: float = 2.0) -> SchedulingProblem:
    """A draping cell like the reference paper's, ``5 * plies`` tasks.

    Per ply a chain ``fetch -> transport -> drape -> inspect -> debulk``:

    * fetch the cut ply from the kit table: human or robot;
    * transport it to the mould: human, robot or both (collaborative transport);
    * drape it: human only (the dexterous step);
    * inspect it: human or robot (camera);
    * debulk (vacuum consolidation): human or robot.

    Plies are laid in order: ``inspect(i) -> drape(i+1)`` and ``fetch(i) -> fetch(i+1)`` (kit
    order) are the cross-chain arcs. The robot is about twice as slow as the human; efforts are
    on a 0-10 scale with the robot's small and subtracted by Eq. (1). Human transitions: walking
    between the kit table and the mould costs ``walk_effort`` (fetch is at the kit table, the
    rest ends at the mould; transport starts at the kit table). Sizes vary per ply with ``seed``.
    """
    rng = random.Random(seed)
    tasks: list[TaskNode] = []
    arcs: list[tuple[str, str]] = []
    starts_at_kit: set[str] = set()
    ends_at_kit: set[str] = set()
    for p in range(1, plies + 1):
        size = rng.uniform(0.7, 1.4)  # ply area scales the handling times

        def t(x: float, size: float = size) -> float:
            return round(x * size, 1)

        name = {s: f"{s}(ply{p})" for s in _PLY_STEPS}
        tasks += [
            TaskNode(
                name["fetch"],
                (ModeOption(Mode.HUMAN, t(6), 3.0), ModeOption(Mode.ROBOT, t(11), 0.5)),
            ),
            TaskNode(
                name["transport"],
                (
                    ModeOption(Mode.HUMAN, t(9), round(4.0 * size, 1)),
                    ModeOption(Mode.ROBOT, t(16), 0.5),
                    ModeOption(Mode.BOTH, t(7), round(2.0 * size, 1)),
                ),
            ),
            TaskNode(name["drape"], (ModeOption(Mode.HUMAN, t(30), round(7.0 * size, 1)),)),
            TaskNode(
                name["inspect"],
                (ModeOption(Mode.HUMAN, t(5), 2.0), ModeOption(Mode.ROBOT, t(9), 0.3)),
            ),
            TaskNode(
                name["debulk"],
                (ModeOption(Mode.HUMAN, t(8), 3.0), ModeOption(Mode.ROBOT, t(14), 0.4)),
            ),
        ]
        steps = [name[s] for s in _PLY_STEPS]
        arcs += list(itertools.pairwise(steps))
        if p > 1:
            arcs += [(f"inspect(ply{p - 1})", name["drape"]), (f"fetch(ply{p - 1})", name["fetch"])]
        starts_at_kit |= {name["fetch"], name["transport"]}
        ends_at_kit.add(name["fetch"])
    idx = {task.name: k for k, task in enumerate(tasks)}
    transitions: dict[tuple[Agent, int, int], float] = {}
    for task in tasks:
        j = idx[task.name]
        # the operator starts at the mould
        if task.name in starts_at_kit:
            transitions[(Agent.HUMAN, -1, j)] = walk_effort
        for other in tasks:
            i = idx[other.name]
            if i != j and (other.name in ends_at_kit) != (task.name in starts_at_kit):
                transitions[(Agent.HUMAN, i, j)] = walk_effort
    return SchedulingProblem(
        tuple(tasks),
        tuple((idx[a], idx[b]) for a, b in arcs),
        transitions,
        name=f"draping-{plies}ply-s{seed}",
    )


def layered_instance(
    n: int, width: int = 5, density: float = 0.3, seed: int = 0
) -> SchedulingProblem:
    """A random layered DAG of ``n`` tasks, ``width`` per layer.

    Each task gets arcs from the previous layer with probability ``density`` (at least one),
    one to three allowed modes (human at most twice as fast as the robot, joint faster than
    either), durations 1-20 s and efforts 0-10 (robot efforts small). A few human transitions
    (walks between two stations) keep the effort objective non-trivial.
    """
    rng = random.Random(seed)
    tasks: list[TaskNode] = []
    arcs: list[tuple[int, int]] = []
    station: list[int] = []
    for k in range(n):
        human = float(rng.randint(1, 20))
        choices: list[ModeOption] = []
        mode_sets = (
            (Mode.HUMAN,),
            (Mode.HUMAN, Mode.ROBOT),
            (Mode.HUMAN, Mode.ROBOT, Mode.BOTH),
            (Mode.ROBOT,),
            (Mode.HUMAN, Mode.BOTH),
        )
        for mode in rng.choice(mode_sets):
            if mode is Mode.HUMAN:
                choices.append(ModeOption(mode, human, float(rng.randint(2, 10))))
            elif mode is Mode.ROBOT:
                choices.append(
                    ModeOption(
                        mode,
                        float(math.ceil(human * rng.uniform(1.0, 2.0))),
                        float(rng.randint(0, 2)),
                    )
                )
            else:
                choices.append(
                    ModeOption(mode, float(math.ceil(human * 0.7)), float(rng.randint(1, 6)))
                )
        tasks.append(TaskNode(f"t{k}", tuple(choices)))
        station.append(rng.randint(0, 1))
        layer = k // width
        if layer:
            prev = range((layer - 1) * width, layer * width)
            chosen = [i for i in prev if rng.random() < density] or [rng.choice(prev)]
            arcs += [(i, k) for i in chosen]
    transitions = {
        (Agent.HUMAN, i, j): 1.0
        for i in range(n)
        for j in range(n)
        if i != j and station[i] != station[j] and abs(i - j) <= 2 * width
    }
    return SchedulingProblem(tuple(tasks), tuple(arcs), transitions, name=f"layered-{n}-s{seed}")


# --- published instances -----------------------------------------------------------------------


def _effort_options(
    human: float, robot: float | None, joint: float | None
) -> tuple[ModeOption, ...]:
    """Options under the module's effort convention (effort = the human's busy seconds)."""
    opts = [ModeOption(Mode.HUMAN, human, human)]
    if robot is not None:
        opts.append(ModeOption(Mode.ROBOT, robot, 0.0))
    if joint is not None:
        opts.append(ModeOption(Mode.BOTH, joint, joint))
    return tuple(opts)


def _parse_time(cell: str) -> float | None:
    value = float(cell)
    return None if value < 0 else value


def load_hrc_alb(path: Path | str) -> SchedulingProblem:
    """One HRC line-balancing CSV (Weckenborg/Sikora) as a one-human-one-robot problem.

    The whole task set is done by one human and one robot (the instance's station count and
    cobot count are ignored); ``-1`` marks a mode the task does not allow. Efforts follow the
    module's convention.
    """
    p = Path(path)
    with p.open(newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[1]
    ids: list[str] = []
    tasks: list[TaskNode] = []
    preds: list[list[str]] = []
    for row in rows[3:]:
        if not row or not row[0].strip():
            continue
        task_id = row[0].strip()
        human = _parse_time(row[1])
        if human is None:
            raise ValueError(f"{p}: task {task_id} has no human time")
        tasks.append(
            TaskNode(task_id, _effort_options(human, _parse_time(row[2]), _parse_time(row[3])))
        )
        ids.append(task_id)
        preds.append([x.strip() for x in row[4].split(",") if x.strip()] if len(row) > 4 else [])
    idx = {name: k for k, name in enumerate(ids)}
    arcs = tuple((idx[a], idx[b]) for b, ps in zip(ids, preds, strict=True) for a in ps)
    return SchedulingProblem(tuple(tasks), arcs, name=header[0] if header else p.stem)


def hrc_alb_files(n: int, root: Path | str | None = None) -> list[Path]:
    """The HRC CSV files of size ``n`` (20, 50 or 100), one per distinct task set.

    The files of one base graph and RF value differ only in station and cobot counts, which a
    one-human-one-robot cell ignores, so only the first of each (base id, RF) group is kept.
    """
    folder = shared_dir(root) / "hrc_alb" / "instances"
    sizes = {20: "small_dataset_n=20", 50: "medium_dataset_n=50", 100: "large_dataset_n=100"}
    files = sorted((folder / sizes[n]).glob("*.csv"), key=_natural)
    seen: set[tuple[str, str]] = set()
    out = []
    for f in files:
        m = re.match(r"instance_n=\d+_(\d+)_RF([\d.]+)_", f.name)
        group = (m.group(1), m.group(2)) if m else (f.name, "")
        if group not in seen:
            seen.add(group)
            out.append(f)
    return out


HRC_ALB_RF = (0.2, 0.4)
"""The robot/collaboration flexibilities of the HRC set: the share of tasks that may be
automated and, separately, the share that may be done collaboratively."""


def hrc_alb_base_ids(n: int, root: Path | str | None = None) -> list[str]:
    """The Otto base graph ids of the HRC set's size-``n`` instances, from the reference table
    (``human_only_salbp2_reference.csv``, which lists all 1500 published instances, also the
    sizes whose files are not here); empty when the table is not there."""
    table = shared_dir(root) / "hrc_alb" / "human_only_salbp2_reference.csv"
    if not table.is_file():
        return []
    with table.open(newline="") as fh:
        names = {row["otto_base_instance"] for row in csv.DictReader(fh)}
    ids = [m.group(1) for m in map(re.compile(rf"instance_n={n}_(\d+)$").match, names) if m]
    return sorted(ids, key=int)


def derive_hrc_alb(otto: Path | str, out: Path | str, seed: int = 0) -> list[Path]:
    """HRC-set-like CSV files from an Otto graph, for a size whose published files are missing.

    The published rules, verified on all 1000 published files of n=20 and n=50 (``SOURCE.md`` of
    the set): human times and arcs are the Otto graph's; robot time is twice the human time,
    collaborative time ``floor(0.7 * t)``; ``RF * n`` tasks allow the robot and, drawn
    independently, ``RF * n`` allow collaboration; the RF 0.2 sets are subsets of the RF 0.4
    ones. Which tasks those are is drawn here with ``seed`` (the published draws are not
    known), so these are instances of the same kind, not the published ones. One file per RF,
    named like the published files with ``derived-s<seed>`` in place of the station counts.
    """
    src = Path(otto)
    problem = load_otto(src)
    n = len(problem.tasks)
    m = re.search(r"_(\d+)$", src.stem)
    base = m.group(1) if m else src.stem
    rng = random.Random(f"hrc-alb-derived-{seed}-{base}")
    robot_order = rng.sample(range(n), n)
    joint_order = rng.sample(range(n), n)
    preds: dict[int, list[str]] = {k: [] for k in range(n)}
    for a, b in problem.precedence:
        preds[b].append(problem.tasks[a].name)
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    files = []
    for rf in HRC_ALB_RF:
        k = round(rf * n)
        robot, joint = set(robot_order[:k]), set(joint_order[:k])
        name = f"instance_n={n}_{base}_RF{rf}_derived-s{seed}"
        path = folder / f"{name}.csv"
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(
                [
                    "File name",
                    "Number of stations",
                    "Number of robots",
                    "Number of tasks",
                    "RD",
                    "RF",
                    "West ratio",
                    "Graph structure",
                    "Desired OS",
                    "Order strength",
                    "Times distribution",
                ]
            )
            w.writerow([name, "", "", n, "", rf, "", "", "", "", ""])
            w.writerow(
                ["Task id", "Human time", "Robot time", "Collaboration time", "Predecessors"]
            )
            for idx, task in enumerate(problem.tasks):
                t = int(task.option(Mode.HUMAN).duration)
                w.writerow(
                    [
                        task.name,
                        t,
                        2 * t if idx in robot else -1,
                        math.floor(0.7 * t) if idx in joint else -1,
                        ", ".join(preds[idx]),
                    ]
                )
        files.append(path)
    return files


def load_otto(path: Path | str, with_joint: bool = True) -> SchedulingProblem:
    """One Otto et al. (2013) ``.alb`` graph as a one-human-one-robot problem.

    Every task may be done by the human (its file time), by the robot in twice that time (as in
    the HRC set) and, with ``with_joint``, by both in ``floor(0.7 * time)`` (the HRC set's
    collaboration rule). Efforts follow the module's convention.
    """
    p = Path(path)
    sections: dict[str, list[str]] = {}
    current = ""
    for raw in p.read_text().splitlines():
        line = raw.strip()
        if line.startswith("<") and line.endswith(">"):
            current = line[1:-1]
            sections[current] = []
        elif line and current:
            sections[current].append(line)
    times: dict[str, float] = {}
    for line in sections.get("task times", []):
        task_id, value = line.split()
        times[task_id] = float(value)
    ids = list(times)
    idx = {name: k for k, name in enumerate(ids)}
    tasks = tuple(
        TaskNode(
            name,
            _effort_options(t, 2.0 * t, float(math.floor(0.7 * t)) if with_joint else None),
        )
        for name, t in times.items()
    )
    arcs = []
    for line in sections.get("precedence relations", []):
        a, b = line.split(",")
        arcs.append((idx[a.strip()], idx[b.strip()]))
    return SchedulingProblem(tasks, tuple(arcs), name=p.stem)


def otto_files(n: int = 1000, root: Path | str | None = None) -> list[Path]:
    """The Otto ``.alb`` files of size ``n`` (20, 50, 100 or 1000), in natural order."""
    sizes = {20: "small_n=20", 50: "medium_n=50", 100: "large_n=100", 1000: "verylarge_n=1000"}
    folder = shared_dir(root) / "salbp_otto2013" / sizes[n]
    return sorted(folder.glob("*.alb"), key=_natural)


def _natural(path: Path) -> list[object]:
    return [int(x) if x.isdigit() else x for x in re.split(r"(\d+)", path.name)]
