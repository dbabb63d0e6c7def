"""Humerus digitizing: guided point collection, the GH centre, the humerus frame, the tool frame.

Points are probe-tip positions expressed in the hemisphere frame HS (the bone is clamped to the
flange, so HS is the bone's reference; a raw tip in OT is brought into HS by the hemisphere pose
of the same tracker frame). Landmarks: ``head`` (~100 points on the humeral head's articular
surface), ``medial`` and ``lateral`` epicondyles (several points each, averaged).

- GH centre: :func:`humrep_lab.geometry.fits.fit_sphere` on the head (algebraic start,
  geometric refinement, outlier rejection), radius and residual checked against anatomical
  ranges in :class:`HumerusSettings`.
- Humerus frame H (:func:`humrep_lab.motion.isb.humerus_frame_epicondyles`): origin GH, z from
  the epicondyle midpoint to GH (proximal), y anterior, x = y × z.
- ``T_HS_H`` and the tool frame ``T_EE_H = T_EE_HS · T_HS_H`` (also FANUC x, y, z mm and
  W, P, R deg for the pendant), each with a one-sigma uncertainty propagated linearly (central
  differences) from the sphere fit's covariance, the epicondyle means' scatter (at least the
  probe's noise) and, when given, the frame identification's covariance of ``T_EE_HS``.
- The digitized tool frame is compared with the tool frame a trial was mapped with; above the
  thresholds, re-mapping with ``--warm-start`` is suggested and (optionally) run, reporting
  what changed (feasibility, peak speed, position and reach margins).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.calibration.frames import CalibrationError
from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import exp_so3, inv, log_so3, make_pose
from humrep_lab.geometry.fits import DegenerateFitError, SphereResult, fit_sphere
from humrep_lab.motion.isb import humerus_frame_epicondyles

Array = NDArray[np.float64]
LANDMARKS = ("head", "medial", "lateral")


@dataclass(frozen=True)
class HumerusSettings:
    """Targets and acceptance ranges of the digitizing (each default stated once, here)."""

    side: str = "right"
    head_target: int = 100               # points asked for on the head
    head_min: int = 40                   # fewest accepted
    head_cap_deg: float = 50.0           # coverage asked for: cap half-angle about the centre
    epicondyle_target: int = 5
    epicondyle_min: int = 3
    radius_range_m: tuple[float, float] = (0.017, 0.032)  # adult humeral head radius
    max_head_rms_m: float = 0.001        # surface + probe residual
    max_epicondyle_scatter_m: float = 0.002
    epicondyle_distance_m: tuple[float, float] = (0.04, 0.10)
    humerus_length_m: tuple[float, float] = (0.20, 0.40)   # GH to mid-epicondyles
    probe_sigma_m: float = 3e-4          # probe tip noise (pivot calibration), per coordinate
    reject_k: float = 3.5
    remap_mm: float = 2.0                # digitized vs mapped tool frame: suggest a re-map above
    remap_deg: float = 1.0

    def __post_init__(self) -> None:
        if self.side not in ("right", "left"):
            raise CalibrationError(f"HumerusSettings.side: expected right or left, got "
                                   f"{self.side!r}")


# --- guided collection ------------------------------------------------------------------------

@dataclass(frozen=True)
class LandmarkStatus:
    """Live state of one landmark: count, target, coverage (head: cap half-angle deg;
    epicondyles: scatter mm), whether it is complete, and a line for the operator."""

    landmark: str
    count: int
    target: int
    coverage: float
    complete: bool
    message: str


class DigitizingSession:
    """Collects probe points per landmark and says what is still missing (for the TUI/CLI)."""

    def __init__(self, settings: HumerusSettings | None = None) -> None:
        self.settings = settings or HumerusSettings()
        self._points: dict[str, list[Array]] = {k: [] for k in LANDMARKS}

    def add(self, landmark: str, tip: ArrayLike, T_OT_HS: ArrayLike | None = None) -> None:
        """Add probe tips (N, 3) m, in HS or — with ``T_OT_HS`` (N, 4, 4) or (4, 4) — in OT.
        Points with NaN (probe or hemisphere not seen) are dropped."""
        if landmark not in self._points:
            raise CalibrationError(f"unknown landmark {landmark!r} (expected one of "
                                   f"{', '.join(LANDMARKS)})")
        p = np.atleast_2d(np.asarray(tip, dtype=float))
        if T_OT_HS is not None:
            p = to_hemisphere(p, T_OT_HS)
        self._points[landmark].append(p[np.isfinite(p).all(axis=1)])

    def points(self, landmark: str) -> Array:
        pts = self._points[landmark]
        return np.concatenate(pts) if pts else np.zeros((0, 3))

    def status(self) -> list[LandmarkStatus]:
        s = self.settings
        out = []
        head = self.points("head")
        cap = head_coverage_deg(head)
        done = len(head) >= s.head_target and cap >= s.head_cap_deg
        hint = " - spread wider" if len(head) >= 10 and cap < s.head_cap_deg else ""
        out.append(LandmarkStatus("head", len(head), s.head_target, cap, done,
                                  f"head: {len(head)}/{s.head_target} points, cap "
                                  f"{cap:.0f}/{s.head_cap_deg:.0f} deg{hint}"))
        for lm in ("medial", "lateral"):
            p = self.points(lm)
            sc = float(np.sqrt(np.mean(np.sum((p - p.mean(0))**2, axis=1)))) if len(p) else 0.0
            ok = len(p) >= s.epicondyle_target and sc <= s.max_epicondyle_scatter_m
            out.append(LandmarkStatus(lm, len(p), s.epicondyle_target, sc * 1e3, ok,
                                      f"{lm} epicondyle: {len(p)}/{s.epicondyle_target} points, "
                                      f"scatter {sc * 1e3:.2f} mm"))
        return out

    @property
    def complete(self) -> bool:
        return all(x.complete for x in self.status())


@dataclass(frozen=True)
class CollectSettings:
    """How live probe frames become digitized points (each default stated once, here)."""

    probe: str = "probe"                 # rigid-body names in the tracker
    hemisphere: str = "hemisphere"
    surface_spacing_m: float = 0.002     # surface (head): a new point this far from the last
                                         # (well above the tip noise, ~0.5 mm 3D)
    steady_frames: int = 20              # landmark: one point per this many held frames ...
    steady_m: float = 0.0003             # ... whose two halves' mean tips are this close
    steady_scatter_m: float = 0.001      # ... and whose tips scatter at most this (RMS)
    timeout_s: float = 600.0             # host time per landmark


def collect_points(tracker, session: DigitizingSession, landmark: str, count: int, *,
                   tip_offset_m: ArrayLike, settings: CollectSettings | None = None,
                   on_status=None) -> int:
    """Collect ``count`` points of ``landmark`` from a running ``Tracker`` into ``session``.

    Every frame with both the probe and the hemisphere determined gives a tip in HS
    (``T_OT_HS⁻¹ · T_OT_probe · tip_offset_m``; the tip offset from the probe's pivot
    calibration, m), read by the probe's collection loop
    (:func:`instruments.optotrak.probe.collect_tips` with the hemisphere as reference). The
    head is a surface: a point whenever the tip has moved ``surface_spacing_m`` from the last
    one (stroke the probe over the head). An epicondyle is a landmark: a point is the mean of
    ``steady_frames`` consecutive tips that do not drift (hold the probe still, lift, touch
    again). ``on_status(list of LandmarkStatus)`` is called after each kept point. Returns the
    number collected; stops after ``timeout_s`` (host time) with fewer.
    """
    import time as _time

    from instruments.optotrak.probe import collect_tips, landmark_picker, surface_picker

    if landmark not in LANDMARKS:
        raise CalibrationError(f"unknown landmark {landmark!r} (expected one of "
                               f"{', '.join(LANDMARKS)})")
    s = settings or CollectSettings()
    pick = (surface_picker(None, s.surface_spacing_m) if landmark == "head"
            else landmark_picker(s.steady_frames, s.steady_m, s.steady_scatter_m))

    def keep(point: Array) -> None:
        session.add(landmark, point)
        if on_status is not None:
            on_status(session.status())

    deadline = _time.monotonic() + s.timeout_s
    got = collect_tips(tracker, s.probe, np.asarray(tip_offset_m, dtype=float), pick,
                       max_points=count, stop=lambda: _time.monotonic() > deadline,
                       reference=s.hemisphere, idle_timeout_s=s.timeout_s, on_point=keep)
    return len(got.points_m)


def to_hemisphere(tip_OT: ArrayLike, T_OT_HS: ArrayLike) -> Array:
    """Probe tips (N, 3) in OT → HS with the hemisphere pose of each point's frame."""
    p = np.atleast_2d(np.asarray(tip_OT, dtype=float))
    T = np.asarray(T_OT_HS, dtype=float)
    T = np.broadcast_to(T, (len(p), 4, 4)) if T.ndim == 2 else T
    Ti = inv(T)
    return np.einsum("nij,nj->ni", Ti[:, :3, :3], p) + Ti[:, :3, 3]


