"""Evaluate placements of a flange trajectory in the robot workspace, vectorized.

A *placement* puts the recorded motion into the robot base frame by a rotation about the
vertical (gravity) axis and a translation, the only rigid maps that leave gravity — and so the
loads — unchanged. It is parameterized about the centroid ``c`` of the humerus path:
``T_R_MC = Trans(t) · Rz(yaw) · Trans(−c)``, so ``t`` is where the centroid lands in ``base``
and yaw spins the motion about its own centre (yaw and translation barely interact).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.geometry import inv, make_pose, rot_z
from humrep_lab.mapping.cost import ExponentialCost
from humrep_lab.mapping.paths import follow_branches, unwrap_into_limits
from humrep_lab.robot.analytic_ik import ik_branches
from humrep_lab.robot.limits import (
    acceleration_utilisation,
    position_margin,
    velocity_utilisation,
)
from humrep_lab.robot.model import RobotModel

Array = NDArray[np.float64]


@dataclass(frozen=True)
class FlangeMotion:
    """Flange poses relative to the humerus-path centroid, in lab axes: ``T_c_EE`` (M, 4, 4)
    with ``T_MC_EE = Trans(c) · T_c_EE``; ``dt`` (M−1,) s between frames."""

    T_c_EE: Array
    dt: Array
    centroid: Array

    @classmethod
    def from_humerus(cls, times: ArrayLike, T_MC_H: ArrayLike, T_EE_H: ArrayLike,
                     centroid: ArrayLike | None = None) -> FlangeMotion:
        """From humerus poses in the lab and a tool frame: ``T_MC_EE = T_MC_H · inv(T_EE_H)``."""
        T_MC_H = np.asarray(T_MC_H, dtype=float)
        c = (np.nanmean(T_MC_H[:, :3, 3], axis=0) if centroid is None
             else np.asarray(centroid, dtype=float))
        T_MC_EE = T_MC_H @ inv(T_EE_H)
        T_c_EE = T_MC_EE.copy()
        T_c_EE[:, :3, 3] -= c
        return cls(T_c_EE=T_c_EE, dt=np.diff(np.asarray(times, dtype=float)), centroid=c)


def placement_pose(x: ArrayLike, centroid: ArrayLike) -> Array:
    """``T_R_MC`` (..., 4, 4) from placement parameters ``x = (yaw, tx, ty, tz)`` (..., 4)."""
    x = np.asarray(x, dtype=float)
    R = rot_z(x[..., 0])
    t = x[..., 1:4] - np.einsum("...ij,j->...i", R, np.asarray(centroid, dtype=float))
    return make_pose(R, t)


def flange_in_base(motion: FlangeMotion, x: ArrayLike) -> Array:
    """Desired ``T_R_EE`` (P, M, 4, 4) for placements x (P, 4)."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    R = rot_z(x[:, 0])                                               # (P, 3, 3)
    Rs = R[:, None] @ motion.T_c_EE[None, :, :3, :3]
    ps = np.einsum("pij,mj->pmi", R, motion.T_c_EE[:, :3, 3]) + x[:, None, 1:4]
    return make_pose(Rs, ps)


@dataclass(frozen=True)
class Evaluation:
    """Joint paths and their figures for P placements × 8 starting branches.

    ``q`` (P, M, 8, 6) URDF rad; ``utilisation`` (P, M−1, 8, 6) of forward-difference joint
    speeds (the speed between two frames, what a controller interpolating them runs); ``cost``
    (P, 8); ``peak`` (P, 8, 6) max utilisation per joint; ``position_margin`` (P, 8, 6) rad
    (< 0: outside a limit); ``reach_margin`` (P, 8) m (< 0: some frame out of reach);
    ``singular_frames``/``unreachable_frames`` (P, 8) counts; ``acc_peak`` (P, 8, 6) or None;
    ``start_position`` (P, 3) flange origin at the first frame in base.
    """

    q: Array
    utilisation: Array
    cost: Array
    peak: Array
    position_margin: Array
    reach_margin: Array
    singular_frames: NDArray[np.int_]
    unreachable_frames: NDArray[np.int_]
    acc_peak: Array | None
    start_position: Array


