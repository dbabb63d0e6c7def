"""Refinement: correct segment times and waypoints from what the robot did (iterative learning).

The study fixed a slow replay with a speed multiplier tuned by hand per trial. Here run k's
measured motion shapes program k+1, without knowing the controller's constants (line time,
acceleration filter, look-ahead, CNT behaviour): only the achieved joints on the controller's
clock are used (a model prediction, a plant, or the controller's joint stream).

One step (:func:`refine_step`), all in joint space, URDF rad, seconds:

1. **Pass times.** For every interior waypoint k (programmed joints ``q_k``, recorded time
   ``t_k``) the time ``p_k`` at which the achieved joints cross the hyperplane through the
   *desired* waypoint normal to the desired direction of travel ``q_{k+1} − q_{k−1}`` (joints
   weighted by 1 / speed limit), the crossing closest to where the run's overall pace puts it.
   Waypoints where the desired motion nearly stops give no reliable crossing; their pass times
   are interpolated from their neighbours.
2. **Timing (ILC on the cumulative times).** With the constant delay ``o = median(p_k − t_k)``
   (the filter delay; verification aligns the same offset) the timing error is
   ``e_k = p_k − o − t_k`` and the programmed time of waypoint k moves by ``−e_k``: a waypoint
   reached late is programmed earlier. Where the controller stretched segments (the achieved
   spacing exceeds the programmed one by more than the run's typical excess), the largest
   spacing it enforced is the *learned floor*; waypoints whose new segment would be shorter than
   that are dropped (segments merged), since the controller cannot follow them.
3. **Path (ILC on the waypoints).** Once the run's tempo is within 2 %, the **norm-optimal
   update** (:func:`norm_optimal_path`, ``program/ilc.py``): the error ``desired − achieved``
   of every mapped frame on the verification's time base (recorded time + the delay), both
   low-passed at 8 Hz as verification filters the achieved, in joint position, velocity and
   acceleration (each over its goal × the desired's RMS; frames near the desired loads' peaks
   weighted more), is mapped to a waypoint change through the operator of the *planner's*
   controller model — hat functions at the waypoints' recorded times smoothed by its 96 ms
   moving average, with the gap between segments the run showed — regularised (``ilc_lambda``)
   and scaled by ``ilc_gain`` < 1 against the plant/planner mismatch. While the tempo is still
   off (the time-aligned error is mostly lag) the same update runs against the planner
   model's own prediction of the program (model inversion: it pre-compensates the filter's
   attenuation without a run). ``path_update="pointwise"`` keeps the earlier update: each
   interior waypoint moves by ``path_gain`` × its own error (at the pass times while the
   tempo is off), at most 3° per iteration. First and last waypoints stay exact (the replay
   starts and ends at rest on the mapped poses).

:func:`refine` iterates program → run (any ``execute`` callable, e.g. a plant) → metrics →
program, and stops when every goal is met or after ``iterations`` refinements; a worse
iteration (kinematic :func:`score`) is not built upon, and :func:`best_iteration` keeps the
one with the lowest :func:`goal_score` (every goal, the loads' error at peak included).
By default (``RefineSettings.virtual_iterations`` > 0) each robot run after the first is
preceded by refinement on the controller model *identified* from the runs so far
(``program/identify.py``): the program the identified model scores best is run instead of
one step's (0: one step per run).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from humrep_lab.errors import HumrepError
from humrep_lab.program.motion_program import (
    MotionProgram,
    ProgramSettings,
    time_program,
)
from humrep_lab.program.refine_defaults import VIRTUAL_ITERATIONS, VIRTUAL_LOAD_WEIGHT
from humrep_lab.robot.kinematics import fk
from humrep_lab.robot.limits import clip_to_position_limits, velocity_utilisation
from humrep_lab.robot.model import RobotModel, m20ia
from humrep_lab.verify.metrics import LOAD_GOAL_PERCENT

if TYPE_CHECKING:
    from humrep_lab.program.load_learning import LoadTarget
    from humrep_lab.verify.kinetics import Loads, ProsthesisModel
    from humrep_lab.verify.verification import VerificationResult

Array = NDArray[np.float64]

DURATION_GOAL_PERCENT = 1.0
"""The replay's duration within 1 % of the recording's (the issue's goal)."""


@dataclass(frozen=True)
class RefineSettings:
    """Settings of the refinement (each default stated once)."""

    iterations: int = 3
    """Refined programs at most (iteration 0 is the initial program)."""
    timing_gain: float = 1.0
    """Fraction of the measured timing error removed per iteration (1: dp/dC = 1 when the
    controller follows the programmed times)."""
    path_gain: float = 0.7
    """Fraction of the measured joint error at the pass time added to each waypoint."""
    max_step_rad: float = float(np.radians(3.0))
    """Largest waypoint change per iteration and joint (rad)."""
    reliable_speed: float = 0.02
    """A waypoint's pass time is measured only where the desired speed is at least this
    fraction of the joint speed limits (weighted norm); elsewhere it is interpolated."""
    gate_s: float = 0.05
    """A crossing counts only within the neighbouring segments' length plus this (weighted
    joints: s at full speed) of the waypoint: room for corner cutting."""
    max_slowdown: float = 3.0
    """A waypoint is searched no later than this many times its recorded spacing after the
    previous one."""
    stretch_margin_s: float = 0.004
    path_at_turnarounds: bool = False
    path_error: str = "time"
    """Which joint error moves the waypoints: ``"time"`` — desired minus achieved at each
    waypoint's recorded time plus the run's delay (the time base verification compares on:
    it also sees the motion the filter shortens along the path) once the run's tempo is within
    ``time_path_tempo``; ``"pass"`` — at the pass times (cross-track only), always."""
    time_path_tempo: float = 0.02
    """|tempo − 1| below which the time-aligned error is used (a slower run first needs its
    timing corrected: its time-aligned error is mostly lag)."""
    """Correct also the waypoints where the desired motion nearly stops (turnarounds, where
    the accelerations peak), at their interpolated pass times. Off by default: measured on the
    four real trials x 3 plants it met one more cell on 6 Hz-prefiltered trials but made the
    raw box lift's acceleration worse (23-36 % instead of 20-29 %)."""
    """A segment counts as stretched by the controller when its achieved spacing exceeds the
    programmed one by this much more than the run's median excess (half an ITP period)."""

    path_update: str = "norm_optimal"
    """How the waypoints learn from the time-aligned error: ``"norm_optimal"`` — the
    norm-optimal update through the planner's controller model (every frame's error in
    position, velocity and acceleration, :func:`norm_optimal_path`); ``"pointwise"`` — each
    waypoint moves by ``path_gain`` × its own error."""
    untimed_path: str = "planner"
    """The waypoints' update while the run's tempo is still off (the time-aligned error is
    mostly lag): ``"pass"`` — ``path_gain`` × the error at the pass times; ``"planner"`` —
    the norm-optimal update against the planner model's own prediction (model inversion)."""
    inverse_always: bool = False
    """Model inversion on every refinement whose run is off tempo; False: only on the first
    (later off-tempo runs get the pointwise pass-time update: where the plant's acceleration
    limit stretches the pre-compensated program, the inversion would keep it off tempo)."""
    inverse_gain: float = 0.8
    """Fraction of the model-inversion change applied (``untimed_path="planner"``)."""
    ilc_gain: float = 1.0
    """Fraction γ of the norm-optimal change applied. The robustness to the plant/planner
    mismatch comes from ``ilc_lambda`` and from not building on a worse iteration (which
    halves the gains); measured on the four real trials x plants 1-3 and 4-6, 1.0 met every
    goal on one cell more than 0.8 on each set."""
    ilc_lambda: float = 0.3
    """Norm-optimal weight on the size of the change (relative, see ``program/ilc.py``)."""
    ilc_mu: float = 0.0
    """Norm-optimal weight on the difference of consecutive changes (relative)."""
    ilc_order_weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Weights of the position, velocity and acceleration errors, each relative to its goal
    (5, 10, 15 %) times the desired joints' RMS of that derivative."""
    ilc_lowpass_hz: float | None = 8.0
    """Low-pass of the achieved joints and of the operator before comparing (verification
    low-passes the achieved at 8 Hz)."""
    ilc_peak_weight: float = 5.0
    """Extra weight of the frames near the desired loads' peaks (Gaussian bump of height
    this, width ``ilc_peak_width_s``): the loads' error at peak is a single frame's."""
    ilc_peak_width_s: float = 0.03
    """Width σ (s) of that bump around each desired load peak."""
    ilc_max_step_rad: float = float(np.radians(5.0))
    """Largest norm-optimal waypoint change per iteration and joint (rad)."""
    operator_filter: str = "identified"
    """The filter length of the learning operator: ``"identified"`` — fitted to each run
    (:func:`fit_operator_filter`, the median over the runs so far); ``"planner"`` — the planner
    model's assumption (``ControllerSettings.accel_time_s``, 96 ms). Measured on the four real
    trials x plants 1-24 and 25-48 (bench_refine, one learning step per run), the cells whose
    desired stays within the plant's acceleration limits meeting every goal: "identified"
    45/54 and 56/62, "planner" 38/54 and 52/62 (before the verification's loads were
    differentiated on the achieved's own samples: 45/54 and 52/62, 39/54 and 47/62, each
    plant's true constant, an oracle, 42/54 and 53/62)."""
    spacing_floor: bool = True
    """The line time bounds a segment's *spacing* (programmed time + the time the controller
    adds to every segment, learned from the run): the programmed floor is the spacing floor
    less that time (at least one ITP period). False: the planner's line time bounds the
    programmed time itself until a floor is learned (on a plant that adds 15 ms per CNT point
    that dropped half the waypoints)."""
    ilc_verification_offset: bool = True
    """Compare on the delay verification aligned the run with (what the metrics see), not the
    median pass-time delay the timing learns from."""
    learn_on_loads: bool = False
    """Which score decides whether an iteration is built upon: the kinematic ``score``
    (False) or the ``goal_score`` with the loads' error at peak (True)."""
    virtual_iterations: int = VIRTUAL_ITERATIONS
    """Before each refined robot run: identify the controller model's constants from the runs
    so far (``program/identify.py``) and refine up to this many times on that model (each
    iteration a model prediction, no robot); the program the model scores best is run. 0: off
    (each run's program comes from one :func:`refine_step` on the best run). Why 6 by
    default: :data:`~humrep_lab.program.refine_defaults.VIRTUAL_ITERATIONS`."""
    ilc_load_weight: float = 0.0
    """Weight of the interface loads' error on every compared frame as rows of the
    norm-optimal update after a robot run (``program/load_learning.py``; each load over its
    goal × span, the peaks' bumps as the joints'); 0: joint errors only. Measured on the four
    real trials x plants 1-24 and 25-48 with one learning step per run (and a first, less
    exact operator window), 3 met every goal within limits in 41/54 and 55/62 cells against
    45/54 and 56/62 for 0: after a robot run the operator is the planner model's, and the
    timing update corrects the same lateness."""
    virtual_load_weight: float = VIRTUAL_LOAD_WEIGHT
    """``ilc_load_weight`` of the virtual iterations, where the run is the identified model's
    and so is the operator. Why this default:
    :data:`~humrep_lab.program.refine_defaults.VIRTUAL_LOAD_WEIGHT`."""
    virtual_disturbance: bool = False
    """Add the identified model's residual on the best run (run − model, on the model's clock)
    to every virtual run: what the model does not explain, taken as repeatable."""

    def __post_init__(self) -> None:
        if not (self.ilc_load_weight >= 0 and self.virtual_load_weight >= 0):
            raise HumrepError(f"ilc_load_weight and virtual_load_weight: expected >= 0, got "
                              f"{self.ilc_load_weight}, {self.virtual_load_weight}")
        if self.iterations < 0 or self.virtual_iterations < 0:
            raise HumrepError(f"iterations and virtual_iterations: expected >= 0, got "
                              f"{self.iterations}, {self.virtual_iterations}")
        if not (0 < self.timing_gain <= 1.5 and 0 <= self.path_gain <= 1.5):
            raise HumrepError("timing_gain in (0, 1.5] and path_gain in [0, 1.5] expected")
        if self.path_update not in ("norm_optimal", "pointwise") or \
                self.untimed_path not in ("planner", "pass"):
            raise HumrepError(f"path_update 'norm_optimal' or 'pointwise' and untimed_path "
                              f"'planner' or 'pass' expected, got {self.path_update!r}, "
                              f"{self.untimed_path!r}")
        if not (0 < self.ilc_gain <= 1.5 and 0 < self.inverse_gain <= 1.5
                and self.ilc_lambda >= 0 and self.ilc_mu >= 0 and self.ilc_peak_weight >= 0
                and self.ilc_peak_width_s > 0 and self.ilc_max_step_rad > 0
                and len(self.ilc_order_weights) == 3 and min(self.ilc_order_weights) >= 0):
            raise HumrepError("ilc_gain and inverse_gain in (0, 1.5], ilc_lambda, ilc_mu, "
                              "ilc_peak_weight, ilc_order_weights (3) >= 0, ilc_peak_width_s "
                              "and ilc_max_step_rad > 0 expected")
        if self.operator_filter not in ("identified", "planner"):
            raise HumrepError(f"operator_filter: expected 'identified' or 'planner', got "
                              f"{self.operator_filter!r}")
        if self.ilc_lowpass_hz is not None and not self.ilc_lowpass_hz > 0:
            raise HumrepError(f"ilc_lowpass_hz: expected > 0 Hz or None, got "
                              f"{self.ilc_lowpass_hz}")
        if self.path_error not in ("time", "pass") or not 0 <= self.time_path_tempo < 0.5:
            raise HumrepError(f"path_error 'time' or 'pass' and time_path_tempo in [0, 0.5) "
                              f"expected, got {self.path_error!r}, {self.time_path_tempo}")


@dataclass(frozen=True, eq=False)
class Desired:
    """What the replay should do: the mapped joints ``q`` (N, 6) at the recorded ``times`` (N,),
    the tool frame ``T_EE_H`` and humerus length (m)."""

    times: Array
    q: Array
    T_EE_H: Array
    humerus_length: float

    def joints_at(self, t: Array) -> Array:
        """Mapped joints (M, 6) at recorded times ``t`` (linear interpolation)."""
        return np.stack([np.interp(t, self.times, self.q[:, j]) for j in range(6)], axis=1)


@dataclass(frozen=True, eq=False)
class Measurement:
    """What one run did at the waypoints: pass times ``p`` (K,) on the run's clock, which were
    measured (``reliable``), the delay ``offset_s``, the timing errors ``timing_error_s`` (K,),
    achieved segment spacings ``achieved_s`` (K−1,), the joints at the pass times ``q_at_pass``
    (K, 6), and the floor the controller enforced (s, NaN if none was seen)."""

    p: Array
    reliable: NDArray[np.bool_]
    offset_s: float
    timing_error_s: Array
    achieved_s: Array
    q_at_pass: Array
    floor_s: float
    typical_excess_s: float
    q_at_time: Array | None = None
    """The achieved joints (K, 6) at each waypoint's recorded time plus the delay (the time
    base verification compares on)."""
    run_t: Array | None = None
    """The run itself: times (M,) s on the run's clock and joints ``run_q`` (M, 6) URDF rad
    (the norm-optimal path update compares every frame, not only the waypoints)."""
    run_q: Array | None = None
    compared_offset_s: float | None = None
    """The delay verification aligned the run with (recorded time of ``mp.times[0]`` → run
    clock), once the run was scored: the time base the norm-optimal update compares on."""

    @property
    def tempo(self) -> float:
        """Achieved / recorded duration between the first and last measured waypoints."""
        k = np.flatnonzero(self.reliable)
        if len(k) < 2:
            return float("nan")
        t = self.p - self.offset_s - self.timing_error_s   # recorded times
        return float((self.p[k[-1]] - self.p[k[0]]) / (t[k[-1]] - t[k[0]]))


def _weights(model: RobotModel) -> Array:
    return 1.0 / np.asarray(model.limits.velocity, dtype=float)


def measure(desired: Desired, mp: MotionProgram, run_t: Array, run_q: Array,
            settings: RefineSettings = RefineSettings(),
            model: RobotModel | None = None) -> Measurement:
    """Pass times and errors of a run (``run_t`` (M,) s, ``run_q`` (M, 6) URDF rad) of program
    ``mp`` (step 1 of the module docstring)."""
    model = model or m20ia()
    w = _weights(model)
    t_rec = mp.times - mp.times[0]
    q_des = desired.q[mp.indices]                    # desired (not programmed) waypoints
    K = len(q_des)
    run_t = np.asarray(run_t, dtype=float)
    run_q = np.asarray(run_q, dtype=float)
    if run_q.shape != (len(run_t), 6) or len(run_t) < 3:
        raise HumrepError(f"run: expected times (M >= 3,) and joints (M, 6), got {run_t.shape} "
                          f"and {run_q.shape}")
    # hyperplane crossings, all waypoints x all samples at once
    u = np.zeros((K, 6))
    u[1:-1] = (q_des[2:] - q_des[:-2]) * w
    du = np.linalg.norm(u, axis=1)            # s at full speed (weighted joints)
    dt2 = np.zeros(K)
    dt2[1:-1] = t_rec[2:] - t_rec[:-2]
    with np.errstate(invalid="ignore", divide="ignore"):
        reliable = (du / np.where(dt2 > 0, dt2, np.inf)) >= settings.reliable_speed
    reliable[[0, -1]] = False
    un = u / np.where(du > 0, du, 1.0)[:, None]
    F = np.einsum("kj,mj->km", un, run_q * w) - np.sum(un * q_des * w, axis=1)[:, None]
    cross = (F[:, :-1] <= 0) & (F[:, 1:] > 0)
    # only crossings near the waypoint (the hyperplane is infinite): within the neighbouring
    # segments' length plus a margin for corner cutting
    near = np.linalg.norm((run_q[None, :-1, :] - q_des[:, None, :]) * w, axis=2)
    cross &= near <= (du + settings.gate_s)[:, None]
    frac = F[:, :-1] / np.where(cross, F[:, :-1] - F[:, 1:], 1.0)
    tc = run_t[:-1][None, :] + frac * np.diff(run_t)[None, :]
    # in order: the first crossing after the previous waypoint's pass time, no later than a
    # few times its recorded spacing (a periodic motion crosses the same plane every cycle)
    speed = np.linalg.norm(np.diff(run_q, axis=0) * w, axis=1) / np.diff(run_t)
    moving = np.flatnonzero(speed > 1e-3 * max(float(speed.max()), 1e-12))
    last = float(run_t[moving[0]]) if len(moving) else float(run_t[0])
    t_last = 0.0
    p = np.full(K, np.nan)
    for k in np.flatnonzero(reliable):
        horizon = last + settings.max_slowdown * (t_rec[k] - t_last) + settings.gate_s * 3
        cand = np.flatnonzero(cross[k] & (tc[k] > last) & (tc[k] <= horizon))
        if len(cand):
            p[k] = last = tc[k, cand[0]]
            t_last = t_rec[k]
        else:
            reliable[k] = False
    _reject_outliers(p, t_rec, reliable, settings.gate_s)
    if reliable.sum() < 2:
        raise HumrepError("refinement: fewer than 2 waypoints measured in the run (does the "
                          "run belong to this program?)")
    r = np.flatnonzero(reliable)
    offset = float(np.median(p[r] - t_rec[r]))
    p = np.interp(t_rec, t_rec[r], p[r], left=np.nan, right=np.nan)
    p = _fill_ends(p, t_rec)          # ends: the recorded spacing from the nearest measured
    err = p - offset - t_rec
    q_at = np.stack([np.interp(p, run_t, run_q[:, j]) for j in range(6)], axis=1)
    q_time = np.stack([np.interp(t_rec + offset, run_t, run_q[:, j]) for j in range(6)], axis=1)
    achieved = np.diff(p)
    both = reliable[:-1] & reliable[1:]
    typical, floor = _fit_spacing(mp.durations_s[both], achieved[both])
    return Measurement(p=p, reliable=reliable, offset_s=offset, timing_error_s=err,
                       achieved_s=achieved, q_at_pass=q_at, floor_s=floor, q_at_time=q_time,
                       typical_excess_s=typical, run_t=run_t, run_q=run_q)


def _reject_outliers(p: Array, t: Array, reliable: NDArray[np.bool_], gate_s: float) -> None:
    """Mark unreliable (in place) the pass times ``p`` whose lag ``p - t`` departs from the
    median of its 5 measured neighbours by more than ``gate_s`` and 3 robust deviations: a
    crossing of the same hyperplane at another time (e.g. on the way to the first waypoints),
    which would shift every later programmed time by its error and the tempo."""
    from scipy.ndimage import median_filter

    r = np.flatnonzero(reliable)
    if len(r) < 5:
        return
    lag = p[r] - t[r]
    dev = np.abs(lag - median_filter(lag, size=5, mode="mirror"))
    bad = dev > max(gate_s, 3.0 * 1.4826 * float(np.median(dev)))
    if (~bad).sum() >= 2:
        reliable[r[bad]] = False


def _fit_spacing(D: Array, a: Array) -> tuple[float, float]:
    """Identify, from programmed durations ``D`` and achieved spacings ``a`` (s), the model
    ``a = max(F, D + g)``: the time ``g`` the controller adds to every segment (blending, CNT
    gaps) and the spacing floor ``F`` it enforces (line processing); least absolute deviations
    over a grid (1 ms), ``g >= 0`` (a controller does not run segments faster than
    programmed: a negative fit is pass-time noise, and it once inflated ``F`` to 39 ms on a
    26 ms plant, dropping a third of the jog's waypoints). ``F`` is NaN when no segment is
    limited by it, or when it does not also fit sums of 3 consecutive (measured) segments
    clearly better than the constant excess: with one programmed time a floor at the achieved
    spacing and a gap of the excess fit alike, and the gap is the cautious reading (a floor
    drops waypoints; it once halved the demo's 154)."""
    if len(D) < 3:
        return 0.0, float("nan")
    gs = np.arange(0.0, 0.060, 0.001)
    Fs = np.arange(0.0, 0.120, 0.001)
    pred = np.maximum(Fs[:, None, None], D[None, None, :] + gs[None, :, None])
    cost = np.sum(np.abs(a[None, None, :] - pred), axis=2)
    i, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
    g, F = float(gs[j]), float(Fs[i])
    limited = D + g + 0.002 < F
    g0 = float(np.median(a - D))
    without = float(np.sum(np.abs(a - D - g0)))
    # a floor only when it explains the spacings clearly better than a constant excess
    if limited.sum() < max(5, 0.25 * len(D)) or cost[i, j] > 0.8 * without:
        return g0, float("nan")
    # ... also over sums of consecutive segments (a pass time blends its neighbouring
    # segments': with a few longer segments among uniform ones the smear makes a floor fit
    # the single spacings better although the sums show the gap)
    w = 3
    if len(D) >= w:
        Dw = np.lib.stride_tricks.sliding_window_view(D, w)
        aw = np.lib.stride_tricks.sliding_window_view(a, w).sum(axis=1)
        floor_w = np.abs(aw - np.maximum(F, Dw + g).sum(axis=1)).sum()
        gw = float(np.median(aw - Dw.sum(axis=1))) / w
        const_w = np.abs(aw - Dw.sum(axis=1) - w * gw).sum()
        if floor_w > 0.8 * const_w:
            return max(gw, 0.0), float("nan")
    return g, F


def _fill_ends(p: Array, t: Array) -> Array:
    """Fill NaN at the ends of p by the recorded spacing from the nearest value."""
    ok = np.flatnonzero(np.isfinite(p))
    p = p.copy()
    p[: ok[0]] = p[ok[0]] - (t[ok[0]] - t[: ok[0]])
    p[ok[-1] + 1:] = p[ok[-1]] + (t[ok[-1] + 1:] - t[ok[-1]])
    return p


@dataclass
class RefineState:
    """What the refiner has learned so far (from runs only): the smallest programmed segment
    the controller follows (s)."""

    min_segment_s: float
    history: list[dict] = field(default_factory=list)
    spacing_floor_s: float | None = None
    """The smallest spacing (programmed time + the time the controller adds) it follows, s:
    the learned floor, else the initial ``min_segment_s`` (the planner's line time)."""
    filter_lengths_s: list[float] = field(default_factory=list)
    """The learning operator's filter length fitted to each run so far (s)."""
    load_target: LoadTarget | None = None
    """The desired loads and the verification's load pipeline (``program/load_learning.py``),
    set from the first run when the update has load rows (``ilc_load_weight`` > 0)."""
    peak_times_s: tuple[float, ...] = ()
    """Recorded times (s, the desired's clock) of the desired loads' peaks (from the
    verification of the first run), where the norm-optimal update weighs the error more."""
    desired_peak: Array | None = None
    """The desired's peak |q̈| (6,) rad/s² over the first program's frames (capability)."""
    run_peaks: list[Array] = field(default_factory=list)
    """Each run's sustained peak |q̈| (6,) rad/s² (``program/capability.py``)."""

    @property
    def operator_filter_s(self) -> float | None:
        """The filter length the next update uses: the median of the fits so far (s), None
        before any."""
        return float(np.median(self.filter_lengths_s)) if self.filter_lengths_s else None


def _merge(C: Array, excess: float, floor: float, q: Array, model: RobotModel
           ) -> NDArray[np.intp]:
    """Positions of the waypoints kept (first and last always) so that every merged segment's
    programmed time ``C[j] - C[i] + (merged - 1) · excess`` (a dropped waypoint also drops the
    time the controller adds to each segment) is at least ``floor`` and at least what its joint
    motion (``q`` (K, 6)) needs at the speed limits."""
    keep = [0]
    for j in range(1, len(C)):
        n = j - keep[-1]
        need = max(floor, float(np.max(velocity_utilisation(q[j] - q[keep[-1]],
                                                            model.limits))))
        if C[j] - C[keep[-1]] + (n - 1) * excess >= need - 1e-12:
            keep.append(j)
    if keep[-1] != len(C) - 1:
        if len(keep) > 1:
            keep[-1] = len(C) - 1
        else:
            keep.append(len(C) - 1)
    return np.asarray(keep, dtype=np.intp)


LIMIT_MARGIN_RAD = float(np.radians(0.01))
"""How far inside its position limits a corrected waypoint stays (rad): 0.01°, far above the
.LS file's 1e-6° rounding of joint values, so the written program is inside the limits too."""


def refine_step(desired: Desired, mp: MotionProgram, m: Measurement, state: RefineState,
                settings: RefineSettings = RefineSettings(),
                model: RobotModel | None = None) -> MotionProgram:
    """Program k+1 from program k and its measurement (steps 2-3 of the module docstring)."""
    model = model or m20ia()
    s = settings
    excess = max(m.typical_excess_s, 0.0)
    # floor on programmed segments: the spacing the controller enforces (the learned floor,
    # else the planner's line time), less the time it adds to every segment
    if s.spacing_floor:
        if state.spacing_floor_s is None:
            state.spacing_floor_s = state.min_segment_s
        if np.isfinite(m.floor_s):
            state.spacing_floor_s = max(state.spacing_floor_s, m.floor_s)
        state.min_segment_s = max(mp.settings.itp_s, state.spacing_floor_s - excess)
    elif np.isfinite(m.floor_s):
        state.min_segment_s = max(state.min_segment_s, m.floor_s - excess)
    C = np.concatenate([[0.0], np.cumsum(mp.durations_s)])
    C_new = C - s.timing_gain * (m.timing_error_s - m.timing_error_s[0])
    C_new[0] = 0.0
    C_new = np.maximum.accumulate(C_new)
    # path: move interior waypoints towards where the robot should have been
    timed = (s.path_error == "time" and m.q_at_time is not None
             and abs(m.tempo - 1.0) <= s.time_path_tempo)
    dq = desired.q[mp.indices] - (m.q_at_time if timed else m.q_at_pass)
    dq[[0, -1]] = 0.0
    if not s.path_at_turnarounds:
        dq[~m.reliable] = 0.0
    if timed and s.path_update == "norm_optimal" and m.run_t is not None:
        kind = "norm_optimal"
        step = norm_optimal_path(desired, mp, m, s, planner=operator_settings(state, s),
                                 peak_times_s=state.peak_times_s, load_target=state.load_target)
    elif not timed and s.untimed_path == "planner" and (s.inverse_always or not state.history):
        kind = "planner_inverse"
        step = norm_optimal_path(desired, mp, None,
                                 dataclasses.replace(s, ilc_gain=s.inverse_gain),
                                 planner=operator_settings(state, s),
                                 peak_times_s=state.peak_times_s)
    else:
        kind = "pointwise_time" if timed else "pointwise_pass"
        step = np.clip(s.path_gain * dq, -s.max_step_rad, s.max_step_rad)
    # a correction never takes a waypoint past a joint limit (the program would be refused)
    q_new = clip_to_position_limits(mp.q + step, model.limits, LIMIT_MARGIN_RAD)
    # merge segments the controller cannot follow (shorter than the learned floor)
    keep_pos = _merge(C_new, excess, state.min_segment_s, q_new, model)
    merged = np.diff(keep_pos) - 1
    requested = np.diff(C_new[keep_pos]) + merged * excess
    idx = mp.indices[keep_pos]
    ps = dataclasses.replace(mp.settings, min_segment_s=state.min_segment_s)
    T_R_H = fk(model, desired.q, desired.T_EE_H)
    state.history.append({"min_segment_s": state.min_segment_s, "points": len(idx),
                          "path_update": kind,
                          "dropped": int(len(mp.indices) - len(idx)),
                          "excess_ms": round(excess * 1e3, 3)})
    return time_program(desired.times, desired.q, T_R_H, idx, desired.T_EE_H,
                        desired.humerus_length, mp.name, mp.subsample, ps, model,
                        requested=requested, q_points=q_new[keep_pos])


def schedule_centres(mp: MotionProgram, m: Measurement) -> Array:
    """Smooth pass times (K,) s of run ``m``: the run's timing model (each segment's programmed
    time plus the time the controller adds, at least the floor it showed) aligned on the
    measured pass times by their median, plus the measured deviation from it smoothed over
    the waypoints (median of 7, mean of 5: it follows stretches and drops the crossing times'
    jitter, ±3 ms on short corner-cut segments). Used as the hats' centres when the filter
    length is fitted: with the raw pass times the fit came out 0.79-0.91 of the plants' true
    constants, with these 0.95-1.04 (run 0 of the four real trials x plants 1-6)."""
    from scipy.ndimage import median_filter, uniform_filter1d

    floor = m.floor_s if np.isfinite(m.floor_s) else 0.0
    spacing = np.maximum(mp.durations_s + max(m.typical_excess_s, 0.0), floor)
    c = np.concatenate([[0.0], np.cumsum(spacing)])
    c = c + float(np.median(m.p[m.reliable] - c[m.reliable]))
    deviation = median_filter(m.p - c, size=7, mode="nearest")
    return c + uniform_filter1d(deviation, 5, mode="nearest")


def fit_operator_filter(mp: MotionProgram, m: Measurement,
                        model: RobotModel | None = None) -> float:
    """The moving-average length (s) that best explains run ``m`` of ``mp``
    (:func:`~humrep_lab.program.ilc.fit_filter_length` on the run's ITP grid, the hats at
    :func:`schedule_centres`, the measured gap)."""
    from humrep_lab.program.ilc import fit_filter_length
    from humrep_lab.verify.signals import interp_rows

    if m.run_t is None or m.run_q is None:
        raise HumrepError("fit_operator_filter: the measurement holds no run")
    model = model or m20ia()
    tg = np.arange(m.run_t[0], m.run_t[-1] + 1e-9, mp.settings.itp_s)
    qg = interp_rows(m.run_t, m.run_q, tg)
    tau, _ = fit_filter_length(tg, qg, mp.q, schedule_centres(mp, m),
                               max(m.typical_excess_s, 0.0), _weights(model))
    return tau


def observe_run(state: RefineState, mp: MotionProgram, m: Measurement,
                settings: RefineSettings, model: RobotModel | None = None) -> dict:
    """Learn what the run ``m`` of ``mp`` shows about the controller (the operator's filter
    length, when ``operator_filter`` is "identified") into ``state``; returns the metrics to
    record (``operator_filter_ms``: the length the next update uses)."""
    if settings.operator_filter != "identified":
        return {}
    state.filter_lengths_s.append(fit_operator_filter(mp, m, model))
    return {"operator_filter_ms": round(state.operator_filter_s * 1e3, 2)}


def operator_settings(state: RefineState, settings: RefineSettings):
    """The controller-model settings the learning operator is built with: the planner's, with
    the filter length identified from the runs so far when ``operator_filter`` asks for it."""
    from instruments.fanuc.controller_model import ControllerSettings

    if settings.operator_filter == "identified" and state.operator_filter_s is not None:
        return ControllerSettings(accel_time_s=state.operator_filter_s)
    return ControllerSettings()


def norm_optimal_path(desired: Desired, mp: MotionProgram, m: Measurement | None,
                      settings: RefineSettings = RefineSettings(),
                      planner=None, peak_times_s: tuple[float, ...] = (),
                      load_target: LoadTarget | None = None) -> Array:
    """Waypoint change (K, 6) rad of the norm-optimal update (``program/ilc.py``): the error
    ``desired − achieved`` of every mapped frame the program covers, on the verification's
    time base (recorded time + the run's delay), in joint position, velocity and acceleration
    (each over its goal × the desired's RMS), against the operator of the *planner's*
    controller model (``planner``: ``ControllerSettings()`` by default; the refinement passes
    :func:`operator_settings`, the filter length fitted to the runs — never the plant's)
    with hats at the waypoints' recorded times and the gap the run showed
    between segments. Both the run and the operator are low-passed as verification filters
    the achieved. First and last waypoints stay. Without a measurement (``m=None``) the
    achieved is the planner model's own prediction of ``mp`` on time (no gap): the update
    then pre-compensates the planner's filter (model inversion, no run needed)."""
    from humrep_lab.motion.smoothing import butterworth_filter
    from humrep_lab.program.ilc import norm_optimal_step, schedule_at, waypoint_basis
    from humrep_lab.verify.metrics import GOALS_PERCENT
    from humrep_lab.verify.signals import interp_rows
    from instruments.fanuc.controller_model import ControllerSettings

    s = settings
    planner = planner or ControllerSettings()
    tau, itp = planner.accel_time_s, planner.itp_s
    t_rec = mp.times - mp.times[0]
    if m is not None:
        assert m.run_t is not None and m.run_q is not None
        run_t = np.asarray(m.run_t, dtype=float)
        offset = m.offset_s if m.compared_offset_s is None or not s.ilc_verification_offset \
            else m.compared_offset_s
        gap = max(m.typical_excess_s, 0.0)
        tg = np.arange(run_t[0], run_t[-1] + 1e-9, itp)
    else:
        offset, gap = 0.0, 0.0
        tg = np.arange(-2 * tau, t_rec[-1] + 2 * tau + 1e-9, itp)
    a, b = schedule_at(t_rec + offset, tau, gap)
    phi = waypoint_basis(tg, a, b, tau)
    qg = interp_rows(run_t, m.run_q, tg) if m is not None else phi @ mp.q
    q_run, phi_run = qg, phi
    if s.ilc_lowpass_hz is not None:
        qg = butterworth_filter(qg, 1.0 / itp, s.ilc_lowpass_hz, 4)
        phi = butterworth_filter(phi, 1.0 / itp, s.ilc_lowpass_hz, 4)
    i0, i1 = int(mp.indices[0]), int(mp.indices[-1])
    u = desired.times[i0:i1 + 1] - mp.times[0]
    tt = u + offset
    ok = (tt >= tg[0]) & (tt <= tg[-1])
    u, tt, q_des = u[ok], tt[ok], desired.q[i0:i1 + 1][ok]
    G = [interp_rows(tg, phi, tt)]
    E = [q_des - interp_rows(tg, qg, tt)]
    D = [q_des]
    for _ in range(2):
        G.append(np.gradient(G[-1], u, axis=0))
        E.append(np.gradient(E[-1], u, axis=0))
        D.append(np.gradient(D[-1], u, axis=0))
    goals = (GOALS_PERCENT["pose"], GOALS_PERCENT["velocity"], GOALS_PERCENT["acceleration"])
    frame_w = peak_weights(u + mp.times[0], peak_times_s, s)
    blocks = []
    for r in range(3):
        scale = float(np.sqrt(np.mean((D[r] - D[r].mean(axis=0)) ** 2))) * goals[r] / 100.0
        wr = s.ilc_order_weights[r] / max(scale, 1e-12) ** 2
        if wr > 0:
            blocks.append((G[r], E[r], wr * frame_w))
    free = np.ones(len(mp.q), dtype=bool)
    free[[0, -1]] = False
    coupled = None
    if m is not None and load_target is not None and s.ilc_load_weight > 0:
        from humrep_lab.program.load_learning import load_rows

        # the loads as verification computes them (on the uniform grid), before the ILC's
        # own low-pass
        coupled = load_rows(load_target, tg, q_run, phi_run, offset - mp.times[0], free,
                            peak_weights(load_target.times, peak_times_s, s),
                            s.ilc_load_weight, LOAD_GOAL_PERCENT)
    delta = norm_optimal_step(blocks, free, s.ilc_lambda, s.ilc_mu, coupled)
    return np.clip(s.ilc_gain * delta, -s.ilc_max_step_rad, s.ilc_max_step_rad)


def peak_weights(times: Array, peak_times_s: tuple[float, ...], s: RefineSettings) -> Array:
    """The norm-optimal update's weight of each frame at recorded ``times`` (s): 1 plus a
    Gaussian bump (height ``ilc_peak_weight``, width ``ilc_peak_width_s``) at each desired
    load peak ``peak_times_s`` (the same clock)."""
    w = np.ones(len(times))
    for tp in peak_times_s:
        w += s.ilc_peak_weight * np.exp(-0.5 * ((times - tp) / s.ilc_peak_width_s) ** 2)
    return w


def program_from_tp(program, desired: Desired, name: str | None = None,
                    indices: NDArray[np.intp] | None = None,
                    settings: ProgramSettings | None = None,
                    model: RobotModel | None = None) -> MotionProgram:
    """The :class:`MotionProgram` of a ``sec``-timed TP program replaying ``desired``: its
    joints (controller convention → URDF), its segment times, and the mapped frames its
    waypoints stand for (``indices``, e.g. from ``NAME.program.json``; else each waypoint's
    nearest mapped frame, which must increase)."""
    from humrep_lab.program.subsample import SubsampleErrors, SubsampleResult
    from humrep_lab.robot.conventions import fanuc_to_urdf

    model = model or m20ia()
    motions = program.motions()
    try:
        q = fanuc_to_urdf(np.radians(program.joint_targets_deg()))
    except ValueError as exc:
        raise HumrepError(f"program {program.name}: {exc} (refinement needs joint "
                          "positions)") from None
    timed = motions[1:]
    if len(timed) < 1 or any(m.unit != "sec" for m in timed):
        raise HumrepError(f"program {program.name}: refinement needs `sec` timing on every "
                          "motion after the first (humrep program --timing sec)")
    durations = np.array([m.speed for m in timed], dtype=float)
    if indices is None:
        w = _weights(model)
        d = np.linalg.norm((q[:, None, :] - desired.q[None, :, :]) * w, axis=2)
        indices = np.argmin(d, axis=1)
    indices = np.asarray(indices, dtype=np.intp)
    if len(indices) != len(q) or np.any(np.diff(indices) <= 0):
        raise HumrepError(f"program {program.name}: its {len(q)} waypoints do not match "
                          "increasing frames of the mapped trajectory (wrong mapping or "
                          "program.json?)")
    cnt = next((m.cnt for m in timed if m.cnt is not None), 100)
    s = settings or ProgramSettings(cnt=cnt, move=timed[0].kind)
    T_R_H = fk(model, desired.q, desired.T_EE_H)
    sub = SubsampleResult(indices=indices, method="nonuniform", keep_fraction=len(indices)
                          / len(desired.q), errors=SubsampleErrors(
                              shape=np.zeros((len(desired.q), 3)),
                              path=np.zeros((len(desired.q), 3)), indices=indices))
    mp = time_program(desired.times, desired.q, T_R_H, indices, desired.T_EE_H,
                      desired.humerus_length, name or program.name, sub, s, model,
                      requested=durations, q_points=q)
    return dataclasses.replace(mp, durations_s=durations)


# -- metrics and the loop ----------------------------------------------------------------------
def score(metrics: dict) -> float:
    """The worst ratio of a kinematic error to its goal (<= 1: those goals met): nMAE per
    variable over the study's goal, the duration error over 1 %. The loads' error at peak is
    not in it (it follows single frames and would choose by noise); :func:`goals_met` checks
    it."""
    from humrep_lab.verify.metrics import GOAL_OF, GOALS_PERCENT

    r = [v / GOALS_PERCENT[GOAL_OF[k]] for k, v in metrics["nmae_percent"].items()]
    r.append(abs(metrics["duration_error_percent"]) / DURATION_GOAL_PERCENT)
    return float(max(r))


def goal_score(metrics: dict) -> float:
    """The worst ratio of any error to its goal, the loads' error at peak (over 10 %)
    included (<= 1: every goal met): what :func:`best_iteration` chooses on."""
    loads = [abs(v["error_at_peak_percent"]) / LOAD_GOAL_PERCENT
             for v in metrics["loads"].values()]
    return float(max([score(metrics), *loads]))


def goals_met(metrics: dict) -> bool:
    """Every kinematic goal, the duration within 1 % and the peak loads within 10 %."""
    return bool(metrics["kinematic_goals_met"]
                and abs(metrics["duration_error_percent"]) <= DURATION_GOAL_PERCENT
                and all(abs(v["error_at_peak_percent"]) <= LOAD_GOAL_PERCENT
                        for v in metrics["loads"].values()))


@dataclass(frozen=True, eq=False)
class VerifiedRun:
    """One run's strict verification and its interface loads (``verify_kinetics``): the
    result, the prosthesis model, the desired and achieved loads (desired clock) and their
    errors per load."""

    result: VerificationResult
    prosthesis: ProsthesisModel
    desired_loads: Loads
    achieved_loads: Loads
    load_errors: dict


def verify_run(trial, mapping_T_R_MC: Array, desired: Desired, run_t: Array, run_q: Array,
               verify_settings=None, model: RobotModel | None = None) -> VerifiedRun:
    """Verify a run (``run_t`` (M,) s, ``run_q`` (M, 6) URDF rad) against the trial, strictly
    (the mapping's ``T_R_MC`` known, the run's clock known), and compute its loads."""
    from humrep_lab.verify.verification import AchievedJoints, VerifySettings, verify
    from humrep_lab.verify.verify_kinetics import verification_loads

    res = verify(trial, AchievedJoints(run_t, run_q, mapping_T_R_MC, desired.T_EE_H),
                 settings=verify_settings or VerifySettings(), model=model)
    return VerifiedRun(res, *verification_loads(res, desired.humerus_length))


def run_metrics(trial, mapping_T_R_MC: Array, desired: Desired, mp: MotionProgram,
                run_t: Array, run_q: Array, m: Measurement, verify_settings=None,
                verified: VerifiedRun | None = None) -> dict:
    """The study's metrics of one run: nMAE (magnitude of the difference, %) per variable from
    the strict verification, its tempo error, the replay duration error (%) from the pass
    times, and the interface loads (nMAE, error at peak, error of the peak, %). ``verified``:
    the run's :func:`verify_run` when the caller has it."""
    v = verified or verify_run(trial, mapping_T_R_MC, desired, run_t, run_q, verify_settings)
    res, d_loads, a_loads, errs = v.result, v.desired_loads, v.achieved_loads, v.load_errors
    loads = {}
    for name in ("axial_force", "bending_moment", "torsional_moment"):
        dp = float(np.max(np.abs(d_loads.scalar(name))))
        ap = float(np.max(np.abs(a_loads.scalar(name))))
        loads[name] = {"nmae_percent": round(errs[name]["mae_pct"], 3),
                       "error_at_peak_percent": round(errs[name]["error_at_peak_pct"], 3),
                       "peak_error_percent": round((ap - dp) / dp * 100.0, 3) if dp > 0
                       else None,
                       "peak_time_s": round(float(errs[name]["peak_time"]), 6)}
    return {
        "points": len(mp.q),
        "programmed_s": round(float(mp.durations_s.sum()), 4),
        "duration_error_percent": round((m.tempo - 1.0) * 100.0, 3),
        "timing_error_ms": {"rms": round(float(np.sqrt(np.mean(
            m.timing_error_s[m.reliable] ** 2))) * 1e3, 3),
            "max": round(float(np.max(np.abs(m.timing_error_s[m.reliable]))) * 1e3, 3)},
        "nmae_percent": {v: round(x["magnitude_of_difference"], 3)
                         for v, x in res.nmae_percent.items()},
        "tempo_error_percent": round(res.tempo.error_percent, 3) if res.tempo else None,
        "alignment_offset_s": round(float(res.alignment.offset_s), 6),
        "kinematic_goals_met": bool(all(res.passed.values())),
        "verification_passed": bool(res.all_passed),
        "loads": loads,
    }


@dataclass(frozen=True, eq=False)
class Iteration:
    """One iteration: its program, the run (times, joints) and the metrics."""

    index: int
    program: MotionProgram
    run_t: Array
    run_q: Array
    metrics: dict


def refine(trial, T_R_MC: Array, desired: Desired, initial: MotionProgram,
           execute: Callable[[MotionProgram], tuple[Array, Array]],
           settings: RefineSettings = RefineSettings(),
           model: RobotModel | None = None,
           on_iteration: Callable[[Iteration], None] | None = None,
           verify_settings=None) -> list[Iteration]:
    """Iterate program → ``execute(program) -> (times, joints)`` → metrics → next program until
    every goal is met or ``settings.iterations`` refinements were made. ``execute`` is the only
    view of the robot (a plant, the controller's joint stream); ``verify_settings`` those of
    the verification that scores each run (e.g. the trial's trim, a known clock)."""
    model = model or m20ia()
    state = RefineState(min_segment_s=initial.settings.min_segment)
    out: list[Iteration] = []
    mp = initial
    best: tuple[float, MotionProgram, Measurement] | None = None
    s = settings
    virtual = ident = None       # the virtual iterations' summary and identification
    for k in range(settings.iterations + 1):
        run_t, run_q = execute(mp)
        metrics, m = assess_run(trial, T_R_MC, desired, mp, run_t, run_q, state, s, model,
                                verify_settings)
        if k > 0:       # how this iteration's waypoints were learned from the previous runs
            metrics["path_update"] = state.history[-1]["path_update"]
            if virtual is not None:
                metrics["virtual"] = virtual
        it = Iteration(k, mp, run_t, run_q, metrics)
        out.append(it)
        if on_iteration is not None:
            on_iteration(it)
        if goals_met(metrics) or k == settings.iterations:
            break
        key = metrics["goal_score" if s.learn_on_loads else "score"]
        if best is None or key < best[0]:
            best = (key, mp, m)
        else:     # worse than the best so far: learn again from the best, more cautiously
            s = dataclasses.replace(s, timing_gain=0.5 * s.timing_gain,
                                    path_gain=0.5 * s.path_gain,
                                    ilc_gain=0.5 * s.ilc_gain,
                                    inverse_gain=0.5 * s.inverse_gain)
        mp, virtual, ident = next_program(trial, T_R_MC, desired, out, best[1], best[2],
                                          state, s, model, verify_settings, ident)
    return out


def assess_run(trial, T_R_MC: Array, desired: Desired, mp: MotionProgram, run_t: Array,
               run_q: Array, state: RefineState, settings: RefineSettings,
               model: RobotModel | None = None, verify_settings=None
               ) -> tuple[dict, Measurement]:
    """Measure and score one run (``run_t`` (M,) s, ``run_q`` (M, 6) URDF rad) of ``mp`` and
    learn from it into ``state``: the study's metrics (:func:`run_metrics`) plus the score,
    the goal score, the learned floor, the operator's filter length so far and the
    acceleration capability over every run so far (``program/capability.py``). The
    measurement returned compares on the verification's delay (what the next update uses)."""
    from humrep_lab.program.capability import (
        CapabilitySettings,
        desired_peak,
        estimate_capability,
        peak_acceleration,
    )

    model = model or m20ia()
    m = measure(desired, mp, run_t, run_q, settings, model)
    verified = verify_run(trial, T_R_MC, desired, run_t, run_q, verify_settings, model)
    metrics = run_metrics(trial, T_R_MC, desired, mp, run_t, run_q, m, verified=verified)
    metrics["learned_min_segment_ms"] = round(state.min_segment_s * 1e3, 2)
    metrics.update(observe_run(state, mp, m, settings, model))
    if not state.peak_times_s:
        state.peak_times_s = tuple(v["peak_time_s"] for v in metrics["loads"].values())
    if state.load_target is None and settings.ilc_load_weight > 0:
        from humrep_lab.program.load_learning import LoadTarget

        v = verified
        state.load_target = LoadTarget.from_verification(
            v.result, v.prosthesis, v.desired_loads, v.load_errors, T_R_MC, desired.T_EE_H,
            model)
    # verification maps desired time t to run time offset + t; mp.times[0] is 0 on the
    # refinement's recorded time base
    m = dataclasses.replace(m, compared_offset_s=metrics["alignment_offset_s"]
                            + float(mp.times[0]))
    metrics["score"] = round(score(metrics), 4)
    metrics["goal_score"] = round(goal_score(metrics), 4)
    if state.desired_peak is None:
        state.desired_peak = desired_peak(desired.times, desired.q, mp.indices)
    state.run_peaks.append(peak_acceleration(run_t, run_q, CapabilitySettings().sustain))
    metrics["capability"] = estimate_capability(
        state.desired_peak, state.run_peaks, model.limits.velocity).as_dict()
    return metrics, m


def next_program(trial, T_R_MC: Array, desired: Desired, runs: list[Iteration],
                 start: MotionProgram, start_m: Measurement, state: RefineState,
                 settings: RefineSettings, model: RobotModel, verify_settings=None,
                 previous=None) -> tuple[MotionProgram, dict | None, object]:
    """The next robot program from the runs so far: with ``virtual_iterations`` > 0 the
    program the identified model scores best after refining ``start`` on it (when that is
    not ``start`` itself), else one :func:`refine_step` on ``start`` (the best run's program)
    and its measurement ``start_m``. Also the virtual iterations' summary and the
    identification (None without virtual iterations; ``previous`` is the last one)."""
    virtual = ident = None
    if settings.virtual_iterations > 0:
        mp, virtual, ident = _virtual_step(trial, T_R_MC, desired, runs, start, settings,
                                           model, verify_settings, previous)
        if virtual["chosen"] > 0:
            state.history.append({"path_update": "virtual"})
            return mp, virtual, ident
    return refine_step(desired, start, start_m, state, settings, model), virtual, ident


def _virtual_step(trial, T_R_MC: Array, desired: Desired, runs: list[Iteration],
                  start: MotionProgram, s: RefineSettings, model: RobotModel, verify_settings,
                  previous) -> tuple[MotionProgram, dict, object]:
    """The next robot program from refinement on the model identified from ``runs`` (see
    ``RefineSettings.virtual_iterations``), starting from ``start`` (the best run's program);
    also what was identified and how the virtual iterations went (JSON-able), and the
    identification (the next one starts from it)."""
    from humrep_lab.program.identify import identify
    from humrep_lab.program.motion_program import to_tp
    from humrep_lab.verify.signals import interp_rows
    from instruments.fanuc.controller_model import ControllerSettings, simulate

    ident = identify(desired, [(it.program, it.run_t, it.run_q) for it in runs], model=model,
                     start=None if previous is None else previous.settings)
    fitted: ControllerSettings = ident.settings
    disturbance = None
    if s.virtual_disturbance:      # run − model on the model's clock, of the start's run
        i = next(j for j, it in enumerate(runs) if it.program is start)
        sim = simulate(to_tp(start)[0], settings=fitted, model=model)
        q_run = interp_rows(runs[i].run_t, runs[i].run_q,
                            sim.times + ident.clock_offsets_s[i])
        disturbance = (sim.times, q_run - sim.q)

    def execute(p: MotionProgram) -> tuple[Array, Array]:
        run = simulate(to_tp(p)[0], settings=fitted, model=model)
        if disturbance is None:
            return run.times, run.q
        d = interp_rows(disturbance[0], disturbance[1], run.times)
        return run.times, run.q + d

    inner = refine(trial, T_R_MC, desired, start, execute,
                   dataclasses.replace(s, iterations=s.virtual_iterations,
                                       virtual_iterations=0,
                                       ilc_load_weight=s.virtual_load_weight), model,
                   verify_settings=verify_settings)
    # a program the robot ran already would only repeat that run: not a candidate
    fresh = [it for it in inner[1:]
             if not any(same_program(it.program, r.program) for r in runs)]
    chosen = best_iteration([inner[0], *fresh])
    info = {"identified": ident.as_dict(), "iterations": len(inner) - 1,
            "chosen": chosen.index, "model_goal_score": chosen.metrics["goal_score"],
            "model_goals_met": goals_met(chosen.metrics),
            "already_run": len(inner) - 1 - len(fresh)}
    return chosen.program, info, ident


SAME_PROGRAM_RAD = float(np.radians(0.01))
"""Waypoints closer than this (rad, every joint) and segment times within
:data:`SAME_PROGRAM_S` make the same program for :func:`same_program`: 0.01° is 0.2 mm at a
1 m lever, below what a replay's verification resolves."""
SAME_PROGRAM_S = 5e-4


def same_program(a: MotionProgram, b: MotionProgram) -> bool:
    """Whether ``a`` and ``b`` would make the same run: as many waypoints, each within
    :data:`SAME_PROGRAM_RAD` per joint, and segment times within :data:`SAME_PROGRAM_S` s."""
    return bool(a.q.shape == b.q.shape
                and np.max(np.abs(a.q - b.q)) <= SAME_PROGRAM_RAD
                and np.max(np.abs(a.durations_s - b.durations_s), initial=0.0)
                <= SAME_PROGRAM_S)


def best_iteration(iterations: list[Iteration]) -> Iteration:
    """The program to keep: among the iterations meeting the study's kinematic goals and the
    duration within 1 % if any, else among all, the one with the lowest :func:`goal_score`
    (the goal asks for the loads at peak too); ties broken by :func:`score`."""
    def key(it: Iteration) -> tuple[bool, float, float]:
        m = it.metrics
        kinematic = m["kinematic_goals_met"] and abs(m["duration_error_percent"]) \
            <= DURATION_GOAL_PERCENT
        return (not kinematic, goal_score(m), m["score"])

    return min(iterations, key=key)


__all__ = [
    "DURATION_GOAL_PERCENT",
    "LOAD_GOAL_PERCENT",
    "Desired",
    "Iteration",
    "Measurement",
    "RefineSettings",
    "RefineState",
    "assess_run",
    "best_iteration",
    "fit_operator_filter",
    "goals_met",
    "measure",
    "next_program",
    "observe_run",
    "operator_settings",
    "program_from_tp",
    "refine",
    "refine_step",
    "run_metrics",
    "same_program",
    "schedule_centres",
    "score",
]