def head_coverage_deg(points: ArrayLike) -> float:
    """Cap half-angle (deg) the head points span about a sphere fitted to them (0 if < 10)."""
    P = np.asarray(points, dtype=float)
    if len(P) < 10:
        return 0.0
    try:
        fit = fit_sphere(P, reject_k=None)
    except DegenerateFitError:
        return 0.0
    u = P - fit.centre
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    m = u.mean(axis=0)
    m /= np.linalg.norm(m)
    return float(np.degrees(np.arccos(np.clip(u @ m, -1, 1)).max()))


# --- the calibration ----------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class HumerusCalibration:
    """The digitized humerus: fits, frames, uncertainties, checks, verdict.

    ``sigma_T_HS_H`` and ``sigma_T_EE_H`` (6,): one-sigma translation (m, in the parent frame)
    then rotation (rad, about the frame's own axes); ``sigma_xyzwpr`` (6,) mm and deg.
    """

    head: SphereResult
    GH_HS: Array
    EM_HS: Array
    EL_HS: Array
    T_HS_H: Array
    T_EE_H: Array | None
    xyzwpr: Array | None
    sigma_T_HS_H: Array
    sigma_T_EE_H: Array | None
    sigma_xyzwpr: Array | None
    checks: dict[str, float]
    accepted: bool
    reasons: tuple[str, ...]
    settings: HumerusSettings = field(default_factory=HumerusSettings)

    def to_dict(self) -> dict:
        h = self.head
        return {
            "GH_HS_m": self.GH_HS, "head_radius_mm": h.radius * 1e3,
            "head_rms_mm": h.rms * 1e3, "head_max_mm": h.max_abs * 1e3,
            "head_points": h.n_points, "head_outliers": int((~h.inliers).sum()),
            "head_condition": h.condition, "GH_sigma_mm": h.centre_std * 1e3,
            "EM_HS_m": self.EM_HS, "EL_HS_m": self.EL_HS,
            "T_HS_H": self.T_HS_H, "T_EE_H": self.T_EE_H, "T_EE_H_xyzwpr_mm_deg": self.xyzwpr,
            "sigma_T_HS_H_mm_deg": _mm_deg(self.sigma_T_HS_H),
            "sigma_T_EE_H_mm_deg": None if self.sigma_T_EE_H is None
            else _mm_deg(self.sigma_T_EE_H),
            "sigma_xyzwpr_mm_deg": self.sigma_xyzwpr, "checks": self.checks,
            "accepted": self.accepted, "reasons": list(self.reasons),
            "settings": asdict(self.settings)}


