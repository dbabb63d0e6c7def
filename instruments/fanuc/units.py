"""The one place where FANUC units meet SI: XYZWPR (mm, deg) <-> 4x4 poses (m, rad).

FANUC's W, P, R are rotations about the *fixed* x, y, z axes applied in that order, so
``R = Rz(r) @ Ry(p) @ Rx(w)`` (scipy's extrinsic ``"xyz"``; the same as intrinsic z-y'-x'').
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from humrep_lab.geometry import check_poses, make_pose

Array = NDArray[np.float64]

MM_PER_M = 1000.0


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
    defined and R is returned as 0.
    """
    T = check_poses(T)
    flat = T.reshape(-1, 4, 4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # scipy's gimbal-lock warning
        wpr = Rotation.from_matrix(flat[:, :3, :3]).as_euler("xyz", degrees=True)
    out = np.concatenate([flat[:, :3, 3] * MM_PER_M, wpr], axis=1)
    return out.reshape(*T.shape[:-2], 6)
