"""Alignment of the achieved trajectory to the desired one: in time (offset and rate) and in space
(yaw about gravity and translation).

**Clocks.** Desired samples are at times ``t`` (desired clock, s); achieved samples at ``tau``
(achieved clock, s). The model is

    tau = offset_s + rate * t,

so an achieved copy delayed by 37 ms has ``offset_s = +0.037``, and a robot running 1.5 % slow
(the reference's "velocity multiplier" ``t_ndi = slope t_mocap + offset``) has ``rate = 1.015``.

**Temporal alignment** (:func:`align_time`) maximises the *normalised cross-correlation* of the
desired and achieved multichannel signals (paper §2.7: positions and rotation vectors
together). Each channel is mean-removed over the compared frames (the reference's ``'coeff'``
was not, §14.2.11), channel groups (e.g. positions, rotation vectors) are scaled by the
desired group's RMS so that they weigh equally whatever their units, and the correlation of the
stacked signals is ``sum_c cov_c / sqrt(sum_c var_d,c * sum_c var_a,c)``.

1. *Coarse*: both signals on a uniform grid of ``coarse_dt`` (<= 20 ms); for every rate of a grid
   over ``1 +- max_rate_error`` (step ``min(0.5 %, 0.02 s / duration)``, so the rate error never
   shifts the trial ends by more than a grid sample) the correlation at every integer lag is
   computed at once by FFT, with exact per-lag overlap sums (partial overlaps are allowed down to
   ``min_overlap`` of the desired frames). The best (rate, lag) is refined by parabolic
   interpolation in lag and rate. The rate grid must get finer as the trial gets longer (its
   step is ``0.02 s / duration``), so searching it over the whole trial costs O(N^2 log N):
   for trials longer than ``2 * COARSE_SPAN_S`` the grid search runs on a window of
   ``COARSE_SPAN_S`` about the desired trial's middle (which every overlap of at least half the
   trial contains, so ``min_overlap >= 0.5`` is required), then the window is doubled until it
   covers the trial, each time searching only a few rates and offsets around the previous
   estimate at the resolution the longer window allows (:func:`_grow`): O(N) in all.
2. *Fine*: Nelder-Mead over (offset, rate) of the correlation at the desired samples, the
   achieved signals evaluated at ``tau`` by a cubic spline; the compared frames are fixed
   (those well inside the achieved record) so the objective is smooth.

Without ``estimate_rate`` the rate is held at 1 (the reference's assumption) and only the offset
is searched. On clean signals the offset is recovered to far below a millisecond and the rate
to ~1e-5 (tests/verify/test_align.py).

**Spatial alignment** (:func:`fit_yaw_translation`): the rigid transform ``G = [Rz(yaw), t]``
about the gravity axis (both frames z-up) minimising, over corresponding frames,
``sum |Rz p_a + t - p_d|^2 + L^2 ||Rz R_a - R_d||_F^2`` (orientations as three body-axis points
at distance L, default the humerus length). It has a closed form: with centred positions,
``yaw = atan2(b, a)`` where ``a = sum(x_d x_a + y_d y_a) + L^2 sum(M00 + M11)``,
``b = sum(y_d x_a - x_d y_a) + L^2 sum(M01 - M10)``, ``M = R_a R_d^T``, and
``t = mean(p_d) - Rz mean(p_a)``. This replaces the reference's yaw from one frame (the first,
or the last for jogging, §11.1.7), which no translation and a single noisy frame determined.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sp_fft
from scipy import optimize
from scipy.interpolate import CubicSpline

from humrep_lab.geometry import make_pose, rot_z
from humrep_lab.verify.signals import VerificationError, interp_rows

Array = NDArray[np.float64]

COARSE_DT_MAX = 0.02   # s, coarse grid spacing at most (50 Hz)
COARSE_SPAN_S = 10.0   # s, window of the full rate-grid search on long trials
MIN_VARIANCE = 1e-24


@dataclass(frozen=True)
class TimeAlignment:
    """``tau = offset_s + rate * t`` (achieved clock from desired clock) and the normalised
    cross-correlation reached (-1..1)."""

    offset_s: float
    rate: float
    correlation: float

    def achieved_time(self, t: ArrayLike) -> Array:
        """Achieved-clock times (s) of desired-clock times ``t`` (s)."""
        return self.offset_s + self.rate * np.asarray(t, dtype=float)


@dataclass(frozen=True)
class FrameAlignment:
    """``G = T_lab_achievedframe`` = [Rz(yaw_rad), translation_m] and the fit's residuals."""

    yaw_rad: float
    translation_m: Array
    rms_position_m: float
    rms_rotation_rad: float

    @property
    def T(self) -> Array:
        """The transform (4, 4) taking achieved-frame poses into the lab: ``G @ T_a``."""
        return make_pose(rot_z(self.yaw_rad), self.translation_m)


