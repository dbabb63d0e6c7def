"""The refinement's learning operator: the planner's controller model, linear in the waypoints.

For J moves the controller model (``instruments/fanuc/controller_model.py``, steps 4, 5 and 7)
moves the joints as ``q(t) = w_0 + Σ_{k≥1} (w_k − w_{k−1}) s_k(t)``: segment k's rectangular
command on ``[a_k, b_k]`` (progress 0 → 1 towards waypoint ``w_k``) filtered by a moving average
of length τ (:func:`~instruments.fanuc.controller_model.filtered_progress`), the segments
superposed. For a fixed schedule ``(a_k, b_k)`` this is linear in the waypoints ``w`` (K, 6):

    q(t) = Σ_k φ_k(t) w_k,   φ_0 = 1 − s_1,   φ_k = s_k − s_{k+1},   φ_{K−1} = s_{K−1}

— hat functions at the waypoints smoothed by the filter, the same for every joint
(:func:`waypoint_basis`). It is exact for the model as long as no speed or acceleration limit
stretches a segment (then the schedule depends on ``w``; :func:`schedule_of_run` reads the
schedule the model planned).

**Norm-optimal update** (:func:`norm_optimal_step`; norm-optimal iterative learning control,
Amann, Owens & Rogers 1996, in lifted form): with error ``e = desired − achieved`` on a set of
frames (and optionally its time derivatives, blocks ``b``), the waypoint change ``Δ`` (K, 6)
minimises

    Σ_b ||W_b^½ (G_b Δ − E_b)||² + λ ||Δ||² + μ ||D Δ||²

(``G_b`` the operator's rows for block b, ``D`` the first difference over the waypoints), the
same normal equations for every joint. ``λ`` and ``μ`` are relative to the mean diagonal of
``Σ_b G_bᵀ W_b G_b``, so they do not depend on the number of frames or on the units. On a plant
equal to the model the error then evolves as ``e_{k+1} = (I − γ G L) e_k`` with the learning
map ``L = (GᵀWG + λI + μDᵀD)⁻¹ GᵀW`` and the gain γ; on a plant with operator ``G_p`` as
``(I − γ G_p L) e_k`` — convergent while the mismatch keeps the spectral radius of
``I − γ L G_p`` below 1, which the regularisation and γ < 1 buy.

Units: seconds, URDF rad. Nothing here reads a plant: the refinement builds the operator from
the planner's filter length and the schedule it measured (pass times, learned gap).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.errors import HumrepError
from instruments.fanuc.controller_model import ControllerRun, filtered_progress

Array = NDArray[np.float64]


def waypoint_basis(t: ArrayLike, starts: ArrayLike, ends: ArrayLike, tau: ArrayLike) -> Array:
    """Φ (M, K): the weight ``φ_k(t)`` of waypoint k in the joints at times ``t`` (M,), for the
    K − 1 segments' command ``starts`` and ``ends`` (K − 1,) s and filter lengths ``tau`` (s,
    scalar or (K − 1,)). Rows sum to 1 (the motion is an affine combination of waypoints)."""
    t = np.asarray(t, dtype=float)
    a = np.asarray(starts, dtype=float)
    b = np.asarray(ends, dtype=float)
    if a.ndim != 1 or a.shape != b.shape or len(a) < 1 or np.any(b < a):
        raise HumrepError(f"waypoint_basis: expected starts <= ends, (K-1,) each, got "
                          f"{a.shape} and {b.shape}")
    T = np.maximum(b - a, 1e-12)
    s, _ = filtered_progress(t[:, None] - a[None, :], T[None, :], np.broadcast_to(tau, a.shape))
    phi = np.empty((len(t), len(a) + 1))
    phi[:, 0] = 1.0 - s[:, 0]
    phi[:, 1:-1] = s[:, :-1] - s[:, 1:]
    phi[:, -1] = s[:, -1]
    return phi


def schedule_of_run(run: ControllerRun, first: int = 1) -> tuple[Array, Array, Array]:
    """(starts, ends, tau) of motion lines ``first`` … of a controller-model run: the schedule
    the model planned (after every stretch). ``first=1`` skips the replay's opening FINE move
    onto ``P[1]`` (zero length); the waypoints are then ``run.targets_urdf[first - 1:]``."""
    c = np.asarray(run.segment_start_times, dtype=float)[first:]
    T = np.asarray(run.segment_command_s, dtype=float)[first:]
    # ACC is not written by humrep's programs: every line has the ACC100 filter length
    tau = np.full(len(c), run.settings.accel_time_s)
    return c, c + T, tau


def schedule_at(centres: ArrayLike, tau: float, gap: float = 0.0) -> tuple[Array, Array]:
    """Command (starts, ends) (K − 1,) whose filtered motion passes waypoint k at ``centres[k]``
    (K,) s: the filtered corner at waypoint k is symmetric about ``b_k + (g + τ)/2`` (the
    command holds ``w_k`` for the gap ``g`` between segments, the moving average lags by
    τ/2), so ``b_k = centre_k − (g + τ)/2`` and ``a_k = b_{k−1} + g`` (the gap at most half
    the segment)."""
    c = np.asarray(centres, dtype=float)
    b = c - 0.5 * (gap + tau)
    seg = np.diff(b)
    a = b[:-1] + np.minimum(gap, 0.5 * seg)
    return a, b[1:]


FILTER_GRID_S = np.arange(0.032, 0.2561, 0.004)
"""Filter lengths (s) :func:`fit_filter_length` tries: 4-32 ITP periods in half periods,
twice as wide as the plausible 64-128 ms at ACC100."""


def fit_filter_length(t: ArrayLike, q: ArrayLike, waypoints: ArrayLike, pass_times: ArrayLike,
                      gap: float, weights: ArrayLike,
                      grid: ArrayLike = FILTER_GRID_S) -> tuple[float, float]:
    """(τ s, residual): the moving-average length whose motion — the waypoint basis with its
    hats at the run's measured ``pass_times`` (K,) and the ``gap`` (s) the run showed between
    segments, :func:`schedule_at` — best explains the run ``q`` (M, 6) at uniform times ``t``
    (M,) from the programmed ``waypoints`` (K, 6): RMS of the ``weights``-scaled joints over the
    ``grid``, then the vertex of the parabola through the best three. The operator's filter
    length identified from a run, not read from the controller (``refine.py``'s
    ``operator_filter``; raw crossing times jitter by a few ms on short segments and pull the
    fit short: ``refine.schedule_centres`` smooths them first)."""
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    w = np.asarray(waypoints, dtype=float)
    scale = np.asarray(weights, dtype=float)
    taus = np.asarray(grid, dtype=float)
    if len(taus) < 3 or np.any(np.diff(taus) <= 0) or taus[0] <= 0:
        raise HumrepError("fit_filter_length: expected an increasing grid of >= 3 lengths > 0 s")
    res = np.empty(len(taus))
    for i, tau in enumerate(taus):
        a, b = schedule_at(pass_times, float(tau), gap)
        e = (q - waypoint_basis(t, a, b, float(tau)) @ w) * scale
        res[i] = float(np.sqrt(np.mean(e * e)))
    k = int(np.argmin(res))
    if not 0 < k < len(taus) - 1:
        return float(taus[k]), float(res[k])
    y0, y1, y2 = res[k - 1:k + 2]
    curvature = y0 - 2 * y1 + y2
    shift = float(np.clip(0.5 * (y0 - y2) / curvature, -1.0, 1.0)) if curvature > 0 else 0.0
    return float(taus[k] + shift * (taus[k + 1] - taus[k])), float(res[k])


def _normal_matrix(blocks: Sequence[tuple[Array, Array]], free: NDArray[np.bool_], lam: float,
                   mu: float) -> tuple[Array, NDArray[np.intp]]:
    """``A = Σ_b G_bᵀ W_b G_b + λ s I + μ s DᵀD`` over the free waypoints (|f|, |f|) and their
    positions ``f``, for ``blocks`` of (G_b (R_b, K), W_b (R_b,)); ``s`` the mean diagonal of
    the first term (module docstring)."""
    free = np.asarray(free, dtype=bool)
    K = len(free)
    H = np.zeros((K, K))
    for G, w in blocks:
        if G.shape != (len(w), K):
            raise HumrepError(f"norm_optimal_step: operator {G.shape} does not match "
                              f"{len(w)} weights x {K} waypoints")
        H += G.T @ (w[:, None] * G)
    f = np.flatnonzero(free)
    Hf = H[np.ix_(f, f)]
    scale = (float(np.mean(np.diag(Hf))) if len(f) else 0.0) or 1.0
    A = Hf + lam * scale * np.eye(len(f))
    if mu > 0 and len(f) > 1:
        # differences between consecutive free waypoints (the fixed ends do not move)
        Df = np.diff(np.eye(len(f)), axis=0)
        A += mu * scale * Df.T @ Df
    return A, f


def learning_matrix(blocks: Sequence[tuple[Array, Array]], free: NDArray[np.bool_],
                    lam: float = 0.0, mu: float = 0.0) -> Array:
    """The learning map ``L`` (K, R) of :func:`norm_optimal_step` for ``blocks`` of
    (operator G_b (R_b, K), row weights W_b (R_b,)), R = Σ R_b: ``Δ = L @ vstack(E_b)``;
    rows of fixed waypoints (``~free``) are 0."""
    A, f = _normal_matrix(blocks, free, lam, mu)
    L = np.zeros((len(free), sum(len(w) for _, w in blocks)))
    if len(f):
        rhs = np.hstack([G[:, f].T * w[None, :] for G, w in blocks])     # (|f|, R)
        L[f] = np.linalg.solve(A, rhs)
    return L


def norm_optimal_step(blocks: Sequence[tuple[Array, Array, Array]], free: NDArray[np.bool_],
                      lam: float = 0.0, mu: float = 0.0,
                      coupled: tuple[Array, Array, Array] | None = None) -> Array:
    """Δ (K, J) minimising ``Σ_b ||W_b^½ (G_b Δ − E_b)||² + λ s ||Δ||² + μ s ||D Δ||²`` over
    the ``free`` waypoints (others stay 0), for ``blocks`` of (operator G_b (R_b, K), errors
    E_b (R_b, J), row weights W_b (R_b,)); ``s`` is the mean diagonal of ``Σ G_bᵀ W_b G_b``
    over the free waypoints (module docstring).

    ``coupled`` adds rows that mix the joints, ``Σ_p w_p (r_p − Σ_kj C_pkj Δ_kj)²``: (C (P, K,
    J) the sensitivity of P scalars — e.g. the interface loads at each frame — to each
    waypoint's joints, r (P,) the change each should make, w (P,) their weights). The joints
    then no longer share one system: one (J·|f|)² solve instead of J right-hand sides."""
    E = np.vstack([np.asarray(E, dtype=float).reshape(len(w), -1) for _, E, w in blocks])
    if coupled is None:
        return learning_matrix([(G, w) for G, _, w in blocks], free, lam, mu) @ E
    C, r, w = (np.asarray(x, dtype=float) for x in coupled)
    A, f = _normal_matrix([(G, wb) for G, _, wb in blocks], free, lam, mu)
    K, J = len(free), E.shape[1]
    if C.shape != (len(r), K, J) or w.shape != r.shape:
        raise HumrepError(f"norm_optimal_step: coupled rows {C.shape} do not match "
                          f"{len(r)} residuals x {K} waypoints x {J} joints")
    out = np.zeros((K, J))
    if not len(f):
        return out
    n = len(f)
    rhs = np.hstack([G[:, f].T * wb[None, :] for G, _, wb in blocks]) @ E      # (n, J)
    # unknowns joint-major: x[j·n + i] = Δ[f[i], j]
    Cf = C[:, f, :].transpose(0, 2, 1).reshape(len(r), J * n)
    M = np.kron(np.eye(J), A) + Cf.T @ (w[:, None] * Cf)
    b = rhs.T.reshape(-1) + Cf.T @ (w * r)
    out[f] = np.linalg.solve(M, b).reshape(J, n).T
    return out


__all__ = ["FILTER_GRID_S", "fit_filter_length", "learning_matrix", "norm_optimal_step",
           "schedule_at", "schedule_of_run", "waypoint_basis"]
