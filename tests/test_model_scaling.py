"""Validating a cell takes time linear in its size: the lines of hatp's code that loading a cell
runs are counted (a deterministic measure, unlike seconds on a shared machine) for a cell and
for one four times its size in every section."""

from __future__ import annotations

import itertools
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

import hatp
from hatp.model.cell import load_cell
from tests.conftest import EXAMPLES

SOURCE = str(Path(hatp.__file__).parent)
KINDS = ("transport", "draping", "inspection", "annotation")


def write_cell(root: Path, plies: int, per_task: int = 6) -> Path:
    """A draping cell of ``plies`` plies (4 tasks each, listed kind by kind, so that the
    reachability check meets blocked tasks), an override per transport, a precedence chain
    and ``per_task`` transitions out of every task for each agent, all written out."""
    root.mkdir(parents=True)
    for name in ("domain.pddl", "actions.yaml"):
        shutil.copy(EXAMPLES / "draping" / name, root / name)
    plys = [f"ply{i}" for i in range(1, plies + 1)]
    tasks = [f"{k}({p})" for k in KINDS for p in plys]
    out = [
        "name: large",
        "objects:",
        f"  ply: [{', '.join(plys)}]",
        "init:",
        "  - foreach: {?p: ply}",
        '    atoms: ["ply-at(?p, table)", "carrier-at(?p, home)"]',
        "goal:",
        "  - foreach: {?p: ply}",
        '    atoms: ["draped(?p)", "inspected(?p)", "annotated(?p)"]',
        "tasks:",
        *(f'  - "{t}"' for t in tasks),
        "overrides:",
        *(f'  - {{task: "transport({p})", agents: [both, human]}}' for p in plys),
        "precedence:",
        *(f'  - ["inspection({a})", "transport({b})"]' for a, b in itertools.pairwise(plys)),
        "transitions:",
    ]
    for agent in ("human", "robot"):
        out.append(f"  {agent}:")
        for i, t in enumerate(tasks):
            for d in range(1, per_task + 1):
                to = tasks[(i + d) % len(tasks)]
                out.append(f'    - {{from: "{t}", to: "{to}", effort: 0.1}}')
    (root / "process.yaml").write_text("\n".join(out) + "\n")
    return root


def lines_run(fn: Callable[[], object]) -> int:
    """How many lines of hatp's own code ``fn`` runs (the libraries' are not counted)."""
    count = 0

    def local(frame: FrameType, event: str, arg: Any) -> Any:
        nonlocal count
        if event == "line":
            count += 1
        return local

    def calls(frame: FrameType, event: str, arg: Any) -> Any:
        return local if frame.f_code.co_filename.startswith(SOURCE) else None

    previous = sys.gettrace()
    sys.settrace(calls)
    try:
        fn()
    finally:
        sys.settrace(previous)
    return count


def test_validating_a_cell_is_linear_in_its_size(tmp_path: Path) -> None:
    small = write_cell(tmp_path / "small", 12)
    large = write_cell(tmp_path / "large", 48)
    for cell in (small, large):
        load_cell(cell)  # imports and caches out of the count
    assert len(load_cell(large).transitions) == 4 * len(load_cell(small).transitions) == 2304
    ratio = lines_run(lambda: load_cell(large)) / lines_run(lambda: load_cell(small))
    # Four times the size: linear is 4 (3.7 measured: fixed costs); one loop over the tasks
    # per transition, in Python, makes it 5.1 at these sizes (and 16 in the limit).
    assert 3.0 < ratio < 4.4, ratio
