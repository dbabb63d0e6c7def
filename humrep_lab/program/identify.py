"""Identify the controller model's constants from runs (grey-box system identification).

The planner predicts with :class:`~instruments.fanuc.controller_model.ControllerSettings`'
defaults, assumptions a real controller does not share. Its runs tell what it does: from pairs
(program, run) — the run being the achieved joints on the controller's clock, whose offset to
the program's start is unknown (a joint stream's clock) — this module fits the constants of the
planner's *own* model (:func:`~instruments.fanuc.controller_model.simulate`) so that the model
reproduces the runs: the acceleration filter ``accel_time_s`` (τ), the CNT overlap
``cnt_overlap_scale`` (fitted as the gap ``(1 − scale) · τ`` a CNT100 point adds), the line
processing time ``min_segment_s``, the ``lookahead`` and ``round_time_to_itp``. The ITP period
is known (``prior.itp_s``). ``fine_settle_s`` only delays the motion's start after the
program's first (FINE) line, which the unknown clock offset absorbs: it is never determined
from a joint stream and stays at the prior.

The residual of a candidate has two parts, both offset-free (so the stream's clock offset never
enters; it is reported, per run, as the median pass-time difference):

- **timing**: the pass times ``p`` of every waypoint (``program/refine.py``'s
  :func:`~humrep_lab.program.refine.measure`, the same definition applied to the run and to the
  model's prediction of the same program), run minus model after removing the median: the
  accumulated drift of a wrong line time, gap, rounding or acceleration limit (s);
- **shape**: the run's joints against the model's after the piecewise-linear time warp that maps
  the run's pass times onto the model's (the drift removed), weighted by 1 / speed limit (s at
  full speed), RMS over the run between its first and last measured waypoints: what the filter
  length does to the path (corner cutting, attenuation) beyond timing.

The objective is ``timing² + (shape_weight · shape)²`` summed over the pairs. A naive
time-domain joint difference (the first prototype) is dominated by accumulated drift and is
rugged; these two are piecewise smooth near the truth. The search: a coarse grid over
(τ, gap), then over (line time, look-ahead), then rounding; a local polish (nlopt
Nelder–Mead on τ, gap, line time; discrete constants re-checked after it); then a one-dimensional
profile per constant: the values whose objective stays within ``profile_tolerance`` of the
optimum are *consistent* with the runs. A constant whose consistent interval covers most of
its bounds is *not determined* (e.g. the line time while every programmed segment is longer
than it): :func:`identify` then returns the consistent value closest to the prior (the planner's
assumption stays where the runs cannot contradict it).

Bounds are this module's own (:class:`IdentifySettings`), wide enough for a real controller;
nothing here reads a plant. Units: s, URDF rad.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from humrep_lab.errors import HumrepError
from humrep_lab.program.motion_program import MotionProgram, to_tp
from humrep_lab.program.refine import Desired, RefineSettings, measure
from humrep_lab.robot.model import RobotModel, m20ia
from humrep_lab.verify.signals import interp_rows
from instruments.fanuc.controller_model import ControllerModelError, ControllerSettings, simulate

Array = NDArray[np.float64]

CONTINUOUS = ("accel_time_s", "gap_s", "min_segment_s")
"""The continuous parameters searched (``gap_s`` = (1 − cnt_overlap_scale) · accel_time_s)."""


@dataclass(frozen=True)
class IdentifySettings:
    """Search bounds and effort of the identification (each default stated once)."""

    accel_time_bounds_s: tuple[float, float] = (0.02, 0.30)
    """τ at ACC100 (s): 2.5–37 ITP periods, beyond any plausible FANUC filter."""
    gap_bounds_s: tuple[float, float] = (0.0, 0.08)
    """Time a CNT100 point adds between consecutive commands (s); capped at τ."""
    min_segment_bounds_s: tuple[float, float] = (0.0, 0.10)
    """Line processing time (s)."""
    lookaheads: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 8, 10, 12)
    """Look-ahead depths tried (motion lines)."""
    shape_weight: float = 10.0
    """Weight of the shape RMS (s at full speed) against the timing RMS (s): a 0.1 ms shape
    residual counts as much as 1 ms of pass-time drift (the shape changes ~10x less per unit
    of τ than the timing does, measured on the four real trials)."""
    grid_accel_time: int = 13
    """Grid points (geometric) over ``accel_time_bounds_s`` (ratio 1.25)."""
    grid_gap: tuple[float, ...] = (-0.004, -0.002, -0.001, 0.0, 0.001, 0.002, 0.004)
    """Gap grid (s) around the excess the run's spacings show (``measure``'s fit): the pass
    times accumulate the gap over every segment, so it needs a fine grid."""
    grid_min_segment: tuple[float, ...] = (0.0, 0.012, 0.024, 0.036, 0.048, 0.072, 0.1)
    starts: int = 3
    """Best grid points the polish starts from (the objective has local minima: a longer
    line time with a shorter look-ahead mimics a CNT gap)."""
    polish_evaluations: int = 50
    """Nelder–Mead evaluations of the local polish (per polish)."""
    profile_points: int = 9
    """Points of each constant's one-dimensional profile over its bounds."""
    profile_tolerance_s: float = 0.5e-3
    """A value is consistent with the runs when its objective is within this (as an RMS, s)
    of the optimum: ``J ≤ J_min + tol²`` — half a millisecond of pass-time drift (pass times
    interpolate an 8 ms stream to ~0.1 ms on the model; a real stream's jitter is larger)."""
    undetermined_line_time: str = "prior"
    """The line time taken when the runs do not determine it: ``"prior"`` — the consistent
    value nearest the planner's; ``"longest"`` — the longest consistent one (cautious: a
    virtual refinement then never relies on segments the controller may not follow)."""
    determined_relative: float = 0.1
    determined_absolute_s: float = 0.002
    """A continuous constant is *determined* when its consistent values span at most
    ``max(determined_relative · estimate, determined_absolute_s)``; a discrete one when at most
    half of its values are consistent."""

    def __post_init__(self) -> None:
        for name in ("accel_time_bounds_s", "gap_bounds_s", "min_segment_bounds_s"):
            lo, hi = getattr(self, name)
            if not (0 <= lo < hi and np.isfinite(hi)):
                raise HumrepError(f"{name}: expected 0 <= low < high, got {(lo, hi)}")
        if self.accel_time_bounds_s[0] <= 0:
            raise HumrepError("accel_time_bounds_s: expected a low bound > 0 s")
        if self.undetermined_line_time not in ("prior", "longest"):
            raise HumrepError(f"undetermined_line_time: 'prior' or 'longest' expected, got "
                              f"{self.undetermined_line_time!r}")
        if not self.lookaheads or min(self.lookaheads) < 1:
            raise HumrepError(f"lookaheads: expected depths >= 1, got {self.lookaheads}")
        if not (self.shape_weight >= 0 and self.grid_accel_time >= 2 and self.profile_points >= 3
                and self.polish_evaluations >= 0 and self.profile_tolerance_s > 0
                and self.determined_relative >= 0 and self.determined_absolute_s >= 0
                and self.starts >= 1):
            raise HumrepError("shape_weight >= 0, grid_accel_time >= 2, profile_points >= 3, "
                              "polish_evaluations >= 0, profile_tolerance_s > 0, "
                              "determined_relative/absolute >= 0 and starts >= 1 expected")


