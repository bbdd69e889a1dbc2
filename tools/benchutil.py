"""What the benchmarks under tools/ share: a median wall-clock timer and the JSON output file."""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path


def median_time(fn, repeats: int) -> tuple[float, object]:
    """Median wall-clock seconds of ``repeats`` calls of ``fn`` (time.perf_counter), and the last result."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def write_json(path, obj) -> Path:
    """Write ``obj`` as indented JSON to ``path`` (its folder made as needed)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(obj, indent=1) + "\n")
    return out
