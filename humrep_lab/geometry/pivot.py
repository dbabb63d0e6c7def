"""Pivot (tip) calibration of a tracked probe by linear least squares.

The probe's tip rests in a divot while the probe is swivelled. For every pose ``T_OT_probe``
(rotation ``R_i``, translation ``t_i``) the tip is at the same point::

    R_i · p_tip + t_i = p_pivot      ⇔      [R_i  −I] [p_tip; p_pivot] = −t_i

Stacking the N poses gives a 3N × 6 system solved in one step (Yaniv 2015's "algebraic one
step"). ``p_tip`` is the tip in the probe frame, ``p_pivot`` the divot in the tracker frame;
the residual of each pose is the distance of its predicted tip from ``p_pivot``. The system has
full rank only if the probe turns about two or more axes; the condition number says how well.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from humrep_lab.errors import HumrepError
from humrep_lab.geometry.se3 import check_poses
from humrep_lab.geometry.so3 import average_rotations, log_so3


class PivotError(HumrepError, ValueError):
    """Too few usable poses for a pivot calibration."""


@dataclass(frozen=True, eq=False)
class PivotResult:
    """A pivot calibration (m) and its quality."""

    tip_probe_m: np.ndarray     # (3,) tip in the probe frame
    pivot_m: np.ndarray         # (3,) divot in the tracker frame
    residuals_m: np.ndarray     # (N,) distance of each pose's predicted tip from the pivot
    rms_m: float
    max_m: float
    n_poses: int
    rotation_span_deg: float    # largest angle of a pose from the mean orientation
    condition: float            # of the stacked 3N × 6 matrix
    threshold_m: float
    passed: bool
    reason: str                 # why it failed ("" when passed)


def pivot_calibration(T_OT_probe: ArrayLike, *, threshold_m: float = 0.5e-3,
                      min_span_deg: float = 15.0, max_condition: float = 1e4) -> PivotResult:
    """Tip offset and pivot point from probe poses (N, 4, 4) in m; NaN poses are left out.

    Passes when the RMS residual is at most ``threshold_m``, the poses span at least
    ``min_span_deg`` from their mean orientation and the system's condition number is at most
    ``max_condition`` (a probe turned about one axis only cannot locate the tip along it).
    """
    T = check_poses(T_OT_probe, "T_OT_probe", stack=True)
    T = T[np.isfinite(T).all(axis=(1, 2))]
    n = len(T)
    if n < 3:
        raise PivotError(f"pivot calibration: {n} usable poses (expected at least 3)")
    R, t = T[:, :3, :3], T[:, :3, 3]
    A = np.concatenate([R, np.broadcast_to(-np.eye(3), (n, 3, 3))], axis=2).reshape(3 * n, 6)
    b = -t.reshape(3 * n)
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    sv = np.linalg.svd(A, compute_uv=False)
    condition = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    tip, pivot = x[:3], x[3:]
    resid = np.linalg.norm(np.einsum("nij,j->ni", R, tip) + t - pivot, axis=1)
    rms = float(np.sqrt(np.mean(resid ** 2)))
    R_mean = average_rotations(R)
    span = float(np.degrees(np.linalg.norm(log_so3(np.swapaxes(R, 1, 2) @ R_mean), axis=1).max()))
    reasons = []
    if rms > threshold_m:
        reasons.append(f"RMS residual {rms * 1e3:.3f} mm > {threshold_m * 1e3:g} mm")
    if span < min_span_deg:
        reasons.append(f"poses span {span:.1f}° < {min_span_deg:g}°: swivel the probe more")
    if condition > max_condition:
        reasons.append(f"condition {condition:.3g} > {max_condition:g}: swivel the probe about "
                       "two axes")
    return PivotResult(tip, pivot, resid, rms, float(resid.max()), n, span, condition,
                       threshold_m, not reasons, "; ".join(reasons))
