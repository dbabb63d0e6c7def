"""Plausibility of a recorded humerus trial: catch unit mistakes before they reach the robot.

A trial in millimetres read as metres moves the humerus at hundreds of m/s; times in
milliseconds read as seconds sample at a fraction of a hertz; a time stamp jump of days makes a
resampling allocate terabytes. None of these is a format error (every number parses), so the
readers accept them; the stages that use a trial (``map``, ``library map``, ``motion convert``)
refuse them here with the likely cause, and ``motion info`` lists them.

The bounds are generous for human motion (humerus origin, i.e. the shoulder centre, moves at a
few m/s even in throwing; motion capture samples at 50..2000 Hz; adult humeri are 0.2..0.4 m
long) and stated once in :class:`PlausibilityLimits`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from humrep_lab.errors import InputFormatError
from humrep_lab.motion.trajectory import Trajectory


@dataclass(frozen=True)
class PlausibilityLimits:
    """Bounds beyond which a trial is refused (units in the names)."""

    min_rate_hz: float = 10.0            # below: times in ms read as s?
    max_gap_s: float = 1.0               # a larger jump between two frames is not a recording
    max_speed_m_s: float = 30.0          # humerus origin; above: positions in mm read as m?
    max_extent_m: float = 20.0           # size of the humerus path's bounding box
    humerus_length_m: tuple[float, float] = (0.1, 0.6)


LIMITS = PlausibilityLimits()


def problems(traj: Trajectory, limits: PlausibilityLimits = LIMITS) -> list[str]:
    """What is implausible about ``traj`` (empty when nothing is), one sentence each."""
    out: list[str] = []
    t = np.asarray(traj.times, dtype=float)
    if len(t) >= 2:
        dt = np.diff(t)
        med = float(np.median(dt))
        if med > 0 and 1.0 / med < limits.min_rate_hz:
            out.append(f"sampling rate {1.0 / med:.3g} Hz is below {limits.min_rate_hz:g} Hz "
                       "(times in milliseconds read as seconds?)")
        k = int(np.argmax(dt))
        if dt[k] > limits.max_gap_s:
            out.append(f"a time gap of {dt[k]:.6g} s after t = {t[k]:.6g} s (more than "
                       f"{limits.max_gap_s:g} s between two frames)")
    p = np.asarray(traj.T_lab_humerus, dtype=float)[:, :3, 3]
    ok = np.isfinite(p).all(axis=1)
    if ok.sum() >= 2:
        extent = float(np.max(np.ptp(p[ok], axis=0)))
        if extent > limits.max_extent_m:
            out.append(f"the humerus moves over {extent:.4g} m (more than "
                       f"{limits.max_extent_m:g} m: positions in millimetres read as metres?)")
        if len(t) >= 2:
            both = ok[1:] & ok[:-1]
            dt = np.diff(t)
            good = both & (dt > 0)
            if good.any():
                speed = np.linalg.norm(np.diff(p, axis=0)[good], axis=1) / dt[good]
                peak = float(speed.max())
                if peak > limits.max_speed_m_s:
                    out.append(f"humerus speed up to {peak:.4g} m/s (more than "
                               f"{limits.max_speed_m_s:g} m/s: positions in millimetres read "
                               "as metres?)")
    L = traj.humerus_length
    lo, hi = limits.humerus_length_m
    if L is not None and not lo <= L <= hi:
        out.append(f"humerus length {L:.4g} m is outside {lo:g}..{hi:g} m"
                   + (" (millimetres read as metres?)" if hi < L else ""))
    return out


def check_plausible(traj: Trajectory, path: str | Path,
                    limits: PlausibilityLimits = LIMITS) -> None:
    """Raise one :class:`InputFormatError` naming ``path`` if ``traj`` is implausible."""
    found = problems(traj, limits)
    if found:
        raise InputFormatError("; ".join(found), path=path,
                               expected="a human humerus trial in m and s")
