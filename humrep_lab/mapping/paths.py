"""Continuous joint paths through the analytic IK branches of a pose sequence.

For each of the 8 starting branches, a path follows the same shoulder and elbow solution over
time. The wrist label of the closed-form solution (θ5 ≥ 0 for wrist 0) swaps when the physical
wrist passes θ5 = 0, so each frame's wrist solution is the one continuing the previous frame (a
swap is detected from frame-to-frame distances of the wrist-0 labels). Joint angles are then
unwrapped over time (FANUC convention for J3) and each joint's path is shifted by a whole number
of turns to sit best inside its limits.

The per-path kernels (:func:`wrist_flips`, :func:`select_wrist`, :func:`unwrap_path`) are
compiled (numba): the
placement search calls them inside its compiled evaluation (:mod:`mapping.evaluate`), once per
placement and branch. :func:`follow_branches` and :func:`unwrap_into_limits` apply them to
stacks of paths.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from humrep_lab.kernels import kernel
from humrep_lab.robot.model import JointLimits

Array = NDArray[np.float64]
TWO_PI = 2.0 * math.pi
TURN_SHIFTS = (0.0, -TWO_PI, TWO_PI)      # 0 first: ties (and paths with no frame) keep turn 0


@kernel(cache=True, error_model="numpy")
def _wrapped_distance(a: Array, b: Array) -> float:
    """Largest joint-angle difference modulo 2π of two joint vectors (6,); NaN if any is NaN."""
    out = 0.0
    for k in range(6):
        d = abs(a[k] - b[k])
        if d > math.pi:                 # rare (a turn between labels): reduce modulo 2π
            d = abs((a[k] - b[k] + math.pi) % TWO_PI - math.pi)
        if math.isnan(d):
            return math.nan
        out = max(out, d)
    return out


@kernel(cache=True, error_model="numpy")
def wrist_flips(A: Array, B: Array, flipped: NDArray[np.bool_]) -> None:
    """Per frame (M,), into ``flipped``: whether the wrist labels of one arm are swapped
    relative to frame 0, from A/B (M, 6), its wrist-0/wrist-1 labelled solutions. A frame with
    NaN (unreachable) never counts as a swap."""
    state = False
    for i in range(A.shape[0]):
        if i > 0 and _wrapped_distance(B[i], A[i - 1]) < _wrapped_distance(A[i], A[i - 1]):
            state = not state
        flipped[i] = state


@kernel(cache=True, error_model="numpy")
def select_wrist(A: Array, B: Array, flipped: NDArray[np.bool_], start: int, out: Array) -> None:
    """The continuous path (M, 6) into ``out`` that starts with wrist ``start`` (0: A, 1: B)."""
    for i in range(A.shape[0]):
        use_b = flipped[i] != (start == 1)
        for k in range(6):
            out[i, k] = B[i, k] if use_b else A[i, k]


@kernel(cache=True, error_model="numpy")
def unwrap_path(path: Array, lower: Array, upper: Array, out: Array) -> None:
    """Unwrap a URDF joint path (M, 6) over time into ``out`` and shift each joint by whole
    turns into the FANUC-convention limits, for the largest smallest distance to them.

    Unwrapping is numpy's ``unwrap`` rule in the controller's convention (J3 = θ3 − θ2, whose
    range exceeds a turn); unreachable (NaN) frames are bridged with the nearest reachable
    value so that one gap does not void the rest, and stay NaN.
    """
    m = path.shape[0]
    for k in range(6):
        first = -1                      # first reachable frame
        for i in range(m):
            v = path[i, k] - (path[i, 1] if k == 2 else 0.0)     # FANUC joint k
            if first < 0 and not math.isnan(v):
                first = i
            out[i, k] = v
        # bridge leading gaps with the first reachable value, later gaps with the previous one
        prev = out[first, k] if first >= 0 else math.nan
        prev_bridged = prev
        acc = 0.0
        lo, hi = math.inf, -math.inf
        for i in range(m):
            v = out[i, k]
            gap = math.isnan(v)
            bridged = prev if gap else v
            if i == 0:
                unwrapped = bridged
            else:
                dd = bridged - prev_bridged
                if not abs(dd) < math.pi:   # a jump of a turn (or NaN): numpy's unwrap rule
                    ddmod = (dd + math.pi) % TWO_PI - math.pi
                    if ddmod == -math.pi and dd > 0.0:
                        ddmod = math.pi
                    acc += ddmod - dd
                unwrapped = bridged + acc
            prev_bridged = bridged
            if not gap:
                prev = v
                lo = min(lo, unwrapped)
                hi = max(hi, unwrapped)
            out[i, k] = math.nan if gap else unwrapped
        best, best_margin = 0.0, -math.inf
        for shift in TURN_SHIFTS:
            margin = min(lo + shift - lower[k], upper[k] - (hi + shift))
            if margin > best_margin:
                best, best_margin = shift, margin
        for i in range(m):
            out[i, k] += best
    for i in range(m):
        out[i, 2] += out[i, 1]


@kernel("f8[:, :, :, ::1](f8[:, :, :, ::1])",
        cache=True, error_model="numpy")
def _follow_stack(q8: Array) -> Array:
    out = np.empty_like(q8)
    half = q8.shape[2] // 2
    flipped = np.empty(q8.shape[1], dtype=np.bool_)
    path = np.empty((q8.shape[1], 6))
    for b in range(q8.shape[0]):
        for a in range(half):
            A = np.ascontiguousarray(q8[b, :, a])
            B = np.ascontiguousarray(q8[b, :, a + half])
            wrist_flips(A, B, flipped)
            for start in range(2):
                select_wrist(A, B, flipped, start, path)
                out[b, :, a + half * start] = path
    return out


@kernel("f8[:, :, :, ::1](f8[:, :, :, ::1], f8[::1], f8[::1])",
        cache=True, error_model="numpy")
def _unwrap_stack(paths: Array, lower: Array, upper: Array) -> Array:
    out = np.empty_like(paths)
    path = np.empty((paths.shape[1], 6))
    for b in range(paths.shape[0]):
        for k in range(paths.shape[2]):
            unwrap_path(np.ascontiguousarray(paths[b, :, k]), lower, upper, path)
            out[b, :, k] = path
    return out


def follow_branches(q8: Array) -> Array:
    """Joint paths (..., M, K, 6) that start in each branch and keep the wrist continuous.

    ``q8`` is (..., M, K, 6) principal solutions per frame (NaN where unreachable), K = 8
    branches in the IK's order or any subset laid out the same way (the first half wrist 0,
    the second half the same arms with wrist 1); entry ``[..., i, b, :]`` of the result is
    frame i of the path starting in branch b.
    """
    q8 = np.asarray(q8, dtype=float)
    stack = np.ascontiguousarray(q8.reshape((-1, *q8.shape[-3:])))
    return _follow_stack(stack).reshape(q8.shape)


def unwrap_into_limits(paths: Array, limits: JointLimits) -> Array:
    """Unwrap paths (..., M, K, 6) over time and shift each joint by whole turns into limits
    (see :func:`unwrap_path`); URDF convention in and out."""
    paths = np.asarray(paths, dtype=float)
    stack = np.ascontiguousarray(paths.reshape((-1, *paths.shape[-3:])))
    return _unwrap_stack(stack, limits.lower, limits.upper).reshape(paths.shape)
