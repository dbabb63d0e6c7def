"""A straight re-implementation of the reference's O(N^2) non-uniform subsampling (§7.3).

``LIB:trajectoryGeneration/library/HelperFunctions/Subsample/SubSample.m`` recomputes, at every
removal, every remaining interior candidate's three errors against its current neighbours, ranks
each error column with ``tiedrank``, scores each candidate by the maximum of its three ranks and
removes the smallest score (first index on ties). This module does exactly that, with the
per-iteration loop over candidates vectorized by numpy (the work is still O(N) per removal, so
O(N^2) in total; a literal per-candidate Python loop would only be slower). It exists to check
``humrep_lab.program.subsample.subsample_nonuniform`` index for index and to time it.

Matlab semantics reproduced, with 0-based indices:

* ``for i = 1:framesToRemove`` with ``framesToRemove = (1 - p) * N``: ``floor((1 - p) * N)``
  iterations (for an integer start and unit step, Matlab's colon floors the end value).
* ``error = NaN(numFrames, 3)``; rows 2 .. end-1 of the *current kept list* are filled, so the
  first and the last kept frame are never candidates.
* ``DetermineError``: ``u = d ./ sqrt(sum(d.^2))`` is NaN for a zero-length chord (p_s = p_e),
  so every distance of that segment, and their ``max``, is NaN.
* ``DetermineErrorOrientation``: ``u`` from ``rotm2axang(R_e R_s^T)``; for an identity chord
  rotation Matlab's singular branch returns ``[0 0 1]`` (a null vector of ``I - R``).
* ``tiedrank``: NaN values get NaN ranks and are left out of the ranking of the others (a
  column with NaNs ranks only its finite values, 1 .. #finite); tied values share their mean rank.
* ``max(errorR, [], 2)`` ignores NaN (NaN only if all three are NaN); ``min`` ignores NaN and
  returns the first index of the minimum; if every score is NaN (no interior frame left) it
  returns ``[NaN, 1]``, so the reference then deletes the *first* frame. That only happens when
  ``floor((1 - p) N) > N - 2`` (e.g. N < 10 at p = 0.2) and is reproduced here as is.

The per-frame arithmetic is the same expression, in the same order, as in
``humrep_lab.program.subsample`` (``(I - u u^T) v`` evaluated as ``v - (u.v) u``; the orientation
error ``1 - (q.q_p)^2`` in its closed form ``|r - (r.u) u|^2``, exact for unit quaternions), so the
two give bit-identical errors and any difference in kept indices is a difference in selection.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray


def _unit(d: NDArray) -> NDArray:
    """Matlab ``makeUnit``: rows divided by their norm, NaN for zero rows."""
    n = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
    with np.errstate(invalid="ignore", divide="ignore"):
        return d / n[:, None]


def _orth_sq(v: NDArray, u: NDArray) -> NDArray:
    """``|(I - u u^T) v|^2`` per row, evaluated as ``|v - (u.v) u|^2``."""
    t = v[:, 0] * u[:, 0] + v[:, 1] * u[:, 1] + v[:, 2] * u[:, 2]
    ex, ey, ez = v[:, 0] - t * u[:, 0], v[:, 1] - t * u[:, 1], v[:, 2] - t * u[:, 2]
    return ex * ex + ey * ey + ez * ez


def _quat_rel_vec(qk: NDArray, qs: NDArray) -> NDArray:
    """Vector part of the quaternion of ``R_k R_s^T`` = ``q_k * conj(q_s)``."""
    ws, xs, ys, zs = qs.T
    wk, xk, yk, zk = qk.T
    return np.stack([ws * xk - wk * xs - (yk * zs - zk * ys),
                     ws * yk - wk * ys - (zk * xs - xk * zs),
                     ws * zk - wk * zs - (xk * ys - yk * xs)], axis=1)


def candidate_errors(proximal: NDArray, distal: NDArray, quat: NDArray,
                     kept: list[int]) -> NDArray:
    """The inner ``for l = 2:length(frames_left_indices)-1`` loop of ``SubSample.m``.

    Returns the (len(kept), 3) error matrix: row ``l`` (a position in ``kept``) holds
    ``[max DetermineError(proximal), max DetermineError(distal), max
    DetermineErrorOrientation]`` for removing ``kept[l]`` between ``kept[l-1]`` and
    ``kept[l+1]``; the first and last rows are NaN.
    """
    out = np.full((len(kept), 3), np.nan)
    if len(kept) < 3:
        return out
    ks = np.asarray(kept)
    s, e = ks[:-2], ks[2:]                       # neighbours of candidates kept[1:-1]
    counts = e - s - 1                           # frames each removal would merge (>= 1)
    seg = np.repeat(np.arange(len(s)), counts)
    k = s[seg] + 1 + (np.arange(len(seg)) - (np.cumsum(counts) - counts)[seg])
    starts = np.cumsum(counts) - counts
    for col, sig in enumerate((proximal, distal)):
        u = _unit(sig[e] - sig[s])               # NaN for a zero-length chord
        d2 = _orth_sq(sig[k] - sig[s][seg], u[seg])
        out[1:-1, col] = np.sqrt(np.maximum.reduceat(d2, starts))
    axis = _quat_rel_vec(quat[e], quat[s])
    n = np.sqrt(axis[:, 0] * axis[:, 0] + axis[:, 1] * axis[:, 1] + axis[:, 2] * axis[:, 2])
    identity = n == 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        u = axis / n[:, None]
    u[identity] = [0.0, 0.0, 1.0]                # rotm2axang's singular branch
    tw = _orth_sq(_quat_rel_vec(quat[k], quat[s][seg]), u[seg])
    out[1:-1, 2] = np.maximum.reduceat(tw, starts)
    return out


def tiedrank(x: NDArray) -> NDArray:
    """Matlab ``tiedrank`` of a vector: 1-based ranks, ties get their mean rank, NaN stays NaN."""
    out = np.full(len(x), np.nan)
    ok = ~np.isnan(x)
    v = x[ok]
    sv = np.sort(v)
    lo = np.searchsorted(sv, v, side="left")     # values strictly smaller
    hi = np.searchsorted(sv, v, side="right")    # values smaller or equal
    out[ok] = (lo + hi + 1) / 2.0                # mean of the 1-based positions lo+1 .. hi
    return out


def reference_subsample(proximal: NDArray, distal: NDArray, quat: NDArray,
                        keep: float) -> NDArray[np.intp]:
    """0-based kept indices exactly as ``SubSample(proximal, distal, rotationM, keep)``.

    Signals as returned by ``humrep_lab.program.subsample.humerus_signals``.
    """
    n = len(proximal)
    frames_left = list(range(n))
    for _ in range(math.floor((1.0 - keep) * n)):
        errors = candidate_errors(proximal, distal, quat, frames_left)
        ranks = np.stack([tiedrank(errors[:, z]) for z in range(3)], axis=1)
        score = np.fmax.reduce(ranks, axis=1)    # max(errorR, [], 2): NaN ignored
        finite = ~np.isnan(score)
        pos = int(np.argmin(np.where(finite, score, np.inf))) if finite.any() else 0
        del frames_left[pos]
    return np.asarray(frames_left, dtype=np.intp)
