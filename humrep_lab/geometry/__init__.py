"""Vectorized SO(3)/SE(3) helpers on stacks of poses.

Poses are homogeneous matrices shaped ``(..., 4, 4)``; ``T_a_b`` is the pose of frame *b*
expressed in frame *a*. Inner letters cancel when composing, so ``T_R_H = T_R_EE @ T_EE_H``
and ``inv(T_a_b) == T_b_a``. Every function broadcasts over the leading dimensions and never
loops over frames in Python. Twists and pose errors are 6-vectors ordered ``[linear, angular]``
(as pinocchio's ``log6``); rotation vectors are axis * angle in rad.

Worked example (a flange 1 m above the base, a tool 0.1 m along the flange z-axis):

>>> import numpy as np
>>> from humrep_lab.geometry import inv, make_pose, rot_z
>>> T_R_EE = make_pose(rot_z(np.pi / 2), [0.0, 0.0, 1.0])
>>> T_EE_H = make_pose(np.eye(3), [0.1, 0.0, 0.0])
>>> T_R_H = T_R_EE @ T_EE_H              # inner "EE" cancels
>>> np.round(T_R_H[:3, 3], 12)           # tool x-offset turned by 90 deg about z
array([0. , 0.1, 1. ])
>>> np.allclose(inv(T_R_EE) @ T_R_H, T_EE_H)
True
"""

from humrep_lab.geometry.se3 import (
    check_poses,
    compose,
    exp_se3,
    extrinsic_difference,
    interpolate_poses,
    inv,
    is_rigid,
    log_se3,
    make_pose,
    pose_difference,
    relative_to_first,
    rotation,
    translation,
)
from humrep_lab.geometry.so3 import (
    average_rotations,
    check_rotations,
    exp_so3,
    log_so3,
    rot_x,
    rot_y,
    rot_z,
    skew,
    vee,
    wrap_angle,
)

__all__ = [
    "average_rotations",
    "check_poses",
    "check_rotations",
    "compose",
    "exp_se3",
    "exp_so3",
    "extrinsic_difference",
    "interpolate_poses",
    "inv",
    "is_rigid",
    "log_se3",
    "log_so3",
    "make_pose",
    "pose_difference",
    "relative_to_first",
    "rot_x",
    "rot_y",
    "rot_z",
    "rotation",
    "skew",
    "translation",
    "vee",
    "wrap_angle",
]