@dataclass(frozen=True)
class Identification:
    """The result: the fitted ``settings`` (the prior's other fields kept), the residual at
    the fit (``timing_rms_s``, ``shape_rms_s``, ``objective``) and at the prior, the
    ``evaluations`` of the model, the clock offset of each run (run clock − model clock, s) and
    per constant the consistent interval and whether it is determined."""

    settings: ControllerSettings
    objective: float
    timing_rms_s: float
    shape_rms_s: float
    prior_objective: float
    evaluations: int
    clock_offsets_s: tuple[float, ...]
    constants: dict

    def as_dict(self) -> dict:
        """JSON-able summary (ms where the name says so)."""
        s = self.settings
        return {"accel_time_ms": round(s.accel_time_s * 1e3, 3),
                "cnt_overlap_scale": round(s.cnt_overlap_scale, 4),
                "gap_ms": round((1 - s.cnt_overlap_scale) * s.accel_time_s * 1e3, 3),
                "min_segment_ms": round(s.min_segment_s * 1e3, 3),
                "lookahead": s.lookahead, "round_time_to_itp": s.round_time_to_itp,
                "timing_rms_ms": round(self.timing_rms_s * 1e3, 4),
                "shape_rms_ms": round(self.shape_rms_s * 1e3, 5),
                "objective": float(f"{self.objective:.4g}"),
                "prior_objective": float(f"{self.prior_objective:.4g}"),
                "evaluations": self.evaluations,
                "clock_offsets_s": [round(o, 5) for o in self.clock_offsets_s],
                "constants": self.constants}


