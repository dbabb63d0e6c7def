"""Evaluate placements of a flange trajectory in the robot workspace (compiled).

A *placement* puts the recorded motion into the robot base frame by a rotation about the
vertical (gravity) axis and a translation, the only rigid maps that leave gravity — and so the
loads — unchanged. It is parameterized about the centroid ``c`` of the humerus path:
``T_R_MC = Trans(t) · Rz(yaw) · Trans(−c)``, so ``t`` is where the centroid lands in ``base``
and yaw spins the motion about its own centre (yaw and translation barely interact).

One evaluation solves every frame with the analytic IK (:func:`humrep_lab.robot.opw.solve_arm`),
connects the frames into continuous paths per starting branch (:mod:`mapping.paths`) and
scores them, in one numba-compiled pass: the placement search makes ~100 evaluations of
15–600 frames per tool frame, where numpy would spend its time in per-call overhead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.cell.clearance import Scene, path_clearance
from humrep_lab.cell.visibility import Visibility, frame_visibility, visibility_arrays
from humrep_lab.geometry import inv, make_pose, rot_z
from humrep_lab.kernels import kernel
from humrep_lab.mapping.cost import ExponentialCost
from humrep_lab.mapping.paths import select_wrist, unwrap_path, wrist_flips
from humrep_lab.robot.model import RobotModel
from humrep_lab.robot.opw import opw_vectors, reach_margin_pose, solve_arm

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
    ``start_position`` (P, 3) flange origin at the first frame in base; ``clearance`` (P, 8) m,
    the smallest signed distance of the scene's checks over all frames (inf without a scene),
    with its ``clearance_frame`` and ``clearance_check`` (P, 8) indices (−1: none);
    ``visibility`` (P, 8) rad, the smallest visibility margin of the hemisphere over the
    desired flange poses (:mod:`humrep_lab.cell.visibility`; inf when not checked), with its
    ``visibility_frame`` (P, 8) (−1: none). It depends on the placement only (not the branch).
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
    clearance: Array
    clearance_frame: NDArray[np.int_]
    clearance_check: NDArray[np.int_]
    visibility: Array
    visibility_frame: NDArray[np.int_]


@kernel(cache=True, inline="always")
def _min(a: float, b: float) -> float:
    """min that spreads NaN, like numpy's reductions."""
    return math.nan if math.isnan(a) or math.isnan(b) else min(a, b)


@kernel(cache=True, inline="always")
def _max(a: float, b: float) -> float:
    """max that spreads NaN, like numpy's reductions."""
    return math.nan if math.isnan(a) or math.isnan(b) else max(a, b)


@kernel("f8[:, ::1](f8[:, :, ::1], f8[::1])",
        cache=True, error_model="numpy")
def _reach_stack(T_root: Array, geometry: Array) -> Array:
    out = np.empty((T_root.shape[0], 2))
    for i in range(T_root.shape[0]):
        for side in range(2):
            out[i, side] = reach_margin_pose(T_root[i], geometry, side)
    return out


def reach_margin(model: RobotModel, T_R_EE: Array) -> Array:
    """Distance (m) of each wrist centre inside the reachable shell, per shoulder side.

    (..., 2): front and back shoulder. Negative means out of reach (too far or too close);
    continuous in the placement, so an optimizer can be steered back into the workspace.
    """
    T = inv(model.chain.T_base_root) @ np.asarray(T_R_EE, dtype=float)
    flat = np.ascontiguousarray(T.reshape(-1, 4, 4))
    return _reach_stack(flat, opw_vectors(model)[0]).reshape((*T.shape[:-2], 2))


# Layout of the kernel's constants vector (one array: few arguments, cheap calls)
# blocks: T_root_base (16), OPW geometry (8), offsets, signs (6 each), singularity tolerances
# (3), lower, upper, velocity limits (6 each), J3 speed rule (1), acceleration limits (6),
# cost parameters (4); _C_* are the block starts
(_C_ROOT, _C_GEOM, _C_OFF, _C_SIGN, _C_TOL, _C_LO, _C_HI, _C_VEL, _C_J3, _C_ACC, _C_COST,
 _C_LEN) = (int(v) for v in np.cumsum([0, 16, 8, 6, 6, 3, 6, 6, 6, 1, 6, 4]))
# Layout of the per-(placement, branch) figures
_F_COST, _F_PEAK, _F_POS, _F_REACH = 0, 1, 7, 13
(_F_SING, _F_UNREACH, _F_ACC, _F_CLEAR, _F_CLEAR_FRAME, _F_CLEAR_CHECK, _F_VIS,
 _F_VIS_FRAME, _F_LEN) = (14, 15, 16, 22, 23, 24, 25, 26, 27)


