"""Vectorized forward kinematics and Jacobians of the URDF chain, over (N, 6) configurations.

Joints are in the URDF convention (rad). Poses are expressed in the FANUC world frame ``base``
unless stated. The implementation chains the URDF joint origins and axis rotations for all N
configurations at once (six fixed steps, never a loop over N); pinocchio is the independent
reference it is tested against.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.robot.model import RobotModel

Array = NDArray[np.float64]
JacobianFrame = Literal["local", "local_world_aligned", "world"]


def check_joints(q: ArrayLike, name: str = "q") -> Array:
    """Return ``q`` as a float array (..., 6) or raise ``ValueError`` naming it."""
    arr = np.asarray(q, dtype=float)
    if arr.ndim < 1 or arr.shape[-1] != 6:
        raise ValueError(f"{name}: expected (..., 6) joint values, got {arr.shape}")
    return arr


def _axis_rotations(axis: Array, angle: Array) -> Array:
    """Rotations (..., 3, 3) about a fixed unit ``axis`` by ``angle`` (Rodrigues)."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s = np.sin(angle)[..., None, None]
    c = np.cos(angle)[..., None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def _rotate_columns(cols: list[Array], axis: Array, angle: Array) -> list[Array]:
    """Columns of ``R @ Rot(axis, angle)`` given the columns of R, each (..., 3).

    About a principal axis (+-x, +-y, +-z: every M-20iA joint) only two columns mix, which is
    several times cheaper than a stacked 3x3 matmul; any other axis takes the general path.
    """
    k = int(np.argmax(np.abs(axis)))
    if abs(abs(axis[k]) - 1.0) > 1e-15:
        Rq = _axis_rotations(axis, angle)
        return [sum(cols[m] * Rq[..., m, j, None] for m in range(3)) for j in range(3)]
    i, j = (k + 1) % 3, (k + 2) % 3
    c = np.cos(angle)[..., None]
    s = np.sin(angle)[..., None] * np.sign(axis[k])
    out = list(cols)
    out[i] = c * cols[i] + s * cols[j]
    out[j] = c * cols[j] - s * cols[i]
    return out


def _apply(cols: list[Array], v: Array) -> Array:
    """``R @ v`` for a constant vector v, from the columns of R; zero entries cost nothing."""
    out = 0.0
    for m in range(3):
        if v[m] != 0.0:
            out = out + cols[m] * v[m]
    return np.broadcast_to(out, cols[0].shape) if np.isscalar(out) else out


def _times_constant(cols: list[Array], M: Array) -> list[Array]:
    """Columns of ``R @ M`` for a constant 3x3 M (identity is free)."""
    if np.array_equal(M, np.eye(3)):
        return cols
    return [_apply(cols, M[:, j]) for j in range(3)]


def _chain(model: RobotModel, q: Array, keep: bool) -> tuple[list[list[Array]], list[Array]]:
    """Rotation columns and origins of each joint frame (after its rotation) and of tool0."""
    ch = model.chain
    lead = (*q.shape[:-1], 3)
    cols = [np.broadcast_to(ch.T_base_root[:3, j], lead) for j in range(3)]
    p = np.broadcast_to(ch.T_base_root[:3, 3], lead)
    frames_R, frames_p = [], []
    for i in range(6):
        o = ch.origins[i]
        p = p + _apply(cols, o[:3, 3])
        cols = _rotate_columns(_times_constant(cols, o[:3, :3]), ch.axes[i], q[..., i])
        if keep:
            frames_R.append(cols)
            frames_p.append(p)
    p = p + _apply(cols, ch.T_last_tool[:3, 3])
    cols = _times_constant(cols, ch.T_last_tool[:3, :3])
    frames_R.append(cols)
    frames_p.append(p)
    return frames_R, frames_p


def joint_frames(model: RobotModel, q: ArrayLike) -> tuple[Array, Array]:
    """World rotations (..., 7, 3, 3) and origins (..., 7, 3) of joints 1-6 and the tool frame.

    Entry i < 6 is joint i's frame *after* its rotation (its axis is ``chain.axes[i]`` in it);
    entry 6 is ``tool0``. All in ``base``.
    """
    q = check_joints(q)
    frames_R, frames_p = _chain(model, q, keep=True)
    Rs = np.stack([np.stack(cols, axis=-1) for cols in frames_R], axis=-3)
    return Rs, np.stack(frames_p, axis=-2)


def fk(model: RobotModel, q: ArrayLike, T_tool0_tip: ArrayLike | None = None) -> Array:
    """``T_base_tool0`` (..., 4, 4) for joints q (..., 6); with ``T_tool0_tip``, ``T_base_tip``.

    >>> from humrep_lab.robot.model import m20ia
    >>> import numpy as np
    >>> np.round(fk(m20ia(), np.zeros(6))[:3, 3], 6)   # zero pose: X 1085, Z 1040 mm
    array([1.085, 0.   , 1.04 ])
    """
    q = check_joints(q)
    frames_R, frames_p = _chain(model, q, keep=False)
    cols, p = frames_R[-1], frames_p[-1]
    T = np.zeros((*q.shape[:-1], 4, 4))
    for j in range(3):
        T[..., :3, j] = cols[j]
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    if T_tool0_tip is not None:
        T = T @ np.asarray(T_tool0_tip, dtype=float)
    return T


def jacobian(model: RobotModel, q: ArrayLike, frame: JacobianFrame = "local_world_aligned",
             T_tool0_tip: ArrayLike | None = None) -> Array:
    """Jacobians (..., 6, 6) of the tool (or tip) frame, rows ``[linear; angular]``.

    ``frame`` has pinocchio's meaning: ``"local_world_aligned"`` gives the velocity of the frame
    origin and the angular velocity, both in ``base`` axes (the textbook geometric Jacobian);
    ``"local"`` the same twist in the frame's own axes; ``"world"`` the spatial twist (linear part
    = velocity of the body point at the ``base`` origin), in ``base`` axes.
    """
    Rs, ps = joint_frames(model, q)
    ch = model.chain
    z = np.einsum("...kij,kj->...ki", Rs[..., :6, :, :], ch.axes)   # joint axes in base (...,6,3)
    R_tip, p_tip = Rs[..., 6, :, :], ps[..., 6, :]
    if T_tool0_tip is not None:
        T_tt = np.asarray(T_tool0_tip, dtype=float)
        p_tip = p_tip + R_tip @ T_tt[:3, 3]
        R_tip = R_tip @ T_tt[:3, :3]
    J = np.empty((*z.shape[:-2], 6, 6))
    if frame == "world":
        lin = np.cross(ps[..., :6, :], z)            # -z x p = p x z: velocity at base origin
    elif frame in ("local_world_aligned", "local"):
        lin = np.cross(z, p_tip[..., None, :] - ps[..., :6, :])
    else:
        raise ValueError(
            f"frame: expected 'local', 'local_world_aligned' or 'world', got {frame!r}")
    J[..., :3, :] = np.swapaxes(lin, -1, -2)
    J[..., 3:, :] = np.swapaxes(z, -1, -2)
    if frame == "local":
        Rt = np.swapaxes(R_tip, -1, -2)
        J[..., :3, :] = Rt @ J[..., :3, :]
        J[..., 3:, :] = Rt @ J[..., 3:, :]
    return J
