"""ISB segment frames (Wu et al. 2005) and joint centres from marker trajectories.

Pure functions: markers are (N, 3) arrays (any length unit, lab frame), poses come out as
(N, 4, 4). NaN markers give NaN poses for those frames.

Frames:

* **Thorax** (ISB): origin IJ; Y from mid(PX, T8) to mid(IJ, C7) (up); Z normal to the plane
  (IJ, C7, mid(PX, T8)) pointing right; X = Y × Z (forward).
* **Humerus** (ours: ISB relabelled so that z is the shaft): origin GH; z = ISB Y_h from the
  elbow centre to GH (proximal); y = ISB X_h (anterior); x = y × z = ISB Z_h (to the subject's
  right for both arms: lateral for a right arm, medial for a left one). This is the reference
  pipeline's humerus frame for a right arm (x lateral, y anterior, z superior).
  ``humerus_frame_epicondyles`` takes y normal to the plane (EL, EM, GH) (ISB option 1);
  ``humerus_frame_forearm`` takes y along the forearm component normal to the shaft (ISB
  option 2, well conditioned only when the elbow is flexed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.geometry import make_pose
from humrep_lab.motion.trajectory import Side

Array = NDArray[np.float64]


def _pts(x: ArrayLike, name: str) -> Array:
    a = np.asarray(x, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name}: expected (N, 3), got {a.shape}")
    return a


def unit(v: ArrayLike) -> Array:
    """Unit vectors along the last axis (NaN for zero vectors)."""
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, v / n, np.nan)


def frame_from_zy(origin: ArrayLike, z: ArrayLike, y_hint: ArrayLike) -> Array:
    """Right-handed frames (N, 4, 4): z along ``z``; y = the part of ``y_hint`` normal to z;
    x = y × z."""
    o = _pts(origin, "origin")
    ez = unit(_pts(z, "z"))
    yh = _pts(y_hint, "y_hint")
    ey = unit(yh - np.sum(yh * ez, axis=1, keepdims=True) * ez)
    ex = np.cross(ey, ez)
    return make_pose(np.stack([ex, ey, ez], axis=-1), o)


def thorax_frame(IJ: ArrayLike, PX: ArrayLike, C7: ArrayLike, T8: ArrayLike) -> Array:
    """ISB thorax poses (N, 4, 4): origin IJ, X forward, Y up, Z right."""
    ij, px, c7, t8 = (_pts(a, n) for a, n in ((IJ, "IJ"), (PX, "PX"), (C7, "C7"), (T8, "T8")))
    low = 0.5 * (px + t8)
    ey = unit(0.5 * (ij + c7) - low)
    ez = unit(np.cross(c7 - ij, low - ij))
    ex = np.cross(ey, ez)
    return make_pose(np.stack([ex, ey, ez], axis=-1), ij)


def _right_of(EL: Array, EM: Array, side: Side) -> Array:
    if side not in ("right", "left"):
        raise ValueError(f"side: expected 'right' or 'left', got {side!r}")
    return EL - EM if side == "right" else EM - EL


def humerus_frame_epicondyles(GH: ArrayLike, EL: ArrayLike, EM: ArrayLike,
                              side: Side = "right") -> Array:
    """Humerus poses (N, 4, 4) from GH and the epicondyles (ISB option 1, z = shaft).

    z = GH - mid(EL, EM); y = z × r with r the epicondyle axis pointing right (EL - EM for a
    right arm); x = y × z.
    """
    gh, el, em = _pts(GH, "GH"), _pts(EL, "EL"), _pts(EM, "EM")
    z = gh - 0.5 * (el + em)
    y = np.cross(unit(z), _right_of(el, em, side))
    return frame_from_zy(gh, z, y)


def humerus_frame_forearm(GH: ArrayLike, EC: ArrayLike, WC: ArrayLike) -> Array:
    """Humerus poses (N, 4, 4) from GH, elbow centre EC and wrist centre WC (ISB option 2):
    z = GH - EC, y = the forearm (WC - EC) component normal to z, x = y × z."""
    gh, ec, wc = _pts(GH, "GH"), _pts(EC, "EC"), _pts(WC, "WC")
    return frame_from_zy(gh, gh - ec, wc - ec)


def elbow_flexion(GH: ArrayLike, EC: ArrayLike, WC: ArrayLike) -> Array:
    """Elbow flexion angle (N,) rad: 0 with the forearm in line with the upper arm."""
    gh, ec, wc = _pts(GH, "GH"), _pts(EC, "EC"), _pts(WC, "WC")
    c = np.sum(unit(ec - gh) * unit(wc - ec), axis=1)
    return np.arccos(np.clip(c, -1.0, 1.0))


def point_in_frame(T: ArrayLike, offset: ArrayLike) -> Array:
    """Points (N, 3) at a fixed ``offset`` (3,) or (N, 3) expressed in frames T (N, 4, 4)."""
    T = np.asarray(T, dtype=float)
    off = np.broadcast_to(np.asarray(offset, dtype=float), (len(T), 3))
    return np.einsum("nij,nj->ni", T[:, :3, :3], off) + T[:, :3, 3]


@dataclass(frozen=True, eq=False)
class CentreResult:
    """A joint centre between two tracked segments (SCoRE, Ehrig et al. 2006).

    ``c_a``/``c_b`` (3,) are the centre in the local frames of segments a and b; ``rms`` the
    RMS distance between the two per-frame estimates ``T_a c_a`` and ``T_b c_b`` (units of the
    input); ``n_frames`` the frames used.
    """

    c_a: Array
    c_b: Array
    rms: float
    n_frames: int


def score_centre(T_a: ArrayLike, T_b: ArrayLike) -> CentreResult:
    """Symmetrical centre of rotation of segment b relative to a (linear least squares).

    Solves ``R_a c_a + t_a = R_b c_b + t_b`` over all frames with finite poses.
    Raises ``ValueError`` with fewer than 3 finite frames or a degenerate (too small) motion.
    """
    Ta, Tb = np.asarray(T_a, dtype=float), np.asarray(T_b, dtype=float)
    if Ta.shape != Tb.shape or Ta.ndim != 3 or Ta.shape[1:] != (4, 4):
        raise ValueError(f"T_a, T_b: expected two (N, 4, 4), got {Ta.shape}, {Tb.shape}")
    ok = np.isfinite(Ta).all((1, 2)) & np.isfinite(Tb).all((1, 2))
    if ok.sum() < 3:
        raise ValueError("score_centre: fewer than 3 frames with finite poses")
    Ta, Tb = Ta[ok], Tb[ok]
    A = np.concatenate([Ta[:, :3, :3], -Tb[:, :3, :3]], axis=2).reshape(-1, 6)
    b = (Tb[:, :3, 3] - Ta[:, :3, 3]).reshape(-1)
    x, _, rank, _ = np.linalg.lstsq(A, b, rcond=None)
    if rank < 6:
        raise ValueError("score_centre: the relative motion does not define a centre")
    d = (A @ x - b).reshape(-1, 3)
    rms = float(np.sqrt(np.mean(np.sum(d**2, axis=1))))
    return CentreResult(c_a=x[:3], c_b=x[3:], rms=rms, n_frames=int(ok.sum()))