def _mm_deg(s: Array) -> list[float]:
    return [*(float(v) * 1e3 for v in s[:3]), *(float(np.degrees(v)) for v in s[3:])]


def _frame(GH: Array, EM: Array, EL: Array, side: str) -> Array:
    return humerus_frame_epicondyles(GH[None], EL[None], EM[None], side=side)[0]  # type: ignore


def _pose_vec(T: Array, T0: Array) -> Array:
    """[translation (3), rotation vector of T0ᵀ T (3)] — local coordinates around T0."""
    return np.concatenate([T[:3, 3], log_so3(T0[:3, :3].T @ T[:3, :3])])


def _propagate(f, x0: Array, cov: Array) -> tuple[Array, Array]:
    """Linear propagation ``J C Jᵀ`` with a central-difference Jacobian of ``f`` at ``x0``."""
    y0 = f(x0)
    J = np.empty((len(y0), len(x0)))
    for k in range(len(x0)):
        h = 1e-6 * max(1.0, abs(x0[k]))
        e = np.zeros_like(x0)
        e[k] = h
        J[:, k] = (f(x0 + e) - f(x0 - e)) / (2 * h)
    C = J @ cov @ J.T
    return np.sqrt(np.clip(np.diag(C), 0, None)), C


def _mean_cov(p: Array, probe_sigma: float) -> Array:
    """Covariance of a landmark mean: (the points' scatter + the probe noise) / n."""
    n = len(p)
    C = np.cov(p.T) if n > 1 else np.zeros((3, 3))
    return (C + probe_sigma**2 * np.eye(3)) / n


