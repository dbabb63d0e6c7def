"""Loads at the bone-implant interface of an idealised osseointegrated prosthesis.

The reference study (Aliaj et al. 2020 §2.8, Table 1; seed_pipeline.md §12; kinematics.md §6)
compares the loads that the desired (motion-capture) and the achieved (robot, optically tracked)
humerus kinematics would put on a transhumeral osseointegrated implant at the 25 % amputation
level. This module reproduces that computation.

**Model**: :class:`humrep_lab.cell.prosthesis.ProsthesisModel` (the same description the
specimen's collision geometry uses; re-exported here).

**Inverse dynamics** (:func:`interface_loads`). Newton–Euler on the lumped body. The input is the
humerus kinematics from :func:`humrep_lab.motion.kinematics.kinematics`, so the kinematics and
the kinetics use the same differentiation scheme. That input is the linear acceleration ``a`` of
the GH centre and the angular velocity ω and acceleration α. With ``r = h + c`` (GH centre →
CoM) and ``c`` (interface → CoM), both constant in humerus axes, and ``g_vec = (0, 0, −g)`` in
the z-up lab:

    F = m (a + α × r + ω × (ω × r) − g_vec)
    M = I_c α + ω × (I_c ω) + c × F          (about the interface)

The computation is done in humerus (body) axes, where ``I_c`` is constant, and rotated to the lab.
**Sign convention:** F and M are the load that the **bone applies to the prosthesis** at the
interface. With the arm hanging at rest, the bone holds the prosthesis up, so F = +m g along +z
(proximal) and the axial force is positive. So a positive axial force is **tension** of the
interface: the weight and inertia of the prosthesis pull it distally, out of the bone, and the
bone holds it. A negative one is compression, where the prosthesis is pushed into the bone, as in
an overhead arm. Reported scalars: **axial force** = F_z (body), **bending moment**
= √(M_x² + M_y²) (body, ≥ 0), **torsional moment** = M_z (body), and the magnitudes |F| and |M|.

**Comparison** (:func:`kinetic_errors`). This follows ``computeKineticsStatistics.m``
(seed_pipeline.md §12), with d = desired − achieved. It reports the normalised MAE and the
normalised **error-at-peak**, |d| at the time of the largest desired |value|, plus the same at
the top-5 desired peaks. Values are percentages of the span. The span is max − min of the desired
signal in the window, except for the bending moment, where it is the desired **max**, as in the
reference.

Units: SI throughout (s, m, kg, N, N·m, rad).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import find_peaks

from humrep_lab.cell.prosthesis import (  # re-exported: the model lives with the specimen
    ELBOW_FLEXION_DEG,
    JUG_ACTIVITIES,
    ProsthesisModel,
    Segment,
    cylinder_inertia,
    parallel_axis,
)
from humrep_lab.errors import InputFormatError, KinematicsError
from humrep_lab.motion.activities import Activity, parse_activity
from humrep_lab.motion.kinematics import Kinematics, kinematics
from humrep_lab.motion.trajectory import Trajectory

Array = NDArray[np.float64]

# -- loads -----------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Loads:
    """Interface loads over time: the load the **bone applies to the prosthesis**.

    ``force_*`` (N, 3) in N, and ``moment_*`` (N, 3) in N·m about the interface point. ``*_body``
    are in humerus axes (z proximal along the shaft) and ``*_lab`` in the lab frame (z up).
    """

    times: Array
    force_body: Array
    moment_body: Array
    force_lab: Array
    moment_lab: Array

    def __len__(self) -> int:
        return len(self.times)

    @property
    def axial_force(self) -> Array:
        """F_z in humerus axes (N,), N. Positive = tension of the interface (hanging arm)."""
        return self.force_body[:, 2]

    @property
    def bending_moment(self) -> Array:
        """√(M_x² + M_y²) in humerus axes (N,), N·m, ≥ 0."""
        return np.hypot(self.moment_body[:, 0], self.moment_body[:, 1])

    @property
    def torsional_moment(self) -> Array:
        """M_z in humerus axes (N,), N·m (right-handed about the proximal shaft axis)."""
        return self.moment_body[:, 2]

    @property
    def force_magnitude(self) -> Array:
        """|F| (N,), N."""
        return np.linalg.norm(self.force_body, axis=1)

    @property
    def moment_magnitude(self) -> Array:
        """|M| (N,), N·m."""
        return np.linalg.norm(self.moment_body, axis=1)

    def scalar(self, name: str) -> Array:
        """One of :data:`QUANTITIES` by name."""
        if name not in QUANTITIES:
            raise InputFormatError(f"{name!r}", field="quantity", expected=f"one of {QUANTITIES}")
        return getattr(self, name)

    def peaks(self) -> dict[str, float]:
        """Peak loads: the largest |axial force| and |torsion|, the max bending moment and the
        max magnitudes (N, N·m), and the signed axial extremes."""
        ax = self.axial_force
        return {"axial_force_max": float(ax.max()), "axial_force_min": float(ax.min()),
                "axial_force_peak": float(np.abs(ax).max()),
                "bending_moment_max": float(self.bending_moment.max()),
                "torsional_moment_peak": float(np.abs(self.torsional_moment).max()),
                "force_magnitude_max": float(self.force_magnitude.max()),
                "moment_magnitude_max": float(self.moment_magnitude.max())}

    def at(self, times: ArrayLike) -> Loads:
        """The loads linearly interpolated, component by component, at ``times`` (s). Those
        times must lie within ``[times[0], times[-1]]``. The scalars are then derived from the
        interpolated vectors."""
        t = np.asarray(times, dtype=float)
        if t.ndim != 1:
            raise InputFormatError(f"shape {t.shape}", field="times", expected="(N,)")
        lo, hi = self.times[0], self.times[-1]
        tol = 1e-9 * max(1.0, abs(hi - lo))
        if len(t) and (t.min() < lo - tol or t.max() > hi + tol):
            raise InputFormatError(f"{t.min():g}-{t.max():g} s outside {lo:g}-{hi:g} s",
                                   field="times", expected="times within the loads' span")

        def interp(x: Array) -> Array:
            return np.stack([np.interp(t, self.times, x[:, k]) for k in range(3)], axis=1)

        return Loads(times=t.copy(), force_body=interp(self.force_body),
                     moment_body=interp(self.moment_body), force_lab=interp(self.force_lab),
                     moment_lab=interp(self.moment_lab))


QUANTITIES: tuple[str, ...] = ("axial_force", "bending_moment", "torsional_moment",
                               "force_magnitude", "moment_magnitude")
UNITS: dict[str, str] = {"axial_force": "N", "bending_moment": "N·m", "torsional_moment": "N·m",
                         "force_magnitude": "N", "moment_magnitude": "N·m"}
# Quantities whose span is the max (not max − min) of the desired signal (§12).
SPAN_IS_MAX: frozenset[str] = frozenset({"bending_moment"})
# Signed quantities: errors at the desired max and at the desired min are reported too (the
# reference splits the IR torsion like this).
SIGNED: frozenset[str] = frozenset({"axial_force", "torsional_moment"})


def _cross(a: Array, b: Array) -> Array:
    """Row-wise cross product of (N, 3) and (N, 3) or (3,) arrays (faster than np.cross)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def loads_from_kinematics(R_lab_humerus: ArrayLike, kin: Kinematics,
                          model: ProsthesisModel) -> Loads:
    """Newton–Euler on the lumped body from already-computed humerus kinematics.

    ``R_lab_humerus`` (N, 3, 3) are the humerus orientations. ``kin`` gives the GH-centre
    acceleration and the humerus ω and α in body axes. See the module docstring for the
    equations and the sign convention.
    """
    R = np.asarray(R_lab_humerus, dtype=float)
    n = len(kin.times)
    if R.shape != (n, 3, 3):
        raise KinematicsError(f"R_lab_humerus: expected ({n}, 3, 3), got {R.shape}")
    m = model.mass
    c = model.com
    r = model.interface_offset + c                 # GH centre → CoM, humerus axes
    inertia = model.inertia
    w, alpha = kin.w_body, kin.alpha_body
    g_body = -model.g * R[:, 2, :]                 # Rᵀ (0, 0, −g)
    a_com = kin.a_body + _cross(alpha, r) + _cross(w, _cross(w, r))
    force_b = m * (a_com - g_body)
    moment_b = alpha @ inertia + _cross(w, w @ inertia) + _cross(c, force_b)   # I symmetric
    force_lab = np.einsum("nij,nj->ni", R, force_b)
    moment_lab = np.einsum("nij,nj->ni", R, moment_b)
    return Loads(times=np.asarray(kin.times, dtype=float).copy(), force_body=force_b,
                 moment_body=moment_b, force_lab=force_lab, moment_lab=moment_lab)


