"""Ramp-up / slow-down augmentation (seed_pipeline.md §2, the paper's "artificial ramp-up").

A trial that starts or ends in motion (jogging, internal rotation) is extended by ``n`` frames
at each end during which every dimension comes to rest. For each of the 3 translational and 3
rotational dimensions the velocity follows the reference's cubic

    v(t) = v0 + a0 t + b2 t² + b3 t³,  b2 = -(3 v0 + 2 a0 tf) / tf²,  b3 = (2 v0 + a0 tf) / tf³,

with ``v(0) = v0``, ``v'(0) = a0`` (the trajectory's boundary velocity and acceleration) and
``v(tf) = v'(tf) = 0``; ``tf = -n dt`` before the first frame, ``+n dt`` after the last. The
position is its closed-form integral (a quartic). Orientation: instead of integrating the
quaternion ODE with ode45 (RelTol 1e-3, never renormalised, §14.2.2), the same quartic is
applied to the rotation vector ``φ(t)`` of ``R(t) R_bᵀ`` (spatial, relative to the boundary
frame) and ``R(t) = exp(φ(t)) R_b`` in closed form. Since the spatial angular velocity is
``ω = J_l(φ) φ'`` and ``J_l(0) = I``, ``φ'(0) = ω0`` and ``φ''(0) = ω'(0)`` match the
trajectory exactly, and ``φ'(tf) = φ''(tf) = 0`` gives ``ω = ω' = 0`` at the ends. Every frame
is an exact rotation (orthonormal to round-off), with no integration drift.

Boundary velocity and acceleration come from a least-squares cubic through the boundary sample
over the ``fit_frames`` frames next to it (exact for cubic motion), not from the one-sided
``gradient``/``del2`` stencils of the reference. All six dimensions use the same ``n`` (the
reference silently used only ``augmentNumPoints(1)``); original frames are copied unchanged.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import exp_so3, make_pose
from humrep_lab.motion.smoothing import continuous_rotvecs, uniform_period
from humrep_lab.motion.trajectory import Trajectory

Array = NDArray[np.float64]

FIT_FRAMES = 7   # frames used to estimate the boundary velocity and acceleration


def ramp_coefficients(v0: ArrayLike, a0: ArrayLike, tf: float) -> tuple[Array, Array]:
    """``(b2, b3)`` of the rest-bringing cubic velocity (closed form of the 2×2 system)."""
    v0 = np.asarray(v0, dtype=float)
    a0 = np.asarray(a0, dtype=float)
    if tf == 0:
        raise ValueError("tf: the ramp duration must be non-zero")
    b2 = -(3.0 * v0 + 2.0 * a0 * tf) / tf**2
    b3 = (2.0 * v0 + a0 * tf) / tf**3
    return b2, b3


def ramp_profile(v0: ArrayLike, a0: ArrayLike, tf: float, t: ArrayLike
                 ) -> tuple[Array, Array, Array]:
    """Displacement, velocity and acceleration of the ramp at times ``t`` (M,).

    ``v0``, ``a0`` are (D,) boundary velocity (units/s) and acceleration (units/s²); ``t`` runs
    from 0 (the boundary) towards ``tf``. Returns three (M, D) arrays; the displacement is
    0 at ``t = 0``. Beyond ``tf`` the ramp is at rest (held), so any ``t`` is valid.
    """
    v0 = np.atleast_1d(np.asarray(v0, dtype=float))
    a0 = np.atleast_1d(np.asarray(a0, dtype=float))
    b2, b3 = ramp_coefficients(v0, a0, tf)
    t = np.asarray(t, dtype=float)
    t = np.where(np.abs(t) > abs(tf), tf, t)[:, None]   # hold after tf (by value, not ==)
    d = v0 * t + a0 * t**2 / 2 + b2 * t**3 / 3 + b3 * t**4 / 4
    v = v0 + a0 * t + b2 * t**2 + b3 * t**3
    a = a0 + 2 * b2 * t + 3 * b3 * t**2
    return d, v, a


def boundary_derivatives(x: ArrayLike, dt: float, fit_frames: int = FIT_FRAMES
                         ) -> tuple[Array, Array]:
    """Velocity and acceleration at sample 0 of ``x`` (M, D) sampled every ``dt`` s.

    Least-squares cubic ``x(s) = x0 + c1 s + c2 s² + c3 s³`` through ``x[0]`` over the first
    ``fit_frames`` samples (``dt`` may be negative for a sequence going back in time).
    Returns ``(c1, 2 c2)``.
    """
    x = np.asarray(x, dtype=float)
    m = min(fit_frames, len(x))
    if m < 4:
        raise InputFormatError(f"{len(x)} frames are too few to estimate the end velocity",
                               field="frames", expected=f"at least 4 (fit_frames={fit_frames})")
    s = np.arange(m) * dt
    A = np.stack([s, s**2, s**3], axis=1)
    coef, *_ = np.linalg.lstsq(A, x[:m] - x[0], rcond=None)
    return coef[0], 2.0 * coef[1]


def _side(T: Array, dt: float, n: int, fit_frames: int) -> Array:
    """``n`` ramp frames beyond ``T[0]``, ordered outward, ``dt`` s apart (``dt < 0``: before).

    ``T`` starts at the boundary frame and runs into the data, i.e. with time step ``-dt``.
    """
    Tb = T[0]
    m = min(fit_frames, len(T))
    p = T[:m, :3, 3]
    phi = continuous_rotvecs(T[:m, :3, :3] @ Tb[:3, :3].T)   # spatial, relative to T_b
    v0, a0 = boundary_derivatives(np.concatenate([p, phi], axis=1), -dt, fit_frames)
    tf = n * dt
    t = np.arange(1, n + 1) * dt
    d, _, _ = ramp_profile(v0, a0, tf, t)
    R = exp_so3(d[:, 3:]) @ Tb[:3, :3]
    return make_pose(R, Tb[:3, 3] + d[:, :3])


def augment(traj: Trajectory, n_frames: int, *, fit_frames: int = FIT_FRAMES) -> Trajectory:
    """Add a ramp-up of ``n_frames`` before and a slow-down of ``n_frames`` after ``traj``.

    The result has ``N + 2 n_frames`` frames, starts and ends at rest (zero analytic velocity
    and acceleration in all six dimensions), joins the original frames with continuous velocity
    and acceleration, and contains the original frames and times unchanged. Times are extended
    by ``n_frames · dt`` on each side. A thorax is held at its first/last pose in the added
    frames. Requires uniform sampling and finite end frames.
    """
    if int(n_frames) != n_frames or n_frames < 0:
        raise InputFormatError(f"{n_frames!r}", field="augment", expected="an integer >= 0")
    n = int(n_frames)
    if n == 0:
        return traj
    dt = uniform_period(traj, "augmentation")
    T = traj.T_lab_humerus
    m = min(fit_frames, len(T))
    if len(T) < 4:
        raise InputFormatError(f"augmentation needs at least 4 frames, got {len(T)}",
                               field="frames")
    ends = np.concatenate([T[:m], T[-m:]])
    if not np.isfinite(ends).all():
        raise InputFormatError(
            f"augmentation: the {m} frames at each end must be finite (NaN/inf found)",
            path=traj.source or None, field="T_lab_humerus")
    pre = _side(T, -dt, n, fit_frames)[::-1]
    post = _side(T[::-1], dt, n, fit_frames)
    humerus = np.concatenate([pre, T, post])
    thorax = None
    if traj.T_lab_thorax is not None:
        Th = traj.T_lab_thorax
        thorax = np.concatenate([np.repeat(Th[:1], n, 0), Th, np.repeat(Th[-1:], n, 0)])
    k = np.arange(1, n + 1)
    times = np.concatenate([traj.times[0] - dt * k[::-1], traj.times, traj.times[-1] + dt * k])
    return traj.replace(times=times, T_lab_humerus=humerus, T_lab_thorax=thorax)
