"""Placement search: where to put the recorded motion in the workspace, and on which branch.

Decision: ``x = (yaw, tx, ty, tz)`` (rad, m; see :mod:`humrep_lab.mapping.evaluate`) and the
IK branch the joint path starts in. Every frame is solved exactly by the analytic IK, so the
tracking error is round-off, not optimizer residue. Constraints: joint position limits and
joint speed limits in the controller's convention at every frame, every frame reachable and
away from singularities, the start flange position inside a workspace box, optional
acceleration limits, and the clearance of every link and the specimen to the cell (floor,
pedestal, keep-out boxes) and to the robot itself at every frame, at least the cell's margin
(:mod:`humrep_lab.cell.clearance`; one constraint: the smallest signed distance over frames
and checks). Objective: the reference's exponential velocity-utilisation cost.

Search: (1) a coarse grid of yaw × distance × height, all 8 branches, evaluated in one
batch on a subsampled trajectory; (2) NLopt COBYLA from the best few grid points at an
intermediate rate; (3) a check at the full rate; if subsampling hid a speed peak, COBYLA again
on the sampled frames plus the full rate's critical frame pairs (an exchange method for the
per-frame constraints, cheap), and only if that fails a short COBYLA polish at the full rate.
J1 turns the whole arm about the vertical, so the grid keeps y = 0 and COBYLA frees all four
parameters. Evaluations are compiled (:mod:`humrep_lab.mapping.evaluate`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import asdict, dataclass, field

import nlopt
import numpy as np
from numpy.typing import NDArray

from humrep_lab.cell.cell import Cell, default_cell
from humrep_lab.cell.clearance import Scene, build_scene, trajectory_clearance
from humrep_lab.cell.specimen import Specimen
from humrep_lab.cell.visibility import Visibility, VisibilityCheck, trajectory_visibility
from humrep_lab.geometry import log_so3
from humrep_lab.kernels import kernel
from humrep_lab.mapping.cost import ExponentialCost
from humrep_lab.mapping.evaluate import (
    BranchEvaluator,
    Evaluation,
    FlangeMotion,
    evaluate,
    flange_in_base,
    placement_pose,
)
from humrep_lab.mapping.gradient import GradientProblem
from humrep_lab.robot.kinematics import fk
from humrep_lab.robot.limits import (
    acceleration_utilisation,
    position_margin,
    velocity_utilisation,
)
from humrep_lab.robot.model import RobotModel, m20ia

Array = NDArray[np.float64]
JOINTS = ("J1", "J2", "J3", "J4", "J5", "J6")


@dataclass(frozen=True)
class WorkspaceBox:
    """Allowed tool0 origin at the first frame, m, in ``base`` (FANUC world)."""

    lower: tuple[float, float, float] = (0.3, -1.5, -0.8)
    upper: tuple[float, float, float] = (1.9, 1.5, 1.5)


@dataclass(frozen=True)
class MappingSettings:
    """Every default of the placement search, stated once."""

    coarse_rate_hz: float = 5.0
    refine_rate_hz: float = 25.0
    yaw_step_deg: float = 45.0
    radii_m: tuple[float, ...] = (0.8, 1.1, 1.4)
    heights_m: tuple[float, ...] = (-0.3, 0.1, 0.5)
    starts: int = 2
    max_evals: int = 40
    exchange_rounds: int = 3          # add the full rate's critical frames, re-solve
    exchange_evals: int = 30
    exchange_threshold: float = 0.9   # frames whose speed exceeds this × the allowed peak
    polish_evals: int = 40
    xtol_rad: float = 2e-3
    xtol_m: float = 5e-4
    ftol_rel: float = 1e-3
    max_utilisation: float = 1.0
    utilisation_margin: float = 0.01
    position_margin_deg: float = 0.25
    reach_safety_m: float = 0.005
    local_solver: str = "cobyla"      # after the grid: "cobyla" or "slsqp" (analytic gradients)
    warm_solver: str = "slsqp"        # after a warm start: "slsqp" or "cobyla"
    gradient_iterations: int = 30
    local_radius_m: float = 0.3       # an SLSQP refinement from the grid stays within this box
    local_radius_deg: float = 45.0
    warm_radius_m: float = 0.05       # an SLSQP refinement from a warm start: within this box
    warm_radius_deg: float = 10.0
    workspace: WorkspaceBox = field(default_factory=WorkspaceBox)
    cost: ExponentialCost = field(default_factory=ExponentialCost)
    cell: Cell = field(default_factory=default_cell)   # floor, pedestal, boxes, margin
    clearance: bool = True            # clearance constraints (False: the study's search)
    exchange_clearance_m: float = 0.02   # exchange frames within this of the margin
    visibility: Visibility | None = None  # the hemisphere must stay seen (None: not checked)
    exchange_visibility_deg: float = 3.0  # exchange frames within this of the required margin
    visibility_reserve_deg: float = 0.1   # the search's reserve on the visibility margin

    def __post_init__(self) -> None:
        for name in ("local_solver", "warm_solver"):
            if getattr(self, name) not in ("cobyla", "slsqp"):
                raise ValueError(f"MappingSettings.{name}: expected 'cobyla' or 'slsqp', "
                                 f"got {getattr(self, name)!r}")


@dataclass(frozen=True)
class MappingResult:
    """A mapped trajectory and everything a user checks before sending it to the robot."""

    times: Array                      # (N,) s
    q: Array                          # (N, 6) URDF rad
    x: Array                          # (yaw rad, tx, ty, tz m)
    T_R_MC: Array                     # (4, 4) lab -> robot base placement
    T_EE_H: Array                     # (4, 4) tool frame used
    branch: int                       # starting IK branch, 4*wrist + 2*shoulder + elbow
    feasible: bool
    reasons: tuple[str, ...]          # why not feasible (empty when feasible)
    cost: float
    peak_utilisation: Array           # (6,) max |speed| / limit per joint
    peak_frame: NDArray[np.int_]      # (6,) frame index of each joint's peak
    position_margin: Array            # (6,) rad to the nearer limit (FANUC convention)
    reach_margin_m: float
    singular_frames: int
    max_pos_err_mm: float
    max_rot_err_deg: float
    evaluations: int
    seconds: float
    settings: MappingSettings
    tolerance_mm_deg: tuple[float, float] | None = None   # pose tolerance used to shave peaks
    exact_peak_utilisation: Array | None = None           # (6,) before shaving, if shaved
    min_clearance_m: float = float("inf")     # smallest signed distance over frames (no scene: inf)
    clearance_frame: int = -1                 # its frame index
    clearance_pair: str = "none"              # which shapes ("forearm (link_4) vs floor")
    visibility: VisibilityCheck | None = None  # the hemisphere's worst frame (None: unchecked)
    scene: Scene | None = field(default=None, repr=False, compare=False)

    @property
    def max_utilisation(self) -> float:
        """The figure users read first: the largest joint speed as a fraction of its limit."""
        return float(np.max(self.peak_utilisation))

    @property
    def min_slowdown(self) -> float:
        """Smallest uniform slow-down factor (≥ 1) that brings every joint speed of this joint
        path within its limit: stretching time by f divides speeds by f. An upper bound for
        the trial, since a re-optimized placement of the slower motion may need less. NaN when
        the path has unreachable frames (no slow-down fixes that)."""
        u = self.max_utilisation
        if not np.isfinite(u):
            return float("nan")
        return float(max(1.0, u / self.settings.max_utilisation))


def _subsample(n: int, rate: float, target: float) -> NDArray[np.int_]:
    step = max(1, round(rate / target))
    idx = np.arange(0, n, step)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def _motion_at(full: FlangeMotion, times: Array, idx: NDArray[np.int_]) -> FlangeMotion:
    return FlangeMotion(T_c_EE=full.T_c_EE[idx], dt=np.diff(times[idx]), centroid=full.centroid)


def _constraint_table(ev: Evaluation, s: MappingSettings, strict: bool = False) -> Array:
    """Constraint values g <= 0, (P, K, 20) for every placement and branch (NaN → violated):
    6 speed peaks, 6 position margins, reach, 6 workspace-box faces, clearance (the cell's
    margin minus the smallest clearance, at least −1 m), visibility (the required margin
    minus the hemisphere's smallest visibility margin, rad, at least −1). Unless ``strict``, the
    search keeps the settings' small safety margins from the speed and position limits, so
    that round-off at a boundary never decides feasibility."""
    u_max = s.max_utilisation - (0.0 if strict else s.utilisation_margin)
    m_min = 0.0 if strict else np.radians(s.position_margin_deg)
    v_min = 0.0 if s.visibility is None else (
        s.visibility.margin + (0.0 if strict else np.radians(s.visibility_reserve_deg)))
    prm = np.array([u_max, m_min, s.reach_safety_m, *s.workspace.lower, *s.workspace.upper,
                    s.cell.margin, v_min])
    g = np.empty((*ev.cost.shape, N_CONSTRAINTS))
    _fill_constraints(ev.peak, ev.position_margin, ev.reach_margin, ev.start_position,
                      ev.clearance, ev.visibility, prm, g)
    return g


N_CONSTRAINTS = 21


@kernel("void(f8[:, :, :], f8[:, :, :], f8[:, :], f8[:, :], f8[:, :], f8[:, :], f8[::1], "
        "f8[:, :, ::1])",
        cache=True)
def _fill_constraints(peak: Array, pos_margin: Array, reach: Array, start: Array,
                      clearance: Array, visibility: Array, prm: Array, g: Array) -> None:
    """g (P, K, 21) of :func:`_constraint_table`; ``prm`` = (allowed peak, position margin,
    reach safety, box lower (3), box upper (3), clearance margin, visibility margin)."""
    for p in range(g.shape[0]):
        for b in range(g.shape[1]):
            for k in range(6):
                g[p, b, k] = peak[p, b, k] - prm[0]
                g[p, b, 6 + k] = prm[1] - pos_margin[p, b, k]
            g[p, b, 12] = prm[2] - reach[p, b]
            for k in range(3):
                g[p, b, 13 + k] = prm[3 + k] - start[p, k]
                g[p, b, 16 + k] = start[p, k] - prm[6 + k]
            g[p, b, 19] = max(prm[9] - clearance[p, b], -1.0)
            g[p, b, 20] = max(prm[10] - visibility[p, b], -1.0)
            for k in range(21):
                if math.isnan(g[p, b, k]):
                    g[p, b, k] = 1.0


def _constraints(ev: Evaluation, p: int, b: int, s: MappingSettings,
                 strict: bool = False) -> Array:
    """Constraint values g <= 0 (21,) of placement p, branch b."""
    return _constraint_table(ev, s, strict)[p, b]


def _violation(g: Array) -> Array:
    """Sum of positive constraint values over the last axis."""
    return np.sum(np.maximum(g, 0.0), axis=-1)


def _score(ev: Evaluation, s: MappingSettings) -> tuple[Array, Array]:
    """(P, K) violation and cost, for ranking grid candidates (feasible and cheap first)."""
    viol = _violation(_constraint_table(ev, s)) + ev.singular_frames
    cost = np.where(np.isnan(ev.cost), np.inf, ev.cost)
    return viol, cost


def _grid(s: MappingSettings) -> Array:
    yaws = np.radians(np.arange(0.0, 360.0, s.yaw_step_deg))
    return np.array([[y, r, 0.0, z] for y in yaws for r in s.radii_m for z in s.heights_m])


class _Problem:
    """COBYLA objective/constraints for one starting branch at one sampling of the motion."""

    def __init__(self, model: RobotModel, motion: FlangeMotion, branch: int,
                 s: MappingSettings, scene: Scene | None = None) -> None:
        self.model, self.motion, self.branch, self.s = model, motion, branch, s
        self.evals = 0
        self._evaluator = BranchEvaluator(model, motion, branch, s.cost, scene,
                                          s.visibility)
        self._x: Array | None = None
        self._ev: Evaluation | None = None

    def _eval(self, x: Array) -> Evaluation:
        if self._x is None or x.tobytes() != self._x.tobytes():
            self._ev = self._evaluator(x)
            self._x = x.copy()
            self.evals += 1
        assert self._ev is not None
        return self._ev

    def objective(self, x: Array, grad: Array) -> float:
        c = float(self._eval(x).cost[0, 0])
        return c if np.isfinite(c) else 1e6

    def constraints(self, result: Array, x: Array, grad: Array) -> None:
        result[:] = _constraints(self._eval(x), 0, 0, self.s)[:len(result)]

    def solve(self, x0: Array, max_evals: int, step_scale: float = 1.0) -> Array:
        """COBYLA from x0; ``step_scale`` < 1 for a start already close to the optimum."""
        opt = nlopt.opt(nlopt.LN_COBYLA, 4)
        opt.set_min_objective(self.objective)
        # without visibility its column is a constant −1: leave it out, so that COBYLA runs
        # exactly as it did before the visibility constraint existed
        n = N_CONSTRAINTS - (self.s.visibility is None)
        opt.add_inequality_mconstraint(self.constraints, np.full(n, 1e-9))
        opt.set_xtol_abs([self.s.xtol_rad, self.s.xtol_m, self.s.xtol_m, self.s.xtol_m])
        opt.set_initial_step(step_scale * np.array([np.radians(15.0), 0.05, 0.05, 0.05]))
        opt.set_ftol_rel(self.s.ftol_rel)
        opt.set_maxeval(max_evals)
        try:
            return np.asarray(opt.optimize(np.asarray(x0, dtype=float)))
        except (nlopt.RoundoffLimited, RuntimeError):
            return self._x if self._x is not None else np.asarray(x0, dtype=float)


def _local_solve(model: RobotModel, motion: FlangeMotion, x0: Array, branch: int,
                 s: MappingSettings, warm: bool, scene: Scene | None = None
                 ) -> tuple[Array, int]:
    """Local refinement from x0 with the solver the settings name for a warm or a grid start:
    SLSQP with analytic gradients inside a box around x0 (falling back to COBYLA if it does
    not end feasible), or COBYLA. Returns x and the number of evaluations."""
    evals = 0
    if (s.warm_solver if warm else s.local_solver) == "slsqp":
        radius_m, radius_deg = ((s.warm_radius_m, s.warm_radius_deg) if warm
                                else (s.local_radius_m, s.local_radius_deg))
        prob_g = GradientProblem(model, motion, branch, s)
        x = prob_g.solve(x0, s.gradient_iterations, radius_m, np.radians(radius_deg))
        evals += prob_g.evals
        ev = evaluate(model, motion, x[None], s.cost, branch, scene, s.visibility)
        if _key(ev, s)[0] == 0.0:
            return x, evals + 1
        x0 = x
    prob = _Problem(model, motion, branch, s, scene)
    x = prob.solve(x0, s.max_evals)
    return x, evals + prob.evals


def _key(ev: Evaluation, s: MappingSettings) -> tuple[float, float]:
    """Ranking of a single-branch evaluation: constraint violation first, then cost."""
    viol = float(_violation(_constraints(ev, 0, 0, s))) + float(ev.singular_frames[0, 0])
    return viol, float(np.nan_to_num(ev.cost[0, 0], nan=np.inf))


def map_trajectory(times: Array, T_MC_H: Array, T_EE_H: Array, *,
                   model: RobotModel | None = None, settings: MappingSettings | None = None,
                   warm_start: MappingResult | tuple[Array, int] | None = None,
                   seeds: tuple[tuple[Array, int], ...] = (),
                   specimen: Specimen | None = None,
                   visibility: Visibility | None = None) -> MappingResult:
    """Map humerus poses ``T_MC_H`` (N, 4, 4) at ``times`` (N,) with tool frame ``T_EE_H``.

    With ``warm_start`` (e.g. the result for the virtual tool frame, when the physical one was
    measured after clamping) the grid is skipped and SLSQP with analytic gradients starts from
    its placement and branch (COBYLA if that does not end feasible). ``seeds`` adds (x, branch)
    starts to the grid's (e.g. a neighbouring tool frame's optimum). Clearances (unless
    ``settings.clearance`` is False) are those of ``settings.cell`` with the robot's links and,
    when given, the ``specimen`` on this tool frame
    (:func:`humrep_lab.cell.specimen.specimen_for_trajectory` builds a trial's). With
    ``visibility`` (or ``settings.visibility``) the hemisphere must stay visible to the
    tracker at every frame (:mod:`humrep_lab.cell.visibility`).
    """
    t_start = time.perf_counter()
    model = model or m20ia()
    s = settings or MappingSettings()
    if visibility is not None:
        s = dataclasses.replace(s, visibility=visibility)
    times = np.asarray(times, dtype=float)
    n = len(times)
    rate = 1.0 / float(np.median(np.diff(times)))
    full = FlangeMotion.from_humerus(times, T_MC_H, T_EE_H)
    scene = build_scene(s.cell, specimen, T_EE_H, model) if s.clearance else None
    evals = 0

    refine_idx = _subsample(n, rate, s.refine_rate_hz)
    refine = _motion_at(full, times, refine_idx)
    candidates: list[tuple[Array, int]] = [(np.asarray(x, float), int(b)) for x, b in seeds]
    if warm_start is not None:
        x_w, b_w = ((warm_start.x, warm_start.branch) if isinstance(warm_start, MappingResult)
                    else warm_start)
        candidates.insert(0, (np.asarray(x_w, dtype=float), int(b_w)))
    else:
        coarse = _motion_at(full, times, _subsample(n, rate, s.coarse_rate_hz))
        X = _grid(s)
        ev = evaluate(model, coarse, X, s.cost, scene=scene, visibility=s.visibility)
        evals += len(X)
        viol, cost = _score(ev, s)
        seen = {b for _, b in candidates}
        for k in np.lexsort((cost.ravel(), viol.ravel())):
            p, b = divmod(int(k), 8)
            if b in seen:                      # one start per branch: diverse candidates
                continue
            seen.add(b)
            candidates.append((X[p], b))
            if len(candidates) >= s.starts + len(seeds):
                break
    # Rank the starts at the refine rate; optimize from the best, and from the next ones only
    # while no feasible solution has been found.
    ranked = []
    for x0, b in candidates:
        ev0 = evaluate(model, refine, x0[None], s.cost, b, scene, s.visibility)
        ranked.append((_key(ev0, s), x0, b))
        evals += 1
    ranked.sort(key=lambda r: r[0])
    best: tuple[tuple[float, float], Array, int] | None = None
    for key0, x0, b in ranked:
        x, n_evals = _local_solve(model, refine, x0, b, s, warm=warm_start is not None,
                                  scene=scene)
        evals += n_evals + 1
        key = _key(evaluate(model, refine, x[None], s.cost, b, scene, s.visibility), s)
        if key0 < key:             # a local solver's end point is never worse than its start
            x, key = x0, key0
        if best is None or key < best[0]:
            best = (key, x, b)
        if best[0][0] == 0.0:
            break
    assert best is not None
    _, x, b = best

    ev = evaluate(model, full, x[None], s.cost, b, scene, s.visibility)
    evals += 1
    # Subsampling averages speeds over a sampling interval and can hide a peak. Exchange
    # method: add the frame pairs where the full-rate speed is near or over the allowed peak
    # (and each joint's extreme position) to the sampled frames and re-solve there, warm;
    # polish at the full rate only if that does not suffice.
    idx = refine_idx
    u_allowed = s.max_utilisation - s.utilisation_margin
    for _ in range(s.exchange_rounds):
        if _key(ev, s)[0] == 0.0:
            break
        u = ev.utilisation[0, :, 0, :]
        hot = np.flatnonzero(~np.all(u <= s.exchange_threshold * u_allowed, axis=1))
        extreme = np.argmin(position_margin(ev.q[0, :, 0, :], model.limits), axis=0)
        close = np.zeros(0, dtype=np.int64)
        if scene is not None:      # frames near or past the clearance margin
            per_frame = trajectory_clearance(scene, ev.q[0, :, 0, :]).per_frame
            close = np.flatnonzero(~(per_frame >= s.cell.margin + s.exchange_clearance_m))
        hidden = np.zeros(0, dtype=np.int64)
        if s.visibility is not None:   # frames near or past the visibility margin
            m = trajectory_visibility(s.visibility, flange_in_base(full, x[None])[0])
            hidden = np.flatnonzero(~(m.margin_per_frame >= s.visibility.margin + np.radians(
                s.exchange_visibility_deg)))
        grown = np.union1d(idx, np.concatenate([hot, hot + 1, extreme, close, hidden]))
        if len(grown) == len(idx):
            break
        idx = grown
        prob = _Problem(model, _motion_at(full, times, idx), b, s, scene)
        x_c = prob.solve(x, s.exchange_evals, step_scale=0.3)
        ev_c = evaluate(model, full, x_c[None], s.cost, b, scene, s.visibility)
        evals += prob.evals + 1
        if _key(ev_c, s) < _key(ev, s):
            x, ev = x_c, ev_c
    if _key(ev, s)[0] > 0 and s.polish_evals > 0:
        prob = _Problem(model, full, b, s, scene)
        x_p = prob.solve(x, s.polish_evals)
        evals += prob.evals + 1
        ev_p = evaluate(model, full, x_p[None], s.cost, b, scene, s.visibility)
        if _key(ev_p, s) < _key(ev, s):
            x, ev = x_p, ev_p
    for x_s, b_s in seeds:            # the result is never worse than a seed, at the full rate
        ev_s = evaluate(model, full, np.asarray(x_s, float)[None], s.cost, int(b_s), scene,
                        s.visibility)
        evals += 1
        if _key(ev_s, s) < _key(ev, s):
            x, b, ev = np.asarray(x_s, float), int(b_s), ev_s
    return _result(model, full, times, np.asarray(T_EE_H, float), x, b, ev, s, evals,
                   time.perf_counter() - t_start, scene)


def _result(model: RobotModel, motion: FlangeMotion, times: Array, T_EE_H: Array, x: Array,
            b: int, ev: Evaluation, s: MappingSettings, evals: int, seconds: float,
            scene: Scene | None = None) -> MappingResult:
    q = ev.q[0, :, 0, :]
    g = _constraints(ev, 0, 0, s, strict=True)
    reasons = []
    n_unreach = int(ev.unreachable_frames[0, 0])
    if n_unreach:
        span = float(np.ptp(motion.T_c_EE[:, :2, 3], axis=0).max())
        hint = (f"; the motion spans {span:.1f} m horizontally: for overground running remove "
                "the forward progression (humrep motion convert --remove-progression)"
                if span > 1.5 else "")
        reasons.append(f"{n_unreach} frame(s) out of reach{hint}")
    peak = ev.peak[0, 0]
    u = ev.utilisation[0, :, 0, :]
    for j in range(6):
        # NaN (unreachable frames, already reported above) is not a speed or position figure:
        # report the finite part, and "undefined" only when nothing else explains it.
        if not peak[j] <= s.max_utilisation:
            known = np.isfinite(u[:, j])
            if known.any() and np.nanmax(u[:, j]) > s.max_utilisation:
                k = int(np.nanargmax(u[:, j]))
                reasons.append(f"{JOINTS[j]} speed {u[k, j]:.0%} of its limit at "
                               f"t = {times[k]:.3f} s")
            elif not n_unreach:
                reasons.append(f"{JOINTS[j]} speed undefined (NaN joint path)")
        pm = ev.position_margin[0, 0, j]
        if np.isfinite(pm) and pm < 0:
            reasons.append(f"{JOINTS[j]} outside its position limits by "
                           f"{np.degrees(-pm):.1f} deg")
        elif not np.isfinite(pm) and not n_unreach:
            reasons.append(f"{JOINTS[j]} position undefined (NaN joint path)")
    if int(ev.singular_frames[0, 0]):
        reasons.append(f"{int(ev.singular_frames[0, 0])} singular frame(s)")
    if np.any(g[13:] > 0):
        reasons.append("start pose outside the workspace box")
    if ev.acc_peak is not None and np.any(ev.acc_peak[0, 0] > 1.0):
        reasons.append("acceleration limit exceeded")
    clear = float(ev.clearance[0, 0])
    clear_i = int(ev.clearance_frame[0, 0])
    pair = scene.check_name(int(ev.clearance_check[0, 0])) if scene is not None else "none"
    if scene is not None and clear_i >= 0 and clear < s.cell.margin:
        what = (f"collision {pair}: depth {-clear * 1000:.0f} mm" if clear < 0 else
                f"clearance {pair} {clear * 1000:.0f} mm < margin {s.cell.margin * 1000:.0f} mm")
        reasons.append(f"{what} at t = {times[clear_i]:.3f} s (frame {clear_i})")
    vis = None
    if s.visibility is not None:      # what the tracker would see of the joint path
        with np.errstate(invalid="ignore"):
            vis = trajectory_visibility(s.visibility, fk(model, q))
        if g[20] > 0:
            reasons.append(vis.describe(times) if vis.frame >= 0 else
                           "hemisphere visibility undefined (NaN joint path)")
    T_des = flange_in_base(motion, x[None])[0] @ T_EE_H           # humerus poses in base
    with np.errstate(invalid="ignore"):
        T_fk = fk(model, q, T_EE_H)
        pos = np.linalg.norm(T_fk[:, :3, 3] - T_des[:, :3, 3], axis=1)
        rot = np.linalg.norm(
            log_so3(np.swapaxes(T_des[:, :3, :3], 1, 2) @ T_fk[:, :3, :3]), axis=1)
    # NaN (no joint path at all) rather than numpy's All-NaN RuntimeWarning on stderr
    pos_err = float(np.nanmax(pos)) if np.isfinite(pos).any() else float("nan")
    rot_err = float(np.nanmax(rot)) if np.isfinite(rot).any() else float("nan")
    known = np.isfinite(u)
    peak_frame = np.where(known.any(axis=0),
                          np.argmax(np.where(known, u, -np.inf), axis=0), -1) if len(u) \
        else np.full(6, -1)
    return MappingResult(
        times=times, q=q, x=x, T_R_MC=placement_pose(x, motion.centroid), T_EE_H=T_EE_H,
        branch=b, feasible=not reasons, reasons=tuple(reasons), cost=float(ev.cost[0, 0]),
        peak_utilisation=peak, peak_frame=peak_frame, position_margin=ev.position_margin[0, 0],
        reach_margin_m=float(ev.reach_margin[0, 0]), singular_frames=int(ev.singular_frames[0, 0]),
        max_pos_err_mm=pos_err * 1000.0, max_rot_err_deg=float(np.degrees(rot_err)),
        evaluations=evals, seconds=seconds, settings=s, min_clearance_m=clear,
        clearance_frame=clear_i, clearance_pair=pair, visibility=vis, scene=scene)


def _with_joints(model: RobotModel, ev: Evaluation, q: Array, dt: Array,
                 s: MappingSettings, scene: Scene | None = None) -> Evaluation:
    """A single-placement, single-branch evaluation with the joint path replaced by ``q``
    (N, 6): speeds, cost, margins and clearance recomputed; reach and singular counts kept."""
    qd = np.diff(q, axis=0) / dt[:, None]
    u = velocity_utilisation(qd, model.limits)
    lim = model.limits
    margin = np.min(position_margin(q, lim), axis=0)
    acc = None
    if lim.acceleration is not None and len(q) > 2:
        qdd = np.diff(qd, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
        acc = np.max(acceleration_utilisation(qdd, lim), axis=0)[None, None]
    clear = {}
    if s.visibility is not None:
        with np.errstate(invalid="ignore"):
            v = trajectory_visibility(s.visibility, fk(model, q))
        clear = {"visibility": np.array([[v.min_margin]]),
                 "visibility_frame": np.array([[v.frame]])}
    if scene is not None:
        c = trajectory_clearance(scene, q)
        k = int(c.check[c.frame]) if c.frame >= 0 else -1
        clear |= {"clearance": np.array([[c.minimum]]),
                 "clearance_frame": np.array([[c.frame]]), "clearance_check": np.array([[k]])}
    return dataclasses.replace(
        ev, **clear, q=q[None, :, None, :], utilisation=u[None, :, None, :],
        cost=np.array([[float(np.sum(s.cost(u)))]]), peak=u.max(axis=0)[None, None],
        position_margin=margin[None, None], acc_peak=acc)


def apply_tolerance(result: MappingResult, T_MC_H: Array, *, pos_tol_mm: float,
                    rot_tol_deg: float, model: RobotModel | None = None) -> MappingResult:
    """Shave the joint-speed peaks of a mapping within a humerus pose tolerance (see
    :mod:`humrep_lab.mapping.tolerance`); placement and branch stay, the report is redone."""
    from humrep_lab.mapping.tolerance import shave_peaks  # scipy's LP solver: only when used

    t0 = time.perf_counter()
    model = model or m20ia()
    s = result.settings
    motion = FlangeMotion.from_humerus(result.times, T_MC_H, result.T_EE_H)
    T_R_H = result.T_R_MC @ np.asarray(T_MC_H, dtype=float)
    shaved = shave_peaks(model, result.q, result.times, T_R_H, result.T_EE_H,
                         pos_tol_mm=pos_tol_mm, rot_tol_deg=rot_tol_deg)
    ev = evaluate(model, motion, result.x[None], s.cost, result.branch, result.scene,
                  s.visibility)
    ev = _with_joints(model, ev, shaved.q, np.diff(result.times), s, result.scene)
    out = _result(model, motion, result.times, result.T_EE_H, result.x, result.branch, ev, s,
                  result.evaluations + 1, result.seconds + time.perf_counter() - t0,
                  result.scene)
    return dataclasses.replace(out, tolerance_mm_deg=(pos_tol_mm, rot_tol_deg),
                               exact_peak_utilisation=result.peak_utilisation)


def settings_dict(s: MappingSettings) -> dict:
    """Settings as plain JSON-able data."""
    out = asdict(dataclasses.replace(s, visibility=None))
    out["visibility"] = None if s.visibility is None else s.visibility.as_dict()
    return out
