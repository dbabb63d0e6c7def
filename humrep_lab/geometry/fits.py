"""Least-squares fits on point sets, vectorized over leading (frame) dimensions.

:func:`kabsch` solves the absolute-orientation problem ``Q ≈ R P + t`` (Kabsch / Horn): centre
both clouds, SVD of the weighted cross-covariance, and a determinant fix against reflections.
Points with a NaN coordinate (marker dropouts) get weight 0, so a stack of frames with
occasional gaps is fitted in one call.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.geometry.se3 import make_pose

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class KabschResult:
    """Result of :func:`kabsch`, all shaped by the leading dimensions ``(...)`` of the input.

    ``R`` (..., 3, 3) and ``t`` (..., 3) map P onto Q (``Q ≈ R P + t``, in the units of the
    points); ``rms`` is the weighted root-mean-square residual distance; ``condition`` is the
    ratio of the first to the second singular value of the centred cross-covariance (large or
    inf when the points are nearly collinear and the rotation about that line is undetermined);
    ``n_points`` is the number of points that took part (finite in P and Q, weight > 0).
    """

    R: Array
    t: Array
    rms: Array
    condition: Array
    n_points: NDArray[np.int64]

    @property
    def T(self) -> Array:
        """The fit as homogeneous poses (..., 4, 4) (``T_Q_P``: P's frame expressed in Q's)."""
        return make_pose(self.R, self.t)


def kabsch(P: ArrayLike, Q: ArrayLike, weights: ArrayLike | None = None) -> KabschResult:
    """Rigid transform (R, t) minimising ``sum_i w_i |Q_i - (R P_i + t)|^2``.

    ``P`` and ``Q`` are (..., M, 3) and broadcast against each other (e.g. one reference cloud
    (M, 3) against frames (N, M, 3)); ``weights`` is (..., M) and broadcasts likewise. Points
    with NaN in P or Q are ignored. Fewer than 3 usable points give NaN results for that stack
    element. Raises ``ValueError`` on bad shapes or negative weights.
    """
    P = np.asarray(P, dtype=float)
    Q = np.asarray(Q, dtype=float)
    if P.ndim < 2 or P.shape[-1] != 3:
        raise ValueError(f"P: expected (..., M, 3), got {P.shape}")
    if Q.ndim < 2 or Q.shape[-1] != 3:
        raise ValueError(f"Q: expected (..., M, 3), got {Q.shape}")
    if P.shape[-2] != Q.shape[-2]:
        raise ValueError(f"P, Q: expected the same number of points M, got {P.shape}, {Q.shape}")
    lead = np.broadcast_shapes(P.shape[:-2], Q.shape[:-2])
    m = P.shape[-2]
    P = np.broadcast_to(P, (*lead, m, 3))
    Q = np.broadcast_to(Q, (*lead, m, 3))
    w = np.ones((*lead, m)) if weights is None else np.asarray(weights, dtype=float)
    if w.shape[-1:] != (m,):
        raise ValueError(f"weights: expected (..., {m}), got {w.shape}")
    if np.any(w < 0):
        raise ValueError("weights: expected non-negative values")
    w = np.broadcast_to(w, (*lead, m))
    ok = np.isfinite(P).all(-1) & np.isfinite(Q).all(-1) & (w > 0)
    w = np.where(ok, w, 0.0)
    P0 = np.where(ok[..., None], P, 0.0)
    Q0 = np.where(ok[..., None], Q, 0.0)
    wsum = w.sum(-1)
    n_points = ok.sum(-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        pc = np.einsum("...m,...mk->...k", w, P0) / wsum[..., None]
        qc = np.einsum("...m,...mk->...k", w, Q0) / wsum[..., None]
    good = n_points >= 3
    pc = np.where(good[..., None], pc, 0.0)
    qc = np.where(good[..., None], qc, 0.0)
    Pd = (P0 - pc[..., None, :]) * ok[..., None]
    Qd = (Q0 - qc[..., None, :]) * ok[..., None]
    H = np.einsum("...m,...mi,...mj->...ij", w, Pd, Qd)
    U, s, Vt = np.linalg.svd(H)
    V = np.swapaxes(Vt, -1, -2)
    d = np.sign(np.linalg.det(V @ np.swapaxes(U, -1, -2)))
    d = np.where(d == 0, 1.0, d)
    D = np.zeros((*lead, 3, 3))
    D[..., 0, 0] = 1.0
    D[..., 1, 1] = 1.0
    D[..., 2, 2] = d
    R = V @ D @ np.swapaxes(U, -1, -2)
    t = qc - np.einsum("...ij,...j->...i", R, pc)
    resid = Q0 - (np.einsum("...ij,...mj->...mi", R, P0) + t[..., None, :])
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(np.einsum("...m,...m->...", w, np.sum(resid**2, -1) * ok) / wsum)
        condition = np.where(s[..., 1] > 0, s[..., 0] / s[..., 1], np.inf)
    R = np.where(good[..., None, None], R, np.nan)
    t = np.where(good[..., None], t, np.nan)
    rms = np.where(good, rms, np.nan)
    condition = np.where(good, condition, np.nan)
    return KabschResult(R=R, t=t, rms=rms, condition=condition, n_points=n_points)