def interface_loads(times: ArrayLike, T_lab_humerus: ArrayLike,
                    model: ProsthesisModel) -> Loads:
    """Interface loads (the bone on the prosthesis) for a humerus motion.

    ``times`` (N,) s, strictly increasing, N ≥ 3. ``T_lab_humerus`` (N, 4, 4) are the humerus
    poses in the z-up lab frame (m), with the origin at the GH centre and z proximal. The poses
    are differentiated with :func:`humrep_lab.motion.kinematics.kinematics` (three-point scheme,
    non-uniform times allowed). Raises :class:`KinematicsError` for non-finite poses or too few
    frames.
    """
    traj = Trajectory(times=np.asarray(times, dtype=float), T_lab_humerus=T_lab_humerus)
    return loads_from_kinematics(traj.T_lab_humerus[:, :3, :3], kinematics(traj), model)


def trajectory_loads(traj: Trajectory, model: ProsthesisModel | None = None) -> Loads:
    """Interface loads for a :class:`Trajectory`. Without ``model``, the model is
    :meth:`ProsthesisModel.for_activity` of the trajectory's activity and humerus length."""
    if model is None:
        from humrep_lab.motion.activities import activity_of
        if traj.humerus_length is None:
            raise InputFormatError("the trajectory has no humerus_length; pass a model",
                                   field="humerus_length")
        model = ProsthesisModel.for_activity(activity_of(traj), traj.humerus_length)
    return interface_loads(traj.times, traj.T_lab_humerus, model)


