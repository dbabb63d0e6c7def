"""Continuous joint paths through the analytic IK branches of a pose sequence.

For each of the 8 starting branches, a path follows the same shoulder and elbow solution over
time. The wrist label of the closed-form solution (θ5 ≥ 0 for wrist 0) swaps when the physical
wrist passes θ5 = 0, so each frame's wrist solution is the one continuing the previous frame
(a swap is detected from frame-to-frame distances and accumulated with a cumulative sum, no
loop over frames). Joint angles are then unwrapped over time (FANUC convention for J3) and each
joint's path is shifted by a whole number of turns to sit best inside its limits.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from humrep_lab.robot.model import JointLimits

Array = NDArray[np.float64]


def _wrapped_distance(a: Array, b: Array) -> Array:
    """Largest joint-angle difference modulo 2π, over the last axis."""
    d = np.abs(np.remainder(a - b + np.pi, 2.0 * np.pi) - np.pi)
    return d.max(axis=-1)


def follow_branches(q8: Array) -> Array:
    """Joint paths (..., M, K, 6) that start in each branch and keep the wrist continuous.

    ``q8`` is (..., M, K, 6) principal solutions per frame (NaN where unreachable), K = 8
    branches in the IK's order or any subset laid out the same way (the first half wrist 0,
    the second half the same arms with wrist 1); entry ``[..., i, b, :]`` of the result is
    frame i of the path starting in branch b.
    """
    half = q8.shape[-2] // 2
    A = q8[..., :, :half, :]                    # wrist 0 of each (shoulder, elbow)
    B = q8[..., :, half:, :]                    # wrist 1
    with np.errstate(invalid="ignore"):
        d_same = _wrapped_distance(A[..., 1:, :, :], A[..., :-1, :, :])
        d_cross = _wrapped_distance(B[..., 1:, :, :], A[..., :-1, :, :])
    swap = d_cross < d_same                     # NaN compares False: no swap
    zeros = np.zeros((*swap.shape[:-2], 1, swap.shape[-1]), dtype=np.int64)
    flipped = (np.concatenate([zeros, np.cumsum(swap, axis=-2)], axis=-2) % 2).astype(bool)
    f = flipped[..., None]
    start0 = np.where(f, B, A)
    start1 = np.where(f, A, B)
    return np.concatenate([start0, start1], axis=-2)


def unwrap_into_limits(paths: Array, limits: JointLimits) -> Array:
    """Unwrap paths (..., M, K, 6) over time and shift each joint by whole turns into limits.

    Unwrapping is done in the controller's convention (J3 = θ3 − θ2, whose range exceeds a
    turn) and the result converted back to URDF. The shift per (path, joint) maximizes the
    smallest distance to the limits over the path.
    """
    j = paths.copy()
    j[..., 2] -= j[..., 1]
    gaps = np.isnan(j)
    if gaps.any():
        # Bridge unreachable (NaN) frames with the nearest reachable value so that one gap
        # does not turn the rest of the path into NaN, unwrap, then put the gaps back.
        m = j.shape[-3]
        frame = np.arange(m).reshape((m,) + (1,) * 2)
        last = np.maximum.accumulate(np.where(gaps, -1, frame), axis=-3)
        nxt = np.flip(np.minimum.accumulate(np.flip(np.where(gaps, m, frame), axis=-3),
                                            axis=-3), axis=-3)
        src = np.where(last >= 0, last, np.minimum(nxt, m - 1))
        j = np.unwrap(np.take_along_axis(j, src, axis=-3), axis=-3)
        j[gaps] = np.nan
    else:
        j = np.unwrap(j, axis=-3)
    # 0 first: a path with no reachable frame has no margin at any shift (all -inf), and
    # argmax then keeps it at turn 0
    shifts = 2.0 * np.pi * np.array([0.0, -1.0, 1.0])
    lo, hi = limits.lower, limits.upper
    jmin = np.min(np.where(gaps, np.inf, j), axis=-3)     # over the reachable frames
    jmax = np.max(np.where(gaps, -np.inf, j), axis=-3)
    margins = np.minimum(jmin[..., None] + shifts - lo[:, None],
                         hi[:, None] - (jmax[..., None] + shifts))   # (..., K, 6, 3)
    margins = np.where(np.isnan(margins), -np.inf, margins)
    best = shifts[np.argmax(margins, axis=-1)]                        # (..., K, 6)
    j = j + best[..., None, :, :]
    j[..., 2] += j[..., 1]
    return j