def calibrate_humerus(head: ArrayLike, medial: ArrayLike, lateral: ArrayLike, *,
                      T_EE_HS: ArrayLike | None = None, cov_T_EE_HS: ArrayLike | None = None,
                      settings: HumerusSettings | None = None) -> HumerusCalibration:
    """The humerus frame from digitized points in HS (m), see the module docstring.

    ``cov_T_EE_HS`` (6, 6) in the frame identification's order (rx, ry, rz, x, y, z, i.e. the
    last six of :data:`frames.PARAMETER_NAMES`). Raises :class:`CalibrationError` when a
    landmark has too few points; out-of-range results are returned with ``accepted=False``.
    """
    from humrep_lab.robot.conventions import to_xyzwpr

    s = settings or HumerusSettings()
    H = np.asarray(head, float).reshape(-1, 3)
    M = np.asarray(medial, float).reshape(-1, 3)
    L = np.asarray(lateral, float).reshape(-1, 3)
    H, M, L = (a[np.isfinite(a).all(axis=1)] for a in (H, M, L))
    for name, pts, need in (("head", H, s.head_min), ("medial", M, s.epicondyle_min),
                            ("lateral", L, s.epicondyle_min)):
        if len(pts) < need:
            raise CalibrationError(f"{name}: {len(pts)} points digitized, at least {need} needed")
    try:
        sph = fit_sphere(H, reject_k=s.reject_k)
    except DegenerateFitError as exc:
        raise CalibrationError(f"head: {exc}") from exc
    GH, EM, EL = sph.centre, M.mean(axis=0), L.mean(axis=0)
    T_HS_H = _frame(GH, EM, EL, s.side)
    cov = np.zeros((9, 9))
    cov[:3, :3] = sph.covariance[:3, :3]
    cov[3:6, 3:6] = _mean_cov(M, s.probe_sigma_m)
    cov[6:9, 6:9] = _mean_cov(L, s.probe_sigma_m)
    x0 = np.concatenate([GH, EM, EL])
    sig_hs, _ = _propagate(lambda x: _pose_vec(_frame(x[:3], x[3:6], x[6:9], s.side), T_HS_H),
                           x0, cov)
    T_EE_H = xyzwpr = sig_ee = sig_w = None
    if T_EE_HS is not None:
        X = np.asarray(T_EE_HS, dtype=float)
        T_EE_H = X @ T_HS_H
        xyzwpr = to_xyzwpr(T_EE_H)
        C = np.zeros((15, 15))
        C[:9, :9] = cov
        if cov_T_EE_HS is not None:
            C[9:, 9:] = np.asarray(cov_T_EE_HS, dtype=float)

        def tool(x: Array) -> Array:
            Xp = make_pose(X[:3, :3] @ exp_so3(x[9:12]), x[12:15])
            return Xp @ _frame(x[:3], x[3:6], x[6:9], s.side)

        y0 = np.concatenate([x0, np.zeros(3), X[:3, 3]])
        sig_ee, _ = _propagate(lambda x: _pose_vec(tool(x), T_EE_H), y0, C)
        sig_w, _ = _propagate(lambda x: _unwrap(to_xyzwpr(tool(x)), xyzwpr), y0, C)

    checks = {"head_radius_m": sph.radius, "head_rms_m": sph.rms,
              "epicondyle_distance_m": float(np.linalg.norm(EL - EM)),
              "humerus_length_m": float(np.linalg.norm(GH - 0.5 * (EM + EL))),
              "medial_scatter_m": _scatter(M), "lateral_scatter_m": _scatter(L)}
    reasons = []
    lo, hi = s.radius_range_m
    if not lo <= sph.radius <= hi:
        reasons.append(f"head radius {sph.radius * 1e3:.1f} mm outside {lo * 1e3:g}..{hi * 1e3:g}"
                       " mm (points not on the head, or the probe tip offset is wrong)")
    if sph.rms > s.max_head_rms_m:
        reasons.append(f"head sphere residual {sph.rms * 1e3:.2f} mm > "
                       f"{s.max_head_rms_m * 1e3:g} mm")
    lo, hi = s.epicondyle_distance_m
    if not lo <= checks["epicondyle_distance_m"] <= hi:
        reasons.append(f"epicondyles {checks['epicondyle_distance_m'] * 1e3:.0f} mm apart "
                       f"(expected {lo * 1e3:g}..{hi * 1e3:g} mm)")
    lo, hi = s.humerus_length_m
    if not lo <= checks["humerus_length_m"] <= hi:
        reasons.append(f"GH to the epicondyle midpoint {checks['humerus_length_m'] * 1e3:.0f} mm"
                       f" (expected {lo * 1e3:g}..{hi * 1e3:g} mm)")
    for lm in ("medial", "lateral"):
        if checks[f"{lm}_scatter_m"] > s.max_epicondyle_scatter_m:
            reasons.append(f"{lm} epicondyle points scatter "
                           f"{checks[f'{lm}_scatter_m'] * 1e3:.1f} mm > "
                           f"{s.max_epicondyle_scatter_m * 1e3:g} mm")
    return HumerusCalibration(head=sph, GH_HS=GH, EM_HS=EM, EL_HS=EL, T_HS_H=T_HS_H,
                              T_EE_H=T_EE_H, xyzwpr=xyzwpr, sigma_T_HS_H=sig_hs,
                              sigma_T_EE_H=sig_ee, sigma_xyzwpr=sig_w, checks=checks,
                              accepted=not reasons, reasons=tuple(reasons), settings=s)


