"""What every benchmark shares: machine info, repeated timing, JSON + markdown output."""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any


def machine_info() -> dict[str, Any]:
    """Where the figures were measured."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
    }


@dataclass(frozen=True)
class Timing:
    """Summary of repeated measurements, seconds."""

    median: float
    minimum: float
    maximum: float
    runs: int

    def as_dict(self, unit: float = 1e3) -> dict[str, float | int]:
        """In milliseconds by default."""
        return {
            "median": self.median * unit,
            "min": self.minimum * unit,
            "max": self.maximum * unit,
            "runs": self.runs,
        }


def summarize(samples: Sequence[float]) -> Timing:
    """Median, min and max of ``samples`` (seconds)."""
    if not samples:
        raise ValueError("no samples")
    return Timing(statistics.median(samples), min(samples), max(samples), len(samples))


def repeat(fn: Callable[[], object], runs: int, warmup: int = 1) -> Timing:
    """Time ``fn`` ``runs`` times after ``warmup`` untimed calls."""
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return summarize(samples)


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A GitHub markdown table; floats get 3 significant decimals."""

    def cell(x: object) -> str:
        if isinstance(x, float):
            return f"{x:.3g}" if abs(x) < 1e4 else f"{x:.0f}"
        return str(x)

    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(cell(x) for x in r) + " |" for r in rows]
    return "\n".join(lines)


def write_results(out_dir: Path, name: str, data: dict[str, Any], markdown: str) -> Path:
    """Write ``name.json`` (with machine info) and ``name.md``; returns the JSON path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    payload = {"benchmark": name, "machine": machine_info(), **data}
    path = out_dir / f"{name}.json"
    path.write_text(json.dumps(payload, indent=2, default=str) + "\n")
    (out_dir / f"{name}.md").write_text(markdown.rstrip() + "\n")
    return path


def span(stats: dict[str, Any] | None) -> str:
    """``median [min, max]`` of a :meth:`Timing.as_dict` result ("-" when None)."""
    if stats is None:
        return "-"
    return f"{stats['median']:.3g} [{stats['min']:.3g}, {stats['max']:.3g}]"
