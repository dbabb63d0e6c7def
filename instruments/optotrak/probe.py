"""Digitizing with a calibrated probe: collect tip points on a surface at a rate until a stop.

The tip (``tip_probe_m``, from :func:`humrep_lab.geometry.pivot.pivot_calibration`) is carried
into the tracker frame by each frame's probe pose, or into a reference body's frame (e.g. a
marker cluster on the specimen, so that the points stay valid if the specimen or the camera
moves). Frames where the probe (or the reference) is undetermined are skipped. Points are taken
at most every ``1 / rate_hz`` seconds of *tracker* time. A surface is stroked (a point whenever
the tip has moved ``min_spacing_m`` from the last one); a landmark is touched and held (a point
is the mean tip of ``steady_frames`` consecutive frames that do not drift). Both share one
collection loop (:func:`collect_tips`); the humerus digitizing
(``humrep_lab.calibration.humerus.collect_points``) uses them.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from instruments.optotrak.errors import TrackerError
from instruments.optotrak.interface import Tracker, TrackerFrame


@dataclass(frozen=True, eq=False)
class CollectedPoints:
    """Tip points (N, 3) in m, in the tracker frame or the reference body's frame."""

    points_m: np.ndarray
    t_device_s: np.ndarray
    frame_numbers: np.ndarray
    frame: str                  # "OT" or the reference body's name
    stopped_by: str             # "max_points", "max_seconds", "stop", "timeout"
    skipped_frames: int         # frames with the probe or reference undetermined


Picker = Callable[[float, np.ndarray | None], np.ndarray | None]
"""``pick(t_device_s, tip or None) -> point or None``: turns each frame's tip (None when the
probe or the reference is undetermined) into a collected point, or not."""


def tip_in_frame(frame: TrackerFrame, probe: str, tip_h: np.ndarray,
                 reference: str | None = None) -> np.ndarray | None:
    """The probe tip (3,) m of one frame in OT or in the reference body's frame; None when the
    probe (or the reference) is undetermined. ``tip_h``: the tip in the probe frame, (4,)."""
    pose = frame.bodies.get(probe)
    T = None if pose is None else np.asarray(pose.T_OT_body)
    if reference is not None and T is not None:
        ref = frame.bodies.get(reference)
        T = None if ref is None else np.linalg.solve(np.asarray(ref.T_OT_body), T)
    if T is None or not np.isfinite(T).all():
        return None
    return (T @ tip_h)[:3]


def collect_tips(tracker: Tracker, probe: str, tip_probe_m: np.ndarray, pick: Picker, *,
                 max_points: int | None = None, max_seconds: float | None = None,
                 stop: threading.Event | Callable[[], bool] | None = None,
                 reference: str | None = None, idle_timeout_s: float = 2.0,
                 on_point: Callable[[np.ndarray], None] | None = None) -> CollectedPoints:
    """The collection loop: read frames from a started ``tracker``, let ``pick`` choose the
    points, until a stop condition.

    Stops at ``max_points`` points, after ``max_seconds`` of tracker time from the first frame,
    when ``stop`` is set (an Event or a callable returning True), or when no frame arrives for
    ``idle_timeout_s`` (then ``stopped_by == "timeout"``). At least one of the first three is
    required. ``on_point(point)`` is called for each point as it is taken.
    """
    if max_points is None and max_seconds is None and stop is None:
        raise TrackerError("collecting probe points: give max_points, max_seconds or stop")
    stopped = (stop.is_set if isinstance(stop, threading.Event) else stop) or (lambda: False)
    tip = np.append(np.asarray(tip_probe_m, float), 1.0)
    pts, times, numbers = [], [], []
    skipped = 0
    t_first = None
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
            x = tip_in_frame(f, probe, tip, reference)
            skipped += x is None
            p = pick(f.t_device_s, x)
            if p is None:
                continue
            pts.append(p)
            times.append(f.t_device_s)
            numbers.append(f.frame_number)
            if on_point is not None:
                on_point(p)
            if max_points is not None and len(pts) >= max_points:
                why = "max_points"
                break
        if why:
            break
    return CollectedPoints(np.array(pts).reshape(-1, 3), np.array(times),
                           np.array(numbers, dtype=np.int64), reference or "OT", why, skipped)


