"""Run a calibration plan on a robot controller while a tracker captures; build the capture.

Works with anything that follows the lab's Protocols (``instruments.fanuc.interface.
RobotController``, ``instruments.optotrak.interface.Tracker``): the real instruments, their
simulators, or test fakes. Sequence: write and validate the programs, upload both (read-back
verified), run INIT (the operator's ``confirm`` is passed through; the robot moves only then),
start the tracker and the joint stream, run the plan, collect until the controller is idle,
then stop everything (the finalizer also aborts the program on any error).

The controller's and the tracker's clocks are not assumed to agree: rests (the robot standing
at a station) are found separately in the joint stream (joint speed) and in the tracker frames
(marker speed) and matched in order; their counts must equal the number of stations. Each
station's joints are the median over its rest (checked against the planned station), and the
tracker frames inside the rest, trimmed at both ends, become that station's observations.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from humrep_lab.calibration.capture import FrameCapture
from humrep_lab.calibration.frames import CalibrationError
from humrep_lab.calibration.plan import CalibrationPlan, to_programs, write_programs
from instruments.fanuc.idle import ended, wait_ended

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RunSettings:
    """How a plan is run and its rests are found (each default stated once, here)."""

    body: str = "hemisphere"              # rigid-body name of the hemisphere in the tracker
    poll_s: float = 0.05                  # read timeout per poll of stream/tracker
    rest_joint_speed_rad_s: float = 2e-3  # below this every joint is at rest
    rest_marker_speed_m_s: float = 0.02   # below this the hemisphere markers are at rest
    speed_half_window_s: float = 0.1      # marker speed from positions ± this far apart
    min_rest_s: float = 0.4               # shorter still periods are not stations
    trim_s: float = 0.1                   # frames dropped at both ends of a rest
    station_tolerance_rad: float = 1e-3   # rest joints vs planned station
    timeout_margin_s: float = 60.0        # on top of 2 × the plan's predicted duration


def rests(t: Array, speed: Array, threshold: float, min_s: float) -> list[tuple[float, float]]:
    """(start, end) times of the runs where ``speed < threshold`` lasting at least ``min_s``."""
    still = np.asarray(speed) < threshold
    out = []
    k, n = 0, len(still)
    while k < n:
        if still[k]:
            j = k
            while j + 1 < n and still[j + 1]:
                j += 1
            if t[j] - t[k] >= min_s:
                out.append((float(t[k]), float(t[j])))
            k = j + 1
        else:
            k += 1
    return out


def _joint_speed(t: Array, q: Array) -> Array:
    """Max joint speed per sample (rad/s), the larger of the two neighbouring differences."""
    if len(t) < 2:
        return np.full(len(t), np.inf)
    v = np.max(np.abs(np.diff(q, axis=0)), axis=1) / np.maximum(np.diff(t), 1e-9)
    return np.maximum(np.concatenate([[v[0]], v]), np.concatenate([v, [v[-1]]]))


def _marker_speed(t: Array, markers: Array, half_window_s: float) -> Array:
    """Marker speed per frame (m/s): the mean over seen markers of the displacement between
    ``half_window_s`` before and after, over that time (centred difference; a window, because
    the frame-to-frame difference is dominated by the tracker's noise)."""
    n = len(t)
    if n < 3:
        return np.full(n, np.inf)
    h = max(round(half_window_s / float(np.median(np.diff(t)))), 1)
    i = np.arange(n)
    lo, hi = np.clip(i - h, 0, n - 1), np.clip(i + h, 0, n - 1)
    d = np.linalg.norm(markers[hi] - markers[lo], axis=-1)          # (N, K), NaN if unseen
    with np.errstate(all="ignore"):
        v = np.nanmean(d, axis=1) / np.maximum(t[hi] - t[lo], 1e-9)
    return np.where(np.isfinite(v), v, np.inf)


@contextmanager
def _program_errors() -> Iterator[None]:
    """A program that stopped (alarm, abort) or overran while waited for
    (:mod:`instruments.fanuc.idle`) becomes a CalibrationError."""
    from instruments.fanuc.errors import ProgramOverdueError, ProgramStoppedError

    try:
        yield
    except (ProgramStoppedError, ProgramOverdueError) as exc:
        raise CalibrationError(str(exc)) from exc


def move_to(controller, q, out_dir: str | Path, *, name: str, confirm: bool,
            settings: RunSettings | None = None, timeout_s: float = 120.0) -> None:
    """Move the robot to ``q`` (6,) rad URDF: write, validate, upload (read-back verified) and
    run a one-move program ``name`` (:func:`plan.move_program`), wait until idle (abort on any
    error). For the digitizing pose."""
    from humrep_lab.calibration.plan import move_program
    from instruments.fanuc.ls import save_ls

    s = settings or RunSettings()
    if not confirm:
        raise CalibrationError("moving the robot: confirm=True is required")
    prog = move_program(q, name, "move to the digitizing pose")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = save_ls(prog, out / f"{name}.LS")
    up = controller.upload(path)
    if not up.verified:
        raise CalibrationError(f"upload of {path.name} to {up.device} was not verified "
                               "(read-back differs)")
    deadline = time.monotonic() + timeout_s
    try:
        with _program_errors():
            controller.run(prog.name, confirm=confirm)
            wait_ended(controller, prog.name, deadline, poll_s=s.poll_s)
    except BaseException:
        controller.abort()
        raise


def run_plan(controller, tracker, plan: CalibrationPlan, out_dir: str | Path, *,
             confirm: bool, tracker_settings, settings: RunSettings | None = None
             ) -> FrameCapture:
    """Run ``plan`` (see the module docstring) and return the capture (not yet written).

    ``tracker_settings`` (``TrackerSettings``) must define the rigid body ``settings.body``.
    Raises :class:`CalibrationError` naming what failed (upload not verified, controller alarm,
    rests not matching the stations, robot not where planned).
    """
    s = settings or RunSettings()
    if not confirm:
        raise CalibrationError("the calibration moves the robot: confirm=True is required")
    bodies = {b.name: b for b in tracker_settings.rigid_bodies}
    if s.body not in bodies:
        raise CalibrationError(f"tracker settings define no rigid body {s.body!r} "
                               f"(have {sorted(bodies)})")
    body = bodies[s.body]
    K = len(body.markers_body_m)
    p_main, p_init = write_programs(plan, out_dir)
    main, init = to_programs(plan)
    for path in (p_init, p_main):
        up = controller.upload(path)
        if not up.verified:
            raise CalibrationError(f"upload of {path.name} to {up.device} was not verified "
                                   "(read-back differs)")
    deadline = time.monotonic() + 2 * plan.duration_s + s.timeout_margin_s
    tq: list[Array] = []
    qq: list[Array] = []
    frames = []
    stream = None
    started = False
    try:
        with _program_errors():
            controller.run(init.name, confirm=confirm)
            wait_ended(controller, init.name, deadline, poll_s=s.poll_s)
            tracker.configure(tracker_settings)
            tracker.start()
            started = True
            stream = controller.open_joint_stream()
            controller.run(main.name, confirm=confirm)
            idle = False
            while True:      # one more read after idle: what arrived with the last status
                page = stream.read(s.poll_s)
                if len(page):
                    tq.append(page.t_controller_s)
                    qq.append(page.q)
                frames.extend(tracker.get_frames(s.poll_s))
                if idle:
                    break
                idle = ended(controller, main.name, deadline) is not None
    except BaseException:
        controller.abort()
        raise
    finally:
        if stream is not None:
            stream.close()
        if started:
            tracker.stop()
    if not qq or not frames:
        raise CalibrationError(f"no data: {sum(len(x) for x in qq)} joint samples, "
                               f"{len(frames)} tracker frames")
    return assemble_capture(np.concatenate(tq), np.concatenate(qq), frames, plan, body, K, s)


def assemble_capture(t_q: Array, q: Array, frames, plan: CalibrationPlan, body, K: int,
                     s: RunSettings) -> FrameCapture:
    """Match rests in the joint stream and in the tracker frames to the plan's stations."""
    order = np.argsort(t_q, kind="stable")
    t_q, q = t_q[order], q[order]
    t_f = np.array([f.t_device_s for f in frames])
    k0 = body.first_marker
    markers = np.stack([np.asarray(f.markers_m)[k0:k0 + K] for f in frames])
    poses = np.stack([np.asarray(f.bodies[s.body].T_OT_body) if s.body in f.bodies
                      else np.full((4, 4), np.nan) for f in frames])
    r_q = rests(t_q, _joint_speed(t_q, q), s.rest_joint_speed_rad_s, s.min_rest_s)
    r_f = rests(t_f, _marker_speed(t_f, markers, s.speed_half_window_s), s.rest_marker_speed_m_s,
                s.min_rest_s)
    S = len(plan.q)
    if len(r_q) != S or len(r_f) != S:
        raise CalibrationError(f"found {len(r_q)} rests in the joint stream and {len(r_f)} in "
                               f"the tracker frames, expected one per station ({S})")
    station, rows, qs = [], [], []
    for k, ((a, b), (c, d)) in enumerate(zip(r_q, r_f, strict=True)):
        qk = np.median(q[(t_q >= a) & (t_q <= b)], axis=0)
        err = float(np.max(np.abs(qk - plan.q[k])))
        if err > s.station_tolerance_rad:
            raise CalibrationError(f"station {k}: the robot rested {np.degrees(err):.3f} deg "
                                   "from the planned joints")
        idx = np.flatnonzero((t_f >= c + s.trim_s) & (t_f <= d - s.trim_s))
        station.append(np.full(len(idx), k))
        rows.append(idx)
        qs.append(np.repeat(qk[None], len(idx), axis=0))
    idx = np.concatenate(rows)
    return FrameCapture(station=np.concatenate(station).astype(np.int64), t=t_f[idx],
                        q=np.concatenate(qs), T_OT_HS=poses[idx], markers_OT=markers[idx],
                        markers_HS=np.asarray(body.markers_body_m, dtype=float),
                        source="instruments")