# -- comparison ------------------------------------------------------------------------------
def _peak_settings(activity: Activity | None, name: str) -> tuple[float, float]:
    """(prominence, width) for ``findpeaks`` on the desired signal (seed_pipeline.md §12)."""
    if activity is Activity.IR:
        return 0.2, 2.0
    if activity is Activity.JJ and name == "bending_moment":
        return 1.0, 15.0
    return 1.0, 5.0


def _window_indices(n: int, window: tuple[int, int] | slice | None) -> Array:
    if window is None:
        return np.arange(n)
    if isinstance(window, slice):
        idx = np.arange(n)[window]
    else:
        start, end = window
        if not (0 <= start < end <= n):
            raise InputFormatError(f"{window!r} for {n} frames", field="window",
                                   expected="0 <= start < end <= N (half-open frame range)")
        idx = np.arange(start, end)
    if len(idx) == 0:
        raise InputFormatError(f"{window!r} selects no frames", field="window")
    return idx


def _take(loads: Loads, idx: Array) -> Loads:
    return Loads(times=loads.times[idx], force_body=loads.force_body[idx],
                 moment_body=loads.moment_body[idx], force_lab=loads.force_lab[idx],
                 moment_lab=loads.moment_lab[idx])


def _pct(value: float, span: float) -> float:
    return float(100.0 * value / span) if span > 0 else float("nan")


