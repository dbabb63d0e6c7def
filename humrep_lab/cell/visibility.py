"""Can the tracker see the hemisphere on the flange? One description, compiled for the mapping.

The tracker (OT, an Optotrak-type camera bar: its −z axis looks at the scene) sits at
``T_R_OT`` in the robot base (R, FANUC world). The hemisphere rigid body (HS) sits at
``T_EE_HS`` on the flange; its markers (K, 3) m and unit LED normals (K, 3) are given in HS
(the tracker's rigid-body definition: passed in as arrays, no import of ``instruments``).
A marker is **visible** when it is in front of the camera (``z_OT < 0``) and the angle
between its LED normal and the direction to the camera is within the LED's cone
(:data:`DEFAULT_CONE_DEG`, the simulated tracker's value). The body is **tracked** at a frame
when at least ``min_visible`` markers are visible (default :func:`default_min_visible`).

The figure the placement search constrains is continuous in the placement: the **visibility
margin** at a frame is the cone half-angle minus the angle of the ``min_visible``-th best
facing marker (rad; behind the camera: π); ≥ 0 ⇔ enough markers visible. The motion is
visible when the smallest margin over the frames is at least ``margin_deg`` (a reserve for
the calibration error of ``T_R_OT`` and ``T_EE_HS``).

:func:`visibility_arrays` gives the compiled evaluation's arguments (markers and normals in
the flange frame, the camera in ``base_link``); :func:`marker_angles` and
:func:`trajectory_visibility` recompute everything with numpy from flange poses (report,
tests).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.errors import InputFormatError
from humrep_lab.kernels import kernel

Array = NDArray[np.float64]
DEFAULT_CONE_DEG = 60.0
DEFAULT_MARGIN_DEG = 5.0


def default_min_visible(n_markers: int) -> int:
    """Markers needed to keep a rigid body tracked: half of them, at least 3 (a pose needs
    3 non-collinear markers), at most all: 4 of the hemisphere's 7."""
    return min(n_markers, max(3, math.ceil(n_markers / 2)))


def _pose(T: ArrayLike, field: str) -> tuple[tuple[float, ...], ...]:
    A = np.asarray(T, dtype=float)
    if A.shape != (4, 4) or not np.isfinite(A).all() or not np.allclose(
            A[:3, :3] @ A[:3, :3].T, np.eye(3), atol=1e-6) or not np.allclose(
            A[3], [0, 0, 0, 1]):
        raise InputFormatError(f"shape {A.shape}", field=field, expected="a rigid 4x4 pose")
    return tuple(tuple(float(v) for v in r) for r in A)