def _unwrap(v: Array, ref: Array) -> Array:
    """XYZWPR with the angles taken within ±180 deg of ``ref`` (for differences)."""
    out = v.copy()
    out[3:] = ref[3:] + (v[3:] - ref[3:] + 180.0) % 360.0 - 180.0
    return out


def _scatter(p: Array) -> float:
    return float(np.sqrt(np.mean(np.sum((p - p.mean(axis=0))**2, axis=1))))


# --- against the mapped tool frame ----------------------------------------------------------------

def compare_tool_frames(T_EE_H_digitized: ArrayLike, T_EE_H_mapped: ArrayLike,
                        settings: HumerusSettings | None = None) -> dict:
    """Difference of the digitized tool frame from the mapped one (mm, deg, humerus axes) and
    whether a re-map is suggested."""
    s = settings or HumerusSettings()
    A, B = np.asarray(T_EE_H_mapped, float), np.asarray(T_EE_H_digitized, float)
    D = inv(A) @ B
    mm = float(np.linalg.norm(B[:3, 3] - A[:3, 3]) * 1e3)
    deg = float(np.degrees(np.linalg.norm(log_so3(D[:3, :3]))))
    return {"position_mm": mm, "rotation_deg": deg,
            "offset_in_H_mm": D[:3, 3] * 1e3, "rotation_vector_in_H_deg":
            np.degrees(log_so3(D[:3, :3])),
            "remap_suggested": mm > s.remap_mm or deg > s.remap_deg,
            "thresholds": {"mm": s.remap_mm, "deg": s.remap_deg}}


def read_mapped_tool_frame(mapping_json: str | Path) -> tuple[Array, str]:
    """(T_EE_H, trial file) of a ``<name>.mapping.json``."""
    import json

    try:
        data = json.loads(Path(mapping_json).read_text())
        T = np.asarray(data["T_EE_H"], dtype=float)
        trial = str(data.get("file", ""))
    except FileNotFoundError:
        raise InputFormatError("no such file", path=mapping_json) from None
    except (ValueError, KeyError, TypeError) as exc:
        raise InputFormatError(f"not a mapping report ({exc})", path=mapping_json,
                               field="T_EE_H") from None
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise InputFormatError("T_EE_H is not a 4x4 pose", path=mapping_json, field="T_EE_H")
    return T, trial


