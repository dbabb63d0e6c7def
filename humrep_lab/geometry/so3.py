"""SO(3): rotation matrices (..., 3, 3), rotation vectors (..., 3), exp/log maps, averaging.

Closed-form Rodrigues formulas with series expansions near 0 and an eigen-free branch near pi,
so that exp/log round-trip to machine precision over the whole ball |w| <= pi. NaN inputs give
NaN outputs (a dropped tracker frame stays a dropped frame).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

_SMALL = 1e-8   # below this angle (rad) the series expansions are exact to double precision


def wrap_angle(x: ArrayLike) -> Array:
    """Angles (rad) wrapped into (-π, π].

    >>> wrap_angle([np.pi, -np.pi, 3 * np.pi / 2]).round(6).tolist()
    [3.141593, 3.141593, -1.570796]
    """
    x = np.asarray(x, dtype=float)
    return x - 2.0 * np.pi * np.ceil((x - np.pi) / (2.0 * np.pi))


def check_rotations(R: ArrayLike, name: str = "R") -> Array:
    """Return ``R`` as a float array shaped (..., 3, 3) or raise ``ValueError`` naming it."""
    arr = np.asarray(R, dtype=float)
    if arr.ndim < 2 or arr.shape[-2:] != (3, 3):
        raise ValueError(f"{name}: expected (..., 3, 3), got {arr.shape}")
    return arr


def _check_vectors(w: ArrayLike, name: str) -> Array:
    arr = np.asarray(w, dtype=float)
    if arr.ndim < 1 or arr.shape[-1] != 3:
        raise ValueError(f"{name}: expected (..., 3), got {arr.shape}")
    return arr


def skew(w: ArrayLike) -> Array:
    """Skew-symmetric matrices (..., 3, 3) with ``skew(w) @ v == cross(w, v)``."""
    w = _check_vectors(w, "w")
    S = np.zeros((*w.shape[:-1], 3, 3))
    S[..., 0, 1], S[..., 0, 2] = -w[..., 2], w[..., 1]
    S[..., 1, 0], S[..., 1, 2] = w[..., 2], -w[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -w[..., 1], w[..., 0]
    return S


def vee(S: ArrayLike) -> Array:
    """Inverse of :func:`skew` on the skew part of ``S``: (..., 3, 3) -> (..., 3)."""
    S = check_rotations(S, "S")
    return 0.5 * np.stack(
        [S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]],
        axis=-1,
    )


def _axis_rotation(angle: ArrayLike, i: int, j: int) -> Array:
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((*a.shape, 3, 3))
    k = 3 - i - j
    R[..., k, k] = 1.0
    R[..., i, i], R[..., i, j] = c, -s
    R[..., j, i], R[..., j, j] = s, c
    return R


def rot_x(angle: ArrayLike) -> Array:
    """Rotation(s) about x by ``angle`` rad; shape ``angle.shape + (3, 3)``."""
    return _axis_rotation(angle, 1, 2)


def rot_y(angle: ArrayLike) -> Array:
    """Rotation(s) about y by ``angle`` rad; shape ``angle.shape + (3, 3)``."""
    return _axis_rotation(angle, 2, 0)


def rot_z(angle: ArrayLike) -> Array:
    """Rotation(s) about z by ``angle`` rad; shape ``angle.shape + (3, 3)``."""
    return _axis_rotation(angle, 0, 1)


def exp_so3(w: ArrayLike) -> Array:
    """Rotation matrices from rotation vectors (Rodrigues): (..., 3) -> (..., 3, 3)."""
    w = _check_vectors(w, "w")
    theta2 = np.einsum("...i,...i->...", w, w)
    theta = np.sqrt(theta2)
    small = theta < _SMALL
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    K = skew(w)
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + a[..., None, None] * K + b[..., None, None] * (K @ K)


def log_so3(R: ArrayLike) -> Array:
    """Rotation vectors (angle in [0, pi]) from rotation matrices: (..., 3, 3) -> (..., 3).

    Past pi/2 the axis is taken from the symmetric part ``(R + R^T) / 2 = c I + (1 - c) a a^T``
    (its largest column), with its sign fixed by the skew part, which keeps full precision
    where ``sin`` vanishes (``theta / sin`` alone loses ~eps / (pi - theta), e.g. 1e-13 at
    pi - 1e-3).
    """
    R = check_rotations(R)
    tr = np.einsum("...ii->...", R)
    cos_t = np.clip(0.5 * (tr - 1.0), -1.0, 1.0)
    theta = np.arccos(cos_t)
    v = vee(R)  # = sin(theta) * axis
    sin_t = np.sqrt(np.einsum("...i,...i->...", v, v))
    theta = np.arctan2(sin_t, cos_t)  # better conditioned than arccos alone
    out = np.empty(R.shape[:-1])
    small = theta < 1e-4
    scale = np.where(small, 1.0 + theta**2 / 6.0 + 7.0 * theta**4 / 360.0,
                     theta / np.where(sin_t > 0, sin_t, 1.0))
    out[...] = scale[..., None] * v
    near_pi = theta > np.pi / 2  # the symmetric part is well conditioned for cos(theta) < 0
    if np.any(near_pi):
        Rp = R[near_pi]
        B = 0.5 * (Rp + np.swapaxes(Rp, -1, -2))        # = c I + (1-c) a a^T, c = cos(theta)
        c = cos_t[near_pi][:, None]
        diag = (np.einsum("nii->ni", B) - c) / (1.0 - c)  # = a_i^2
        k = np.argmax(diag, axis=1)
        rows = np.arange(len(k))
        col = B[rows, :, k] - c * np.eye(3)[k]          # = (1-c) a a_k
        axis = col / np.linalg.norm(col, axis=1, keepdims=True)
        vp = v[near_pi]
        sign = np.where(np.einsum("ni,ni->n", axis, vp) < 0, -1.0, 1.0)
        out[near_pi] = (sign * theta[near_pi])[:, None] * axis
    nan_rows = np.isnan(R).any(axis=(-2, -1))
    out[nan_rows] = np.nan
    return out


def average_rotations(R: ArrayLike, weights: ArrayLike | None = None) -> Array:
    """Chordal L2 mean of rotations (..., N, 3, 3) over the N axis -> (..., 3, 3).

    The weighted sum of matrices is projected back onto SO(3) by SVD (the rotation closest in
    Frobenius norm), which is the maximum-likelihood mean for isotropic noise and needs no
    iteration. NaN rotations are ignored; where no rotation has positive weight (all NaN),
    the mean is NaN.
    """
    R = check_rotations(R)
    if R.ndim < 3 or R.shape[-3] == 0:
        raise ValueError(f"R: expected (..., N>=1, 3, 3), got {R.shape}")
    w = np.ones(R.shape[:-2]) if weights is None else np.broadcast_to(
        np.asarray(weights, float), R.shape[:-2])
    good = ~np.isnan(R).any(axis=(-2, -1))
    w = np.where(good, w, 0.0)
    M = np.einsum("...n,...nij->...ij", w, np.where(good[..., None, None], R, 0.0))
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    U[..., :, 2] *= d[..., None]
    mean = U @ Vt
    mean[~(w.sum(axis=-1) > 0)] = np.nan  # nothing to average: a dropped frame stays dropped
    return mean