@kernel("void(f8[:, :, ::1], f8[::1], f8[:, ::1], i8[::1], f8[::1], f8[:, :, :, ::1], "
        "f8[:, :, :, ::1], f8[:, :, ::1], f8[:, ::1], b1, f8[::1], i8[::1], f8[:, :, ::1], "
        "f8[:, ::1], f8[:, ::1], f8[:, ::1], i8[:, ::1], f8[::1], f8[:, ::1])",
        cache=True, error_model="numpy")
def _evaluate_kernel(T_c_EE: Array, dt: Array, X: Array, branches: NDArray[np.int64],
                     consts: Array, q: Array, u: Array, figures: Array, start: Array,
                     with_acc: bool, chain: Array, cap_body: NDArray[np.int64], cap_p: Array,
                     cap_r: Array, planes: Array, boxes: Array,
                     checks: NDArray[np.int64], vis_prm: Array, vis_body: Array) -> None:
    """Fill the outputs of :func:`evaluate`: q (P, M, K, 6), u (P, M−1, K, 6), figures
    (P, K, _F_LEN) and start (P, 3). Figures per element are those of ``robot.limits``
    (velocity/position/acceleration in the FANUC convention) and ``mapping.cost``:
    tests/mapping/test_evaluate.py holds the kernel to both. The clearance figures are
    :func:`humrep_lab.cell.clearance.frame_clearance` over the reachable frames (the scene's
    arrays follow ``with_acc``; no checks: inf). The visibility figures are
    :func:`humrep_lab.cell.visibility.frame_visibility` of every desired flange pose (no
    markers in ``vis_body``: inf)."""
    P, M, K = X.shape[0], T_c_EE.shape[0], branches.shape[0]
    T_root_base = consts[_C_ROOT:_C_GEOM].reshape((4, 4))
    geometry, offsets = consts[_C_GEOM:_C_OFF], consts[_C_OFF:_C_SIGN]
    signs, tol = consts[_C_SIGN:_C_TOL], consts[_C_TOL:_C_LO]
    lower, upper, velocity = consts[_C_LO:_C_HI], consts[_C_HI:_C_VEL], consts[_C_VEL:_C_J3]
    j3_velocity_on_urdf_too = consts[_C_J3] != 0.0
    acceleration, cost_prm = consts[_C_ACC:_C_COST], consts[_C_COST:_C_LEN]
    T = np.empty((M, 4, 4))                          # flange in base_link, one placement
    fb = np.empty((3, 4))                            # flange in base, one frame
    arms = np.empty((4, M, 2, 6))                    # both wrists of each (shoulder, elbow)
    arm_sing = np.zeros((4, M), dtype=np.bool_)
    arm_ok = np.zeros((4, M), dtype=np.bool_)
    arm_flips = np.zeros((4, M), dtype=np.bool_)
    reach_f = np.empty((2, M))                       # reach margin per shoulder and frame
    raw = np.empty((M, 6))
    path = np.empty((M, 6))
    two = np.empty((2, 6))
    qd = np.empty((max(M - 1, 0), 6))
    mult, denom, brk, at_two = cost_prm[0], cost_prm[1], cost_prm[2], cost_prm[3]
    c_b = (math.exp(mult * brk) - 1.0) / denom
    slope = (at_two - c_b) / (2.0 - brk)
    with_acc = with_acc and M > 2
    frames = np.empty((8, 4, 4))
    ends = np.empty((cap_body.shape[0], 2, 3))
    vis_scratch = np.empty(vis_body.shape[0])
    for p in range(P):
        cy, sy = math.cos(X[p, 0]), math.sin(X[p, 0])
        for i in range(M):
            # T_base_EE = [Rz(yaw) | t] · T_c_EE, then T_root = T_root_base · T_base_EE
            for c in range(4):
                x0, y0 = T_c_EE[i, 0, c], T_c_EE[i, 1, c]
                fb[0, c] = cy * x0 - sy * y0
                fb[1, c] = sy * x0 + cy * y0
                fb[2, c] = T_c_EE[i, 2, c]
            for r in range(3):
                fb[r, 3] += X[p, 1 + r]
            if i == 0:
                start[p, :] = fb[:, 3]
            for r in range(3):
                for c in range(4):
                    T[i, r, c] = (T_root_base[r, 0] * fb[0, c] + T_root_base[r, 1] * fb[1, c]
                                  + T_root_base[r, 2] * fb[2, c])
                T[i, r, 3] += T_root_base[r, 3]
            T[i, 3, :] = 0.0
            T[i, 3, 3] = 1.0
        vis_min, vis_i = math.inf, -1
        if vis_body.shape[0] > 0:
            for i in range(M):
                v = frame_visibility(T[i], vis_prm, vis_body, vis_scratch)
                if v < vis_min or math.isnan(v):
                    vis_min, vis_i = v, i
                    if math.isnan(v):
                        break
        done = np.zeros(4, dtype=np.bool_)
        reach_done = np.zeros(2, dtype=np.bool_)
        for kb in range(K):
            b = branches[kb]
            a, shoulder, elbow = b & 3, (b >> 1) & 1, b & 1
            if not done[a]:
                for i in range(M):
                    ok, sing = solve_arm(T[i], geometry, offsets, signs, tol, shoulder,
                                         elbow, two)
                    arms[a, i] = two
                    arm_ok[a, i], arm_sing[a, i] = ok, sing
                wrist_flips(arms[a, :, 0], arms[a, :, 1], arm_flips[a])
                done[a] = True
            if not reach_done[shoulder]:
                for i in range(M):
                    reach_f[shoulder, i] = reach_margin_pose(T[i], geometry, shoulder)
                reach_done[shoulder] = True
            select_wrist(arms[a, :, 0], arms[a, :, 1], arm_flips[a], b >> 2, raw)
            unwrap_path(raw, lower, upper, path)
            q[p, :, kb] = path
            r_min = math.inf
            n_sing = 0
            n_unreach = 0
            for i in range(M):
                r_min = _min(r_min, reach_f[shoulder, i])
                n_sing += arm_sing[a, i]
                n_unreach += not arm_ok[a, i]
            figures[p, kb, _F_REACH] = r_min
            figures[p, kb, _F_SING], figures[p, kb, _F_UNREACH] = n_sing, n_unreach
            # position margins, speeds, cost in the controller's convention (NaN spreads)
            for k in range(6):
                pm = math.inf
                for i in range(M):
                    jv = path[i, k] - (path[i, 1] if k == 2 else 0.0)
                    pm = _min(pm, _min(jv - lower[k], upper[k] - jv))
                figures[p, kb, _F_POS + k] = pm
                figures[p, kb, _F_PEAK + k] = 0.0
            total = 0.0
            for i in range(M - 1):
                for k in range(6):
                    qd[i, k] = (path[i + 1, k] - path[i, k]) / dt[i]
                for k in range(6):
                    ui = abs(qd[i, k] - (qd[i, 1] if k == 2 else 0.0)) / velocity[k]
                    if k == 2 and j3_velocity_on_urdf_too:
                        ui = _max(ui, abs(qd[i, 2]) / velocity[2])
                    u[p, i, kb, k] = ui
                    figures[p, kb, _F_PEAK + k] = _max(figures[p, kb, _F_PEAK + k], ui)
                    total += (math.expm1(mult * min(ui, brk)) / denom if ui <= brk
                              else c_b + slope * (ui - brk))
            figures[p, kb, _F_COST] = total
            clear, clear_i, clear_k = path_clearance(path, chain, cap_body, cap_p, cap_r,
                                                     planes, boxes, checks, frames, ends)
            figures[p, kb, _F_CLEAR] = clear
            figures[p, kb, _F_CLEAR_FRAME] = clear_i
            figures[p, kb, _F_CLEAR_CHECK] = clear_k
            figures[p, kb, _F_VIS] = vis_min
            figures[p, kb, _F_VIS_FRAME] = vis_i
            if with_acc:
                for k in range(6):
                    figures[p, kb, _F_ACC + k] = 0.0
                for i in range(M - 2):
                    dt_mid = 0.5 * (dt[i] + dt[i + 1])
                    for k in range(6):
                        dk = (qd[i + 1, k] - qd[i, k]) / dt_mid
                        if k == 2:
                            dk -= (qd[i + 1, 1] - qd[i, 1]) / dt_mid
                        figures[p, kb, _F_ACC + k] = _max(figures[p, kb, _F_ACC + k],
                                                          abs(dk) / acceleration[k])


