"""Shared fixtures: the example cells, and copies of them to break."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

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
