"""Shared benchmark plumbing: best-of-k timing and one JSON line per case on stdout."""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable
from typing import Any

from humrep_lab.fileio import json_safe


def best_time(fn: Callable[[], Any], repeat: int = 7) -> tuple[float, Any]:
    """Minimum wall time (s) of ``repeat`` calls after one warm-up, and the last result."""
    result = fn()
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def emit(name: str, size: int, seconds: float, **quality: Any) -> None:
    """Print one benchmark case as a JSON line (NaN/inf become null: strict JSON)."""
    print(json.dumps(json_safe({"name": name, "size": size, "seconds": round(seconds, 6),
                              **quality}), allow_nan=False), flush=True)


def machine() -> dict[str, Any]:
    """Where the numbers were measured."""
    return {"python": platform.python_version(), "cpu": platform.processor() or platform.machine(),
            "cores": os.cpu_count()}
