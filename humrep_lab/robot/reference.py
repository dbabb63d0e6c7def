"""Pinocchio view of the bundled URDF: the independent reference for FK, Jacobians, dynamics.

Production code uses the vectorized numpy kinematics; tests and benchmarks compare against
pinocchio through these helpers. Pinocchio's batch APIs want configurations as columns
(nq x N); we keep (N, 6) and transpose only at that call.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from humrep_lab.robot.model import RobotModel, m20ia

if TYPE_CHECKING:
    import pinocchio

Array = NDArray[np.float64]


@functools.cache
def _pin_model(urdf: str) -> pinocchio.Model:
    import pinocchio as pin

    return pin.buildModelFromXML(urdf)


def pinocchio_model(model: RobotModel | None = None) -> pinocchio.Model:
    """The pinocchio ``Model`` built from the model's URDF text (cached; create your own Data)."""
    return _pin_model((model or m20ia()).urdf)


def pinocchio_fk(q: Array, frame: str = "tool0", model: RobotModel | None = None) -> Array:
    """``T_base_frame`` (N, 4, 4) computed by pinocchio, one configuration at a time."""
    import pinocchio as pin

    pm = pinocchio_model(model)
    data = pm.createData()
    fid, bid = pm.getFrameId(frame), pm.getFrameId("base")
    q = np.atleast_2d(q)
    out = np.empty((len(q), 4, 4))
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(pm, data, qk)
        out[k] = data.oMf[bid].actInv(data.oMf[fid]).homogeneous
    return out