def remap_warm_start(mapping_json: str | Path, T_EE_H: ArrayLike,
                     trial: str | Path | None = None) -> dict:
    """Re-map the trial with the digitized tool frame from the previous mapping (warm start);
    return before/after feasibility, peak speed per joint, position and reach margins."""
    from humrep_lab.mapping.report import read_warm_start, result_summary
    from humrep_lab.mapping.sweep import map_toolframes
    from humrep_lab.motion.io import read_trajectory

    T_old, trial_file = read_mapped_tool_frame(mapping_json)
    path = Path(trial or trial_file)
    traj = read_trajectory(path)
    warm = read_warm_start(mapping_json)
    Ts = np.stack([T_old, np.asarray(T_EE_H, dtype=float)])
    sweep = map_toolframes(traj.times, traj.T_lab_humerus, Ts, ("mapped", "digitized"),
                           warm_start=warm)
    keys = ("feasible", "reasons", "max_vel_utilisation", "peak_vel_utilisation",
            "position_margin_deg", "reach_margin_m", "placement")
    before, after = (result_summary(r) for r in sweep.results)
    return {"trial": str(path), "before": {k: before[k] for k in keys},
            "after": {k: after[k] for k in keys},
            "clearance": "not checked here (the cell's clearance model is engineer 10's)"}


# --- points files --------------------------------------------------------------------------------

POINT_COLUMNS = ("landmark", "tip_x", "tip_y", "tip_z")
POSE_COLUMNS = ("hs_px", "hs_py", "hs_pz",
                *(f"hs_r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)))


def write_points(path: str | Path, landmarks: list[str], tips: ArrayLike,
                 T_OT_HS: ArrayLike | None = None) -> Path:
    """Digitized points as CSV: ``landmark, tip_x, tip_y, tip_z`` (m; in OT with the pose
    columns ``hs_px … hs_r33`` of T_OT_HS at each point, else already in HS)."""
    from humrep_lab.fileio import atomic_write

    tips = np.asarray(tips, dtype=float)
    cols = list(POINT_COLUMNS)
    rows = [list(map(repr, map(float, t))) for t in tips]
    if T_OT_HS is not None:
        T = np.asarray(T_OT_HS, dtype=float)
        cols += POSE_COLUMNS
        vals = np.column_stack([T[:, :3, 3], T[:, :3, :3].reshape(-1, 9)])
        rows = [r + list(map(repr, map(float, v))) for r, v in zip(rows, vals, strict=True)]
    with atomic_write(path, newline="") as f:
        f.write(",".join(cols) + "\n")
        for lm, r in zip(landmarks, rows, strict=True):
            f.write(",".join([lm, *r]) + "\n")
    return Path(path)


def read_points(path: str | Path) -> dict[str, Array]:
    """Points in HS per landmark from a :func:`write_points` CSV (errors name line and field)."""
    path = Path(path)
    if not path.is_file():
        raise InputFormatError("no such file", path=path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as exc:
        raise InputFormatError(f"not UTF-8 text ({exc.reason} at byte {exc.start})",
                               path=path) from None
    if not lines:
        raise InputFormatError("empty file", path=path, expected="a header line")
    head = [c.strip() for c in lines[0].split(",")]
    if tuple(head[:4]) != POINT_COLUMNS or head[4:] not in ([], list(POSE_COLUMNS)):
        raise InputFormatError("unexpected header", path=path, line=1,
                               expected=",".join(POINT_COLUMNS) + "[," + ",".join(POSE_COLUMNS)
                               + "]")
    out: dict[str, list[Array]] = {k: [] for k in LANDMARKS}
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = [c.strip() for c in line.split(",")]
        if len(cells) != len(head):
            raise InputFormatError(f"{len(cells)} fields", path=path, line=n,
                                   expected=f"{len(head)}")
        if cells[0] not in out:
            raise InputFormatError(f"unknown landmark {cells[0]!r}", path=path, line=n,
                                   field="landmark", expected=" or ".join(LANDMARKS))
        try:
            v = np.array([float(c) for c in cells[1:]])
        except ValueError:
            raise InputFormatError("not a number", path=path, line=n,
                                   field=head[1 + next(i for i, c in enumerate(cells[1:])
                                                       if not _is_float(c))]) from None
        tip = v[:3]
        if len(v) > 3:
            T = np.eye(4)
            T[:3, 3] = v[3:6]
            T[:3, :3] = v[6:15].reshape(3, 3)
            if not np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-6) and np.isfinite(
                    T).all():
                raise InputFormatError("hemisphere rotation not orthonormal", path=path,
                                       line=n, field="hs_r11..hs_r33")
            tip = to_hemisphere(tip, T)[0]
        out[cells[0]].append(tip)
    return {k: np.array(v).reshape(-1, 3) for k, v in out.items()}


def _is_float(c: str) -> bool:
    try:
        float(c)
    except ValueError:
        return False
    return True
