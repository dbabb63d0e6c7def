"""FANUC M-20iA model: bundled URDF, vectorized FK/Jacobians, analytic OPW IK, limits.

Joints are URDF convention (rad) everywhere inside; :mod:`humrep_lab.robot.conventions`
converts to FANUC's J3 = θ3 − θ2 at the controller boundary, and limits are checked in the
controller's convention by :mod:`humrep_lab.robot.limits`.

The names below are imported on first use (``from humrep_lab.robot import fk`` works as usual),
so that ``humrep_lab.robot.cli`` can be imported without numpy and the compiled IK kernel.
"""

from humrep_lab.lazy import lazy_exports

_EXPORTS = {
    "OUT_OF_LIMITS": "analytic_ik", "SINGULAR": "analytic_ik", "UNREACHABLE": "analytic_ik",
    "IKSolutions": "analytic_ik", "ik": "analytic_ik",
    "fanuc_to_urdf": "conventions", "urdf_to_fanuc": "conventions",
    "fk": "kinematics", "jacobian": "kinematics",
    "acceleration_utilisation": "limits", "position_margin": "limits",
    "velocity_utilisation": "limits", "within_position_limits": "limits",
    "JointLimits": "model", "OPWParameters": "model", "RobotModel": "model", "m20ia": "model",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = [  # the names of _EXPORTS (a test keeps the two equal)
    "OUT_OF_LIMITS", "SINGULAR", "UNREACHABLE", "IKSolutions", "JointLimits", "OPWParameters",
    "RobotModel", "acceleration_utilisation", "fanuc_to_urdf", "fk", "ik", "jacobian", "m20ia",
    "position_margin", "urdf_to_fanuc", "velocity_utilisation", "within_position_limits",
]