@dataclass(frozen=True, eq=False)
class Visibility:
    """The tracker, the hemisphere on the flange and when it counts as seen (module doc).

    ``T_R_OT`` (4, 4) tracker in base, m; ``T_EE_HS`` (4, 4) hemisphere on tool0, m;
    ``markers_m``/``normals`` (K, 3) in HS; ``cone_deg`` LED half-angle; ``min_visible``
    (None: :func:`default_min_visible`); ``margin_deg`` reserve on the margin."""

    T_R_OT: ArrayLike
    T_EE_HS: ArrayLike
    markers_m: ArrayLike
    normals: ArrayLike
    cone_deg: float = DEFAULT_CONE_DEG
    min_visible: int | None = None
    margin_deg: float = DEFAULT_MARGIN_DEG

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "T_R_OT", np.asarray(_pose(self.T_R_OT, "visibility.T_R_OT")))
        set_(self, "T_EE_HS", np.asarray(_pose(self.T_EE_HS, "visibility.T_EE_HS")))
        m = np.array(self.markers_m, dtype=float)
        n = np.array(self.normals, dtype=float)
        if m.ndim != 2 or m.shape[1] != 3 or len(m) < 3 or n.shape != m.shape \
                or not (np.isfinite(m).all() and np.isfinite(n).all()):
            raise InputFormatError(f"markers {m.shape}, normals {n.shape}",
                                   field="visibility.markers",
                                   expected="(K, 3) finite markers and normals, K >= 3")
        norm = np.linalg.norm(n, axis=1)
        if not (norm > 1e-9).all():
            raise InputFormatError("a zero LED normal", field="visibility.normals")
        set_(self, "markers_m", m)
        set_(self, "normals", n / norm[:, None])
        if not (math.isfinite(self.cone_deg) and 0.0 < self.cone_deg < 180.0):
            raise InputFormatError(f"{self.cone_deg!r}", field="visibility.cone_deg",
                                   expected="0 < cone < 180 deg")
        if not (math.isfinite(self.margin_deg) and 0.0 <= self.margin_deg < self.cone_deg):
            raise InputFormatError(f"{self.margin_deg!r}", field="visibility.margin_deg",
                                   expected="0 <= margin < cone deg")
        k = default_min_visible(len(m)) if self.min_visible is None else int(self.min_visible)
        if not 1 <= k <= len(m):
            raise InputFormatError(f"{self.min_visible!r}", field="visibility.min_visible",
                                   expected=f"1..{len(m)} markers")
        set_(self, "min_visible", k)

    @property
    def n_markers(self) -> int:
        return len(self.markers_m)

    @property
    def margin(self) -> float:
        """The required visibility margin, rad."""
        return math.radians(self.margin_deg)

    def as_dict(self) -> dict:
        """JSON-able description (for reports)."""
        return {"T_R_OT": self.T_R_OT.tolist(), "T_EE_HS": self.T_EE_HS.tolist(),
                "markers_m": self.markers_m.tolist(), "normals": self.normals.tolist(),
                "cone_deg": self.cone_deg, "min_visible": self.min_visible,
                "margin_deg": self.margin_deg}


def visibility_arrays(vis: Visibility | None, T_base_root: ArrayLike) -> tuple[Array, Array]:
    """Arguments of the compiled evaluation: ``prm`` (8,) = camera origin (3) and OT z axis
    (3) in ``base_link``, cone half-angle (rad), ``min_visible``; ``body`` (K, 6) = markers
    and normals in the flange (tool0) frame. Off (``vis`` None): K = 0."""
    if vis is None:
        return np.zeros(8), np.zeros((0, 6))
    T_root_OT = np.linalg.inv(np.asarray(T_base_root, dtype=float)) @ vis.T_R_OT
    T = vis.T_EE_HS
    body = np.column_stack([vis.markers_m @ T[:3, :3].T + T[:3, 3], vis.normals @ T[:3, :3].T])
    prm = np.r_[T_root_OT[:3, 3], T_root_OT[:3, 2], math.radians(vis.cone_deg),
                vis.min_visible]
    return np.ascontiguousarray(prm), np.ascontiguousarray(body)


@kernel(cache=True)
def frame_visibility(T: Array, prm: Array, body: Array, scratch: Array) -> float:
    """Visibility margin (rad) at one flange pose ``T`` (4, 4) in ``base_link``, from the
    arrays of :func:`visibility_arrays`; ``scratch`` (K,). NaN pose: NaN."""
    K = body.shape[0]
    for k in range(K):
        p0 = T[0, 0] * body[k, 0] + T[0, 1] * body[k, 1] + T[0, 2] * body[k, 2] + T[0, 3]
        p1 = T[1, 0] * body[k, 0] + T[1, 1] * body[k, 1] + T[1, 2] * body[k, 2] + T[1, 3]
        p2 = T[2, 0] * body[k, 0] + T[2, 1] * body[k, 1] + T[2, 2] * body[k, 2] + T[2, 3]
        n0 = T[0, 0] * body[k, 3] + T[0, 1] * body[k, 4] + T[0, 2] * body[k, 5]
        n1 = T[1, 0] * body[k, 3] + T[1, 1] * body[k, 4] + T[1, 2] * body[k, 5]
        n2 = T[2, 0] * body[k, 3] + T[2, 1] * body[k, 4] + T[2, 2] * body[k, 5]
        d0, d1, d2 = prm[0] - p0, prm[1] - p1, prm[2] - p2
        if -(d0 * prm[3] + d1 * prm[4] + d2 * prm[5]) >= 0.0:
            scratch[k] = math.pi                       # behind the camera
        else:
            c = (n0 * d0 + n1 * d1 + n2 * d2) / math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            if math.isnan(c):
                return math.nan
            scratch[k] = math.acos(min(1.0, max(-1.0, c)))
    for k in range(1, K):                              # insertion sort: K is small (7)
        v = scratch[k]
        j = k - 1
        while j >= 0 and scratch[j] > v:
            scratch[j + 1] = scratch[j]
            j -= 1
        scratch[j + 1] = v
    return prm[6] - scratch[int(prm[7]) - 1]


