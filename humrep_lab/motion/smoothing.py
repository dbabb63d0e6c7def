"""Smoothing of humerus trajectories: Gaussian (the reference) and zero-phase Butterworth.

Both filters act on the pose *relative to the first frame*, ``D_i = inv(F_0) @ F_i`` (motion in
the first frame's body axes, seed_pipeline.md §3), split into its translation (m) and rotation
vector (rad). Each of these 6 signals is filtered independently, then the poses are recomposed
as ``F_0 @ [exp(w_i), t_i]``. Relative to the first frame the rotation vectors stay small for
most trials; where a rotation passes beyond π from the start pose the rotation vectors are
*unwrapped* (continued past π along a continuous axis, see :func:`continuous_rotvecs`) so the
filter never sees the ±π jump, and ``exp`` of a vector longer than π is still a rotation.

NaN policy: smoothing refuses a trajectory with NaN (or inf) humerus frames, naming the frames,
because a filter would spread the gap over the neighbouring window. Gap-fill or window such
frames out first. A thorax whose translation column is entirely NaN (orientation-only sources)
is smoothed in rotation and keeps NaN translation; any other non-finite thorax frame is refused.

Fixes of §14.2: no NaN from a zero rotation vector (``exp_so3`` has a series branch at 0), the
kernel honours the requested window (even windows as Matlab: centred on the current and previous
sample), and sampling must be uniform (checked, not assumed).
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import exp_so3, inv, log_so3, make_pose
from humrep_lab.motion.activities import PadMode
from humrep_lab.motion.trajectory import Trajectory

Array = NDArray[np.float64]

_UNIFORM_RTOL = 1e-3   # max |dt_i - median dt| / median dt accepted as uniform sampling


# -- kernels and 1-D filters on (N, ...) arrays -------------------------------------------------
def gaussian_kernel(window: int) -> Array:
    """Normalised Gaussian weights (window,), σ = window/5 samples (Matlab ``smoothdata``).

    Sample offsets are ``arange(window) - window // 2``: symmetric for odd windows; for even
    windows centred on the current and previous sample, as Matlab does.
    """
    if int(window) != window or window < 1:
        raise InputFormatError(f"{window!r}", field="gauss_window", expected="an integer >= 1")
    window = int(window)
    k = np.arange(window) - window // 2
    sigma = window / 5.0
    g = np.exp(-0.5 * (k / sigma) ** 2)
    return g / g.sum()


def gaussian_filter(x: ArrayLike, window: int) -> Array:
    """Gaussian moving average of ``x`` (N, ...) along axis 0 (Matlab ``smoothdata gaussian``).

    At the ends the window shrinks to the available samples and the weights are re-normalised.
    """
    x = np.asarray(x, dtype=float)
    g = gaussian_kernel(window)
    n = x.shape[0]
    if n == 0:
        return x.copy()
    left = len(g) // 2
    right = len(g) - 1 - left
    pad = [(left, right)] + [(0, 0)] * (x.ndim - 1)
    xp = np.pad(x, pad)
    mask = np.pad(np.ones(n), (left, right))
    # sliding windows over axis 0: (N, ..., w); weight w at offset k - left
    win = np.lib.stride_tricks.sliding_window_view(xp, len(g), axis=0)
    num = win @ g
    den = np.lib.stride_tricks.sliding_window_view(mask, len(g)) @ g
    return num / den.reshape((n,) + (1,) * (x.ndim - 1))


def butterworth_sos(fs: float, cutoff_hz: float, order: int) -> Array:
    """Second-order sections of a digital low-pass Butterworth filter (scipy ``butter``),
    designed once per (fs, cut-off, order) (the refinement filters thousands of short windows
    with one design) and copied out."""
    if not (0 < cutoff_hz < 0.5 * fs):
        raise InputFormatError(f"cut-off {cutoff_hz:g} Hz", field="cutoff_hz",
                               expected=f"0 < cut-off < Nyquist {0.5 * fs:g} Hz")
    if int(order) != order or order < 1:
        raise InputFormatError(f"{order!r}", field="order", expected="an integer >= 1")
    return _butter(float(fs), float(cutoff_hz), int(order)).copy()


@functools.lru_cache(maxsize=64)
def _butter(fs: float, cutoff_hz: float, order: int) -> Array:
    return signal.butter(order, cutoff_hz, btype="low", fs=fs, output="sos")


def butterworth_filter(x: ArrayLike, fs: float, cutoff_hz: float, order: int = 4) -> Array:
    """Zero-phase low-pass of ``x`` (N, ...) along axis 0: ``sosfiltfilt`` of a Butterworth of
    ``order`` at ``cutoff_hz`` (Hz, sampling ``fs`` Hz), so the magnitude response is squared
    (effective order 2·order, gain 1/2 at the cut-off) and the phase is zero.

    Ends are padded by odd reflection (scipy's default); too short a signal raises
    :class:`InputFormatError`.
    """
    x = np.asarray(x, dtype=float)
    sos = butterworth_sos(fs, cutoff_hz, order)
    padlen = 3 * (2 * len(sos) + 1)
    if x.shape[0] <= padlen:
        raise InputFormatError(
            f"{x.shape[0]} frames are too few for an order-{order} zero-phase filter",
            field="frames", expected=f"more than {padlen}")
    return signal.sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=padlen)


# -- pose stacks <-> 6-vector signals -------------------------------------------------------
def continuous_rotvecs(R: ArrayLike) -> Array:
    """Rotation vectors (N, 3) of rotations (N, 3, 3), continuous along the sequence.

    ``log_so3`` returns angles in [0, π]; when a rotation crosses π its axis flips and the
    vector jumps from about ``π a`` to ``-π a`` (and at 2π the axis flips through 0). Here the
    axis sign is carried across every reversal between consecutive frames and the signed angle
    is unwrapped, so the vectors grow past π (``exp_so3`` maps them to the same rotations).
    Sign choices where the angle is near 0 do not change the vectors.
    Vectorized: cumulative sign parity, then ``np.unwrap``.
    """
    w = log_so3(R)
    if len(w) < 2:
        return w
    theta = np.linalg.norm(w, axis=1)
    defined = theta > 1e-12
    if not defined.any():
        return w
    axis = np.divide(w, theta[:, None], out=np.zeros_like(w), where=defined[:, None])
    # where the axis is undefined (the identity) it continues the previous one (the first
    # defined one at the start), so an unwrapped 2πk passing through the identity survives
    last = np.maximum.accumulate(np.where(defined, np.arange(len(w)), -1))
    last = np.where(last < 0, int(np.argmax(defined)), last)
    axis = axis[last]
    flip = np.einsum("ni,ni->n", axis[1:], axis[:-1]) < 0
    sign = np.concatenate([[1.0], np.where(np.cumsum(flip) % 2 == 1, -1.0, 1.0)])
    psi = np.unwrap(sign * theta, period=2 * np.pi)
    return (psi * sign)[:, None] * axis


def uniform_period(traj: Trajectory, what: str) -> float:
    """The sample period (s) of a uniformly sampled ``traj``; raises :class:`InputFormatError`
    naming ``what`` needed it when the intervals vary by more than 0.1 %."""
    if len(traj) < 2:
        raise InputFormatError(f"{what} needs at least 2 frames, got {len(traj)}",
                               field="frames")
    d = np.diff(traj.times)
    dt = float(np.median(d))
    worst = float(np.max(np.abs(d - dt)))
    if worst > _UNIFORM_RTOL * dt:
        raise InputFormatError(
            f"{what} needs uniform sampling; frame intervals vary by {worst * 1e3:.3g} ms "
            f"around {dt * 1e3:.4g} ms (resample first, e.g. `humrep motion convert --rate`)",
            path=traj.source or None, field="times")
    return dt


def _nonfinite_frames(T: Array) -> NDArray[np.intp]:
    return np.flatnonzero(~np.isfinite(T).all(axis=(1, 2)))


def _describe_frames(idx: NDArray[np.intp], n: int) -> str:
    shown = ", ".join(str(int(i)) for i in idx[:5]) + (", ..." if len(idx) > 5 else "")
    return f"{len(idx)} of {n} frames are NaN/inf (frames {shown})"


def _check_finite(traj: Trajectory, what: str) -> None:
    bad = _nonfinite_frames(traj.T_lab_humerus)
    if len(bad):
        raise InputFormatError(
            f"{what}: {_describe_frames(bad, len(traj))}; gap-fill them or window them out",
            path=traj.source or None, field="T_lab_humerus")
    if traj.T_lab_thorax is not None:
        Th = traj.T_lab_thorax
        p = Th[:, :3, 3]
        rot_ok = np.isfinite(Th[:, :3, :3]).all(axis=(1, 2))
        trans_ok = np.isfinite(p).all() or np.isnan(p).all()
        if not rot_ok.all() or not trans_ok:
            bad = np.flatnonzero(~(rot_ok & np.isfinite(p).all(axis=1))) if not trans_ok \
                else np.flatnonzero(~rot_ok)
            raise InputFormatError(
                f"{what}: thorax {_describe_frames(bad, len(traj))}; gap-fill them or window "
                "them out", path=traj.source or None, field="T_lab_thorax")


def _to_signals(T: Array, reference: Array | None = None) -> tuple[Array, Array]:
    """Reference pose T0 (4, 4) (``reference``, else the first pose) and the 6-vector signals
    [t, w] (N, 6) of ``inv(T0) @ T_i``.

    NaN translations (orientation-only thorax) stay NaN and do not disturb the rotation.
    """
    T0 = (T[0] if reference is None else np.asarray(reference, dtype=float)).copy()
    nan_p = np.isnan(T0[:3, 3]).any()
    if nan_p:
        T0[:3, 3] = 0.0
    D = inv(T0) @ T
    X = np.concatenate([D[:, :3, 3], continuous_rotvecs(D[:, :3, :3])], axis=1)
    if nan_p:
        T0[:3, 3] = np.nan
    return T0, X


def _from_signals(T0: Array, X: Array) -> Array:
    nan_p = np.isnan(T0[:3, 3]).any()
    base = T0.copy()
    if nan_p:
        base[:3, 3] = 0.0
    T = base @ make_pose(exp_so3(X[:, 3:]), np.nan_to_num(X[:, :3]))
    if nan_p:
        T[:, :3, 3] = np.nan
    return T


def _pad(X: Array, n_pad: int, mode: PadMode) -> Array:
    if n_pad == 0:
        return X
    if mode == "hold":
        # the reference: identity (frame 0 relative to itself) before, the last pose after
        return np.concatenate([np.repeat(X[:1], n_pad, 0), X, np.repeat(X[-1:], n_pad, 0)])
    if len(X) <= n_pad:
        raise InputFormatError(f"{len(X)} frames are too few for odd padding of {n_pad}",
                               field="frames", expected=f"more than {n_pad}")
    head = 2.0 * X[0] - X[n_pad:0:-1]
    tail = 2.0 * X[-1] - X[-2:-2 - n_pad:-1]
    return np.concatenate([head, X, tail])


def _extended_times(times: Array, dt: float, n_ext: int) -> Array:
    if n_ext == 0:
        return times.copy()
    k = np.arange(1, n_ext + 1)
    return np.concatenate([times[0] - dt * k[::-1], times, times[-1] + dt * k])


# -- trajectory filters -----------------------------------------------------------------------
def smooth_gaussian(
    traj: Trajectory,
    window: int = 15,
    pad_length: int = 10,
    pad_removal: int = 7,
    pad_mode: PadMode = "hold",
) -> Trajectory:
    """Gaussian smoothing of the humerus (and thorax) poses relative to the first frame.

    ``window`` samples (σ = window/5) as Matlab ``smoothdata``. ``pad_mode="hold"`` is the
    reference (§3): ``pad_length`` stationary frames are added at each end, the padded signal is
    smoothed and ``pad_removal`` frames are dropped from each end, so the result has
    ``N + 2 (pad_length - pad_removal)`` frames (N + 6 with 10/7) that come to rest beyond the
    data; their times extend the clock by one period each. ``pad_mode="odd"`` pads by odd
    reflection (constant, linear and end velocity preserved) and returns the N original frames.
    Original frames keep their times exactly. Defaults mirror :class:`ActivitySettings`.
    """
    if pad_removal > pad_length or pad_length < 0 or pad_removal < 0:
        raise InputFormatError(f"pad_length {pad_length}, pad_removal {pad_removal}",
                               field="pad_removal", expected="0 <= pad_removal <= pad_length")
    if pad_mode not in ("hold", "odd"):
        raise InputFormatError(f"{pad_mode!r}", field="pad_mode", expected="'hold' or 'odd'")
    dt = uniform_period(traj, "Gaussian smoothing")
    _check_finite(traj, "Gaussian smoothing")
    n = len(traj)
    cut = pad_length if pad_mode == "odd" else pad_removal
    n_ext = pad_length - cut

    def run(T: Array) -> Array:
        T0, X = _to_signals(T)
        Y = gaussian_filter(_pad(X, pad_length, pad_mode), window)
        return _from_signals(T0, Y[cut:len(Y) - cut])

    humerus = run(traj.T_lab_humerus)
    thorax = None if traj.T_lab_thorax is None else run(traj.T_lab_thorax)
    assert len(humerus) == n + 2 * n_ext
    return traj.replace(times=_extended_times(traj.times, dt, n_ext), T_lab_humerus=humerus,
                        T_lab_thorax=thorax)


def smooth_butterworth(traj: Trajectory, cutoff_hz: float, order: int = 4) -> Trajectory:
    """Zero-phase Butterworth low-pass (``cutoff_hz`` Hz, ``order`` before doubling by
    forward-backward filtering) of the humerus (and thorax) poses relative to the first frame.

    Same N frames and times. See :func:`butterworth_filter` for the response.
    """
    dt = uniform_period(traj, "Butterworth filtering")
    _check_finite(traj, "Butterworth filtering")

    def run(T: Array) -> Array:
        return butterworth_poses(T, 1.0 / dt, cutoff_hz, order)

    thorax = None if traj.T_lab_thorax is None else run(traj.T_lab_thorax)
    return traj.replace(T_lab_humerus=run(traj.T_lab_humerus), T_lab_thorax=thorax)


def butterworth_poses(T: ArrayLike, fs: float, cutoff_hz: float, order: int = 4,
                      reference: ArrayLike | None = None) -> Array:
    """:func:`butterworth_filter` of poses ``T`` (N, 4, 4), or of a batch (V, N, 4, 4) on one
    clock (one filter call for all), sampled at ``fs`` Hz, as the 6-vector signals of
    ``inv(T0) @ T_i`` (translation, continuous rotation vector) mapped back. ``T0`` is
    ``reference`` (4, 4) when given, else each sequence's first pose (what
    :func:`smooth_butterworth` does): a shared reference keeps windows of one motion in the
    same chart."""
    T = np.asarray(T, dtype=float)
    batch = T.reshape((-1, *T.shape[-3:]))
    refs, signals = zip(*(_to_signals(Tv, reference) for Tv in batch), strict=True)
    Y = butterworth_filter(np.concatenate(signals, axis=1), fs, cutoff_hz, order)  # (N, 6·V)
    out = np.stack([_from_signals(T0, Y[:, 6 * v:6 * v + 6]) for v, T0 in enumerate(refs)])
    return out.reshape(T.shape)