# -- spatial ------------------------------------------------------------------------------------
def fit_yaw_translation(T_d: ArrayLike, T_a: ArrayLike, length_scale: float = 0.3
                        ) -> FrameAlignment:
    """The yaw-about-z + translation ``G`` that best maps corresponding achieved poses T_a
    (N, 4, 4, in a z-up frame) onto desired poses T_d (N, 4, 4, lab); closed form of the module
    docstring, orientation weighted by ``length_scale`` (m)."""
    T_d = np.asarray(T_d, dtype=float)
    T_a = np.asarray(T_a, dtype=float)
    if T_d.shape != T_a.shape or T_d.ndim != 3 or len(T_d) < 1:
        raise VerificationError(f"frame fit: expected two (N, 4, 4) stacks, got {T_d.shape} "
                                f"and {T_a.shape}")
    pd_, pa = T_d[:, :3, 3], T_a[:, :3, 3]
    cd, ca = pd_.mean(0), pa.mean(0)
    xd, xa = pd_ - cd, pa - ca
    M = T_a[:, :3, :3] @ np.swapaxes(T_d[:, :3, :3], 1, 2)
    L2 = float(length_scale) ** 2
    a = np.sum(xd[:, 0] * xa[:, 0] + xd[:, 1] * xa[:, 1]) + L2 * np.sum(M[:, 0, 0] + M[:, 1, 1])
    b = np.sum(xd[:, 1] * xa[:, 0] - xd[:, 0] * xa[:, 1]) + L2 * np.sum(M[:, 0, 1] - M[:, 1, 0])
    yaw = float(np.arctan2(b, a))
    Rz = rot_z(yaw)
    t = cd - Rz @ ca
    res_p = pd_ - (pa @ Rz.T + t)
    R_err = np.einsum("ij,njk->nik", Rz, T_a[:, :3, :3]) @ np.swapaxes(T_d[:, :3, :3], 1, 2)
    ang = np.arccos(np.clip(0.5 * (np.einsum("nii->n", R_err) - 1.0), -1.0, 1.0))
    return FrameAlignment(yaw_rad=yaw, translation_m=t,
                          rms_position_m=float(np.sqrt(np.mean(np.sum(res_p**2, 1)))),
                          rms_rotation_rad=float(np.sqrt(np.mean(ang**2))))


# -- temporal -----------------------------------------------------------------------------------
def _group_scales(d: Array, groups: Sequence[Sequence[int]]) -> Array:
    """Per-channel scale 1 / RMS of the desired group (mean-removed), so groups weigh equally."""
    scale = np.zeros(d.shape[1])
    dc = d - d.mean(0)
    for g in groups:
        g = list(g)
        rms = float(np.sqrt(np.mean(np.sum(dc[:, g] ** 2, axis=1))))
        scale[g] = 1.0 / rms if rms > 1e-15 else 0.0
    if not np.any(scale > 0):
        raise VerificationError("the desired signals do not vary; nothing to align on")
    return scale