_CONSTANTS: dict[int, tuple] = {}


def _constants(model: RobotModel, cost: ExponentialCost) -> Array:
    """The kernel's constants vector of a model and cost, built once per pair of objects."""
    key = id(model) ^ (id(cost) << 1)
    hit = _CONSTANTS.get(key)
    if hit is None or hit[0] is not model or hit[1] is not cost:
        lim = model.limits
        acc = np.full(6, np.nan) if lim.acceleration is None else lim.acceleration
        c = np.concatenate([inv(model.chain.T_base_root).ravel(), *opw_vectors(model),
                            lim.lower, lim.upper, lim.velocity,
                            [float(lim.j3_velocity_on_urdf_too)], acc, cost.parameters])
        assert len(c) == _C_LEN
        if len(_CONSTANTS) > 16:
            _CONSTANTS.clear()
        hit = _CONSTANTS[key] = (model, cost, c)
    return hit[2]


_DEFAULT_COST = ExponentialCost()


def evaluate(model: RobotModel, motion: FlangeMotion, x: ArrayLike,
             cost: ExponentialCost | None = None, branch: int | None = None,
             scene: Scene | None = None, visibility: Visibility | None = None) -> Evaluation:
    """Solve, connect and score the flange motion for placements x (P, 4) (or (4,)).

    With ``branch`` only the path starting in that branch is built (the branch axis of every
    result then has length 1): what an optimizer over the placement needs, at 1/8 the work.
    With ``scene`` (:func:`humrep_lab.cell.clearance.build_scene`) every frame's clearance is
    computed too; with ``visibility`` the hemisphere's visibility margin at every frame.
    """
    X = np.atleast_2d(np.asarray(x, dtype=float))
    branches = _ALL_BRANCHES if branch is None else np.array([branch])
    return _Buffers(model, motion, cost, branches, len(X), scene, visibility).run(X)


