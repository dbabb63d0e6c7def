"""The one place where FANUC units meet SI: XYZWPR (mm, deg) <-> 4x4 poses (m, rad).

FANUC's W, P, R are rotations about the *fixed* x, y, z axes applied in that order, so
``R = Rz(r) @ Ry(p) @ Rx(w)`` (scipy's extrinsic ``"xyz"``; the same as intrinsic z-y'-x'').
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from humrep_lab.geometry import check_poses, make_pose, rot_y, rot_z

Array = NDArray[np.float64]

MM_PER_M = 1000.0
_GIMBAL_COS = 1e-14  # below this cos(P) the lock is taken as exact and R set to 0 (100x the
#                     rounding of cos(pi/2)); the pose error this leaves is < pi * 1e-14 rad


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
    R = Rotation.from_euler("xyz", flat[:, 3:], degrees=True).as_matrix()
    T = make_pose(R, flat[:, :3] / MM_PER_M)
    return T.reshape(*v.shape[:-1], 4, 4)


def to_xyzwpr(T: ArrayLike) -> Array:
    """FANUC ``[x, y, z, w, p, r]`` (..., 6) in mm and deg from poses (..., 4, 4) in m.

    W and R are in (-180, 180], P in [-90, 90]; at P = +-90 deg (gimbal lock) only W -/+ R is
    defined and R is returned as 0. Poses containing NaN give NaN rows.
    """
    T = check_poses(T)
    flat = T.reshape(-1, 4, 4)
    good = np.isfinite(flat).all(axis=(1, 2))
    out = np.full((len(flat), 6), np.nan)
    Rm = Rotation.from_matrix(flat[good, :3, :3]).as_matrix()  # nearest rotation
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
