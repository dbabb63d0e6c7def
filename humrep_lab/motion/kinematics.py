"""Derived kinematics of a Trajectory: velocities, accelerations, humerus elevation, resampling.

**The differentiation scheme** (one for everything, valid for non-uniform times). At frame i the
derivative of a signal f is the exact derivative at t_i of the quadratic through three samples:
(i-1, i, i+1) in the interior -- the non-uniform central difference -- and (0, 1, 2) or
(N-3, N-2, N-1) at the ends -- the second-order one-sided difference. With h1, h2 the two
spacings of the stencil, the interior weights are

    f'_i = -h2/(h1(h1+h2)) f_{i-1} + (h2-h1)/(h1 h2) f_i + h1/(h2(h1+h2)) f_{i+1},

which is second-order accurate and, for uniform spacing, ``(f_{i+1} - f_{i-1}) / 2h``. This is the
same operator as ``numpy.gradient(f, t, edge_order=2)``; it is exact for any quadratic in t
(so constant acceleration gives exact velocities *including the end frames*).

- linear velocity ``v = D[p]``, linear acceleration ``a = D[v]`` (the operator applied twice, so
  a constant acceleration is recovered exactly at every frame, ends included);
- angular velocity, rotation-aware: the stencil neighbours are mapped into the tangent space at
  R_i as lab-frame rotation vectors ``phi_j = log(R_j R_i^T)`` (phi_i = 0), and the same weights
  are applied to them, ``w_i = sum_j c_ij phi_j``. For uniform spacing this is
  ``(log(R_{i+1} R_i^T) - log(R_{i-1} R_i^T)) / 2h``; it is exact for a constant angular velocity
  about a fixed axis and never differentiates matrix elements (unlike the reference's
  ``Rdot R^T``). It needs less than pi rad of rotation between frames of one stencil;
- angular acceleration ``alpha = D[w]``.

Lab quantities are expressed in the lab frame; body quantities are the same vectors in humerus
axes: ``x_body = R^T x_lab`` (so ``v_body`` is the velocity of the humerus origin in humerus axes,
not the derivative of a body-frame position). Because ``R^T Rdot`` is skew, ``alpha_body`` is
also the time derivative of ``w_body``. All in SI: m/s, m/s^2, rad/s, rad/s^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.errors import KinematicsError
from humrep_lab.geometry import interpolate_poses, log_so3
from humrep_lab.motion.trajectory import Trajectory

Array = NDArray[np.float64]

MIN_FRAMES = 3  # a three-point stencil needs three samples


def _stencil(times: Array) -> tuple[Array, Array]:
    """Indices (N, 3) and weights (N, 3) of the three-point first-derivative stencil."""
    t = np.asarray(times, dtype=float)
    n = len(t)
    if n < MIN_FRAMES:
        raise KinematicsError(
            f"derivatives need at least {MIN_FRAMES} frames (second-order stencil), got {n}")
    dt = np.diff(t)
    if not np.all(dt > 0) or not np.all(np.isfinite(t)):
        raise KinematicsError("times: expected finite, strictly increasing values")
    centre = np.clip(np.arange(n), 1, n - 2)        # stencil centre: i, or 1 / N-2 at the ends
    idx = centre[:, None] + np.array([-1, 0, 1])
    h1 = dt[centre - 1]
    h2 = dt[centre]
    # Derivative at t_i of the Lagrange quadratic through t_{c-1}, t_c, t_{c+1}:
    # x = t_i - t_c is -h1 (start), 0 (interior) or +h2 (end).
    x = t - t[centre]
    # l_k'(x) for nodes at -h1, 0, +h2
    w_m = (2 * x - h2) / (h1 * (h1 + h2))
    w_0 = -(2 * x + h1 - h2) / (h1 * h2)
    w_p = (2 * x + h1) / (h2 * (h1 + h2))
    return idx, np.stack([w_m, w_0, w_p], axis=1)


def derivative(times: ArrayLike, values: ArrayLike) -> Array:
    """First time derivative of ``values`` (N, ...) sampled at ``times`` (N,), same shape.

    Three-point scheme of this module (central inside, second-order one-sided at the ends,
    non-uniform spacing allowed). Needs N >= 3; raises :class:`KinematicsError` otherwise.
    """
    t = np.asarray(times, dtype=float)
    f = np.asarray(values, dtype=float)
    if t.ndim != 1 or len(f) != len(t):
        raise KinematicsError(f"values: expected ({len(t)}, ...) to match times, got {f.shape}")
    idx, w = _stencil(t)
    w = w.reshape(w.shape + (1,) * (f.ndim - 1))
    return (f[idx] * w).sum(axis=1)


def angular_velocity(times: ArrayLike, R: ArrayLike) -> Array:
    """Angular velocity (N, 3) in rad/s, in the frame the rotations R (N, 3, 3) are expressed in.

    For ``R = R_lab_body`` this is the spatial (lab-frame) angular velocity ``w`` with
    ``Rdot = skew(w) R``; see the module docstring for the rotation-aware stencil.
    """
    t = np.asarray(times, dtype=float)
    R = np.asarray(R, dtype=float)
    if R.ndim != 3 or R.shape[1:] != (3, 3) or len(R) != len(t):
        raise KinematicsError(f"R: expected ({len(t)}, 3, 3), got {R.shape}")
    idx, w = _stencil(t)
    RiT = np.swapaxes(R, -1, -2)[:, None]                   # (N, 1, 3, 3)
    phi = log_so3(R[idx] @ RiT)                              # (N, 3, 3): log(R_j R_i^T)
    return np.einsum("nk,nkj->nj", w, phi)


@dataclass(frozen=True, eq=False)
class Kinematics:
    """Velocities and accelerations of the humerus, each (N, 3), SI units.

    ``*_lab``: expressed in the lab frame; ``*_body``: the same vectors in humerus axes
    (``R_lab_humerus^T x_lab``). ``v``/``a`` are of the humerus origin (glenohumeral centre),
    ``w``/``alpha`` are the humerus angular velocity and acceleration.
    """

    times: Array
    v_lab: Array
    a_lab: Array
    w_lab: Array
    alpha_lab: Array
    v_body: Array
    a_body: Array
    w_body: Array
    alpha_body: Array

    @property
    def speed(self) -> Array:
        """Linear speed of the humerus origin (N,) in m/s."""
        return np.linalg.norm(self.v_lab, axis=1)

    @property
    def angular_speed(self) -> Array:
        """Angular speed of the humerus (N,) in rad/s."""
        return np.linalg.norm(self.w_lab, axis=1)


def kinematics(traj: Trajectory) -> Kinematics:
    """Humerus linear/angular velocity and acceleration in lab and body axes (needs N >= 3)."""
    t = traj.times
    T = traj.T_lab_humerus
    if not np.all(np.isfinite(T)):
        raise KinematicsError("T_lab_humerus: expected finite poses (fill gaps first)")
    R = T[:, :3, :3]
    p = T[:, :3, 3]
    v = derivative(t, p)
    a = derivative(t, v)
    w = angular_velocity(t, R)
    alpha = derivative(t, w)
    RT = np.swapaxes(R, -1, -2)

    def body(x: Array) -> Array:
        return np.einsum("nij,nj->ni", RT, x)

    return Kinematics(times=t.copy(), v_lab=v, a_lab=a, w_lab=w, alpha_lab=alpha,
                      v_body=body(v), a_body=body(a), w_body=body(w), alpha_body=body(alpha))


def _angle_between(u: Array, v: Array) -> Array:
    """Angle (N,) in [0, pi] between vectors (N, 3); robust near 0 and pi (atan2 form)."""
    cross = np.linalg.norm(np.cross(u, v), axis=-1)
    dot = np.einsum("ni,ni->n", u, v)
    return np.arctan2(cross, dot)


def humerus_elevation(traj: Trajectory) -> Array:
    """Humerus elevation (N,) in rad, in [0, pi].

    The angle between the shaft pointing distally (-z of the humerus frame) and the thorax's
    inferior direction (-y of the ISB thorax frame, y up the spine) when ``T_lab_thorax`` is
    present, else the lab's down direction (-z, the lab is z-up). 0 = arm hanging, pi/2 = arm
    horizontal. Frames whose thorax rotation is NaN give NaN.
    """
    distal = -traj.T_lab_humerus[:, :3, 2]
    if traj.T_lab_thorax is not None:
        down = -traj.T_lab_thorax[:, :3, 1]
    else:
        down = np.broadcast_to([0.0, 0.0, -1.0], distal.shape)
    return _angle_between(distal, down)


def resample(traj: Trajectory, rate_hz: float) -> Trajectory:
    """The trajectory on a uniform grid ``t0 + k / rate_hz`` (k = 0, 1, ... up to the last time).

    Poses by SE(3) interpolation (linear position, slerp rotation) of humerus and thorax;
    events, metadata and the time origin are kept. A single frame stays a single frame.
    """
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz: expected a finite rate > 0 Hz, got {rate_hz!r}")
    n = len(traj)
    if n == 0:
        raise ValueError("resample: the trajectory has no frames")
    t = traj.times
    span = float(t[-1] - t[0])
    # frames that fit in the span; the 1e-9 guards against k/rate landing a hair past t_end
    count = int(np.floor(span * rate_hz * (1 + 1e-12) + 1e-9)) + 1
    new_t = t[0] + np.arange(count) / float(rate_hz)
    new_t = np.minimum(new_t, t[-1])
    hum = interpolate_poses(t, traj.T_lab_humerus, new_t)
    tho = None
    if traj.T_lab_thorax is not None:
        tho = interpolate_poses(t, traj.T_lab_thorax, new_t)
    return traj.replace(times=new_t, T_lab_humerus=hum, T_lab_thorax=tho)