def reach_margin(model: RobotModel, T_R_EE: Array) -> Array:
    """Distance (m) of each wrist centre inside the reachable shell, per shoulder side.

    (..., 2): front and back shoulder. Negative means out of reach (too far or too close);
    continuous in the placement, so an optimizer can be steered back into the workspace.
    """
    prm = model.opw
    T = inv(model.chain.T_base_root) @ T_R_EE
    c = T[..., :3, 3] - prm.c4 * T[..., :3, 2]
    nx1 = np.sqrt(c[..., 0] ** 2 + c[..., 1] ** 2 - prm.b ** 2) - prm.a1
    dz = c[..., 2] - prm.c1
    kappa = np.hypot(prm.a2, prm.c3)
    out = []
    for nx in (nx1, nx1 + 2.0 * prm.a1):
        s = np.hypot(nx, dz)
        out.append(np.minimum(prm.c2 + kappa - s, s - abs(prm.c2 - kappa)))
    return np.stack(out, axis=-1)


def evaluate(model: RobotModel, motion: FlangeMotion, x: ArrayLike,
             cost: ExponentialCost | None = None, branch: int | None = None) -> Evaluation:
    """Solve, connect and score the flange motion for placements x (P, 4) (or (4,)).

    With ``branch`` only the path starting in that branch is built (the branch axis of every
    result then has length 1): what an optimizer over the placement needs, at 1/8 the work.
    """
    cost = cost or ExponentialCost()
    T = flange_in_base(motion, x)                                    # (P, M, 4, 4)
    P, M = T.shape[:2]
    br = ik_branches(model, T.reshape(-1, 4, 4))
    q8 = br.q.reshape(P, M, 8, 6)
    # The wrist swap only exchanges the two wrist labels, and the singular/unreachable flags
    # are shared by both wrist solutions, so the flag counts of a path are those of its start.
    sing = br.singular.reshape(P, M, 8)
    unreach = br.unreachable.reshape(P, M, 8)
    if branch is None:
        q = unwrap_into_limits(follow_branches(q8), model.limits)
        shoulder = (np.arange(8) >> 1) & 1
    else:
        pair = [branch & 3, (branch & 3) + 4]
        start = branch >> 2
        q = unwrap_into_limits(follow_branches(q8[:, :, pair])[:, :, start:start + 1],
                               model.limits)
        sing, unreach = sing[:, :, [branch]], unreach[:, :, [branch]]
        shoulder = np.array([(branch >> 1) & 1])
    singular_frames = sing.sum(axis=1)
    unreachable_frames = unreach.sum(axis=1)

    qd = np.diff(q, axis=1) / motion.dt[None, :, None, None]
    u = velocity_utilisation(qd, model.limits)
    with np.errstate(invalid="ignore"):
        peak = np.max(u, axis=1) if M > 1 else np.zeros((P, q.shape[2], 6))
        c = np.sum(cost(u), axis=(1, 3))
    acc = None
    if model.limits.acceleration is not None and M > 2:
        dt_mid = 0.5 * (motion.dt[1:] + motion.dt[:-1])
        qdd = np.diff(qd, axis=1) / dt_mid[None, :, None, None]
        acc = np.max(acceleration_utilisation(qdd, model.limits), axis=1)
    pos_margin = np.min(position_margin(q, model.limits), axis=1)
    reach = reach_margin(model, T).min(axis=1)                       # (P, 2)
    return Evaluation(q=q, utilisation=u, cost=c, peak=peak, position_margin=pos_margin,
                      reach_margin=reach[:, shoulder], singular_frames=singular_frames,
                      unreachable_frames=unreachable_frames, acc_peak=acc,
                      start_position=T[:, 0, :3, 3])