def kinetic_errors(desired: Loads, achieved: Loads, window: tuple[int, int] | slice | None = None,
                   *, activity: Activity | str | None = None, top: int = 5,
                   peak_distance: int = 10) -> dict[str, dict[str, Any]]:
    """Errors of the achieved loads against the desired ones, per quantity of :data:`QUANTITIES`.

    **Time base.** ``achieved`` should be aligned to ``desired`` by the caller. If its times
    differ from ``desired.times``, it is linearly interpolated onto them (:meth:`Loads.at`).
    Desired frames outside the achieved time span are left out of the statistics.

    ``window`` selects desired frames: a half-open ``(start, end)`` frame range or a slice. The
    default is all frames. With d = desired − achieved, each quantity gets (in its unit, with
    ``*_pct`` = % of span):

    - ``span``: max − min of the desired signal in the window. For the bending moment it is the
      desired max (seed_pipeline.md §12).
    - ``mae``, ``rms``, ``mean``, ``max_abs`` of d, and ``mae_pct`` (the normalised MAE).
    - ``error_at_peak``: |d| at the frame of the largest desired |value|. Also ``peak_time``
      (s), ``peak_desired``, ``peak_achieved`` and ``error_at_peak_pct`` (the normalised
      error-at-peak of the paper).
    - ``top_times``, ``top_errors`` and ``top_errors_pct``: the same at up to ``top`` desired
      peaks. These are local maxima of |desired|, found with ``scipy.signal.find_peaks``
      (``distance=peak_distance`` frames, and the reference's prominence/width: 1 / 5, or 0.2 / 2
      for IR, and width 15 for the JJ bending moment), ordered by height. ``top_mean_pct`` is
      their mean. The lists are not zero-padded (the reference padded with zeros, which biased
      the means low).
    - signed quantities (axial force, torsion) also get ``error_at_max`` / ``error_at_min``:
      |d| at the desired max and at the desired min (the IR "first/second half" split).
    - ``n_frames``, ``t_start``, ``t_end``: the frames used.
    """
    act = None if activity is None else (
        activity if isinstance(activity, Activity) else parse_activity(activity))
    idx = _window_indices(len(desired), window)
    same_base = len(achieved.times) == len(desired.times) and np.allclose(
        achieved.times, desired.times, rtol=0, atol=1e-9)
    if not same_base:
        lo, hi = achieved.times[0], achieved.times[-1]
        t_d = desired.times[idx]
        idx = idx[(t_d >= lo) & (t_d <= hi)]
    if len(idx) < 2:
        raise InputFormatError(f"{len(idx)} desired frame(s) to compare (window and achieved "
                               "span)", field="window", expected="at least 2 frames")
    t = desired.times[idx]
    # achieved on the windowed desired frames: sliced, or interpolated onto their times
    ach = _take(achieved, idx) if same_base else achieved.at(t)
    out: dict[str, dict[str, Any]] = {}
    for name in QUANTITIES:
        des = desired.scalar(name)[idx]
        got = ach.scalar(name)
        d = des - got
        ad = np.abs(d)
        span = float(des.max()) if name in SPAN_IS_MAX else float(des.max() - des.min())
        mae = float(ad.mean())
        k = int(np.argmax(np.abs(des)))
        stats: dict[str, Any] = {
            "unit": UNITS[name], "n_frames": len(idx), "t_start": float(t[0]),
            "t_end": float(t[-1]), "span": span, "mae": mae, "mae_pct": _pct(mae, span),
            "rms": float(np.sqrt(np.mean(d * d))), "mean": float(d.mean()),
            "max_abs": float(ad.max()), "error_at_peak": float(ad[k]),
            "error_at_peak_pct": _pct(float(ad[k]), span), "peak_time": float(t[k]),
            "peak_desired": float(des[k]), "peak_achieved": float(got[k]),
        }
        prominence, width = _peak_settings(act, name)
        pk, _ = find_peaks(np.abs(des), distance=max(1, int(peak_distance)),
                               prominence=prominence, width=width)
        order = np.argsort(-np.abs(des[pk]), kind="stable")[:top]
        pk = pk[order]
        stats["top_times"] = [float(x) for x in t[pk]]
        stats["top_errors"] = [float(x) for x in ad[pk]]
        stats["top_errors_pct"] = [_pct(float(x), span) for x in ad[pk]]
        stats["top_mean_pct"] = (float(np.mean(stats["top_errors_pct"])) if len(pk)
                                 else float("nan"))
        if name in SIGNED:
            stats["error_at_max"] = float(ad[int(np.argmax(des))])
            stats["error_at_min"] = float(ad[int(np.argmin(des))])
            stats["error_at_max_pct"] = _pct(stats["error_at_max"], span)
            stats["error_at_min_pct"] = _pct(stats["error_at_min"], span)
        out[name] = stats
    return out


__all__ = [
    "ELBOW_FLEXION_DEG",
    "JUG_ACTIVITIES",
    "QUANTITIES",
    "Loads",
    "ProsthesisModel",
    "Segment",
    "cylinder_inertia",
    "interface_loads",
    "kinetic_errors",
    "loads_from_kinematics",
    "parallel_axis",
    "trajectory_loads",
]
