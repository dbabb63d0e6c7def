"""Least-squares fits: Kabsch (vectorized over frames), sphere, plane, circle, hand-eye.

:func:`kabsch` solves the absolute-orientation problem ``Q ≈ R P + t`` (Kabsch / Horn): centre
both clouds, SVD of the weighted cross-covariance, and a determinant fix against reflections.
Points with a NaN coordinate (marker dropouts) get weight 0, so a stack of frames with
occasional gaps is fitted in one call.

:func:`fit_sphere` (pivot points, the humeral head), :func:`fit_plane`, :func:`fit_circle`
(a marker rotating about a joint axis) and :func:`fit_robot_world_hand_eye` (``A_i X = Z B_i``)
each fit one point or pose set and return a result with residual RMS, a conditioning number and
uncertainties; data that cannot determine the fit raises :class:`DegenerateFitError` with the
reason.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.errors import HumrepError
from humrep_lab.geometry.se3 import check_poses, make_pose
from humrep_lab.geometry.so3 import average_rotations, check_rotations, log_so3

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


# ---------------------------------------------------------------------------------------------
# Single-set fits: sphere, plane, circle, robot-world/hand-eye. Each returns a result dataclass
# with its residual RMS and a conditioning number (STYLE §5.3); degenerate input raises
# :class:`DegenerateFitError` naming why.


class DegenerateFitError(HumrepError, ValueError):
    """The data cannot determine the fit (too few points, collinear points, one rotation axis)."""


def _points(points: ArrayLike, name: str, minimum: int, what: str) -> Array:
    """Finite rows of ``points`` (N, 3); raise if fewer than ``minimum`` remain."""
    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"{name}: expected (N, 3), got {P.shape}")
    P = P[np.isfinite(P).all(axis=1)]
    if len(P) < minimum:
        raise DegenerateFitError(f"{what} needs at least {minimum} finite points, got {len(P)}")
    return P


def _covariance(J: Array, r: Array) -> tuple[Array, float]:
    """Parameter covariance ``s² (JᵀJ)⁻¹`` with ``s² = |r|² / (m − n)`` (Gauss–Newton at the
    optimum) and the condition number of J (inf when rank-deficient)."""
    m, n = J.shape
    s = np.linalg.svd(J, compute_uv=False)
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    dof = max(m - n, 1)
    s2 = float(r @ r) / dof
    cov = s2 * np.linalg.pinv(J.T @ J)
    return cov, cond


@dataclass(frozen=True, eq=False)
class SphereResult:
    """Result of :func:`fit_sphere` (units of the points).

    ``centre`` (3,), ``radius``; ``rms`` and ``max_abs`` of the radial residuals
    ``|x − c| − r`` of the inliers; ``centre_std`` (3,) and ``radius_std`` one-sigma
    uncertainties from the Gauss–Newton covariance; ``condition`` the condition number of the
    geometric Jacobian (grows as the points cover a smaller cap); ``inliers`` (N,) mask over the
    input rows (False for NaN rows and rejected outliers); ``algebraic_centre``,
    ``algebraic_radius`` the linear (Kåsa) start, kept for comparison.
    """

    centre: Array
    radius: float
    rms: float
    max_abs: float
    centre_std: Array
    radius_std: float
    condition: float
    n_points: int
    inliers: NDArray[np.bool_]
    algebraic_centre: Array
    algebraic_radius: float
    covariance: Array


def _kasa_sphere(P: Array) -> tuple[Array, float, float]:
    """Algebraic sphere (a circle for 2D points): ``2 c·x + d = |x|²`` with ``d = r² − |c|²``
    (points centred first so the system is well scaled); returns centre, radius and the
    design-matrix condition."""
    dim = P.shape[1]
    m = P.mean(axis=0)
    X = P - m
    A = np.column_stack([2.0 * X, np.ones(len(X))])
    b = np.sum(X * X, axis=1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    s = np.linalg.svd(A, compute_uv=False)
    c = sol[:dim]
    r2 = sol[dim] + c @ c
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    return c + m, float(np.sqrt(max(r2, 0.0))), cond


def _radial(P: Array, c: Array, r: float) -> tuple[Array, Array]:
    """Radial residuals ``|x − c| − r`` and their Jacobian w.r.t. (c, r)."""
    d = P - c
    dist = np.linalg.norm(d, axis=1)
    u = d / np.where(dist > 0, dist, 1.0)[:, None]
    return dist - r, np.column_stack([-u, -np.ones(len(P))])


def _geometric_sphere(P: Array, c0: Array, r0: float, iterations: int = 50
                      ) -> tuple[Array, float, Array, Array]:
    """Gauss–Newton on ``|x − c| − r`` from (c0, r0) (any dimension); returns c, r, residuals,
    Jacobian at the result."""
    dim = P.shape[1]
    c, r = c0.copy(), float(r0)
    for _ in range(iterations):
        res, J = _radial(P, c, r)
        step, *_ = np.linalg.lstsq(J, -res, rcond=None)
        c = c + step[:dim]
        r = r + float(step[dim])
        if np.linalg.norm(step) <= 1e-14 * max(1.0, abs(r)):
            break
    res, J = _radial(P, c, r)
    return c, float(r), res, J


def _outliers(res: Array, k: float, floor: float) -> NDArray[np.bool_]:
    """Residuals further than ``max(k · 1.4826 · MAD, floor)`` from their median."""
    med = np.median(res)
    scale = 1.4826 * np.median(np.abs(res - med))
    return np.abs(res - med) > max(k * scale, floor)


def fit_sphere(points: ArrayLike, *, reject_k: float | None = 4.0, reject_floor: float = 0.0,
               max_passes: int = 5) -> SphereResult:
    """Sphere through points (N, 3): algebraic (Kåsa) start, geometric refinement, outliers.

    The algebraic fit is biased toward small radii on a small cap; Gauss–Newton on the radial
    distance removes that bias (kinematics.md §4.4). With ``reject_k``, points whose radial
    residual lies more than ``reject_k`` robust sigmas (1.4826·MAD, at least ``reject_floor``)
    from the median are dropped and the fit repeated, at most ``max_passes`` times. NaN rows are
    ignored. Raises :class:`DegenerateFitError` with fewer than 4 points or coplanar points.
    """
    P_all = np.asarray(points, dtype=float)
    _points(P_all, "points", 4, "a sphere fit")
    keep = np.isfinite(P_all).all(axis=1)
    P = P_all[keep]
    ca, ra, cond_a = _kasa_sphere(P)
    if not np.isfinite(cond_a) or cond_a > 1e12:
        raise DegenerateFitError("a sphere fit needs points that are not all in one plane "
                                 f"(design condition {cond_a:.3g})")
    c, r, res, J = _geometric_sphere(P, ca, ra)
    for _ in range(max_passes if reject_k is not None else 0):
        bad = _outliers(res, reject_k, reject_floor)  # type: ignore[arg-type]
        if not bad.any() or (~bad).sum() < 4:
            break
        idx = np.flatnonzero(keep)
        keep[idx[bad]] = False
        P = P_all[keep]
        c, r, res, J = _geometric_sphere(P, c, r)
    cov, cond = _covariance(J, res)
    return SphereResult(
        centre=c, radius=r, rms=float(np.sqrt(np.mean(res**2))),
        max_abs=float(np.max(np.abs(res))), centre_std=np.sqrt(np.diag(cov)[:3]),
        radius_std=float(np.sqrt(cov[3, 3])), condition=cond, n_points=len(P),
        inliers=keep, algebraic_centre=ca, algebraic_radius=ra, covariance=cov)


@dataclass(frozen=True, eq=False)
class PlaneResult:
    """Result of :func:`fit_plane`: ``point`` (centroid, on the plane), unit ``normal`` (the
    direction of least spread, sign: right-handed with ``axes``), ``axes`` (2, 3) in-plane unit
    directions of most and second spread; ``rms``/``max_abs`` point-to-plane distances;
    ``condition`` = spread along the first over the second in-plane axis (inf when the points
    are collinear and the plane is undetermined); ``normal_std`` one-sigma tilt of the normal
    (rad) about each in-plane axis."""

    point: Array
    normal: Array
    axes: Array
    rms: float
    max_abs: float
    condition: float
    normal_std: Array
    n_points: int


def fit_plane(points: ArrayLike) -> PlaneResult:
    """Least-squares plane (total least squares, SVD of the centred points) through (N, 3).

    Raises :class:`DegenerateFitError` for fewer than 3 points or collinear points.
    """
    P = _points(points, "points", 3, "a plane fit")
    c = P.mean(axis=0)
    X = P - c
    _, s, Vt = np.linalg.svd(X, full_matrices=False)
    if s[1] <= 1e-12 * max(s[0], 1e-300):
        raise DegenerateFitError("a plane fit needs points that are not all on one line")
    n = np.cross(Vt[0], Vt[1])
    d = X @ n
    dof = max(len(P) - 3, 1)
    sigma = np.sqrt(float(d @ d) / dof)
    return PlaneResult(point=c, normal=n, axes=Vt[:2].copy(), rms=float(np.sqrt(np.mean(d**2))),
                       max_abs=float(np.max(np.abs(d))), condition=float(s[0] / s[1]),
                       normal_std=sigma / s[:2], n_points=len(P))


@dataclass(frozen=True, eq=False)
class CircleResult:
    """Result of :func:`fit_circle` (a circle in 3D): ``centre`` (3,), ``radius``, unit
    ``normal`` (the circle's axis; right-handed with the order of the points: positive rotation
    about it takes the first point toward the later ones); ``rms``/``max_abs`` of the 3D
    distance of each point from the circle; ``plane_rms`` the out-of-plane part (axis wobble);
    ``arc_deg`` the angle the points span around the centre; ``centre_std`` (3,) and
    ``radius_std`` one-sigma in-plane uncertainties; ``condition`` of the in-plane geometric
    Jacobian (grows as the arc shrinks)."""

    centre: Array
    radius: float
    normal: Array
    rms: float
    max_abs: float
    plane_rms: float
    arc_deg: float
    centre_std: Array
    radius_std: float
    condition: float
    n_points: int


def fit_circle(points: ArrayLike) -> CircleResult:
    """Circle through points (N, 3) in 3D: plane fit, Kåsa circle in the plane, Gauss–Newton on
    the in-plane radial distance, centre lifted back to 3D (kinematics.md §4.5).

    The normal's sign follows the direction of travel (the mean of consecutive cross products),
    so a joint rotating positively gives its axis. Raises :class:`DegenerateFitError` for fewer
    than 3 points or collinear points.
    """
    P = _points(points, "points", 3, "a circle fit")
    plane = fit_plane(P)
    e1, e2 = plane.axes
    X = P - plane.point
    uv = np.column_stack([X @ e1, X @ e2])
    c0, r0, _ = _kasa_sphere(uv)
    c2, r, res, J = _geometric_sphere(uv, c0, r0)
    d = uv - c2
    cov, cond = _covariance(J, res)
    centre = plane.point + c2[0] * e1 + c2[1] * e2
    n = plane.normal
    rel = P - centre
    turn = np.cross(rel[:-1], rel[1:]).sum(axis=0) if len(P) > 1 else n
    if turn @ n < 0:
        n = -n
    h = X @ plane.normal
    dist3 = np.sqrt(res**2 + h**2)
    ang = np.arctan2(d[:, 1], d[:, 0])
    a = np.sort(np.mod(ang - ang[0], 2 * np.pi))
    gaps = np.diff(np.concatenate([a, [2 * np.pi]]))
    arc = 2 * np.pi - gaps.max() if len(a) > 1 else 0.0
    cstd = np.sqrt(np.abs(cov[0, 0] * e1**2 + cov[1, 1] * e2**2 + 2 * cov[0, 1] * e1 * e2))
    return CircleResult(centre=centre, radius=r, normal=n, rms=float(np.sqrt(np.mean(dist3**2))),
                        max_abs=float(dist3.max()), plane_rms=plane.rms,
                        arc_deg=float(np.degrees(arc)), centre_std=cstd,
                        radius_std=float(np.sqrt(cov[2, 2])), condition=cond,
                        n_points=len(P))


@dataclass(frozen=True, eq=False)
class HandEyeResult:
    """Result of :func:`fit_robot_world_hand_eye` for ``A_i X = Z B_i``.

    ``X``, ``Z`` (4, 4); ``rms_rotation`` (rad) and ``rms_translation`` (units of the input) of
    the pose residuals ``A_i X (Z B_i)⁻¹``; ``condition_rotation`` = sqrt(λ_max / λ_2) of the
    18×18 rotation normal matrix (λ_1 ≈ 0 is the solution; λ_2 → 0 when every rotation is about
    one axis); ``condition_translation`` of the 3N×6 translation system; ``n_poses``.
    """

    X: Array
    Z: Array
    rms_rotation: float
    rms_translation: float
    condition_rotation: float
    condition_translation: float
    n_poses: int


def rotation_spread(R: ArrayLike) -> tuple[float, float, Array]:
    """How well rotations (N, 3, 3) are spread about different axes.

    Returns (largest angle from the chordal mean, rad; the second singular value over the first
    of the stacked rotation vectors relative to the mean — 0 when every rotation is about one
    axis; that axis (3,)). Used to explain a degenerate motion plan.
    """
    R = check_rotations(R, "R")
    mean = average_rotations(R)
    w = log_so3(np.swapaxes(mean, -1, -2) @ R)
    ang = np.linalg.norm(w, axis=-1)
    if len(w) < 2 or ang.max() == 0:
        return float(ang.max(initial=0.0)), 0.0, np.array([0.0, 0.0, 1.0])
    _, s, Vt = np.linalg.svd(w, full_matrices=False)
    ratio = float(s[1] / s[0]) if len(s) > 1 else 0.0
    return float(ang.max()), ratio, mean @ Vt[0]


def fit_robot_world_hand_eye(A: ArrayLike, B: ArrayLike) -> HandEyeResult:
    """Closed-form robot-world/hand-eye ``A_i X = Z B_i`` (Li et al. 2010, Kronecker form).

    For a marker body on the flange seen by a fixed tracker: ``A = T_R_EE`` (robot FK),
    ``B = T_OT_HS`` (tracked body), ``X = T_EE_HS``, ``Z = T_R_OT``. Rotation: the null vector
    of the stacked ``[R_A ⊗ I, −I ⊗ R_Bᵀ]`` (row-major vec), scaled and projected onto SO(3),
    then one alternation ``R_Z = mean(R_A R_X R_Bᵀ)``, ``R_X = mean(R_Aᵀ R_Z R_B)``;
    translation: linear least squares ``[R_A, −I][t_X; t_Z] = R_Z t_B − t_A``. NaN poses are
    ignored. Raises :class:`DegenerateFitError` for fewer than 3 poses or when the rotations
    (all about one axis) or translations cannot separate X from Z.
    """
    A = check_poses(A, "A", stack=True)
    B = check_poses(B, "B", stack=True)
    if len(A) != len(B):
        raise ValueError(f"A, B: expected the same number of poses, got {len(A)}, {len(B)}")
    ok = np.isfinite(A).all(axis=(1, 2)) & np.isfinite(B).all(axis=(1, 2))
    A, B = A[ok], B[ok]
    n = len(A)
    if n < 3:
        raise DegenerateFitError(f"robot-world/hand-eye needs at least 3 poses, got {n}")
    RA, RB, tA, tB = A[:, :3, :3], B[:, :3, :3], A[:, :3, 3], B[:, :3, 3]
    eye = np.eye(3)
    M = np.concatenate([np.einsum("nij,kl->nikjl", RA, eye).reshape(n, 9, 9),
                        -np.einsum("ij,nlk->nikjl", eye, RB).reshape(n, 9, 9)], axis=2)
    N = np.einsum("nki,nkj->ij", M, M)
    lam, V = np.linalg.eigh(N)
    lam = np.maximum(lam, 0.0)
    if lam[1] <= 1e-10 * lam[-1]:
        _, ratio, axis = rotation_spread(RA)
        raise DegenerateFitError(
            "the rotations do not determine X and Z: the robot rotations are all about one axis "
            f"(spread ratio {ratio:.2g}, axis {np.round(axis, 3).tolist()} in the robot frame); "
            "add rotations about a second axis")
    v = V[:, 0]
    Xh, Zh = v[:9].reshape(3, 3), v[9:].reshape(3, 3)
    d = np.linalg.det(Xh)
    Xh, Zh = Xh / np.cbrt(d), Zh / np.cbrt(d)
    RX = average_rotations(Xh[None])
    RZ = average_rotations(RA @ RX @ np.swapaxes(RB, 1, 2))
    RX = average_rotations(np.swapaxes(RA, 1, 2) @ RZ @ RB)
    C = np.concatenate([RA, -np.broadcast_to(eye, (n, 3, 3))], axis=2).reshape(3 * n, 6)
    rhs = (np.einsum("ij,nj->ni", RZ, tB) - tA).reshape(-1)
    sol, *_ = np.linalg.lstsq(C, rhs, rcond=None)
    s = np.linalg.svd(C, compute_uv=False)
    cond_t = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    if not cond_t < 1e10:
        raise DegenerateFitError("the translations do not determine X and Z: every robot pose "
                                 "has the same orientation; add rotations")
    X, Z = make_pose(RX, sol[:3]), make_pose(RZ, sol[3:])
    E = A @ X @ np.linalg.inv(Z @ B)
    rot = np.linalg.norm(log_so3(E[:, :3, :3]), axis=1)
    tr = np.linalg.norm((A @ X)[:, :3, 3] - (Z @ B)[:, :3, 3], axis=1)
    return HandEyeResult(X=X, Z=Z, rms_rotation=float(np.sqrt(np.mean(rot**2))),
                         rms_translation=float(np.sqrt(np.mean(tr**2))),
                         condition_rotation=float(np.sqrt(lam[-1] / lam[1])),
                         condition_translation=cond_t, n_poses=n)
