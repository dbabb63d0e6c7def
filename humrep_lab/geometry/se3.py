"""SE(3): homogeneous poses (..., 4, 4), inverse, composition, exp/log maps, pose differences.

``T_a_b`` is the pose of frame b in frame a. Twists are ``[v, w]`` (linear first, as pinocchio).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.geometry.so3 import _check_vectors, check_rotations, exp_so3, log_so3, skew

Array = NDArray[np.float64]


def check_poses(T: ArrayLike, name: str = "T", *, stack: bool = False) -> Array:
    """Return ``T`` as a float array (..., 4, 4); with ``stack=True`` require exactly (N, 4, 4).

    Raises ``ValueError`` naming the argument and both shapes, e.g.
    ``T_R_H: expected (N, 4, 4), got (4, 4)``.
    """
    arr = np.asarray(T, dtype=float)
    if stack:
        if arr.ndim != 3 or arr.shape[1:] != (4, 4):
            raise ValueError(f"{name}: expected (N, 4, 4), got {arr.shape}")
    elif arr.ndim < 2 or arr.shape[-2:] != (4, 4):
        raise ValueError(f"{name}: expected (..., 4, 4), got {arr.shape}")
    return arr


def make_pose(R: ArrayLike, p: ArrayLike) -> Array:
    """Homogeneous poses from rotations (..., 3, 3) and translations (..., 3), broadcast."""
    R = check_rotations(R, "R")
    p = _check_vectors(p, "p")
    lead = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    T = np.zeros((*lead, 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def rotation(T: ArrayLike) -> Array:
    """Rotation blocks (..., 3, 3) of poses (a fresh array)."""
    return check_poses(T)[..., :3, :3].copy()


def translation(T: ArrayLike) -> Array:
    """Translation columns (..., 3) of poses (a fresh array)."""
    return check_poses(T)[..., :3, 3].copy()


def inv(T: ArrayLike) -> Array:
    """Rigid inverse ``[R^T, -R^T p]``: ``inv(T_a_b) == T_b_a``. NaN propagates."""
    T = check_poses(T)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return make_pose(Rt, -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


def compose(*Ts: ArrayLike) -> Array:
    """Product ``Ts[0] @ Ts[1] @ ...`` with broadcasting, e.g. ``compose(T_R_EE, T_EE_H)``."""
    if not Ts:
        raise ValueError("compose: expected at least one pose")
    out = check_poses(Ts[0], "Ts[0]")
    for k, T in enumerate(Ts[1:], start=1):
        out = out @ check_poses(T, f"Ts[{k}]")
    return out


def is_rigid(T: ArrayLike, tol: float = 1e-6) -> NDArray[np.bool_]:
    """True where T is a proper rigid transform: R^T R = I, det R = +1, last row [0 0 0 1]."""
    T = check_poses(T)
    R = T[..., :3, :3]
    ortho = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1)) <= tol
    det = np.abs(np.linalg.det(R) - 1.0) <= tol
    row = np.abs(T[..., 3, :] - [0.0, 0.0, 0.0, 1.0]).max(axis=-1) <= tol
    return ortho & det & row & np.isfinite(T).all(axis=(-2, -1))


def _left_jacobian_terms(theta2: Array) -> tuple[Array, Array]:
    """Coefficients b, c of V = I + b K + c K^2 (K = skew(w)), with series near 0."""
    theta = np.sqrt(theta2)
    small = theta < 1e-4
    t = np.where(small, 1.0, theta)
    # (1 - cos t) / t^2 written as 2 sin^2(t/2) / t^2: no cancellation just above the series
    b = np.where(small, 0.5 - theta2 / 24.0, 0.5 * (np.sin(0.5 * t) / (0.5 * t)) ** 2)
    c = np.where(small, 1.0 / 6.0 - theta2 / 120.0, (t - np.sin(t)) / (t * t * t))
    return b, c


def exp_se3(xi: ArrayLike) -> Array:
    """Poses from twists ``[v, w]`` (..., 6): ``R = exp(w)``, ``p = V(w) v``."""
    xi = np.asarray(xi, dtype=float)
    if xi.ndim < 1 or xi.shape[-1] != 6:
        raise ValueError(f"xi: expected (..., 6), got {xi.shape}")
    v, w = xi[..., :3], xi[..., 3:]
    K = skew(w)
    b, c = _left_jacobian_terms(np.einsum("...i,...i->...", w, w))
    V = np.eye(3) + b[..., None, None] * K + c[..., None, None] * (K @ K)
    return make_pose(exp_so3(w), np.einsum("...ij,...j->...i", V, v))


def log_se3(T: ArrayLike) -> Array:
    """Twists ``[v, w]`` (..., 6) with ``exp_se3(log_se3(T)) == T`` (angle in [0, pi])."""
    T = check_poses(T)
    w = log_so3(T[..., :3, :3])
    theta2 = np.einsum("...i,...i->...", w, w)
    theta = np.sqrt(theta2)
    small = theta < 1e-4
    t = np.where(small, 1.0, theta)
    # V^-1 = I - K/2 + d K^2 with d = (1 - (t/2) cot(t/2)) / t^2
    half = 0.5 * t
    d = np.where(small, 1.0 / 12.0 + theta2 / 720.0,
                 (1.0 - half * np.cos(half) / np.sin(half)) / (t * t))
    K = skew(w)
    Vinv = np.eye(3) - 0.5 * K + d[..., None, None] * (K @ K)
    v = np.einsum("...ij,...j->...i", Vinv, T[..., :3, 3])
    return np.concatenate([v, w], axis=-1)


def pose_difference(T_a: ArrayLike, T_b: ArrayLike) -> Array:
    """Body-frame pose error ``log_se3(inv(T_a) @ T_b)`` as (..., 6) ``[v, w]``.

    Zero iff the poses are equal; ``w`` is the rotation from a to b in a's axes.
    """
    return log_se3(inv(check_poses(T_a, "T_a")) @ check_poses(T_b, "T_b"))


def extrinsic_difference(T_start: ArrayLike, T_stop: ArrayLike) -> Array:
    """Reference-pipeline pose difference ``[p_stop - p_start, rotvec(R_stop R_start^T)]``.

    Position and rotation are both expressed in the common (outer) frame: this is the error the
    reference C++ code paired with the world-aligned Jacobian (seed_pipeline.md §0).
    """
    A = check_poses(T_start, "T_start")
    B = check_poses(T_stop, "T_stop")
    dp = B[..., :3, 3] - A[..., :3, 3]
    dw = log_so3(B[..., :3, :3] @ np.swapaxes(A[..., :3, :3], -1, -2))
    return np.concatenate([dp, dw], axis=-1)


def relative_to_first(T: ArrayLike, *, body: bool = True) -> Array:
    """Motion relative to the first pose of a stack (N, 4, 4).

    ``body=True``: ``inv(T[0]) @ T[i]`` (motion in the first frame's axes, the reference's
    intrinsic ``cumFrameDiff``); ``body=False``: ``T[i] @ inv(T[0])`` (active/extrinsic).
    An empty stack returns an empty stack.
    """
    T = check_poses(T, stack=True)
    if len(T) == 0:
        return T.copy()
    T0inv = inv(T[0])
    return T0inv @ T if body else T @ T0inv


def interpolate_poses(times: ArrayLike, T: ArrayLike, new_times: ArrayLike) -> Array:
    """Poses at ``new_times`` by linear interpolation of position and slerp of rotation.

    ``times`` must be strictly increasing; ``new_times`` outside the range are clamped to the
    end poses. Each output pose lies on the geodesic between its two bracketing samples.
    """
    t = np.asarray(times, dtype=float)
    T = check_poses(T, "T", stack=True)
    tn = np.asarray(new_times, dtype=float)
    if t.ndim != 1 or len(t) != len(T):
        raise ValueError(f"times: expected ({len(T)},), got {t.shape}")
    if len(t) == 0:
        raise ValueError("T: cannot interpolate an empty trajectory")
    if len(t) == 1:
        return np.broadcast_to(T[0], (*tn.shape, 4, 4)).copy()
    if np.any(np.diff(t) <= 0):
        raise ValueError("times: expected strictly increasing values")
    tc = np.clip(tn, t[0], t[-1])
    k = np.clip(np.searchsorted(t, tc, side="right") - 1, 0, len(t) - 2)
    u = (tc - t[k]) / (t[k + 1] - t[k])
    A, B = T[k], T[k + 1]
    R_a = A[..., :3, :3]
    dR = log_so3(np.swapaxes(R_a, -1, -2) @ B[..., :3, :3])
    R = R_a @ exp_so3(u[..., None] * dR)
    p = (1.0 - u)[..., None] * A[..., :3, 3] + u[..., None] * B[..., :3, 3]
    return make_pose(R, p)