class _Record:
    """A long signal ``a`` (Na, C) prepared once for correlating many short signals against it
    at every lag: its running sums (for the per-lag means and variances) and its spectrum."""

    def __init__(self, a: Array, max_short: int) -> None:
        self.a = a
        self.na = len(a)
        self.nfft = sp_fft.next_fast_len(max_short + self.na - 1, real=True)
        self.spec = sp_fft.rfft(a, self.nfft, axis=0)
        self.c1 = _running(a)
        self.c2 = _running(a * a)

    def xcorr(self, d: Array, min_count: int) -> tuple[Array, Array]:
        """Normalised (Pearson, channels stacked) correlation of d (Nd, C), Nd <= max_short,
        with the record at every integer lag l = -(Nd-1)..Na-1 (d_j paired with a_{j+l});
        returns (lags, rho), rho = -inf where the overlap is shorter than ``min_count``."""
        nd, na = len(d), self.na
        lags = np.arange(-(nd - 1), na)
        # overlap of lag l: d_j with j in [j0, j1), a_i with i = j + l in [j0 + l, j1 + l)
        j0 = np.maximum(0, -lags)
        j1 = np.minimum(nd, na - lags)
        n = (j1 - j0).astype(float)
        cd1, cd2 = _running(d), _running(d * d)
        sd, sdd = cd1[j1] - cd1[j0], cd2[j1] - cd2[j0]
        sa, saa = self.c1[j1 + lags] - self.c1[j0 + lags], self.c2[j1 + lags] - self.c2[j0 + lags]
        # cross sums sum_c sum_j d_jc a_(j+l)c at all lags: one FFT correlation, the channels
        # summed in the frequency domain (one inverse transform)
        spec = (self.spec * sp_fft.rfft(d[::-1], self.nfft, axis=0)).sum(1)
        sad = sp_fft.irfft(spec, self.nfft)[: nd + na - 1]
        with np.errstate(invalid="ignore", divide="ignore"):
            nn = np.maximum(n, 1.0)[:, None]
            cov = sad - (sa * sd / nn).sum(1)
            vd = (sdd - sd * sd / nn).sum(1)
            va = (saa - sa * sa / nn).sum(1)
            rho = cov / np.sqrt(np.maximum(vd * va, MIN_VARIANCE))
        rho = np.where((n >= min_count - 0.5) & (vd > 1e-12) & (va > 1e-12), rho, -np.inf)
        return lags, rho


def _running(x: Array) -> Array:
    """Running sums with a leading zero row: rows lo..hi-1 of ``x`` sum to ``c[hi] - c[lo]``."""
    c = np.zeros((len(x) + 1, x.shape[1]))
    np.cumsum(x, axis=0, out=c[1:])
    return c


def _xcorr_all_lags(d: Array, a: Array, min_count: int) -> tuple[Array, Array]:
    """:meth:`_Record.xcorr` of d (Nd, C) against a (Na, C), for one pair."""
    return _Record(a, len(d)).xcorr(d, min_count)


def _parabola(ym: float, y0: float, yp: float) -> float:
    """Vertex offset (-0.5..0.5) of the parabola through (-1, ym), (0, y0), (1, yp)."""
    den = ym - 2.0 * y0 + yp
    if not np.isfinite(den) or den >= 0:
        return 0.0
    return float(np.clip(0.5 * (ym - yp) / den, -0.5, 0.5))


def _pearson(d: Array, a: Array) -> float:
    dc = d - d.mean(0)
    ac = a - a.mean(0)
    den = np.sqrt(np.sum(dc * dc) * np.sum(ac * ac))
    return float(np.sum(dc * ac) / den) if den > 0 else -1.0