def marker_angles(vis: Visibility, T_R_EE: ArrayLike) -> Array:
    """Angle (N, K) rad between each LED normal and the direction to the camera for flange
    poses ``T_R_EE`` (N, 4, 4) in base; π for a marker behind the camera; NaN poses: NaN."""
    T = np.asarray(T_R_EE, dtype=float) @ vis.T_EE_HS
    p = np.einsum("nij,kj->nki", T[:, :3, :3], vis.markers_m) + T[:, None, :3, 3]
    n = np.einsum("nij,kj->nki", T[:, :3, :3], vis.normals)
    d = vis.T_R_OT[:3, 3] - p
    with np.errstate(invalid="ignore"):
        c = np.einsum("nki,nki->nk", n, d) / np.linalg.norm(d, axis=-1)
        ang = np.arccos(np.clip(c, -1.0, 1.0))
        behind = np.einsum("nki,i->nk", -d, vis.T_R_OT[:3, 2]) >= 0.0
    return np.where(behind & np.isfinite(ang), math.pi, ang)


@dataclass(frozen=True)
class VisibilityCheck:
    """Visibility of a motion: per frame (N,) margin rad and visible-marker count, the worst
    frame (−1: none) and its figures; ``visible`` = the smallest margin ≥ the required one."""

    margin_per_frame: Array
    visible_per_frame: NDArray[np.int_]
    frame: int
    min_margin: float
    n_visible: int
    required: Visibility

    @property
    def visible(self) -> bool:
        return bool(np.isfinite(self.min_margin) and self.min_margin >= self.required.margin)

    @property
    def worst_angle_deg(self) -> float:
        """Angle (deg) of the ``min_visible``-th best facing marker at the worst frame."""
        return self.required.cone_deg - math.degrees(self.min_margin)

    def describe(self, times: ArrayLike) -> str:
        """``hemisphere visible on 2 of 7 markers at t = 1.200 s (frame 120), 4 needed ...``"""
        v = self.required
        t = float(np.asarray(times)[self.frame])
        return (f"hemisphere visible on {self.n_visible} of {v.n_markers} markers at "
                f"t = {t:.3f} s (frame {self.frame}), {v.min_visible} needed: the "
                f"{_ordinal(v.min_visible)} best faces the tracker at "
                f"{self.worst_angle_deg:.1f} deg (cone {v.cone_deg:g} deg, margin "
                f"{v.margin_deg:g} deg)")


def _ordinal(k: int) -> str:
    return f"{k}{'th' if 10 <= k % 100 <= 20 else {1: 'st', 2: 'nd', 3: 'rd'}.get(k % 10, 'th')}"


def trajectory_visibility(vis: Visibility, T_R_EE: ArrayLike) -> VisibilityCheck:
    """Visibility of flange poses ``T_R_EE`` (N, 4, 4) in base (e.g. ``fk(model, q)``)."""
    ang = marker_angles(vis, T_R_EE)
    cone = math.radians(vis.cone_deg)
    count = np.sum(ang <= cone, axis=1)
    kth = np.sort(ang, axis=1)[:, vis.min_visible - 1]      # NaN sorts last: NaN rows stay NaN
    margin = cone - kth
    known = np.isfinite(margin)
    if not known.any():
        return VisibilityCheck(margin, count, -1, float("nan"), 0, vis)
    i = int(np.flatnonzero(known)[np.argmin(margin[known])])
    return VisibilityCheck(margin, count, i, float(margin[i]), int(count[i]), vis)