@dataclass(frozen=True, eq=False)
class _Pair:
    """One (program, run) pair with what is measured on the run once: its pass times, which
    were measured, the samples the shape compares (between the first and last measured)."""

    tp: object
    mp: MotionProgram
    run_t: Array
    run_q: Array
    p: Array
    reliable: NDArray[np.bool_]
    sel: NDArray[np.bool_]
    excess_s: float
    """The time the run adds to every segment, as refine's spacing fit reads it."""


class _Objective:
    """The residual of candidate constants over every pair (counts evaluations, caches)."""

    def __init__(self, desired: Desired, pairs: list[_Pair], prior: ControllerSettings,
                 settings: IdentifySettings, model: RobotModel) -> None:
        self.desired, self.pairs, self.prior, self.s, self.model = \
            desired, pairs, prior, settings, model
        self.w = 1.0 / np.asarray(model.limits.velocity, dtype=float)
        self.evaluations = 0
        self.cache: dict[tuple, tuple[float, float, float, tuple[float, ...]]] = {}

    def controller(self, x: dict) -> ControllerSettings:
        tau = float(x["accel_time_s"])
        scale = 1.0 - min(float(x["gap_s"]), tau) / tau
        return dataclasses.replace(self.prior, accel_time_s=tau,
                                   cnt_overlap_scale=float(np.clip(scale, 0.0, 1.0)),
                                   min_segment_s=float(x["min_segment_s"]),
                                   lookahead=int(x["lookahead"]),
                                   round_time_to_itp=bool(x["round_time_to_itp"]))

    def __call__(self, x: dict) -> float:
        return self.detail(x)[0]

    def detail(self, x: dict) -> tuple[float, float, float, tuple[float, ...]]:
        key = (round(float(x["accel_time_s"]), 7), round(float(x["gap_s"]), 7),
               round(float(x["min_segment_s"]), 7), int(x["lookahead"]),
               bool(x["round_time_to_itp"]))
        if key in self.cache:
            return self.cache[key]
        self.evaluations += 1
        s = self.controller(x)
        jt = js = 0.0
        offsets = []
        try:
            for pr in self.pairs:
                sim = simulate(pr.tp, settings=s, model=self.model)
                ms = measure(self.desired, pr.mp, sim.times, sim.q, RefineSettings(),
                             self.model)
                ok = pr.reliable & ms.reliable
                if ok.sum() < 2:
                    raise HumrepError("too few common pass times")
                r = pr.p[ok] - ms.p[ok]
                off = float(np.median(r))
                jt += float(np.mean((r - off) ** 2))
                offsets.append(off)
                t = pr.run_t[pr.sel]
                tw = np.interp(t, pr.p[ok], ms.p[ok])
                qs = interp_rows(sim.times, sim.q, tw)
                js += float(np.mean(np.sum(((qs - pr.run_q[pr.sel]) * self.w) ** 2, axis=1)))
        except (ControllerModelError, HumrepError):
            out = (np.inf, np.inf, np.inf, ())
            self.cache[key] = out
            return out
        n = len(self.pairs)
        jt, js = jt / n, js / n
        out = (jt + self.s.shape_weight ** 2 * js, float(np.sqrt(jt)), float(np.sqrt(js)),
               tuple(offsets))
        self.cache[key] = out
        return out