def _grid_search(grid_d: Array, dc: Array, t_a: Array, a: Array, rates: Array, dt_c: float,
                 min_count: int) -> tuple[Array, Array]:
    """For every rate: the best correlation over all integer lags of the coarse grid (FFT) and
    its offset (parabolic in lag). Returns (best_rho, best_off) per rate."""
    dur_a = float(t_a[-1] - t_a[0])
    best_rho = np.full(len(rates), -np.inf)
    best_off = np.zeros(len(rates))
    for i, r in enumerate(rates):
        # achieved on a grid whose spacing is r * dt_c on its clock = dt_c on the desired clock
        grid_a = t_a[0] + np.arange(int(np.floor(dur_a / (r * dt_c))) + 1) * (r * dt_c)
        if len(grid_a) < 3:
            continue
        ac = interp_rows(t_a, a, grid_a)
        lags, rho = _xcorr_all_lags(dc, ac, min_count)
        j = int(np.argmax(rho))
        if not np.isfinite(rho[j]):
            continue
        frac = 0.0
        if 0 < j < len(rho) - 1:
            frac = _parabola(rho[j - 1], rho[j], rho[j + 1])
        best_rho[i] = rho[j]
        best_off[i] = t_a[0] + (lags[j] + frac) * r * dt_c - r * grid_d[0]
    return best_rho, best_off


def _window_search(t_d: Array, d: Array, t0: float, span: float, t_a: Array, a: Array,
                   rates: Array, dt_c: float, min_overlap: float) -> tuple[Array, Array]:
    """:func:`_grid_search` for a desired window ``[t0, t0 + span]`` s much shorter than the
    achieved record: the record is put on its grid (spacing ``dt_c`` on its clock) and prepared
    once, and for each rate the window is resampled instead (spacing ``dt_c / r``)."""
    grid_a = t_a[0] + np.arange(int(np.floor((t_a[-1] - t_a[0]) / dt_c)) + 1) * dt_c
    n_max = int(np.floor(span * float(rates.max()) / dt_c)) + 1
    record = _Record(interp_rows(t_a, a, grid_a), n_max)
    best_rho = np.full(len(rates), -np.inf)
    best_off = np.zeros(len(rates))
    for i, r in enumerate(rates):
        tw = t0 + np.arange(int(np.floor(span * r / dt_c)) + 1) * (dt_c / r)
        lags, rho = record.xcorr(interp_rows(t_d, d, tw),
                                 max(3, int(np.ceil(min_overlap * len(tw)))))
        j = int(np.argmax(rho))
        if not np.isfinite(rho[j]):
            continue
        frac = _parabola(rho[j - 1], rho[j], rho[j + 1]) if 0 < j < len(rho) - 1 else 0.0
        best_rho[i] = rho[j]
        # d(t0 + k dt_c / r) pairs with a(grid_a[k + lag]): tau = grid_a[0] + lag dt_c + r (t - t0)
        best_off[i] = grid_a[0] + (lags[j] + frac) * dt_c - r * t0
    return best_rho, best_off


def _refine_rate(rates: Array, best_rho: Array, best_off: Array, step: float, mid: float
                 ) -> tuple[float, float] | None:
    """(offset, rate) at the best rate, parabolic in rate about the window middle ``mid``."""
    i = int(np.argmax(best_rho))
    if not np.isfinite(best_rho[i]):
        return None
    rate0, off0 = float(rates[i]), float(best_off[i])
    if 0 < i < len(rates) - 1 and np.all(np.isfinite(best_rho[i - 1:i + 2])):
        frac = _parabola(best_rho[i - 1], best_rho[i], best_rho[i + 1])
        rate0 += frac * step
        off0 -= frac * step * mid      # keep the window's middle where it was
    return off0, rate0


