"""Kinematic verification: how close did the robot come to the desired humerus motion?

:func:`verify` takes the desired trial (humerus poses in the lab, optionally the thorax) and the
achieved motion, either

* :class:`AchievedJoints` -- a joint trajectory (``humrep simulate`` output or the controller
  log) with the mapping's placement ``T_R_MC`` and tool frame ``T_EE_H``: the humerus in the lab
  is ``inv(T_R_MC) fk(q) T_EE_H`` exactly, no spatial fit; or
* a :class:`~humrep_lab.motion.trajectory.Trajectory` of measured humerus poses (tracker) in a
  gravity-aligned (z-up) frame such as the robot base: it is brought into the lab by the
  yaw-about-gravity + translation fit of :func:`humrep_lab.verify.align.fit_yaw_translation`
  (``frame_fit="none"`` skips it when the poses are already in the lab).

Steps: (1) the achieved poses are put on a uniform clock if needed and low-passed with the
zero-phase Butterworth (default 8 Hz, 4th order, paper §2.7) relative to their first pose; the
desired are not filtered (they were smoothed when prepared). (2) For a tracked trajectory a
coarse time alignment on yaw- and translation-invariant signals (height and the vertical
components of the humerus axes) gives correspondences for the frame fit, then fit and time
alignment alternate twice. (3) The time alignment ``tau = offset + rate t`` maximises the
normalised cross-correlation of positions and rotation vectors together
(:func:`humrep_lab.verify.align.align_time`). The achieved clock is trusted, not fitted
(verification that cannot flatter): only the offset is aligned (the study's method); the rate
that would fit best is measured anyway and reported as the *tempo error* (a replay 8 % slow
fails, whatever its shape, :data:`TEMPO_GOAL_PERCENT`); a clock-drift fit is used only when the
fitted rate lies within ``max_clock_drift`` (±0.05 %, a physical bound for crystal clocks).
``estimate_rate=True`` restores the old free rate fit. (4) The statistics window is the desired
frames whose aligned time lies inside the achieved record, minus the trimmed end frames: what the
trial's preparation added (:func:`trim_from_provenance`, :func:`settings_for_trial`) or else the
activity's (:data:`TRIM_FRAMES`). (5) Positions and orientations are taken relative to the desired
first waypoint (``origin="desired"``; ``"own"`` is the paper's Eq 11, each relative to its own first
waypoint), velocities and accelerations are differentiated on each signal's own clock
(physical seconds: a robot running slow shows as a velocity error; ``derivative_clock="desired"``
rescales the achieved derivatives by rate^k instead), everything is expressed in the initial
thorax axes (ML, AP, IS), and the nMAE of :mod:`humrep_lab.verify.metrics` is computed.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from humrep_lab import __version__
from humrep_lab.fileio import atomic_path, atomic_write, json_safe
from humrep_lab.geometry import interpolate_poses
from humrep_lab.motion.activities import Activity, activity_of, parse_activity
from humrep_lab.motion.smoothing import smooth_butterworth
from humrep_lab.motion.trajectory import Trajectory
from humrep_lab.verify.align import TimeAlignment, align_time, fit_yaw_translation
from humrep_lab.verify.metrics import (
    GOALS_PERCENT,
    MagnitudeSpan,
    PassMetric,
    passes,
    variable_nmae,
)
from humrep_lab.verify.signals import (
    AXES,
    VARIABLES,
    Axes,
    Signals,
    VerificationError,
    achieved_from_joints,
    check_finite_poses,
    interp_rows,
    kinematic_signals,
    nearest_equivalent_rotvecs,
    pose_signals,
    relative_rotvecs,
    thorax_axes,
)

Array = NDArray[np.float64]

TRIM_FRAMES: dict[Activity, tuple[int, int]] = {
    Activity.JJ: (10, 10), Activity.JL: (18, 18), Activity.JO: (30, 30),
    Activity.IR: (10, 10), Activity.GENERIC: (10, 10)}
"""Desired frames left out of the statistics at (start, end), per activity (seed_pipeline.md
§11.5/§13: JJ 11..N-10, JL 19..N-18, JO 31..N-30, IR 11..N-10, 1-based inclusive): the smoothing
pad plus half the Gaussian window, or the ramp-up/slow-down frames. GENERIC as JJ (it is
smoothed like a jumping jack)."""

_UNIFORM_RTOL = 1e-3


def settings_for_trial(path: str | Path, desired: Trajectory,
                       settings: VerifySettings | None = None) -> VerifySettings:
    """``settings`` (default :class:`VerifySettings`) with the trim of the trial file ``path``'s
    provenance (:func:`trim_from_provenance`) unless a trim is set already."""
    from humrep_lab.motion.io import read_provenance

    s = settings or VerifySettings()
    if s.trim_frames is not None or len(desired) < 2:
        return s
    trim = trim_from_provenance(read_provenance(path), desired.rate)
    return s if trim is None else dataclasses.replace(s, trim_frames=trim)


def trim_from_provenance(provenance: Mapping | None, rate_hz: float) -> tuple[int, int] | None:
    """The (start, end) frames to leave out of the statistics for a trial prepared by
    :func:`humrep_lab.motion.prepare.prepare` (its provenance record, stored under
    ``humrep_provenance``): exactly the frames the activity window was widened by on each side
    (``widened_s``, at the trial's rate ``rate_hz``), the padded frames smoothing kept beyond
    them (``pad_length − pad_removal``) and the ramp frames of an augmentation.
    ``None`` when the record has no activity window or augmentation (then :data:`TRIM_FRAMES`
    applies) or no provenance is given."""
    if not provenance:
        return None
    ops = provenance.get("operations") or []
    trim = [0, 0]
    found = False
    for op in ops:
        if not isinstance(op, Mapping):
            continue
        if op.get("op") == "activity_window" and "widened_s" in op:
            found = True
            trim = [t + round(float(w) * rate_hz) for t, w in zip(trim, op["widened_s"],
                                                                         strict=True)]
        elif op.get("op") == "smooth" and found:
            # the padded frames smoothing keeps (pad_length - pad_removal per side)
            extra = int(op.get("pad_length", 0)) - int(op.get("pad_removal", 0))
            trim = [t + max(extra, 0) for t in trim]
        elif op.get("op") == "augment":
            found = True
            trim = [t + int(op["frames_per_side"]) for t in trim]
    return (trim[0], trim[1]) if found else None

TEMPO_GOAL_PERCENT = 1.0
"""A replay whose fitted rate differs from 1 by more than this (%) fails: its duration is not
within 1 % of the recording's (the issue's goal; the study tuned a speed multiplier instead)."""


@dataclass(frozen=True)
class Tempo:
    """The achieved tempo: ``fitted_rate`` the rate (achieved s per desired s) that would fit
    best, ``used_rate`` the one the comparison used (1 unless inside the drift bound or
    ``estimate_rate``), ``clock``: ``"offset_only"``, ``"drift_fit"`` or ``"rate_fit"``."""

    fitted_rate: float
    used_rate: float
    clock: str
    goal_percent: float = TEMPO_GOAL_PERCENT

    @property
    def error_percent(self) -> float:
        """(fitted rate - 1) in %: positive = the replay is slow."""
        return (self.fitted_rate - 1.0) * 100.0

    @property
    def passed(self) -> bool:
        """|tempo error| within the goal."""
        return bool(np.isfinite(self.fitted_rate) and abs(self.error_percent)
                    <= self.goal_percent)


@dataclass(frozen=True)
class VerifySettings:
    """Settings of :func:`verify` (every default stated here once).

    ``cutoff_hz``/``order``: Butterworth low-pass of the achieved poses (None: no filter);
    ``filter_desired``: filter the desired too; ``max_rate_error``: the fitted rate (the tempo
    error) is searched within ``1 +- max_rate_error``; it is used for the comparison only inside
    ``1 +- max_clock_drift`` (clock drift) or with ``estimate_rate`` (the old, flattering free
    fit), else the comparison is offset-only (rate 1, the reference); ``min_overlap``:
    fraction of the desired trial the achieved record must cover; ``frame_fit``: ``"yaw"`` fits
    yaw + translation for a tracked Trajectory, ``"none"`` trusts its frame; ``origin``:
    ``"desired"`` or ``"own"`` first waypoint; ``derivative_clock``: ``"achieved"`` (physical)
    or ``"desired"``; ``activity``: overrides the trial's; ``trim_frames``: (start, end) frames
    overriding :data:`TRIM_FRAMES`; ``magnitude_span``, ``pass_metric``: see
    :mod:`humrep_lab.verify.metrics`; ``length_scale_m``: orientation weight of the frame fit
    (None: the trial's humerus length, else 0.3 m); ``known_offset_s``: the achieved clock is
    known (device clocks synchronized, e.g. ``recording/sync.py``: seconds since the trigger
    edge), so ``tau = known_offset_s + t`` is used as it is, no offset or rate fitted; the rate
    that would fit best is still measured and reported as the tempo error (``clock``
    ``"known"``).
    """

    cutoff_hz: float | None = 8.0
    order: int = 4
    filter_desired: bool = False
    estimate_rate: bool = False
    max_rate_error: float = 0.10
    max_clock_drift: float = 0.0005
    min_overlap: float = 0.5
    frame_fit: Literal["yaw", "none"] = "yaw"
    origin: Literal["desired", "own"] = "desired"
    derivative_clock: Literal["achieved", "desired"] = "achieved"
    activity: str | None = None
    trim_frames: tuple[int, int] | None = None
    magnitude_span: MagnitudeSpan = "range"
    pass_metric: PassMetric = "magnitude_of_difference"
    length_scale_m: float | None = None
    known_offset_s: float | None = None

    def __post_init__(self) -> None:
        checks = [
            (self.cutoff_hz is None or (np.isfinite(self.cutoff_hz) and self.cutoff_hz > 0),
             "cutoff_hz", "a cut-off > 0 Hz or None"),
            (isinstance(self.order, int) and self.order >= 1, "order", "an integer >= 1"),
            (0 <= self.max_rate_error < 0.5, "max_rate_error", "0 <= value < 0.5"),
            (0 <= self.max_clock_drift <= 0.01, "max_clock_drift", "0 <= value <= 0.01"),
            (0 < self.min_overlap <= 1, "min_overlap", "0 < value <= 1"),
            (self.frame_fit in ("yaw", "none"), "frame_fit", "'yaw' or 'none'"),
            (self.origin in ("desired", "own"), "origin", "'desired' or 'own'"),
            (self.derivative_clock in ("achieved", "desired"), "derivative_clock",
             "'achieved' or 'desired'"),
            (self.magnitude_span in ("range", "max"), "magnitude_span", "'range' or 'max'"),
            (self.pass_metric in ("magnitude_of_difference", "difference_of_magnitudes", "all"),
             "pass_metric", "magnitude_of_difference, difference_of_magnitudes or all"),
            (self.trim_frames is None or (len(self.trim_frames) == 2
                                          and min(self.trim_frames) >= 0),
             "trim_frames", "two frame counts >= 0"),
            (self.length_scale_m is None or self.length_scale_m > 0, "length_scale_m",
             "a length > 0 m or None"),
            (self.known_offset_s is None or bool(np.isfinite(self.known_offset_s)),
             "known_offset_s", "a finite offset in s or None"),
        ]
        for ok, name, expected in checks:
            if not ok:
                raise VerificationError(f"setting {name} = {getattr(self, name)!r}: expected "
                                        f"{expected}")

    def as_dict(self) -> dict:
        """JSON-able settings."""
        d = dataclasses.asdict(self)
        d["trim_frames"] = None if self.trim_frames is None else list(self.trim_frames)
        return d


@dataclass(frozen=True, eq=False)
class AchievedJoints:
    """An achieved joint trajectory: ``times`` (N,) s, ``q`` (N, 6) rad (URDF), the placement
    ``T_R_MC`` (lab in the robot base) and tool frame ``T_EE_H`` (humerus in the flange), m."""

    times: Array
    q: Array
    T_R_MC: Array
    T_EE_H: Array
    source: str = ""

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        q = np.asarray(self.q, dtype=float)
        if t.ndim != 1 or q.shape != (len(t), 6):
            raise VerificationError(f"achieved joints: expected times (N,) and q (N, 6), got "
                                    f"{t.shape} and {q.shape}")
        for name in ("T_R_MC", "T_EE_H"):
            T = np.asarray(getattr(self, name), dtype=float)
            if T.shape != (4, 4) or not np.isfinite(T).all():
                raise VerificationError(f"{name}: expected a finite (4, 4) pose, got {T.shape}")
            object.__setattr__(self, name, T)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "q", q)


@dataclass(frozen=True)
class Alignment:
    """How achieved was put onto desired: ``tau = offset_s + rate t`` and, for a tracked
    trajectory, ``T_lab = [Rz(yaw_deg), translation_m] T_achieved``."""

    offset_s: float
    rate: float
    yaw_deg: float
    translation_m: tuple[float, float, float]
    correlation: float


@dataclass(frozen=True, eq=False)
class Record:
    """The compared signals over every desired frame the achieved record covers (R frames):
    ``times`` (R,) desired clock, ``achieved_times`` (R,), ``in_window`` (R,) the frames of the
    statistics window, the signals in the thorax axes and the humerus poses (lab, m)."""

    times: Array
    achieved_times: Array
    in_window: NDArray[np.bool_]
    desired_signals: Signals
    achieved_signals: Signals
    T_lab_humerus_desired: Array
    T_lab_humerus_achieved: Array


@dataclass(frozen=True, eq=False)
class VerificationResult:
    """The comparison over the verification window (M frames), SI units.

    ``times`` (M,) desired clock, ``achieved_times`` (M,) achieved clock; ``desired_signals``
    and ``achieved_signals`` in the (ML, AP, IS) axes of ``axes`` (rows of ``R_axes_lab``
    are those axes in the lab); ``T_lab_humerus_*`` the humerus poses used (M, 4, 4), lab frame,
    the achieved interpolated at ``achieved_times``; ``nmae_percent[VAR][METRIC]``,
    ``spans[VAR][AXIS or "magnitude"]`` (SI) and ``passed[VAR]``.
    """

    desired: str
    achieved: str
    activity: str
    times: Array
    achieved_times: Array
    window_frames: tuple[int, int]
    desired_signals: Signals
    achieved_signals: Signals
    T_lab_humerus_desired: Array
    T_lab_humerus_achieved: Array
    achieved_track: tuple[Array, Array]
    """The achieved humerus on its own uniform clock, as compared: (times (K,) s on the
    achieved clock, poses (K, 4, 4) lab frame, m) after the low-pass and any frame fit. What
    is differentiated further (the interface loads) is differentiated here, on the achieved's
    own samples, and only then taken at ``achieved_times``: poses interpolated between samples
    are piecewise linear, and their second differences are artefacts of the order of the
    acceleration itself (as the kinematic signals above are computed for the same reason)."""
    alignment: Alignment
    axes: Axes
    R_axes_lab: Array
    nmae_percent: Mapping[str, Mapping[str, float]]
    spans: Mapping[str, Mapping[str, float]]
    passed: Mapping[str, bool]
    settings: VerifySettings = field(default_factory=VerifySettings)
    notes: tuple[str, ...] = ()
    tempo: Tempo | None = None
    calibration_error: Mapping[str, object] | None = None
    """With trusted frames (``frame_fit="none"`` on measured poses): the yaw (deg) and
    translation (m) a yaw + translation fit would still have absorbed."""
    humerus_length_assumed_m: float | None = None
    """The humerus length (m) the frame fit assumed because the desired trial has none."""
    record: Record | None = None
    """Every desired frame inside the achieved record (the window plus the trimmed ends), for
    plots and ``signals.parquet``; the statistics use only ``record.in_window``."""

    @property
    def frames(self) -> int:
        """Frames M in the verification window."""
        return len(self.times)

    @property
    def all_passed(self) -> bool:
        """True when every variable meets its goal and the tempo is within its goal."""
        return all(self.passed.values()) and (self.tempo is None or self.tempo.passed)


# -- helpers ---------------------------------------------------------------------------------
def _uniform(t: Array, T: Array, notes: list[str]) -> tuple[Array, Array]:
    d = np.diff(t)
    dt = float(np.median(d))
    if np.max(np.abs(d - dt)) <= _UNIFORM_RTOL * dt:
        return t, T
    n = int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1
    t_new = t[0] + np.arange(n) * dt
    notes.append(f"achieved resampled onto a uniform {dt * 1e3:.4g} ms clock (it was not "
                 "uniform) before filtering")
    return t_new, interpolate_poses(t, T, t_new)


def _lowpass(t: Array, T: Array, s: VerifySettings) -> Array:
    if s.cutoff_hz is None:
        return T
    return smooth_butterworth(Trajectory(times=t, T_lab_humerus=T), s.cutoff_hz,
                              s.order).T_lab_humerus


def _pose_channels(T: Array, T_ref: Array) -> Array:
    p, w = pose_signals(T, T_ref)
    return np.concatenate([p, w], axis=1)


def _invariant_channels(T: Array) -> Array:
    """Yaw- and translation-invariant (after mean removal) signals: height and the vertical
    (lab z) components of the three humerus axes."""
    return np.concatenate([T[:, 2, 3:4], T[:, 2, :3]], axis=1)


def _name(obj: object, default: str) -> str:
    for attr in ("source", "trial"):
        v = getattr(obj, attr, "")
        if v:
            return str(v)
    return default


# -- the verification ------------------------------------------------------------------------
def verify(desired: Trajectory, achieved: Trajectory | AchievedJoints, *,
           settings: VerifySettings = VerifySettings(), model: object | None = None
           ) -> VerificationResult:
    """Compare achieved against desired (module docstring); ``model`` is the robot model for
    :class:`AchievedJoints` (default ``m20ia()``). Raises :class:`VerificationError`."""
    s = settings
    notes: list[str] = []
    if len(desired) < 3:
        raise VerificationError(f"desired: {len(desired)} frame(s), expected at least 3")
    check_finite_poses(desired.T_lab_humerus, "desired")
    t_d = desired.times
    T_d = desired.T_lab_humerus
    if s.filter_desired and s.cutoff_hz is not None:
        T_d = smooth_butterworth(desired, s.cutoff_hz, s.order).T_lab_humerus
    A, axes = thorax_axes(desired)
    if axes == "lab":
        notes.append("the desired trial has no thorax: lab axes x, y, z reported as ML, AP, IS")
    activity = (parse_activity(s.activity) if s.activity else activity_of(desired))
    trim = s.trim_frames if s.trim_frames is not None else TRIM_FRAMES[activity]

    if isinstance(achieved, AchievedJoints):
        t_a = achieved.times
        if len(t_a) < 3:
            raise VerificationError(f"achieved: {len(t_a)} frame(s), expected at least 3")
        if not np.all(np.diff(t_a) > 0):
            raise VerificationError("achieved: times are not strictly increasing")
        T_a = achieved_from_joints(achieved.q, achieved.T_R_MC, achieved.T_EE_H, model)
        fit = False
        residual_wanted = False
    elif isinstance(achieved, Trajectory):
        t_a, T_a = achieved.times, achieved.T_lab_humerus
        fit = s.frame_fit == "yaw"
        residual_wanted = s.frame_fit == "none"
    else:
        raise VerificationError(f"achieved: expected a Trajectory or AchievedJoints, got "
                                f"{type(achieved).__name__}")
    length_assumed = None           # the frame fit weighs orientation by the humerus length
    if (fit or residual_wanted) and not (s.length_scale_m or desired.humerus_length):
        length_assumed = desired.humerus_length_or_default
    if len(t_a) < 3:
        raise VerificationError(f"achieved: {len(t_a)} frame(s), expected at least 3")
    check_finite_poses(T_a, "achieved")
    t_a, T_a = _uniform(t_a, T_a, notes)
    T_a = _lowpass(t_a, T_a, s)

    T_ref = T_d[0]
    sig_d = _pose_channels(T_d, T_ref)
    pose_groups = [[0, 1, 2], [3, 4, 5]]
    kw = dict(estimate_rate=s.max_rate_error > 0, max_rate_error=s.max_rate_error,
              min_overlap=s.min_overlap)
    G = np.eye(4)
    if fit:
        length = s.length_scale_m or desired.humerus_length_or_default
        ta = align_time(t_d, _invariant_channels(T_d), t_a, _invariant_channels(T_a),
                        groups=[[0], [1, 2, 3]], **kw)
        for _ in range(2):
            tau = ta.achieved_time(t_d)
            inside = (tau >= t_a[0]) & (tau <= t_a[-1])
            if inside.sum() < 3:
                raise VerificationError("frame fit: fewer than 3 desired frames overlap the "
                                        "achieved record")
            delta = fit_yaw_translation(T_d[inside],
                                        G @ interpolate_poses(t_a, T_a, tau[inside]), length)
            G = delta.T @ G
            ta = align_time(t_d, sig_d, t_a, _pose_channels(G @ T_a, T_ref), groups=pose_groups,
                            **kw)
    else:
        ta = align_time(t_d, sig_d, t_a, _pose_channels(T_a, T_ref), groups=pose_groups, **kw)
    ta, tempo = _tempo_policy(ta, t_d, sig_d, t_a, _pose_channels(G @ T_a, T_ref), pose_groups,
                              s, notes)
    T_a = G @ T_a
    yaw = float(np.degrees(np.arctan2(G[1, 0], G[0, 0])))

    # -- window --------------------------------------------------------------------------
    n = len(t_d)
    tau_all = ta.achieved_time(t_d)
    eps = 1e-9
    idx = np.arange(n)
    win = ((tau_all >= t_a[0] - eps) & (tau_all <= t_a[-1] + eps)
           & (idx >= trim[0]) & (idx < n - trim[1]))
    if win.sum() < 3:
        raise VerificationError(
            f"the verification window has {int(win.sum())} frame(s): the achieved record "
            f"covers desired {max(t_d[0], (t_a[0] - ta.offset_s) / ta.rate):.3f}.."
            f"{min(t_d[-1], (t_a[-1] - ta.offset_s) / ta.rate):.3f} s and {trim[0]}+{trim[1]} "
            "end frames are trimmed")
    sel = np.flatnonzero(win)
    first, last = int(sel[0]), int(sel[-1])
    tau = tau_all[win]
    calibration = None
    if residual_wanted:      # known frames: the residual a fit would absorb is reported
        length = s.length_scale_m or desired.humerus_length_or_default
        res = fit_yaw_translation(T_d[win], interpolate_poses(t_a, T_a, tau), length)
        calibration = {"yaw_deg": float(np.degrees(res.yaw_rad)),
                       "translation_m": [float(v) for v in res.translation_m],
                       "translation_mm_norm": float(np.linalg.norm(res.translation_m) * 1e3)}
        notes.append(f"frames trusted (no yaw/translation fit); the residual a fit would absorb "
                     f"is reported as calibration error: yaw {calibration['yaw_deg']:.3f} deg, "
                     f"translation {calibration['translation_mm_norm']:.2f} mm")

    # -- signals (every desired frame inside the achieved record; the window is a subset) --
    rec = (tau_all >= t_a[0] - eps) & (tau_all <= t_a[-1] + eps)
    tau_rec = tau_all[rec]
    in_win = win[rec]
    kin_d = kinematic_signals(t_d, T_d, T_ref).take(rec)
    T_dw = T_d[rec]
    T_aw = interpolate_poses(t_a, T_a, tau_rec)
    if s.origin == "desired":
        T_ref_a = T_ref
    else:
        T_ref_a = interpolate_poses(t_a, T_a, np.array([tau_all[0]]))[0]
        if not t_a[0] <= tau_all[0] <= t_a[-1]:
            notes.append("origin 'own': the achieved record starts after the desired first "
                         "waypoint; its first sample is the reference")
    kin_a_full = kinematic_signals(t_a, T_a, T_ref_a)
    k = ta.rate if s.derivative_clock == "desired" else 1.0
    p_a, w_a = pose_signals(T_aw, T_ref_a)
    w_a = nearest_equivalent_rotvecs(w_a, kin_d.orientation)
    kin_a = Signals(
        position=p_a, orientation=w_a,
        linear_velocity=k * interp_rows(t_a, kin_a_full.linear_velocity, tau_rec),
        angular_velocity=k * interp_rows(t_a, kin_a_full.angular_velocity, tau_rec),
        linear_acceleration=k**2 * interp_rows(t_a, kin_a_full.linear_acceleration, tau_rec),
        angular_acceleration=k**2 * interp_rows(t_a, kin_a_full.angular_acceleration, tau_rec))
    # geodesic orientation error rotvec((R_d R_ref^T)(R_a R_ref_a^T)^T), lab frame
    R_rel_d = T_dw[in_win][:, :3, :3] @ T_ref[:3, :3].T
    R_rel_a = T_aw[in_win][:, :3, :3] @ T_ref_a[:3, :3].T
    e_rot = relative_rotvecs(_as_pose(R_rel_d), _as_pose(R_rel_a))

    record = Record(times=t_d[rec].copy(), achieved_times=tau_rec.copy(), in_window=in_win,
                    desired_signals=kin_d.rotated(A), achieved_signals=kin_a.rotated(A),
                    T_lab_humerus_desired=T_dw.copy(), T_lab_humerus_achieved=T_aw)
    kin_d = kin_d.take(in_win)
    kin_a = kin_a.take(in_win)
    T_dw = T_dw[in_win]
    T_aw = T_aw[in_win]
    D = kin_d.rotated(A)
    Aa = kin_a.rotated(A)
    e_rot = e_rot @ A.T
    nmae: dict[str, dict[str, float]] = {}
    spans: dict[str, dict[str, float]] = {}
    for var in VARIABLES:
        nmae[var], spans[var] = variable_nmae(
            D[var], Aa[var], e_rot if var == "orientation" else None,
            magnitude_span=s.magnitude_span)
    return VerificationResult(
        desired=_name(desired, "desired"), achieved=_name(achieved, "achieved"),
        activity=activity.value, times=t_d[win].copy(), achieved_times=tau.copy(),
        window_frames=(first, last + 1), desired_signals=D, achieved_signals=Aa,
        T_lab_humerus_desired=T_dw.copy(), T_lab_humerus_achieved=T_aw,
        achieved_track=(t_a, T_a),
        alignment=Alignment(offset_s=ta.offset_s, rate=ta.rate, yaw_deg=yaw,
                            translation_m=tuple(float(v) for v in G[:3, 3]),
                            correlation=ta.correlation),
        axes=axes, R_axes_lab=A, nmae_percent=nmae, spans=spans,
        passed=passes(nmae, s.pass_metric), settings=s, notes=tuple(notes), tempo=tempo,
        calibration_error=calibration, record=record,
        humerus_length_assumed_m=length_assumed)


def _tempo_policy(ta: TimeAlignment, t_d: Array, sig_d: Array, t_a: Array, sig_a: Array,
                  groups: list[list[int]], s: VerifySettings, notes: list[str]
                  ) -> tuple[TimeAlignment, Tempo]:
    """The alignment the comparison uses, from the free fit ``ta``: the known clock
    (``known_offset_s``), itself with ``estimate_rate`` or inside the drift bound, else the
    offset-only alignment (rate 1)."""
    fitted = float(ta.rate)
    if s.known_offset_s is not None:
        known = TimeAlignment(offset_s=float(s.known_offset_s), rate=1.0,
                              correlation=float("nan"))
        notes.append(f"achieved clock known (offset {s.known_offset_s * 1e3:.3f} ms given, no "
                     f"offset or rate fitted); the fitted rate {fitted:.5f} is reported as the "
                     "tempo error")
        return known, Tempo(fitted, 1.0, "known")
    if s.estimate_rate:
        notes.append(f"clock rate fitted freely ({fitted:.5f}): the comparison absorbs any "
                     "tempo error (estimate_rate)")
        return ta, Tempo(fitted, fitted, "rate_fit")
    if abs(fitted - 1.0) <= s.max_clock_drift:
        return ta, Tempo(fitted, fitted, "drift_fit")
    fixed = align_time(t_d, sig_d, t_a, sig_a, groups=groups, estimate_rate=False,
                       min_overlap=s.min_overlap)
    notes.append(f"tempo error {(fitted - 1) * 100:+.2f} % (fitted rate {fitted:.5f}) is "
                 f"outside the clock-drift bound ±{s.max_clock_drift * 100:g} %: compared on "
                 "the achieved clock, offset only")
    return fixed, Tempo(fitted, 1.0, "offset_only")


def _as_pose(R: Array) -> Array:
    T = np.zeros((len(R), 4, 4))
    T[:, :3, :3] = R
    T[:, 3, 3] = 1.0
    return T


# -- files -----------------------------------------------------------------------------------
def _num(v: float, digits: int = 6) -> float | None:
    return round(float(v), digits) if np.isfinite(v) else None


def summary(result: VerificationResult) -> dict:
    """The ``verification.json`` document (file contract in the module of :func:`verify`)."""
    r = result
    al = r.alignment
    return {
        "desired": r.desired,
        "achieved": r.achieved,
        "frames": r.frames,
        "window": {"start_s": _num(r.times[0], 9), "end_s": _num(r.times[-1], 9)},
        "alignment": {"offset_s": _num(al.offset_s, 9), "rate": _num(al.rate, 9),
                      "yaw_deg": _num(al.yaw_deg, 6),
                      "translation_m": [_num(v, 9) for v in al.translation_m],
                      "correlation": _num(al.correlation, 9)},
        "axes": r.axes,
        "nmae_percent": {v: {k: _num(x) for k, x in r.nmae_percent[v].items()}
                         for v in VARIABLES},
        "goals_percent": {k: int(g) if float(g).is_integer() else g
                          for k, g in GOALS_PERCENT.items()},
        "pass": {v: bool(r.passed[v]) for v in VARIABLES},
        "tempo": None if r.tempo is None else {
            "fitted_rate": _num(r.tempo.fitted_rate, 9), "used_rate": _num(r.tempo.used_rate, 9),
            "clock": r.tempo.clock, "error_percent": _num(r.tempo.error_percent, 6),
            "goal_percent": r.tempo.goal_percent, "pass": r.tempo.passed},
        "all_pass": r.all_passed,
        "calibration_error": None if r.calibration_error is None else json_safe(
            r.calibration_error),
        "settings": r.settings.as_dict(),
        "humrep_lab_version": __version__,
        # additions beyond the contract (readers may ignore them)
        "activity": r.activity,
        "window_frames": list(r.window_frames),
        "spans_si": {v: {k: _num(x, 9) for k, x in r.spans[v].items()} for v in VARIABLES},
        "R_axes_lab": np.round(r.R_axes_lab, 12).tolist(),
        "notes": list(r.notes),
        "humerus_length_assumed_m": r.humerus_length_assumed_m,
    }


def signals_frame(result: VerificationResult) -> pd.DataFrame:
    """The ``signals.parquet`` table: ``t`` (desired clock, s), ``achieved_t`` (achieved clock,
    s), ``in_window`` (True inside the statistics window; the rows outside are the trimmed ends
    the achieved record still covers, for plots only), ``{src}_{VAR}_{axis}`` (SI) and
    ``{src}_hum_r11..r33, {src}_hum_px..pz`` (lab, m). Readers that select the rows inside the
    window (``window`` in ``verification.json``, or ``in_window``) get the statistics' frames."""
    r = result.record
    if r is None:         # a result built without its record: the window only
        r = Record(times=result.times, achieved_times=result.achieved_times,
                   in_window=np.ones(len(result.times), dtype=bool),
                   desired_signals=result.desired_signals,
                   achieved_signals=result.achieved_signals,
                   T_lab_humerus_desired=result.T_lab_humerus_desired,
                   T_lab_humerus_achieved=result.T_lab_humerus_achieved)
    cols: dict[str, ArrayLike] = {"t": r.times, "achieved_t": r.achieved_times,
                                  "in_window": np.asarray(r.in_window, dtype=bool)}
    for src, sig in (("desired", r.desired_signals), ("achieved", r.achieved_signals)):
        for var in VARIABLES:
            for j, ax in enumerate(AXES):
                cols[f"{src}_{var}_{ax}"] = sig[var][:, j]
    for src, T in (("desired", r.T_lab_humerus_desired),
                   ("achieved", r.T_lab_humerus_achieved)):
        for i in range(3):
            for j in range(3):
                cols[f"{src}_hum_r{i + 1}{j + 1}"] = T[:, i, j]
        for i, c in enumerate("xyz"):
            cols[f"{src}_hum_p{c}"] = T[:, i, 3]
    return pd.DataFrame(cols)


def write_verification(result: VerificationResult, out_dir: str | Path) -> dict:
    """Write ``verification.json`` and ``signals.parquet`` into ``out_dir`` (atomically);
    return the JSON document written."""
    out = Path(out_dir)
    doc = summary(result)
    with atomic_path(out / "signals.parquet") as tmp:
        signals_frame(result).to_parquet(tmp, index=False)
    with atomic_write(out / "verification.json") as f:
        json.dump(doc, f, indent=2, allow_nan=False)
    return doc


__all__ = [
    "TEMPO_GOAL_PERCENT",
    "TRIM_FRAMES",
    "AchievedJoints",
    "Alignment",
    "Record",
    "Tempo",
    "TimeAlignment",
    "VerificationError",
    "VerificationResult",
    "VerifySettings",
    "settings_for_trial",
    "signals_frame",
    "summary",
    "trim_from_provenance",
    "verify",
    "write_verification",
]
