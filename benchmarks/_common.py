"""Pieces every benchmark script shares: median timing, the machine line, and the JSON report.

The scripts run as ``python benchmarks/bench_*.py`` (their folder is on ``sys.path``), so they
import this as ``_common``.
"""

from __future__ import annotations

import json
import platform
import statistics
import time
from typing import Any, Callable, Optional


def median_ms(fn: Callable[[], Any], repeats: int, warmup: int = 0) -> float:
    """Median wall time of ``repeats`` calls of ``fn()`` in milliseconds, after ``warmup`` untimed calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def machine() -> str:
    """``"<arch> python <version>"``, recorded beside every result."""
    return f"{platform.machine()} python {platform.python_version()}"


def today() -> str:
    return time.strftime("%Y-%m-%d")


def emit(out: dict, json_path: Optional[str]) -> None:
    """Write ``out`` to ``json_path`` (when given) and print it as one JSON line."""
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(out, fh, indent=1)
    print(json.dumps(out))
