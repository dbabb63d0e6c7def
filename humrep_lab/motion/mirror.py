"""Left arms in the right-arm convention: mirror a trial through the body's sagittal plane.

Our humerus frame (``motion/isb.py``) has z proximal along the shaft, y anterior and x = y × z
to the subject's right for *both* arms, so it is right-handed for both; the price is that for a
left arm x points medially, and a positive rotation about z (axial rotation, and the torsional
moment about the shaft) turns the anterior axis towards the subject's left, i.e. *externally*
for a left arm and *internally* for a right one. Pooled with right arms, left-arm axial
rotations and torsions would therefore carry the opposite anatomical meaning.

:func:`mirror_to_right` removes that: it reflects positions through the sagittal plane
``S = I - 2 n nᵀ`` (n: the subject's right, from the thorax, horizontal; the plane through the
mean thorax origin), and maps each frame with ``R' = S R D`` where ``D`` flips the axis normal
to the plane in the segment (humerus x, thorax Z): the result is a proper rotation, the mirrored
left humerus has x lateral like a right one, and flexion, abduction and axial rotation keep
their anatomical sign. Gravity is vertical and the plane vertical, so the loads of the mirrored
motion are the mirror images of the original's (torsion included, with the right-arm sign).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.errors import InputFormatError
from humrep_lab.motion.trajectory import Trajectory

Array = NDArray[np.float64]

FLIP_HUMERUS_X = np.diag([-1.0, 1.0, 1.0])
FLIP_THORAX_Z = np.diag([1.0, 1.0, -1.0])      # ISB thorax: Z to the right


def sagittal_plane(traj: Trajectory) -> tuple[Array, Array]:
    """(point, unit normal to the subject's right) of the sagittal plane, from the thorax:
    the mean of its Z axis (ISB: right) made horizontal, through the mean thorax origin."""
    if traj.T_lab_thorax is None:
        raise InputFormatError("no thorax poses: the sagittal plane is unknown",
                               path=traj.source or None, field="thorax",
                               expected="a trial with a thorax, or mirror_to_right(normal=...)")
    T = traj.T_lab_thorax
    ok = np.isfinite(T).all(axis=(1, 2))
    n = T[ok, :3, 2].mean(axis=0)
    n[2] = 0.0                                   # z-up lab: the plane is vertical
    norm = np.linalg.norm(n)
    if not ok.any() or norm < 1e-6:
        raise InputFormatError("the thorax gives no horizontal left-right direction",
                               path=traj.source or None, field="thorax")
    return T[ok, :3, 3].mean(axis=0), n / norm


MIRROR_OPERATION = {"op": "mirror_to_right", "plane": "sagittal, from the thorax",
                    "note": "left arm mirrored: axial rotation and torsion have the right-arm "
                            "sign"}
"""How a mirrored trial's provenance records the mirroring (first of its operations)."""


def mirror_to_right(traj: Trajectory, *, normal: ArrayLike | None = None,
                    point: ArrayLike | None = None) -> Trajectory:
    """A left-arm trial as the right arm of the mirrored subject (module docstring); a right
    arm (or a trial of unknown side) is returned unchanged. ``normal``/``point`` give the
    sagittal plane (lab frame, m) when the trial has no thorax."""
    if traj.side != "left":
        return traj
    if normal is None:
        c, n = sagittal_plane(traj)
    else:
        n = np.asarray(normal, dtype=float)
        n = n / np.linalg.norm(n)
        c = np.zeros(3) if point is None else np.asarray(point, dtype=float)
    S = np.eye(3) - 2.0 * np.outer(n, n)

    def reflect(T: Array, D: Array) -> Array:
        out = T.copy()
        out[:, :3, :3] = S @ T[:, :3, :3] @ D
        out[:, :3, 3] = (T[:, :3, 3] - c) @ S.T + c
        return out

    thorax = None if traj.T_lab_thorax is None else reflect(traj.T_lab_thorax, FLIP_THORAX_Z)
    return traj.replace(T_lab_humerus=reflect(traj.T_lab_humerus, FLIP_HUMERUS_X),
                        T_lab_thorax=thorax, side="right")
