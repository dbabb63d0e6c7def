"""ISB humerothoracic angles (Wu et al. 2005): plane of elevation, elevation, axial rotation.

The humerus relative to the thorax, both in ISB axes, decomposed as the Y–X–Y sequence
``R_T_H = Ry(plane) · Rx(−elevation) · Ry(axial)`` (the ISB's elevation about X is negative
for a right arm; we report it ≥ 0). Frames: the thorax's ISB axes are X
anterior, Y up, Z right; our humerus frame (z along the shaft proximally, y anterior,
x = y × z) has ISB axes X_h = y, Y_h = z, Z_h = x. Plane of elevation 0 = abduction in the
frontal plane, 90° = forward flexion. At 0 elevation (arm along the trunk) plane and axial
rotation are not separable (gimbal lock): plane 0, axial = the whole rotation about Y.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def thorax_isb_from_axes(R_axes_lab: ArrayLike) -> Array:
    """(3, 3) ISB thorax axes in the lab (columns X anterior, Y up, Z right) from the
    verification's ``R_axes_lab`` (rows: ML, AP, IS axes in the lab)."""
    A = np.asarray(R_axes_lab, dtype=float)
    return np.stack([A[1], A[2], A[0]], axis=1)


def humerus_isb(R_lab_humerus: ArrayLike) -> Array:
    """(N, 3, 3) ISB humerus axes in the lab from our humerus frames (N, 3, 3)."""
    R = np.asarray(R_lab_humerus, dtype=float)
    return R[..., [1, 2, 0]]


def yxy_angles(R: ArrayLike) -> Array:
    """(N, 3) rad ``(a, b, c)`` with ``R = Ry(a) Rx(b) Ry(c)``, ``b`` in [0, pi]."""
    R = np.asarray(R, dtype=float)
    b = np.arccos(np.clip(R[..., 1, 1], -1.0, 1.0))
    lock = np.sin(b) < 1e-9
    a = np.where(lock, 0.0, np.arctan2(R[..., 0, 1], R[..., 2, 1]))
    c = np.where(lock, np.arctan2(R[..., 0, 2], R[..., 0, 0]),
                 np.arctan2(R[..., 1, 0], -R[..., 1, 2]))
    return np.stack([a, b, c], axis=-1)


def humerothoracic_angles(R_lab_thorax_isb: ArrayLike, R_lab_humerus: ArrayLike) -> Array:
    """(N, 3) rad: plane of elevation, elevation (≥ 0), axial rotation of the humerus (our
    frames, (N, 3, 3), lab) relative to the thorax (ISB axes, (3, 3) or (N, 3, 3), lab)."""
    T = np.asarray(R_lab_thorax_isb, dtype=float)
    H = humerus_isb(R_lab_humerus)
    R_T_H = np.swapaxes(T, -1, -2) @ H
    ang = yxy_angles(R_T_H)
    # the ISB's branch has elevation <= 0 (a right arm abducts about -X): the same rotation is
    # Ry(a + pi) Rx(-b) Ry(c + pi); report that plane and axial rotation, elevation as b >= 0
    lock = np.sin(ang[..., 1]) < 1e-9
    ang[..., 0] = np.where(lock, 0.0, np.angle(np.exp(1j * (ang[..., 0] + np.pi))))
    ang[..., 2] = np.where(lock, ang[..., 2], np.angle(np.exp(1j * (ang[..., 2] + np.pi))))
    if ang.ndim == 2:
        ang[:, 0] = np.unwrap(ang[:, 0])
        ang[:, 2] = np.unwrap(ang[:, 2])
    return ang


__all__ = ["humerothoracic_angles", "humerus_isb", "thorax_isb_from_axes", "yxy_angles"]
