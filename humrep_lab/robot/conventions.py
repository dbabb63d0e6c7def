"""Conventions at the controller boundary: URDF joints (inside) <-> FANUC joints, and FANUC
XYZWPR (mm, deg) <-> poses (m, rad).

FANUC's J3 is the forearm angle against the horizontal ("J2/J3 interaction"); URDF joint_3 is
relative to the upper arm. Hence ``J3_fanuc = θ3 − θ2`` and ``θ3 = J3_fanuc + J2_fanuc``; every
other joint is the same number. The map is linear, so velocities and accelerations convert with
the same functions. Values stay in rad here; degrees exist only where .LS text is written.

FANUC's W, P, R are rotations about the *fixed* x, y, z axes applied in that order, so
``R = Rz(r) @ Ry(p) @ Rx(w)`` (scipy's extrinsic ``"xyz"``; the same as intrinsic z-y'-x'').
:func:`from_xyzwpr` and :func:`to_xyzwpr` are the one place where XYZWPR meets SI
(:mod:`instruments.fanuc.units` re-exports them at the instrument boundary).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.geometry import check_poses, make_pose, rot_x, rot_y, rot_z

Array = NDArray[np.float64]

MM_PER_M = 1000.0
_GIMBAL_COS = 1e-14  # below this cos(P) the lock is taken as exact and R set to 0 (100x the
#                     rounding of cos(pi/2)); the pose error this leaves is < pi * 1e-14 rad


def _as_joints(q: ArrayLike, name: str) -> Array:
    arr = np.array(q, dtype=float)  # a fresh copy
    if arr.ndim < 1 or arr.shape[-1] != 6:
        raise ValueError(f"{name}: expected (..., 6) joint values, got {arr.shape}")
    return arr


def urdf_to_fanuc(q_urdf: ArrayLike) -> Array:
    """FANUC-convention joints (..., 6) from URDF joints (positions, velocities or accelerations).

    >>> urdf_to_fanuc([0.0, 0.2, -0.1, 0.0, 0.0, 0.0]).round(12).tolist()
    [0.0, 0.2, -0.3, 0.0, 0.0, 0.0]
    """
    q = _as_joints(q_urdf, "q_urdf")
    q[..., 2] -= q[..., 1]
    return q


def fanuc_to_urdf(j_fanuc: ArrayLike) -> Array:
    """URDF joints (..., 6) from FANUC-convention joints (inverse of :func:`urdf_to_fanuc`)."""
    j = _as_joints(j_fanuc, "j_fanuc")
    j[..., 2] += j[..., 1]
    return j


def from_xyzwpr(xyzwpr: ArrayLike) -> Array:
    """Poses (..., 4, 4) in m from FANUC ``[x, y, z, w, p, r]`` (..., 6) in mm and deg.

    >>> T = from_xyzwpr([100.0, 0.0, 50.0, 0.0, 0.0, 90.0])
    >>> np.round(T[:3, 3], 6).tolist(), np.round(T[:3, 0], 6).tolist()
    ([0.1, 0.0, 0.05], [0.0, 1.0, 0.0])
    """
    v = np.asarray(xyzwpr, dtype=float)
    if v.ndim < 1 or v.shape[-1] != 6:
        raise ValueError(f"xyzwpr: expected (..., 6) [x y z mm, w p r deg], got {v.shape}")
    flat = v.reshape(-1, 6)
    w, p, r = np.radians(flat[:, 3:]).T
    T = make_pose(rot_z(r) @ rot_y(p) @ rot_x(w), flat[:, :3] / MM_PER_M)
    return T.reshape(*v.shape[:-1], 4, 4)


def _nearest_rotation(M: Array) -> Array:
    """The rotation nearest (Frobenius) to each 3x3 of ``M`` (N, 3, 3): the polar factor."""
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    return (U * np.stack([np.ones_like(d), np.ones_like(d), d], axis=-1)[:, None, :]) @ Vt


def to_xyzwpr(T: ArrayLike) -> Array:
    """FANUC ``[x, y, z, w, p, r]`` (..., 6) in mm and deg from poses (..., 4, 4) in m.

    W and R are in (-180, 180], P in [-90, 90]; at P = +-90 deg (gimbal lock) only W -/+ R is
    defined and R is returned as 0. Poses containing NaN give NaN rows.

    >>> to_xyzwpr(from_xyzwpr([1.0, 2.0, 3.0, 10.0, -20.0, 30.0])).round(9).tolist()
    [1.0, 2.0, 3.0, 10.0, -20.0, 30.0]
    """
    T = check_poses(T)
    flat = T.reshape(-1, 4, 4)
    good = np.isfinite(flat).all(axis=(1, 2))
    out = np.full((len(flat), 6), np.nan)
    Rm = _nearest_rotation(flat[good, :3, :3])
    # Closed form for Rz(r) Ry(p) Rx(w). scipy's as_euler is not used: within ~1e-7 rad of
    # P = +-90 deg it sets R = 0 although the lock is not exact, an orientation error up to
    # ~2e-7 rad. Here R = 0 only where cos P < 1e-14, and W comes from the residual
    # Rx(W) = Ry(P)^T Rz(R)^T Rm, so the pose is reproduced to rounding for every P.
    cos_p = np.hypot(Rm[:, 0, 0], Rm[:, 1, 0])
    p = np.arctan2(-Rm[:, 2, 0], cos_p)
    r = np.where(cos_p > _GIMBAL_COS, np.arctan2(Rm[:, 1, 0], Rm[:, 0, 0]), 0.0)
    M = np.swapaxes(rot_z(r) @ rot_y(p), -1, -2) @ Rm
    w = np.arctan2(M[:, 2, 1], M[:, 1, 1])
    wpr = np.degrees(np.stack([w, p, r], axis=1))
    out[good, :3] = flat[good, :3, 3] * MM_PER_M
    out[good, 3:] = np.where(wpr <= -180.0, wpr + 360.0, wpr) + 0.0  # (-180, 180], no -0
    return out.reshape(*T.shape[:-2], 6)