def _pairs(desired: Desired, runs, model: RobotModel) -> list[_Pair]:
    out = []
    for i, item in enumerate(runs):
        try:
            mp, run_t, run_q = item
        except (TypeError, ValueError):
            raise HumrepError(f"identify: run {i}: expected (MotionProgram, times, joints)") \
                from None
        run_t = np.asarray(run_t, dtype=float)
        run_q = np.asarray(run_q, dtype=float)
        if run_t.ndim != 1 or run_q.shape != (len(run_t), 6) or len(run_t) < 3 \
                or not (np.isfinite(run_t).all() and np.isfinite(run_q).all()) \
                or np.any(np.diff(run_t) <= 0):
            raise HumrepError(f"identify: run {i}: expected increasing finite times (M >= 3,) "
                              f"and finite joints (M, 6) rad, got {run_t.shape} and "
                              f"{run_q.shape}")
        m = measure(desired, mp, run_t, run_q, RefineSettings(), model)
        k = np.flatnonzero(m.reliable)
        sel = (run_t >= m.p[k[0]]) & (run_t <= m.p[k[-1]])
        out.append(_Pair(to_tp(mp)[0], mp, run_t, run_q, m.p, m.reliable.copy(), sel,
                         max(float(m.typical_excess_s), 0.0)))
    if not out:
        raise HumrepError("identify: no runs given")
    return out


def _nelder_mead(f, x: dict, bounds: dict, evaluations: int) -> dict:
    """Polish the continuous constants of ``x`` (nlopt Nelder–Mead on the unit box)."""
    import nlopt

    names = [n for n in CONTINUOUS if bounds[n][1] > bounds[n][0]]
    if evaluations <= 0 or not names:
        return x
    lo = np.array([bounds[n][0] for n in names])
    hi = np.array([bounds[n][1] for n in names])

    def g(u, grad):
        return f({**x, **dict(zip(names, lo + np.clip(u, 0, 1) * (hi - lo), strict=True))})

    u0 = np.clip((np.array([x[n] for n in names]) - lo) / (hi - lo), 0, 1)
    opt = nlopt.opt(nlopt.LN_NELDERMEAD, len(names))
    opt.set_lower_bounds([0.0] * len(names))
    opt.set_upper_bounds([1.0] * len(names))
    opt.set_min_objective(g)
    opt.set_maxeval(evaluations)
    opt.set_xtol_abs(1e-4)
    opt.set_initial_step([0.05] * len(names))
    try:
        u = opt.optimize(u0)
    except (nlopt.RoundoffLimited, ValueError):
        u = u0
    cand = {**x, **dict(zip(names, lo + np.clip(u, 0, 1) * (hi - lo), strict=True))}
    return cand if f(cand) <= f(x) else x


def identify(desired: Desired, runs: Sequence[tuple[MotionProgram, Array, Array]],
             settings: IdentifySettings = IdentifySettings(),
             prior: ControllerSettings | None = None,
             model: RobotModel | None = None,
             start: ControllerSettings | None = None) -> Identification:
    """Fit the controller model's constants to ``runs``: (program, run times (M,) s on the
    controller's clock, run joints (M, 6) URDF rad) of ``sec``-timed programs replaying
    ``desired`` (see the module docstring). ``prior``: the planner's settings (default
    ``ControllerSettings()``): where the search starts, what undetermined constants keep, and
    every field not identified (ITP period, tool frame, limits). ``start``: a previous
    estimate to polish from instead of the grids (cheaper; e.g. after one more run). Raises
    :class:`HumrepError` for malformed runs or runs that do not belong to their programs."""
    model = model or m20ia()
    prior = prior or ControllerSettings()
    s = settings
    pairs = _pairs(desired, runs, model)
    f = _Objective(desired, pairs, prior, s, model)
    bounds = {"accel_time_s": s.accel_time_bounds_s, "gap_s": s.gap_bounds_s,
              "min_segment_s": s.min_segment_bounds_s}
    x0 = _as_x(prior, s)
    prior_objective = f(x0)
    tops = [x0, _as_x(start, s)] if start is not None else _grids(f, x0, s)
    best = min((_nelder_mead(f, x, bounds, s.polish_evaluations) for x in tops), key=f)
    discrete = min(({**best, "lookahead": la, "round_time_to_itp": r}
                    for la in s.lookaheads for r in (False, True)), key=f)
    if f(discrete) < f(best):
        best = _nelder_mead(f, discrete, bounds, s.polish_evaluations)
    constants, best = _profiles(f, best, bounds, x0, s)
    J, jt, js, offsets = f.detail(best)
    return Identification(settings=f.controller(best), objective=J, timing_rms_s=jt,
                          shape_rms_s=js, prior_objective=prior_objective,
                          evaluations=f.evaluations, clock_offsets_s=offsets,
                          constants=constants)


