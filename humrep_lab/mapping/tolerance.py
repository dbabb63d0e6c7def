"""Shave joint-speed peaks within a pose tolerance (the reference's full-trajectory problem).

Exact tracking fixes the joint path once the placement is chosen. Allowing the humerus pose to
deviate by a small tolerance (mm, deg) at every frame gives the joints room to smooth their
speed peaks. Over all frames at once, with joint corrections δ_i as variables, this is solved as
a sequence of sparse linear programs (HiGHS through ``scipy.optimize.linprog``):

    minimize  s  (the peak speed / limit over every frame and joint)
    subject to  |e_i + J_i δ_i|_k ≤ tol / √3   per axis, position and rotation, every frame
                |Δ(q + δ)_ij| ≤ s · v_j · dt_i  every step and joint (controller convention)
                lower ≤ q + δ ≤ upper,  |δ| ≤ trust radius,  δ_first = δ_last = 0

``e_i`` is the humerus pose error (base-frame position difference and rotation vector) at the
current iterate and ``J_i`` the world-aligned Jacobian of the humerus frame, so each LP is the
linearization around the current path; a few iterations converge, and the true (nonlinear)
error of the result is checked against the tolerance with FK. The per-axis bound of tol/√3
guarantees the Euclidean norm stays within the tolerance. Start and end stay exact so that
augmented trials still begin and end at rest on the programmed pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.optimize import linprog

from humrep_lab.errors import HumrepError
from humrep_lab.geometry import log_so3
from humrep_lab.robot.kinematics import fk, jacobian
from humrep_lab.robot.limits import velocity_utilisation
from humrep_lab.robot.model import RobotModel

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ToleranceResult:
    """The shaved joint path and what it cost in tracking accuracy."""

    q: Array                      # (N, 6) URDF rad
    peak_before: Array            # (6,) speed / limit per joint of the exact path
    peak_after: Array             # (6,)
    max_pos_err_mm: float         # true (FK) humerus position deviation, max over frames
    max_rot_err_deg: float
    iterations: int


def _pose_error(model: RobotModel, q: Array, T_des: Array, T_EE_H: Array) -> Array:
    """(N, 6) humerus error [p(q) − p_des, rotvec(R(q) R_desᵀ)] in base axes."""
    T = fk(model, q, T_EE_H)
    dp = T[:, :3, 3] - T_des[:, :3, 3]
    dw = log_so3(T[:, :3, :3] @ np.swapaxes(T_des[:, :3, :3], 1, 2))
    return np.concatenate([dp, dw], axis=1)


def shave_peaks(model: RobotModel, q: Array, times: Array, T_R_H: Array, T_EE_H: Array, *,
                pos_tol_mm: float, rot_tol_deg: float, iterations: int = 3,
                trust_rad: float = np.radians(1.0)) -> ToleranceResult:
    """Lower the peak joint-speed utilisation of ``q`` (N, 6) keeping the humerus within
    ``pos_tol_mm``/``rot_tol_deg`` of ``T_R_H`` (N, 4, 4, desired humerus poses in base)."""
    if pos_tol_mm < 0 or rot_tol_deg < 0 or not (pos_tol_mm > 0 or rot_tol_deg > 0):
        raise HumrepError(f"pose tolerance must be >= 0 and not both 0, got {pos_tol_mm} mm, "
                          f"{rot_tol_deg} deg")
    lim = model.limits
    q0 = np.asarray(q, dtype=float)
    n = len(q0)
    dt = np.diff(np.asarray(times, dtype=float))
    tol = np.r_[np.full(3, pos_tol_mm / 1000.0), np.full(3, np.radians(rot_tol_deg))] / np.sqrt(3)
    peak_before = np.max(velocity_utilisation(np.diff(q0, axis=0) / dt[:, None], lim), axis=0)

    # Speed rows: FANUC joints j = C q (J3 = q3 - q2), plus the URDF J3 when conservative.
    C = np.eye(6)
    C[2, 1] = -1.0
    rows = [C[j] for j in range(6)]
    vmax = list(lim.velocity)
    if lim.j3_velocity_on_urdf_too:
        rows.append(np.eye(6)[2])
        vmax.append(lim.velocity[2])
    Cv = np.array(rows)                                              # (R, 6)
    # Difference operator over frames: (Δx)_i = x_{i+1} - x_i
    Dt = sp.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], shape=(n - 1, n))
    A_speed = sp.kron(Dt, sp.csr_matrix(Cv), format="csr")          # ((n-1) R, 6n)
    scale = (np.outer(dt, vmax)).ravel()                             # s * v * dt
    nv = 6 * n + 1

    q_cur = q0.copy()
    done = 0
    radius = trust_rad
    for _ in range(iterations + 8):                       # successful steps + radius halvings
        if done == iterations or radius < 1e-6:
            break
        e = _pose_error(model, q_cur, T_R_H, T_EE_H)                 # (n, 6)
        J = jacobian(model, q_cur, frame="local_world_aligned", T_tool0_tip=T_EE_H)
        A_pose = sp.block_diag(list(J), format="csr")                # (6n, 6n)
        d_speed = np.diff(q_cur, axis=0) @ Cv.T                       # (n-1, R)
        # speed:  A δ - s·scale <= -d  and  -A δ - s·scale <= d
        col_s = sp.csr_matrix(-scale[:, None])
        A_ub = sp.vstack([
            sp.hstack([A_speed, col_s]), sp.hstack([-A_speed, col_s]),
            sp.hstack([A_pose, sp.csr_matrix((6 * n, 1))]),
            sp.hstack([-A_pose, sp.csr_matrix((6 * n, 1))]),
        ], format="csr")
        b_ub = np.concatenate([-d_speed.ravel(), d_speed.ravel(),
                               (tol - e).ravel(), (tol + e).ravel()])
        # variable bounds: trust region, limits in the controller's convention (on q here:
        # J3 bound approximated through θ3 with θ2 fixed at its current value)
        jc = q_cur @ C.T
        lo = np.maximum(-radius, lim.lower - jc)
        hi = np.minimum(radius, lim.upper - jc)
        lo[[0, -1]] = 0.0
        hi[[0, -1]] = 0.0
        bounds = [*zip(lo.ravel(), hi.ravel(), strict=True), (0.0, None)]
        c = np.zeros(nv)
        c[-1] = 1.0
        res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
        if res.status != 0:
            break
        delta = res.x[:-1].reshape(n, 6)
        q_new = q_cur + delta
        err = _pose_error(model, q_new, T_R_H, T_EE_H)
        within = (np.linalg.norm(err[:, :3], axis=1).max() <= pos_tol_mm / 1000.0 + 1e-9 and
                  np.linalg.norm(err[:, 3:], axis=1).max() <= np.radians(rot_tol_deg) + 1e-12)
        peak_new = np.max(velocity_utilisation(np.diff(q_new, axis=0) / dt[:, None], lim))
        peak_cur = np.max(velocity_utilisation(np.diff(q_cur, axis=0) / dt[:, None], lim))
        if not within:
            radius *= 0.5                  # linearization too coarse: shrink and retry
            continue
        if peak_new >= peak_cur - 1e-6:
            break
        q_cur = q_new
        done += 1
    err = _pose_error(model, q_cur, T_R_H, T_EE_H)
    peak_after = np.max(velocity_utilisation(np.diff(q_cur, axis=0) / dt[:, None], lim), axis=0)
    return ToleranceResult(q=q_cur, peak_before=peak_before, peak_after=peak_after,
                           max_pos_err_mm=float(np.linalg.norm(err[:, :3], axis=1).max() * 1e3),
                           max_rot_err_deg=float(np.degrees(np.linalg.norm(err[:, 3:],
                                                                          axis=1).max())),
                           iterations=done)