def _no_scene(model: RobotModel) -> tuple:
    """Scene arguments of the kernel with no check (clearance not evaluated)."""
    from humrep_lab.cell.clearance import chain_constants

    return (chain_constants(model), np.zeros(0, dtype=np.int64), np.zeros((0, 2, 3)),
            np.zeros((0, 2)), np.zeros((0, 4)), np.zeros((0, 15)),
            np.zeros((0, 3), dtype=np.int64))


class _Buffers:
    """Constants and output arrays of the compiled pass for P placements × the branches."""

    def __init__(self, model: RobotModel, motion: FlangeMotion, cost: ExponentialCost | None,
                 branches: NDArray[np.int64], P: int, scene: Scene | None = None,
                 visibility: Visibility | None = None) -> None:
        M, K = len(motion.T_c_EE), len(branches)
        self.scene_args = ((_no_scene(model) if scene is None else scene.arrays)
                           + visibility_arrays(visibility, model.chain.T_base_root))
        self.T_c_EE = np.ascontiguousarray(motion.T_c_EE)
        self.dt = np.ascontiguousarray(motion.dt)
        self.branches = branches
        self.consts = _constants(model, cost or _DEFAULT_COST)
        self.with_acc = model.limits.acceleration is not None and M > 2
        self.q = np.empty((P, M, K, 6))
        self.u = np.empty((P, max(M - 1, 0), K, 6))
        self.f = np.empty((P, K, _F_LEN))
        self.start = np.empty((P, 3))

    def run(self, X: Array) -> Evaluation:
        f = self.f
        _evaluate_kernel(self.T_c_EE, self.dt, np.ascontiguousarray(X, dtype=float),
                         self.branches, self.consts, self.q, self.u, f, self.start,
                         self.with_acc, *self.scene_args)
        return Evaluation(q=self.q, utilisation=self.u, cost=f[..., _F_COST],
                          peak=f[..., _F_PEAK:_F_POS], position_margin=f[..., _F_POS:_F_REACH],
                          reach_margin=f[..., _F_REACH],
                          singular_frames=f[..., _F_SING].astype(np.int64),
                          unreachable_frames=f[..., _F_UNREACH].astype(np.int64),
                          acc_peak=f[..., _F_ACC:_F_CLEAR] if self.with_acc else None,
                          start_position=self.start, clearance=f[..., _F_CLEAR],
                          clearance_frame=f[..., _F_CLEAR_FRAME].astype(np.int64),
                          clearance_check=f[..., _F_CLEAR_CHECK].astype(np.int64),
                          visibility=f[..., _F_VIS],
                          visibility_frame=f[..., _F_VIS_FRAME].astype(np.int64))


class BranchEvaluator:
    """:func:`evaluate` of one placement on one branch, for an optimizer's many calls.

    Constants and output arrays are set up once, so a call costs the compiled pass plus a few
    microseconds. The arrays of the returned :class:`Evaluation` are **reused by the next
    call**: copy what must outlive it.
    """

    def __init__(self, model: RobotModel, motion: FlangeMotion, branch: int,
                 cost: ExponentialCost | None = None, scene: Scene | None = None,
                 visibility: Visibility | None = None) -> None:
        self._buffers = _Buffers(model, motion, cost, np.array([branch]), 1, scene,
                                 visibility)
        self._X = np.empty((1, 4))

    def __call__(self, x: ArrayLike) -> Evaluation:
        self._X[0] = x
        return self._buffers.run(self._X)


_ALL_BRANCHES = np.arange(8)