def _grow(grid_d: Array, dc: Array, t_a: Array, a: Array, off: float, rate: float,
          span: float, step: float, dt_c: float, min_overlap: float) -> tuple[float, float, float]:
    """Refine (offset, rate) from a window of ``span`` s about the desired middle to the whole
    trial, doubling the window: each doubling searches 9 rates (the previous uncertainty
    ``+- 2 step`` at the new resolution ``dt_c / span``) x 9 middle offsets (``+- 2 dt_c``),
    then interpolates the best parabolically. Returns (offset, rate, final rate step)."""
    mid = 0.5 * (grid_d[0] + grid_d[-1])
    total = float(grid_d[-1] - grid_d[0])
    n_side = 4
    while span < total:
        span = min(2.0 * span, total)
        sel = np.abs(grid_d - mid) <= 0.5 * span + 1e-9
        tw, dw = grid_d[sel] - mid, dc[sel]
        need = max(3, int(np.ceil(min_overlap * len(tw))))
        new_step = min(step, dt_c / span)
        r_grid = rate + (2.0 * step / n_side) * np.arange(-n_side, n_side + 1)
        m_grid = off + rate * mid + (2.0 * dt_c / n_side) * np.arange(-n_side, n_side + 1)
        rho = np.full((len(r_grid), len(m_grid)), -np.inf)
        for i, r in enumerate(r_grid):
            for j, m in enumerate(m_grid):
                tau = m + r * tw
                inside = (tau >= t_a[0]) & (tau <= t_a[-1])
                if inside.sum() >= need:
                    rho[i, j] = _pearson(dw[inside], interp_rows(t_a, a, tau[inside]))
        i, j = np.unravel_index(int(np.argmax(rho)), rho.shape)
        if not np.isfinite(rho[i, j]):
            break
        r_best, m_best = float(r_grid[i]), float(m_grid[j])
        if 0 < i < len(r_grid) - 1 and np.isfinite(rho[i - 1:i + 2, j]).all():
            r_best += _parabola(*rho[i - 1:i + 2, j]) * (r_grid[1] - r_grid[0])
        if 0 < j < len(m_grid) - 1 and np.isfinite(rho[i, j - 1:j + 2]).all():
            m_best += _parabola(*rho[i, j - 1:j + 2]) * (m_grid[1] - m_grid[0])
        rate, off, step = r_best, m_best - r_best * mid, new_step
    return off, rate, step


