"""Kinematic signals compared by the verification: pose, velocity and acceleration of the humerus.

Everything here is SI (m, rad, s) and starts from humerus poses ``T_lab_humerus`` (N, 4, 4).

* **Pose** (paper Eqs 10-11): the translation relative to a reference waypoint, ``p_i - p_ref``
  (m), and the rotation relative to the reference orientation as a *continuous* rotation vector
  of the extrinsic (lab-frame) difference ``R_i R_ref^T`` (rad, unwrapped past pi, see
  :func:`humrep_lab.motion.smoothing.continuous_rotvecs`).
* **Velocities and accelerations** (lab frame): ``v = D[p]``, ``a = D[v]``, ``w`` the spatial
  angular velocity (rotation-aware stencil), ``alpha = D[w]``, all with the three-point scheme of
  :mod:`humrep_lab.motion.kinematics` (non-uniform times allowed).
* **Axes**: lab vectors are finally expressed in the axes of the *initial thorax* of the desired
  trial, ordered (ML, AP, IS). With the ISB thorax frame (X forward, Y up, Z to the subject's
  right): ``ML = Z_thorax`` (+ right), ``AP = X_thorax`` (+ anterior), ``IS = Y_thorax``
  (+ superior). When the desired trial has no thorax the lab axes are used instead, in the order
  (x, y, z) -> (ML, AP, IS) (the lab is z-up, so only IS keeps its anatomical meaning) and the
  result says ``axes = "lab"``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.errors import HumrepError
from humrep_lab.geometry import inv, log_so3
from humrep_lab.motion.kinematics import angular_velocity, derivative
from humrep_lab.motion.smoothing import continuous_rotvecs
from humrep_lab.motion.trajectory import Trajectory

Array = NDArray[np.float64]
Axes = Literal["thorax", "lab"]

VARIABLES = ("position", "orientation", "linear_velocity", "angular_velocity",
             "linear_acceleration", "angular_acceleration")
"""The six compared variables, in the order of the file contract."""
AXES = ("ML", "AP", "IS")
UNITS = {"position": "m", "orientation": "rad", "linear_velocity": "m/s",
         "angular_velocity": "rad/s", "linear_acceleration": "m/s^2",
         "angular_acceleration": "rad/s^2"}


class VerificationError(HumrepError, ValueError):
    """The desired and achieved trajectories cannot be compared (no overlap, too few frames,
    no correlation, non-finite poses, ...)."""


@dataclass(frozen=True, eq=False)
class Signals:
    """The six variables (N, 3) each, in one set of axes (lab, or (ML, AP, IS)), SI units."""

    position: Array
    orientation: Array
    linear_velocity: Array
    angular_velocity: Array
    linear_acceleration: Array
    angular_acceleration: Array

    def __getitem__(self, name: str) -> Array:
        if name not in VARIABLES:
            raise KeyError(name)
        return getattr(self, name)

    def __len__(self) -> int:
        return len(self.position)

    def rotated(self, A: ArrayLike) -> Signals:
        """Every vector re-expressed as ``A @ x`` (A (3, 3): rows are the new axes in the old)."""
        A = np.asarray(A, dtype=float)
        return Signals(**{v: self[v] @ A.T for v in VARIABLES})

    def take(self, idx: ArrayLike) -> Signals:
        """The rows ``idx`` (a slice, mask or index array) of every variable."""
        return Signals(**{v: self[v][idx] for v in VARIABLES})


def check_finite_poses(T: Array, what: str) -> None:
    """Raise :class:`VerificationError` naming the first non-finite frames of ``T``."""
    bad = np.flatnonzero(~np.isfinite(T).all(axis=(1, 2)))
    if len(bad):
        raise VerificationError(f"{what}: {len(bad)} pose(s) are NaN/inf (frames "
                                f"{bad[:5].tolist()}); gap-fill or window them out first")


def pose_signals(T: Array, T_ref: Array) -> tuple[Array, Array]:
    """Position ``p_i - p_ref`` (N, 3) in m and continuous rotation vectors of
    ``R_i R_ref^T`` (N, 3) in rad, lab frame, for poses ``T`` (N, 4, 4) and a reference (4, 4)."""
    p = T[:, :3, 3] - T_ref[:3, 3]
    w = continuous_rotvecs(T[:, :3, :3] @ T_ref[:3, :3].T)
    return p, w


def kinematic_signals(times: Array, T: Array, T_ref: Array) -> Signals:
    """All six variables (lab frame) of poses ``T`` (N, 4, 4) at ``times`` (N,) s, pose relative
    to ``T_ref`` (4, 4). Needs N >= 3."""
    if len(times) < 3:
        raise VerificationError(f"kinematics need at least 3 frames, got {len(times)}")
    p, w = pose_signals(T, T_ref)
    v = derivative(times, T[:, :3, 3])
    om = angular_velocity(times, T[:, :3, :3])
    return Signals(position=p, orientation=w, linear_velocity=v, angular_velocity=om,
                   linear_acceleration=derivative(times, v),
                   angular_acceleration=derivative(times, om))


def thorax_axes(traj: Trajectory) -> tuple[Array, Axes]:
    """The (3, 3) matrix A whose rows are the ML, AP, IS axes in lab coordinates, and its kind.

    Initial thorax of ``traj`` (its first frame with a finite thorax rotation):
    rows ``Z_T, X_T, Y_T`` of ISB (ML + right, AP + anterior, IS + superior); a lab vector x
    becomes ``A @ x``. Without a thorax (or no finite thorax frame): the identity, ``"lab"``.
    """
    if traj.T_lab_thorax is not None:
        R = traj.T_lab_thorax[:, :3, :3]
        ok = np.flatnonzero(np.isfinite(R).all(axis=(1, 2)))
        if len(ok):
            R0 = R[ok[0]]
            return R0[:, [2, 0, 1]].T.copy(), "thorax"
    return np.eye(3), "lab"


def nearest_equivalent_rotvecs(w: Array, ref: Array) -> Array:
    """Per row, the rotation vector equivalent to ``w`` (same rotation: ``w + 2 pi k w/|w|``,
    k in -1, 0, 1) closest to ``ref``; keeps two unwrapped sequences on the same branch."""
    theta = np.linalg.norm(w, axis=1, keepdims=True)
    axis = np.divide(w, theta, out=np.zeros_like(w), where=theta > 1e-12)
    cands = w[None] + 2 * np.pi * np.array([-1.0, 0.0, 1.0])[:, None, None] * axis[None]
    best = np.argmin(np.linalg.norm(cands - ref[None], axis=2), axis=0)
    return cands[best, np.arange(len(w))]


def relative_rotvecs(T_a: Array, T_b: Array) -> Array:
    """Rotation vectors (N, 3) of ``R_a R_b^T`` (lab frame, angle in [0, pi]): the geodesic
    orientation error of b with respect to a, in rad."""
    return log_so3(T_a[:, :3, :3] @ np.swapaxes(T_b[:, :3, :3], 1, 2))


def interp_rows(t: Array, x: Array, t_new: Array) -> Array:
    """Linear interpolation of rows ``x`` (N, C) sampled at ``t`` (N,) onto ``t_new`` (M,),
    vectorized over columns; ``t_new`` outside ``t`` is clamped to the end rows."""
    tc = np.clip(t_new, t[0], t[-1])
    k = np.clip(np.searchsorted(t, tc, side="right") - 1, 0, len(t) - 2)
    u = ((tc - t[k]) / (t[k + 1] - t[k]))[:, None]
    return (1.0 - u) * x[k] + u * x[k + 1]


def achieved_from_joints(q: ArrayLike, T_R_MC: ArrayLike, T_EE_H: ArrayLike,
                         model: object | None = None) -> Array:
    """Humerus poses in the lab ``T_MC_H = inv(T_R_MC) @ fk(q) @ T_EE_H`` (N, 4, 4) for joints
    q (N, 6) in rad (URDF convention); ``T_R_MC`` is the lab in the robot base (mapping
    placement), ``T_EE_H`` the humerus in the flange (tool frame)."""
    from humrep_lab.robot import fk, m20ia

    model = m20ia() if model is None else model
    T_R_H = fk(model, np.asarray(q, dtype=float), np.asarray(T_EE_H, dtype=float))
    return inv(np.asarray(T_R_MC, dtype=float)) @ T_R_H