# -- files -------------------------------------------------------------------------------
def read_pose(path: str | Path) -> Array:
    """One pose (4, 4) m from a CSV row: 16 numbers (4x4 row-major, m) or XYZWPR (x, y, z mm,
    w, p, r deg, optional header) — the tool-frame formats of :mod:`motion.formats.seed`."""
    from humrep_lab.motion.formats.seed import read_tool_frames, read_tool_frames_xyzwpr

    try:
        T = read_tool_frames(path)
    except InputFormatError as first:
        try:
            T = read_tool_frames_xyzwpr(path)
        except InputFormatError:
            raise InputFormatError(first.problem, path=path, line=first.line,
                                   expected="one row: 16 numbers (4x4 row-major, m) or "
                                            "x, y, z mm, w, p, r deg") from None
    if len(T) != 1:
        raise InputFormatError(f"{len(T)} poses", path=path, expected="exactly one pose")
    return T[0]


_HS_KEYS = {"T_EE_HS", "markers_m", "normals", "cone_deg", "min_visible", "margin_deg"}


def load_hemisphere(path: str | Path, T_R_OT: ArrayLike) -> Visibility:
    """The :class:`Visibility` of a hemisphere file and the tracker pose ``T_R_OT``::

        [hemisphere]
        T_EE_HS = [[1, 0, 0, 0], [0, 1, 0, 0.01], [0, 0, 1, 0.08], [0, 0, 0, 1]]   # m
        markers_m = [[0, 0, 0.05], ...]   # (K, 3) in HS, the rigid-body definition's
        normals = [[0, 0, 1], ...]        # (K, 3) LED normals in HS
        cone_deg = 60.0                   # optional, defaults of Visibility
        min_visible = 4
        margin_deg = 5.0
    """
    from humrep_lab.cell.cell import read_toml

    path = Path(path)
    hs = read_toml(path).get("hemisphere")
    if not isinstance(hs, dict):
        raise InputFormatError("no [hemisphere] table", path=path, field="hemisphere")
    unknown = sorted(set(hs) - _HS_KEYS)
    missing = sorted({"T_EE_HS", "markers_m", "normals"} - set(hs))
    if unknown or missing:
        raise InputFormatError(f"unknown {unknown}, missing {missing}", path=path,
                               field="hemisphere", expected=f"keys among {sorted(_HS_KEYS)}")
    try:
        kw = {k: hs[k] for k in ("cone_deg", "min_visible", "margin_deg") if k in hs}
        for k, v in kw.items():
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise InputFormatError(f"{v!r}", field=f"hemisphere.{k}", expected="a number")
        return Visibility(T_R_OT, np.asarray(hs["T_EE_HS"], dtype=float),
                          np.asarray(hs["markers_m"], dtype=float),
                          np.asarray(hs["normals"], dtype=float), **kw)
    except InputFormatError as exc:
        raise InputFormatError(exc.problem, path=path, field=exc.field,
                               expected=exc.expected) from None
    except (ValueError, TypeError) as exc:
        raise InputFormatError(f"not numeric arrays ({exc})", path=path,
                               field="hemisphere") from None


def hemisphere_toml(vis: Visibility) -> str:
    """The TOML text of a visibility's hemisphere (:func:`load_hemisphere` reads it back)."""
    def rows(A: Array) -> str:
        return "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in r) + "]" for r in A) + "]"

    return "\n".join(["[hemisphere]", f"T_EE_HS = {rows(vis.T_EE_HS)}",
                      f"markers_m = {rows(vis.markers_m)}", f"normals = {rows(vis.normals)}",
                      f"cone_deg = {float(vis.cone_deg)!r}", f"min_visible = {vis.min_visible}",
                      f"margin_deg = {float(vis.margin_deg)!r}"]) + "\n"


__all__ = [
    "DEFAULT_CONE_DEG",
    "DEFAULT_MARGIN_DEG",
    "Visibility",
    "VisibilityCheck",
    "default_min_visible",
    "frame_visibility",
    "hemisphere_toml",
    "load_hemisphere",
    "marker_angles",
    "read_pose",
    "trajectory_visibility",
    "visibility_arrays",
]