def align_time(t_d: ArrayLike, d: ArrayLike, t_a: ArrayLike, a: ArrayLike, *,
               groups: Sequence[Sequence[int]] | None = None, estimate_rate: bool = True,
               max_rate_error: float = 0.10, min_overlap: float = 0.5) -> TimeAlignment:
    """Offset and rate (``tau = offset + rate t``) maximising the normalised cross-correlation
    of desired signals d (Nd, C) at t_d (Nd,) s and achieved signals a (Na, C) at t_a (Na,) s
    (see the module docstring). ``groups`` lists channel indices weighted as one group (default:
    every channel its own group); ``min_overlap`` is the smallest fraction of the desired span
    that must overlap the achieved record."""
    t_d = np.asarray(t_d, dtype=float)
    t_a = np.asarray(t_a, dtype=float)
    d = np.asarray(d, dtype=float)
    a = np.asarray(a, dtype=float)
    if d.ndim == 1:
        d = d[:, None]
    if a.ndim == 1:
        a = a[:, None]
    if len(t_d) < 3 or len(t_a) < 3:
        raise VerificationError(f"alignment needs at least 3 frames each, got {len(t_d)} "
                                f"desired and {len(t_a)} achieved")
    if d.shape != (len(t_d), a.shape[1]) or a.shape[0] != len(t_a):
        raise VerificationError(f"alignment: signal shapes {d.shape}, {a.shape} do not match "
                                f"times ({len(t_d)},), ({len(t_a)},)")
    if not (np.isfinite(d).all() and np.isfinite(a).all()):
        raise VerificationError("alignment: the signals contain NaN/inf")
    if not 0 <= max_rate_error < 0.5:
        raise VerificationError(f"max_rate_error {max_rate_error!r}: expected 0 <= value < 0.5")
    groups = [[c] for c in range(d.shape[1])] if groups is None else groups
    scale = _group_scales(d, groups)
    d = d * scale
    a = a * scale

    dur_d = float(t_d[-1] - t_d[0])
    dt_d = float(np.median(np.diff(t_d)))
    dt_a = float(np.median(np.diff(t_a)))
    dt_c = min(COARSE_DT_MAX, max(dt_d, dt_a))
    grid_d = t_d[0] + np.arange(int(np.floor(dur_d / dt_c)) + 1) * dt_c
    dc = interp_rows(t_d, d, grid_d)
    min_count = max(3, int(np.ceil(min_overlap * len(grid_d))))
    if estimate_rate and max_rate_error > 0:
        step = min(0.005, 0.02 / max(dur_d, 1e-9))
        k = int(np.ceil(max_rate_error / step))
        rates = 1.0 + step * np.arange(-k, k + 1)
    else:
        step, rates = 0.0, np.array([1.0])

    windowed = len(rates) > 1 and min_overlap >= 0.5 and dur_d > 2.0 * COARSE_SPAN_S
    if windowed:        # long trial: the grid search on a window, then grow it (linear time)
        mid = 0.5 * (t_d[0] + t_d[-1])
        span = COARSE_SPAN_S
        step = min(0.005, 0.02 / span)
        k = int(np.ceil(max_rate_error / step))
        rates = 1.0 + step * np.arange(-k, k + 1)
        best_rho, best_off = _window_search(t_d, d, mid - 0.5 * span, span, t_a, a, rates,
                                            dt_c, min_overlap)
    else:
        best_rho, best_off = _grid_search(grid_d, dc, t_a, a, rates, dt_c, min_count)
        mid = 0.5 * (t_d[0] + t_d[-1])
    found = _refine_rate(rates, best_rho, best_off, step, mid)
    if found is None:
        raise VerificationError(
            "no temporal alignment found: the achieved record overlaps less than "
            f"{min_overlap:.0%} of the desired trial at every offset, or a signal is constant")
    off0, rate0 = found
    if windowed:
        off0, rate0, step = _grow(grid_d, dc, t_a, a, off0, rate0, span, step, dt_c,
                                  min_overlap)

    # -- fine: Nelder-Mead on (offset, rate) at the desired samples -------------------------
    spline = CubicSpline(t_a, a, axis=0)
    margin = 2 * dt_c + abs(step) * dur_d + 2 * dt_a
    tau0 = off0 + rate0 * t_d
    keep = (tau0 >= t_a[0] + margin) & (tau0 <= t_a[-1] - margin)
    if keep.sum() < max(3, int(min_overlap * len(t_d) * 0.5)):
        keep = (tau0 >= t_a[0]) & (tau0 <= t_a[-1])
    td_k, d_k = t_d[keep], d[keep]
    if len(td_k) < 3:
        raise VerificationError("temporal alignment: fewer than 3 desired frames overlap the "
                                "achieved record")
    t_mid = float(np.mean(td_k))   # parameterise about the middle: offset and rate decouple

    def neg(x: Array) -> float:
        r = rate0 + x[1] * max(step, 1e-3)
        tau = off0 + rate0 * t_mid + x[0] * dt_c + r * (td_k - t_mid)
        return -_pearson(d_k, spline(np.clip(tau, t_a[0], t_a[-1])))

    if len(rates) > 1:
        res = optimize.minimize(neg, np.zeros(2), method="Nelder-Mead",
                                options={"xatol": 1e-7, "fatol": 1e-15, "maxiter": 600,
                                         "initial_simplex": [[0, 0], [0.5, 0], [0, 0.5]]})
        x = res.x
    else:
        r1 = optimize.minimize_scalar(lambda s: neg(np.array([s, 0.0])), bounds=(-1.0, 1.0),
                                      method="bounded", options={"xatol": 1e-7})
        x = np.array([r1.x, 0.0])
    rate = rate0 + x[1] * max(step, 1e-3) if len(rates) > 1 else 1.0
    tau_mid = off0 + rate0 * t_mid + x[0] * dt_c
    offset = tau_mid - rate * t_mid
    return TimeAlignment(offset_s=float(offset), rate=float(rate), correlation=float(-neg(x)))