def _as_x(c: ControllerSettings, s: IdentifySettings) -> dict:
    """Search point of controller settings ``c`` (clipped into the bounds)."""
    return {"accel_time_s": float(np.clip(c.accel_time_s, *s.accel_time_bounds_s)),
            "gap_s": float(np.clip((1 - c.cnt_overlap_scale) * c.accel_time_s,
                                   *s.gap_bounds_s)),
            "min_segment_s": float(np.clip(c.min_segment_s, *s.min_segment_bounds_s)),
            "lookahead": int(c.lookahead), "round_time_to_itp": bool(c.round_time_to_itp)}


def _grids(f, x0: dict, s: IdentifySettings) -> list[dict]:
    """Starting points of the polish: the best ``starts`` of a grid over (τ, gap) (the gap
    around the run's measured excess, the other constants at the prior), each then over (line
    time, look-ahead), then rounding."""
    lo, hi = s.accel_time_bounds_s
    g_run = float(np.median([p.excess_s for p in f.pairs]))
    gaps = np.unique(np.clip([g_run + d for d in s.grid_gap], *s.gap_bounds_s))
    grid_a = [{**x0, "accel_time_s": float(t), "gap_s": float(g)}
              for t in np.geomspace(lo, hi, s.grid_accel_time) for g in gaps]
    tops = sorted([x0, *grid_a], key=f)[:s.starts]
    las = sorted({1, 2, 4, 8} & set(s.lookaheads)) or list(s.lookaheads[:1])
    grid_b = [{**x, "min_segment_s": float(m), "lookahead": la} for x in tops
              for m in s.grid_min_segment
              if s.min_segment_bounds_s[0] <= m <= s.min_segment_bounds_s[1] for la in las]
    tops = sorted([*tops, *grid_b], key=f)[:s.starts]
    return [min(({**x, "round_time_to_itp": r} for r in (False, True)), key=f) for x in tops]


_RELATIVE = (0.9, 0.95, 0.98, 0.99, 0.995, 1.005, 1.01, 1.02, 1.05, 1.1)
_ABSOLUTE = (-0.005, -0.002, -0.001, -0.0005, -0.00025, 0.00025, 0.0005, 0.001, 0.002, 0.005)


def _profiles(f, best: dict, bounds: dict, x0: dict, s: IdentifySettings
              ) -> tuple[dict, dict]:
    """Per constant, the values consistent with the runs (objective within the tolerance of
    the optimum, the others held), and the estimate moved to the consistent value nearest the
    prior where a constant is not determined."""
    J0 = f(best)
    tol = J0 + s.profile_tolerance_s ** 2
    out: dict = {}
    moved = dict(best)
    for name in CONTINUOUS:
        lo, hi = bounds[name]
        b = best[name]
        local = b * np.array(_RELATIVE) if name == "accel_time_s" else b + np.array(_ABSOLUTE)
        vals = np.unique(np.clip(np.concatenate([np.linspace(lo, hi, s.profile_points),
                                                 local, [b]]), lo, hi))
        J = np.array([f({**best, name: float(v)}) for v in vals])
        ok = vals[tol >= J]
        span = (float(ok.min()), float(ok.max())) if len(ok) else (b, b)
        determined = (span[1] - span[0]) <= max(s.determined_relative * abs(b),
                                                s.determined_absolute_s)
        if not determined:
            cand = float(np.clip(x0[name], *span))
            if name == "min_segment_s" and s.undetermined_line_time == "longest":
                cand = span[1]
            if f({**moved, name: cand}) <= tol:
                moved[name] = cand
        out[name] = {"consistent_ms": [round(span[0] * 1e3, 3), round(span[1] * 1e3, 3)],
                     "determined": bool(determined)}
    for name, values in (("lookahead", s.lookaheads), ("round_time_to_itp", (False, True))):
        ok = [v for v in values if f({**best, name: v}) <= tol]
        determined = len(ok) <= max(1, len(values) // 2)
        if not determined and x0[name] in ok and f({**moved, name: x0[name]}) <= tol:
            moved[name] = x0[name]
        out[name] = {"consistent": [int(v) if name == "lookahead" else bool(v) for v in ok],
                     "determined": bool(determined)}
    out["fine_settle_s"] = {"determined": False,
                            "note": "delays only the start (clock offset); prior kept"}
    return out, moved


__all__ = ["Identification", "IdentifySettings", "identify"]
