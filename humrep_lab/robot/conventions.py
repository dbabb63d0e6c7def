"""Joint conventions at the controller boundary: URDF (inside) <-> FANUC (controller).

FANUC's J3 is the forearm angle against the horizontal ("J2/J3 interaction"); URDF joint_3 is
relative to the upper arm. Hence ``J3_fanuc = θ3 − θ2`` and ``θ3 = J3_fanuc + J2_fanuc``; every
other joint is the same number. The map is linear, so velocities and accelerations convert with
the same functions. Values stay in rad here; degrees exist only where .LS text is written.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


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
