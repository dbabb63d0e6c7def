"""Joint-limit checks in the controller's convention (FANUC J3 = θ3 − θ2).

Inputs are URDF-convention arrays (..., 6); the conversion happens here, once, so callers never
compare URDF values with FANUC limits by mistake.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.robot.conventions import urdf_to_fanuc
from humrep_lab.robot.model import JointLimits

Array = NDArray[np.float64]


def position_margin(q_urdf: ArrayLike, limits: JointLimits) -> Array:
    """Signed distance (rad) to the nearer position limit per joint (..., 6); < 0 is outside."""
    j = urdf_to_fanuc(q_urdf)
    return np.minimum(j - limits.lower, limits.upper - j)


def within_position_limits(q_urdf: ArrayLike, limits: JointLimits) -> NDArray[np.bool_]:
    """True (...) where all six joints are inside their limits (NaN is outside)."""
    return np.all(position_margin(q_urdf, limits) >= 0.0, axis=-1)


def velocity_utilisation(qd_urdf: ArrayLike, limits: JointLimits) -> Array:
    """|joint speed| / speed limit per joint (..., 6), in the controller's convention.

    With ``limits.j3_velocity_on_urdf_too`` the J3 entry is the larger of the FANUC-J3 and the
    URDF-θ3 utilisation (the documented conservative choice). Values > 1 exceed the limit.
    """
    qd = np.asarray(qd_urdf, dtype=float)
    u = np.abs(urdf_to_fanuc(qd)) / limits.velocity
    if limits.j3_velocity_on_urdf_too:
        u[..., 2] = np.maximum(u[..., 2], np.abs(qd[..., 2]) / limits.velocity[2])
    return u


def acceleration_utilisation(qdd_urdf: ArrayLike, limits: JointLimits) -> Array | None:
    """|joint acceleration| / limit per joint (..., 6), or None when no limits are set."""
    if limits.acceleration is None:
        return None
    return np.abs(urdf_to_fanuc(qdd_urdf)) / limits.acceleration
