"""Shared fixtures: the example cells, and copies of them to break."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

# torch's intra-op thread pool, on the recogniser's small windows, spins against the other
# processes on a 2-core machine: the streaming tests ran 25x slower with two threads than with
# one. Set before torch is imported, and inherited by the node processes the tests start.
os.environ.setdefault("OMP_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
SHARED = ROOT.parent / "shared"


@pytest.fixture
def draping_copy(tmp_path: Path) -> Path:
    """A writable copy of the draping cell."""
    dst = tmp_path / "draping"
    shutil.copytree(EXAMPLES / "draping", dst, ignore=shutil.ignore_patterns("skeletons"))
    return dst


def edit(path: Path, old: str, new: str) -> None:
    """Replace ``old`` (which must occur) by ``new`` in a file."""
    text = path.read_text()
    assert old in text, f"{old!r} not in {path}"
    path.write_text(text.replace(old, new, 1))