def surface_picker(rate_hz: float | None = 20.0, min_spacing_m: float = 0.0) -> Picker:
    """A point at most every ``1 / rate_hz`` s of tracker time (None: no limit) and only when
    the tip is at least ``min_spacing_m`` from the last point (stroking a surface)."""
    if rate_hz is not None and rate_hz <= 0:
        raise TrackerError(f"collecting surface points: rate_hz = {rate_hz:g} (expected > 0)")
    step = 0.0 if rate_hz is None else 1.0 / rate_hz
    last: list = [None, None]                    # time, point

    def pick(t: float, x: np.ndarray | None) -> np.ndarray | None:
        if x is None or (last[0] is not None and t - last[0] < step - 1e-9):
            return None
        if last[1] is not None and np.linalg.norm(x - last[1]) < min_spacing_m:
            return None
        last[:] = [t, x]
        return x
    return pick


def landmark_picker(steady_frames: int = 20, steady_m: float = 3e-4,
                    max_scatter_m: float = 1e-3) -> Picker:
    """A point per held touch: the mean tip of ``steady_frames`` consecutive determined frames
    whose first and second halves' means are within ``steady_m`` (not drifting: a test on
    means, so the tracker's per-frame noise hardly counts against it) and whose RMS distance
    from their mean is at most ``max_scatter_m`` (not swinging through a turning point, e.g.
    the top of a lift, where the halves' means agree)."""
    if steady_frames < 2:
        raise TrackerError(f"collecting landmarks: steady_frames = {steady_frames} (expected "
                           ">= 2)")
    window: list[np.ndarray] = []
    h = steady_frames // 2

    def pick(t: float, x: np.ndarray | None) -> np.ndarray | None:
        if x is None:
            window.clear()
            return None
        window.append(x)
        del window[:-steady_frames]
        if len(window) < steady_frames:
            return None
        W = np.asarray(window)
        m = W.mean(axis=0)
        if (np.linalg.norm(W[:h].mean(axis=0) - W[h:].mean(axis=0)) > steady_m
                or np.sqrt(np.mean(np.sum((W - m)**2, axis=1))) > max_scatter_m):
            return None
        window.clear()
        return m
    return pick


def collect_surface_points(tracker: Tracker, probe: str, tip_probe_m: np.ndarray, *,
                           rate_hz: float | None = 20.0, min_spacing_m: float = 0.0,
                           max_points: int | None = None, max_seconds: float | None = None,
                           stop: threading.Event | Callable[[], bool] | None = None,
                           reference: str | None = None, idle_timeout_s: float = 2.0,
                           on_point: Callable[[np.ndarray], None] | None = None,
                           ) -> CollectedPoints:
    """Collect probe-tip points on a surface from a started ``tracker`` (see
    :func:`surface_picker` and the stop conditions of :func:`collect_tips`)."""
    return collect_tips(tracker, probe, tip_probe_m, surface_picker(rate_hz, min_spacing_m),
                        max_points=max_points, max_seconds=max_seconds, stop=stop,
                        reference=reference, idle_timeout_s=idle_timeout_s, on_point=on_point)


def collect_landmark_points(tracker: Tracker, probe: str, tip_probe_m: np.ndarray, *,
                            steady_frames: int = 20, steady_m: float = 3e-4,
                            max_scatter_m: float = 1e-3, max_points: int | None = None,
                            max_seconds: float | None = None,
                            stop: threading.Event | Callable[[], bool] | None = None,
                            reference: str | None = None, idle_timeout_s: float = 2.0,
                            on_point: Callable[[np.ndarray], None] | None = None,
                            ) -> CollectedPoints:
    """Collect landmark touches (held probe, see :func:`landmark_picker`) from a started
    ``tracker`` (stop conditions of :func:`collect_tips`)."""
    return collect_tips(tracker, probe, tip_probe_m, landmark_picker(steady_frames, steady_m,
                                                                  max_scatter_m),
                        max_points=max_points, max_seconds=max_seconds, stop=stop,
                        reference=reference, idle_timeout_s=idle_timeout_s, on_point=on_point)
