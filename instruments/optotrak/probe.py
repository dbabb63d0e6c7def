"""Digitizing with a calibrated probe: collect tip points on a surface at a rate until a stop.

The tip (``tip_probe_m``, from :func:`humrep_lab.geometry.pivot.pivot_calibration`) is carried
into the tracker frame by each frame's probe pose, or into a reference body's frame (e.g. a
marker cluster on the specimen, so that the points stay valid if the specimen or the camera
moves). Frames where the probe (or the reference) is undetermined are skipped. Points are taken
at most every ``1 / rate_hz`` seconds of *tracker* time.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from instruments.optotrak.errors import TrackerError
from instruments.optotrak.interface import Tracker


@dataclass(frozen=True, eq=False)
class CollectedPoints:
    """Tip points (N, 3) in m, in the tracker frame or the reference body's frame."""

    points_m: np.ndarray
    t_device_s: np.ndarray
    frame_numbers: np.ndarray
    frame: str                  # "OT" or the reference body's name
    stopped_by: str             # "max_points", "max_seconds", "stop", "timeout"
    skipped_frames: int         # frames with the probe or reference undetermined


def collect_surface_points(tracker: Tracker, probe: str, tip_probe_m: np.ndarray, *,
                           rate_hz: float = 20.0, max_points: int | None = None,
                           max_seconds: float | None = None,
                           stop: threading.Event | Callable[[], bool] | None = None,
                           reference: str | None = None, idle_timeout_s: float = 2.0,
                           ) -> CollectedPoints:
    """Collect probe-tip points from a started ``tracker`` until a stop condition.

    Stops at ``max_points`` points, after ``max_seconds`` of tracker time from the first frame,
    when ``stop`` is set (an Event or a callable returning True), or when no frame arrives for
    ``idle_timeout_s`` (then ``stopped_by == "timeout"``). At least one of the first three is
    required.
    """
    if max_points is None and max_seconds is None and stop is None:
        raise TrackerError("collect_surface_points: give max_points, max_seconds or stop")
    if rate_hz <= 0:
        raise TrackerError(f"collect_surface_points: rate_hz = {rate_hz:g} (expected > 0)")
    stopped = (stop.is_set if isinstance(stop, threading.Event) else stop) or (lambda: False)
    tip = np.append(np.asarray(tip_probe_m, float), 1.0)
    pts, times, numbers = [], [], []
    skipped = 0
    t_first = t_last = None
    step = 1.0 / rate_hz
    t_seen = time.monotonic()
    while True:
        if stopped():
            why = "stop"
            break
        frames = tracker.get_frames(min(idle_timeout_s, 0.2))
        if not frames:
            if time.monotonic() - t_seen >= idle_timeout_s:
                why = "timeout"
                break
            continue
        t_seen = time.monotonic()
        why = ""
        for f in frames:
            if t_first is None:
                t_first = f.t_device_s
            if max_seconds is not None and f.t_device_s - t_first >= max_seconds:
                why = "max_seconds"
                break
            if t_last is not None and f.t_device_s - t_last < step - 1e-9:
                continue
            pose = f.bodies.get(probe)
            T = None if pose is None else pose.T_OT_body
            if reference is not None and T is not None:
                ref = f.bodies.get(reference)
                T = None if ref is None else np.linalg.solve(ref.T_OT_body, T)
            if T is None or not np.isfinite(T).all():
                skipped += 1
                continue
            pts.append((T @ tip)[:3])
            times.append(f.t_device_s)
            numbers.append(f.frame_number)
            t_last = f.t_device_s
            if max_points is not None and len(pts) >= max_points:
                why = "max_points"
                break
        if why:
            break
    return CollectedPoints(np.array(pts).reshape(-1, 3), np.array(times),
                           np.array(numbers, dtype=np.int64), reference or "OT", why, skipped)
