"""Joint-limit checks in the controller's convention (FANUC J3 = θ3 − θ2).

Inputs are URDF-convention arrays (..., 6); the conversion happens here, once, so callers never
compare URDF values with FANUC limits by mistake.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.robot.conventions import fanuc_to_urdf, urdf_to_fanuc
from humrep_lab.robot.model import JointLimits

Array = NDArray[np.float64]


def position_margin(q_urdf: ArrayLike, limits: JointLimits) -> Array:
    """Signed distance (rad) to the nearer position limit per joint (..., 6); < 0 is outside."""
    j = urdf_to_fanuc(q_urdf)
    return np.minimum(j - limits.lower, limits.upper - j)


def clip_to_position_limits(q_urdf: ArrayLike, limits: JointLimits,
                            margin_rad: float = 0.0) -> Array:
    """``q_urdf`` (..., 6) with every joint moved inside its position limit by at least
    ``margin_rad``, the limits applied in the controller's convention (J3 = θ3 − θ2, so
    clipping J2 keeps the FANUC J3 it had); joints already inside are unchanged."""
    j = urdf_to_fanuc(q_urdf)
    j = np.clip(j, limits.lower + margin_rad, limits.upper - margin_rad)
    return fanuc_to_urdf(j)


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
