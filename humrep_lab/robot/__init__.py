"""FANUC M-20iA model: bundled URDF, vectorized FK/Jacobians, analytic OPW IK, limits.

Joints are URDF convention (rad) everywhere inside; :mod:`humrep_lab.robot.conventions`
converts to FANUC's J3 = θ3 − θ2 at the controller boundary, and limits are checked in the
controller's convention by :mod:`humrep_lab.robot.limits`.
"""

from humrep_lab.robot.analytic_ik import OUT_OF_LIMITS, SINGULAR, UNREACHABLE, IKSolutions, ik
from humrep_lab.robot.conventions import fanuc_to_urdf, urdf_to_fanuc
from humrep_lab.robot.kinematics import fk, jacobian
from humrep_lab.robot.limits import (
    acceleration_utilisation,
    position_margin,
    velocity_utilisation,
    within_position_limits,
)
from humrep_lab.robot.model import JointLimits, OPWParameters, RobotModel, m20ia

__all__ = [
    "OUT_OF_LIMITS",
    "SINGULAR",
    "UNREACHABLE",
    "IKSolutions",
    "JointLimits",
    "OPWParameters",
    "RobotModel",
    "acceleration_utilisation",
    "fanuc_to_urdf",
    "fk",
    "ik",
    "jacobian",
    "m20ia",
    "position_margin",
    "urdf_to_fanuc",
    "velocity_utilisation",
    "within_position_limits",
]
