"""Shared benchmark plumbing: best-of-k timing and one JSON line per case on stdout."""

from __future__ import annotations

import json
import math
import os
import platform
import time
from collections.abc import Callable
from typing import Any


def best_time(fn: Callable[[], Any], repeat: int = 7) -> tuple[float, Any]:
    """Minimum wall time (s) of ``repeat`` calls after one warm-up, and the last result."""
    result = fn()
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def emit(name: str, size: int, seconds: float, **quality: Any) -> None:
    """Print one benchmark case as a JSON line (NaN/inf become null: strict JSON)."""
    print(json.dumps(_finite({"name": name, "size": size, "seconds": round(seconds, 6),
                              **quality}), allow_nan=False), flush=True)


def machine() -> dict[str, Any]:
    """Where the numbers were measured."""
    return {"python": platform.python_version(), "cpu": platform.processor() or platform.machine(),
            "cores": os.cpu_count()}
