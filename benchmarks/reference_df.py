"""Baseline: the study's derivative-free (COBYLA) joint-space mapping, ported to Python.

A faithful, readable port of ``klevis-a/Trajectory_Optimization_Derivative_Free``
(``m20ia_pinv_opt``) as described in /work/shared/reference/seed_pipeline.md §4 (Aliaj et al.
2020). It exists so that our own mapping can be compared against it in the same run; it is not
production code (benchmarks/ is not a package: import it via ``sys.path`` or ``importlib``).

Algorithm (seed_pipeline.md §4.1-4.5)
-------------------------------------
* Data: ``S_i = F_i · T_EE_H⁻¹`` (flange in the lab), ``C_i = S_0⁻¹ S_i`` and the desired
  6-vectors ``dx_i = [t(C_i); rotvec(C_i)]`` (intrinsic, relative to the start flange frame).
* Decision vector: the 6 initial URDF joints θ_0, box-bounded by the URDF limits.
* Derived trajectory (one pseudo-inverse resolved-rate step per frame, no inner iterations):
  ``X_0 = FK(θ_0)``, ``X*_i = X_0 C_i``, ``e = [p*_i − p_{i−1}; rotvec(R*_i R_{i−1}ᵀ)]``,
  ``θ_i = θ_{i−1} + J(θ_{i−1})⁺ e`` (J: tool0 Jacobian, rows [v; ω], base axes; SVD
  pseudo-inverse with singular values ≤ 1e-4 · σ_max set to zero), then
  ``dxA_i = [t(X_0⁻¹X_i); rotvec(X_0⁻¹X_i)]``.
* Objective: Σ_i Σ_j c(|Δθ_ij| / dt / vlim_j) with the exponential cost c
  (:class:`humrep_lab.mapping.cost.ExponentialCost`), forward differences, vlim = URDF
  velocity limits on URDF joints (as the reference configured them).
* Equalities (3): x and y components of rotvec(R_S0 R_FK(θ0)ᵀ) (tolerance ``rot_tol``: the
  lab→robot map is a pure rotation about vertical z), and Σ_i ||dx_i − dxA_i||² (``tol``).
* Inequalities (``tol``), in the reference order: 6(N−1) velocity ``|Δθ_ij|/dt − vlim_j``;
  12N joint limits ``θ_ij − ub_j``, ``lb_j − θ_ij`` interleaved per joint for all N frames; 6
  workspace-box terms on the start flange position p(FK(θ_0)) in ``base``.
* NLopt ``LN_COBYLA``, ``maxeval``, ``xtol_rel``; constraints through
  ``add_equality_mconstraint`` / ``add_inequality_mconstraint`` with the tolerances above
  (pagmo passed its ``c_tol`` to NLopt the same way); NLopt's default initial step (pagmo set none).
* Seeds: every seed is evaluated once and NLopt runs **once**, from the best one under pagmo's
  constrained ordering (feasible first, then more satisfied constraints, then smaller L2
  violation, then lower objective). Like pagmo's champion, the returned point is the better of
  the NLopt result and that seed under the same ordering (``keep_pagmo_champion``). Because the
  ordering counts satisfied constraints before their size, an infeasible NLopt end point with
  many small velocity excesses loses against a seed that violates only the two tilt
  equalities (even by 170°): the reference then writes the seed's trajectory.

Deviations from the reference (none changes the mathematics)
------------------------------------------------------------
* Kinematics: pinocchio (or our numpy FK/Jacobian) on the bundled URDF instead of KDL; the
  Jacobian is the same (tool0 origin, base axes). SVD: LAPACK ``dgesvd`` instead of Eigen's
  JacobiSVD (same singular values to rounding; COBYLA's path is sensitive to the last digits,
  so runs that differ only in the SVD routine can stop at slightly different θ_0).
* One derivation per distinct x, shared by the objective and constraints (see below).
* ``workspace=None`` drops the 6 box terms (the reference always had a box); a non-finite
  objective is replaced by 1e30 so COBYLA never sees NaN.
* pagmo's ``compare_fc`` sums the two violation norms for its first argument and takes the
  root-sum-square for its second; this port uses the root-sum-square for both.

Cost per evaluation (what the timings mean)
-------------------------------------------
One derivation = (N−1) × [1 FK + 1 Jacobian (one pinocchio ``computeFrameJacobian`` call gives
both at θ_{i−1}) + 1 6×6 SVD + 1 log3] + 1 vectorized FK of all N frames + N vectorized log3.
The reference ran ``computeDerived`` (N FK + (N−1) J + (N−1) SVD) **three times per pagmo
fitness call**, and pagmo's NLopt wrapper calls ``fitness`` once for the objective and once per
constraint block, i.e. about 9 derivations per NLopt evaluation. **Here the derivation is done
once per distinct x and cached** for the objective and both constraint blocks: the baseline is
~9× cheaper per evaluation than the reference's own structure, so any speed comparison with it
is conservative (in the baseline's favour).

Reporting (seed_pipeline.md §4.7)
---------------------------------
The reference C++ decided nothing; the Matlab checks computed ``errorS`` (Σ of squared
differences of the intrinsic cumulative humerus 6-vectors), ``errorX/errorY`` (x, y of the
**unit axis** of R_FK0 R_smooth0ᵀ) and the velocity violations (fraction > 0.99). ``feasible``
here means: no violation, ``errorS ≤ tol`` and no tilt, where "no tilt" accepts either
``max(|errorX|, |errorY|) ≤ axis_tol`` or a tilt angle ≤ ``rot_tol`` (the unit axis is
meaningless when the lab→robot rotation is almost the identity, so a human reading §4.7 would
not reject that case).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import nlopt
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.lapack import dgesvd as _dgesvd

from humrep_lab.geometry import check_poses, inv, log_so3
from humrep_lab.mapping.cost import ExponentialCost
from humrep_lab.robot import fanuc_to_urdf, fk, m20ia, velocity_utilisation
from humrep_lab.robot.kinematics import joint_frames
from humrep_lab.robot.model import RobotModel

Array = NDArray[np.float64]
Backend = Literal["pinocchio", "numpy"]

#: Pseudo-inverse cut-off of the reference (singular values ≤ this × σ_max are dropped).
SVD_CUTOFF = 1e-4
#: §4.7: a (frame, joint) velocity fraction above this counts as a violation.
VIOLATION_FRACTION = 0.99

#: Default seeds in the FANUC convention, deg (J3 relative to the horizontal):
#: 0 the robot home position (flange pointing down; the paper reports DF converging from it),
#: 1 the zero pose (flange pointing forward, +x), 2 the flange pointing up (J5 = +90°),
#: 3 home turned 30° about J1 with the arm slightly raised (breaks the J1 = 0 symmetry).
DEFAULT_SEEDS_FANUC_DEG: Array = np.array([
    [0.0, 0.0, 0.0, 0.0, -90.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, 90.0, 0.0],
    [30.0, 10.0, -10.0, 0.0, -90.0, 0.0],
])


def default_seeds() -> Array:
    """:data:`DEFAULT_SEEDS_FANUC_DEG` as URDF joints (K, 6), rad."""
    return fanuc_to_urdf(np.radians(DEFAULT_SEEDS_FANUC_DEG))


@dataclass(frozen=True)
class ReferenceResult:
    """Outcome of :func:`solve_reference_df`. Joints URDF (rad), errors against the desired
    **relative humerus** trajectory ``F_0⁻¹F_i`` vs ``(X_0 T_EE_H)⁻¹(X_i T_EE_H)``."""

    joints: Array                    # (N, 6) URDF rad
    cost: float                      # Σ c(u), u from URDF forward differences / URDF vlim
    max_vel_utilisation: Array       # (6,) controller convention (robot.velocity_utilisation)
    max_vel_utilisation_urdf: Array  # (6,) the reference's own measure (what it constrained)
    n_violations: int                # (frame, joint) entries with URDF fraction > 0.99 (§4.7)
    max_pos_err_mm: float            # humerus origin, relative trajectory
    max_rot_err_deg: float           # humerus orientation, relative trajectory
    tracking_error_s: float          # §4.7 errorS, m² + rad² (unweighted, as the reference)
    no_tilt_residual: Array          # (2,) x, y of rotvec(R_S0 R_FK0ᵀ), rad (the equalities)
    no_tilt_axis: Array              # (2,) §4.7 errorX, errorY (unit-axis components)
    tilt_deg: float                  # angle between lab z and base z under the implied map
    T_base_lab: Array                # (4, 4) implied lab→base map X_0 S_0⁻¹
    seed_index: int                  # which seed NLopt started from
    champion_is_seed: bool           # pagmo kept the seed: NLopt's end point ranked worse
    within_tolerances: bool          # every constraint of §4.4 within tol / rot_tol
    n_evals: int                     # NLopt evaluations (objective calls)
    n_derivations: int               # trajectory derivations actually computed (incl. seeds)
    seconds: float                   # wall time of the whole solve
    nlopt_result: int                # NLopt return code (4 = XTOL_REACHED, 5 = MAXEVAL, ...)
    converged: bool                  # NLopt stopped on a tolerance (1-4), not maxeval/failure
    feasible: bool                   # §4.7 acceptance (see module docstring)


# ----------------------------------------------------------------------------------------------
# Kinematics per configuration: (J (6, 6) [v; ω] base axes, R (3, 3), p (3,)) of tool0 in base
def _pinocchio_kinematics(model: RobotModel) -> Callable[[Array], tuple[Array, Array, Array]]:
    """One ``computeFrameJacobian`` call per configuration (it also places tool0)."""
    import pinocchio as pin

    from humrep_lab.robot.reference import pinocchio_model

    pm = pinocchio_model(model)
    data = pm.createData()
    fid = pm.getFrameId("tool0")
    lwa = pin.LOCAL_WORLD_ALIGNED
    T_br = model.chain.T_base_root               # base_link (pinocchio world) → base
    R_br, p_br = T_br[:3, :3].copy(), T_br[:3, 3].copy()
    rotated = not np.allclose(R_br, np.eye(3))

    def kin(q: Array) -> tuple[Array, Array, Array]:
        J = pin.computeFrameJacobian(pm, data, q, fid, lwa)
        M = data.oMf[fid]
        R, p = M.rotation, M.translation
        if rotated:                               # not the case for the bundled URDF
            J = np.vstack([R_br @ J[:3], R_br @ J[3:]])
            return J, R_br @ R, R_br @ p + p_br
        return J, R, p + p_br

    return kin


def _numpy_kinematics(model: RobotModel) -> Callable[[Array], tuple[Array, Array, Array]]:
    """Our vectorized numpy kinematics called on one configuration (slow: ~0.2 ms per call)."""
    axes = model.chain.axes

    def kin(q: Array) -> tuple[Array, Array, Array]:
        Rs, ps = joint_frames(model, q)
        z = np.einsum("kij,kj->ki", Rs[:6], axes)
        J = np.empty((6, 6))
        J[:3] = np.cross(z, ps[6] - ps[:6]).T
        J[3:] = z.T
        return J, Rs[6], ps[6]

    return kin


def _log3_fn(backend: Backend) -> Callable[[Array], Array]:
    if backend == "pinocchio":
        import pinocchio as pin

        return pin.log3
    return log_so3


def _pinv_step(J: Array, e: Array) -> Array:
    """``J⁺ e`` by SVD, singular values ≤ SVD_CUTOFF · σ_max zeroed (the reference's pinv).

    LAPACK ``dgesvd`` is called directly (half the overhead of ``np.linalg.svd``).
    """
    U, s, Vt, info = _dgesvd(J)
    if info != 0:
        raise np.linalg.LinAlgError(f"SVD did not converge (dgesvd info={info})")
    if s[-1] > SVD_CUTOFF * s[0]:
        return Vt.T @ ((U.T @ e) / s)
    keep = s > SVD_CUTOFF * s[0]
    return Vt[keep].T @ ((U[:, keep].T @ e) / s[keep])


def _six_vectors(T: Array) -> Array:
    """Reference ``frameToVectorDiff``: (M, 4, 4) -> (M, 6) ``[t; axis·angle]``."""
    return np.concatenate([T[:, :3, 3], log_so3(T[:, :3, :3])], axis=1)


# ----------------------------------------------------------------------------------------------
class _Problem:
    """The reference's problem for one trajectory and tool frame; caches the last derivation."""

    def __init__(self, model: RobotModel, T_lab_humerus: Array, dt: float, T_EE_H: Array,
                 workspace: tuple[ArrayLike, ArrayLike] | None, tol: float, rot_tol: float,
                 backend: Backend) -> None:
        self.model = model
        self.F = T_lab_humerus
        self.n = len(T_lab_humerus)
        self.dt = float(dt)
        self.T_EE_H = T_EE_H
        self.S = T_lab_humerus @ inv(T_EE_H)                     # flange in the lab (§4.1)
        self.C = inv(self.S[0]) @ self.S                         # C_0 = I
        self.dx = _six_vectors(self.C[1:])
        self.lb, self.ub = model.chain.lower.copy(), model.chain.upper.copy()
        self.vlim = model.chain.velocity.copy()                  # URDF rad/s on URDF joints
        self.cost = ExponentialCost()
        self.workspace = (None if workspace is None else
                          (np.asarray(workspace[0], float), np.asarray(workspace[1], float)))
        self.kin = _pinocchio_kinematics(model) if backend == "pinocchio" else \
            _numpy_kinematics(model)
        self.log3 = _log3_fn(backend)
        self.m_eq = 3
        self.m_ineq = 6 * (self.n - 1) + 12 * self.n + (6 if workspace is not None else 0)
        self.tol_eq = np.array([rot_tol, rot_tol, tol])
        self.tol_ineq = np.full(self.m_ineq, tol)
        self.n_derivations = 0
        self.derivations_per_evaluation = 1
        self._key: bytes | None = None
        self._val: tuple[Array, float, Array, Array] | None = None

    # -- the derived trajectory (CostComp::computeDerived) -------------------------------------
    def derive(self, q0: Array) -> tuple[Array, Array]:
        """Joints (N, 6) from θ_0, and the achieved tool0 poses (N, 4, 4) in ``base``."""
        self.n_derivations += 1
        X0 = fk(self.model, q0)
        Xd = X0 @ self.C                                          # desired tool0 poses
        p_des, R_des = Xd[:, :3, 3], Xd[:, :3, :3]
        q = np.empty((self.n, 6))
        q[0] = q0
        e = np.empty(6)
        kin, log3 = self.kin, self.log3
        for i in range(1, self.n):
            J, R, p = kin(q[i - 1])
            e[:3] = p_des[i] - p
            e[3:] = log3(R_des[i] @ R.T)
            q[i] = q[i - 1] + _pinv_step(J, e)
        return q, fk(self.model, q)

    def evaluate(self, x: Array) -> tuple[Array, float, Array, Array]:
        """(joints, objective, equalities (3,), inequalities (m,)) at x, cached per x."""
        key = x.tobytes()
        if key == self._key and self._val is not None:
            return self._val
        for _ in range(self.derivations_per_evaluation - 1):   # the reference's own cost
            self.derive(np.array(x, dtype=float))
        q, X = self.derive(np.array(x, dtype=float))
        dq = np.abs(np.diff(q, axis=0)) / self.dt                 # forward differences
        obj = float(self.cost(dq / self.vlim).sum())
        dxA = _six_vectors(inv(X[0]) @ X[1:])
        w = log_so3(self.S[0, :3, :3] @ X[0, :3, :3].T)           # poseDiffExtrinsic(FK, S0)
        eq = np.array([w[0], w[1], float(np.sum((self.dx - dxA) ** 2))])
        parts = [(dq - self.vlim).ravel(),
                 np.stack([q - self.ub, self.lb - q], axis=-1).ravel()]
        if self.workspace is not None:
            lo, hi = self.workspace
            p0 = X[0, :3, 3]
            parts.append(np.stack([p0 - hi, lo - p0], axis=-1).ravel())
        ineq = np.concatenate(parts)
        if not np.isfinite(obj):                                  # guard COBYLA against NaN
            obj = 1e30
        self._key, self._val = key, (q, obj, eq, ineq)
        return self._val

    # -- pagmo's constrained ordering (utils/constrained.cpp: compare_fc) ----------------------
    def rank_key(self, x: Array) -> tuple[int, float, float]:
        """Sort key: (−satisfied constraints, L2 violation, objective); feasible ⇒ L2 = 0."""
        _, obj, eq, ineq = self.evaluate(x)
        v_eq = np.maximum(np.abs(eq) - self.tol_eq, 0.0)
        v_in = np.maximum(ineq - self.tol_ineq, 0.0)
        n_sat = int(np.sum(v_eq <= 0) + np.sum(v_in <= 0))
        l2 = float(np.sqrt(np.sum(v_eq ** 2) + np.sum(v_in ** 2)))
        feasible = n_sat == self.m_eq + self.m_ineq
        return -n_sat, l2, obj if feasible else 0.0


def _report(prob: _Problem, q: Array, tol: float, rot_tol: float,
            axis_tol: float) -> dict[str, object]:
    """§4.7-style quality figures of a joint trajectory (N, 6) URDF."""
    model, dt = prob.model, prob.dt
    qd = np.diff(q, axis=0) / dt
    u_urdf = np.abs(qd) / prob.vlim
    H = fk(model, q, prob.T_EE_H)                                 # humerus poses in base
    A = inv(H[0]) @ H                                             # achieved, relative
    D = inv(prob.F[0]) @ prob.F                                   # desired, relative
    pos_err = np.linalg.norm(A[:, :3, 3] - D[:, :3, 3], axis=1)
    rot_err = np.linalg.norm(log_so3(np.swapaxes(D[:, :3, :3], -1, -2) @ A[:, :3, :3]), axis=1)
    error_s = float(np.sum((_six_vectors(A[1:]) - _six_vectors(D[1:])) ** 2))
    R_map = H[0, :3, :3] @ prob.F[0, :3, :3].T                    # = R_FK0 R_S0ᵀ
    w_map = log_so3(R_map)
    ang = float(np.linalg.norm(w_map))
    axis = w_map / ang if ang > 0 else np.array([0.0, 0.0, 1.0])  # Matlab rotm2axang(I)
    w_eq = log_so3(prob.S[0, :3, :3] @ fk(model, q[0])[:3, :3].T)
    tilt = float(np.degrees(np.arccos(np.clip(R_map[2, 2], -1.0, 1.0))))
    n_viol = int(np.sum(u_urdf > VIOLATION_FRACTION))
    no_tilt = max(abs(axis[0]), abs(axis[1])) <= axis_tol or np.radians(tilt) <= rot_tol
    T_base_lab = fk(model, q[0]) @ inv(prob.S[0])
    return dict(
        cost=float(prob.cost(u_urdf).sum()),
        max_vel_utilisation=velocity_utilisation(qd, model.limits).max(axis=0),
        max_vel_utilisation_urdf=u_urdf.max(axis=0),
        n_violations=n_viol,
        max_pos_err_mm=float(pos_err.max() * 1e3),
        max_rot_err_deg=float(np.degrees(rot_err.max())),
        tracking_error_s=error_s,
        no_tilt_residual=w_eq[:2].copy(),
        no_tilt_axis=axis[:2].copy(),
        tilt_deg=tilt,
        T_base_lab=T_base_lab,
        feasible=bool(n_viol == 0 and error_s <= tol and no_tilt),
    )


def solve_reference_df(T_lab_humerus: ArrayLike, dt: float, T_EE_H: ArrayLike,
                       seeds: ArrayLike | None = None, *, max_eval: int = 2000,
                       xtol_rel: float = 1e-3, tol: float = 1e-3, rot_tol: float = 1e-3,
                       workspace: tuple[ArrayLike, ArrayLike] | None = None,
                       axis_tol: float = 1e-2, backend: Backend = "pinocchio",
                       keep_pagmo_champion: bool = True, derivations_per_evaluation: int = 1,
                       model: RobotModel | None = None) -> ReferenceResult:
    """Map a humerus trajectory to URDF joints the way the study's DF (COBYLA) program did.

    ``T_lab_humerus`` (N, 4, 4): humerus poses in the z-up lab (m), sampled every ``dt`` s.
    ``T_EE_H`` (4, 4): humerus frame in the flange (tool0) frame, m. ``seeds`` (K, 6): URDF
    initial joints (rad) inside the URDF limits; default :func:`default_seeds`. ``workspace``:
    ``(lower(3), upper(3))`` box in ``base`` (m) for the start flange position, or None (no
    box: the 6 workspace inequalities are dropped). ``tol``/``rot_tol``: the reference's
    ``Tolerance``/``RotTolerance``. ``backend`` selects pinocchio (fast) or our numpy
    kinematics for the per-frame FK/Jacobian (identical results). ``keep_pagmo_champion=False``
    always returns NLopt's end point instead of pagmo's champion.
    """
    t0 = time.perf_counter()
    model = model or m20ia()
    F = check_poses(T_lab_humerus, "T_lab_humerus", stack=True)
    if len(F) < 2:
        raise ValueError(f"T_lab_humerus: expected at least 2 frames, got {len(F)}")
    if not dt > 0:
        raise ValueError(f"dt: expected > 0 s, got {dt!r}")
    T_EE_H = check_poses(T_EE_H, "T_EE_H")
    seeds = default_seeds() if seeds is None else np.atleast_2d(np.asarray(seeds, float))
    if seeds.ndim != 2 or seeds.shape[1] != 6 or len(seeds) == 0:
        raise ValueError(f"seeds: expected (K, 6) URDF joints, got {seeds.shape}")
    lb, ub = model.chain.lower, model.chain.upper
    if np.any(seeds < lb) or np.any(seeds > ub):
        raise ValueError("seeds: every seed must lie inside the URDF joint limits")
    if backend not in ("pinocchio", "numpy"):
        raise ValueError(f"backend: expected 'pinocchio' or 'numpy', got {backend!r}")

    prob = _Problem(model, F, dt, T_EE_H, workspace, tol, rot_tol, backend)
    prob.derivations_per_evaluation = max(1, int(derivations_per_evaluation))

    # pagmo: push_back every seed with its fitness, start NLopt from the best one
    keys = [prob.rank_key(s) for s in seeds]
    best = min(range(len(seeds)), key=lambda k: keys[k])
    x0 = seeds[best].copy()

    opt = nlopt.opt(nlopt.LN_COBYLA, 6)
    opt.set_lower_bounds(lb)
    opt.set_upper_bounds(ub)
    opt.set_maxeval(int(max_eval))
    opt.set_xtol_rel(float(xtol_rel))
    opt.set_exceptions_enabled(False)                             # keep the best point

    def objective(x: Array, grad: Array) -> float:
        return prob.evaluate(x)[1]

    def equalities(result: Array, x: Array, grad: Array) -> None:
        result[:] = prob.evaluate(x)[2]

    def inequalities(result: Array, x: Array, grad: Array) -> None:
        result[:] = prob.evaluate(x)[3]

    opt.set_min_objective(objective)
    opt.add_equality_mconstraint(equalities, prob.tol_eq)
    opt.add_inequality_mconstraint(inequalities, prob.tol_ineq)
    x = opt.optimize(x0)
    code = int(opt.last_optimize_result())
    n_evals = int(opt.get_numevals())

    # pagmo's champion: the NLopt result only replaces the seed if it ranks better
    champion_is_seed = keep_pagmo_champion and prob.rank_key(x) > prob.rank_key(x0)
    if champion_is_seed:
        x = x0
    n_sat = -prob.rank_key(np.asarray(x, float))[0]
    q = prob.evaluate(np.asarray(x, float))[0].copy()
    rep = _report(prob, q, tol, rot_tol, axis_tol)
    return ReferenceResult(
        joints=q, seed_index=int(best), champion_is_seed=bool(champion_is_seed),
        within_tolerances=n_sat == prob.m_eq + prob.m_ineq,
        n_evals=n_evals, n_derivations=prob.n_derivations,
        seconds=time.perf_counter() - t0, nlopt_result=code, converged=1 <= code <= 4,
        **rep,  # type: ignore[arg-type]
    )
