"""Clearances of the robot and the specimen in a cell, compiled (numba).

A :class:`Scene` is the cell, the robot's link capsules (:mod:`cell.links`) and the specimen's
capsules for one tool frame, flattened into arrays, with the list of *checks*: a capsule
against the floor plane, against a box, or against another capsule. A check's value is the
signed distance (m) between the two shapes: > 0 apart, < 0 the penetration depth along the
best direction the capsule axis offers (for capsule–capsule it is exact: the segment distance
minus both radii). The scene's **clearance** at a frame is the smallest check value; the
motion is clear when it is at least the cell's margin at every frame.

Distances (all in ``base_link``, m):

- capsule–plane: ``min(n·a, n·b) − d − r`` (the lower end of the segment);
- capsule–box: the segment's distance to the box, exact: the squared distance is a convex
  piecewise-quadratic function of the segment parameter, minimized piece by piece between the
  parameters where the segment crosses a face plane; if the segment enters the box, the most
  negative signed distance along it (convex, golden-section search to 1e-12 of the parameter);
  minus the radius;
- capsule–capsule: closest points of two segments (Ericson, *Real-Time Collision Detection*
  §5.1.9), minus both radii.

The kernels are called per frame inside the mapping's compiled evaluation
(:mod:`humrep_lab.mapping.evaluate`); :func:`trajectory_clearance` applies them to a joint
trajectory (N, 6). Independent check: :mod:`humrep_lab.cell.coal_check` (pinocchio + coal).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.cell.cell import Cell, default_cell
from humrep_lab.cell.links import (
    BODY_NAMES,
    ENVIRONMENT_BODIES,
    M20IA_CAPSULES,
    SELF_PAIRS,
    SPECIMEN_VS,
    TOOL0,
)
from humrep_lab.cell.specimen import Specimen
from humrep_lab.kernels import kernel
from humrep_lab.robot.model import RobotModel, m20ia

Array = NDArray[np.float64]
PLANE, BOX, CAPSULE = 0, 1, 2
_GOLDEN = 0.5 * (math.sqrt(5.0) - 1.0)


# -- distances ---------------------------------------------------------------------------
@kernel(cache=True, inline="always")
def _clamp01(x: float) -> float:
    return 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)


@kernel(cache=True)
def _segments(ax: float, ay: float, az: float, ux: float, uy: float, uz: float,
              bx: float, by: float, bz: float, vx: float, vy: float, vz: float) -> float:
    """Distance between segments a + s·u and b + t·v, s, t in [0, 1] (Ericson §5.1.9), in
    scalars: no temporaries in the per-frame kernel."""
    rx, ry, rz = ax - bx, ay - by, az - bz
    aa = ux * ux + uy * uy + uz * uz
    ee = vx * vx + vy * vy + vz * vz
    f = vx * rx + vy * ry + vz * rz
    eps = 1e-18
    if aa <= eps and ee <= eps:
        s = t = 0.0
    elif aa <= eps:
        s = 0.0
        t = _clamp01(f / ee)
    else:
        c = ux * rx + uy * ry + uz * rz
        if ee <= eps:
            t = 0.0
            s = _clamp01(-c / aa)
        else:
            bb = ux * vx + uy * vy + uz * vz
            den = aa * ee - bb * bb
            s = _clamp01((bb * f - c * ee) / den) if den > eps * aa * ee else 0.0
            t = (bb * s + f) / ee
            if t < 0.0:
                t = 0.0
                s = _clamp01(-c / aa)
            elif t > 1.0:
                t = 1.0
                s = _clamp01((bb - c) / aa)
    dx = rx + s * ux - t * vx
    dy = ry + s * uy - t * vy
    dz = rz + s * uz - t * vz
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@kernel("f8(f8[:], f8[:], f8[:], f8[:])",
        cache=True)
def segment_segment(a0: Array, a1: Array, b0: Array, b1: Array) -> float:
    """Distance (m) between segments a0–a1 and b0–b1 (3,) (Ericson §5.1.9)."""
    return _segments(a0[0], a0[1], a0[2], a1[0] - a0[0], a1[1] - a0[1], a1[2] - a0[2],
                     b0[0], b0[1], b0[2], b1[0] - b0[0], b1[1] - b0[1], b1[2] - b0[2])


@kernel(cache=True, inline="always")
def _box_sq(p0: Array, d: Array, t: float, half: Array) -> float:
    s = 0.0
    for a in range(3):
        x = abs(p0[a] + t * d[a]) - half[a]
        if x > 0.0:
            s += x * x
    return s


@kernel(cache=True, inline="always")
def _box_signed(p0: Array, d: Array, t: float, half: Array) -> float:
    """Signed distance of the point p0 + t·d to the box |x_a| <= half_a."""
    out2 = 0.0
    inside = -math.inf
    for a in range(3):
        x = abs(p0[a] + t * d[a]) - half[a]
        inside = max(inside, x)
        if x > 0.0:
            out2 += x * x
    return math.sqrt(out2) if inside > 0.0 else inside


@kernel("f8(f8[:], f8[:], f8[:])",
        cache=True)
def segment_box(p0: Array, p1: Array, half: Array) -> float:
    """Signed distance (m) between the segment p0–p1 (in the box frame) and the box
    ``|x_a| <= half_a`` centred at the origin (module docstring)."""
    d = p1 - p0
    # does the segment enter the box? (slab clipping, Liang-Barsky)
    t_in, t_out = 0.0, 1.0
    for a in range(3):
        if d[a] == 0.0:
            if abs(p0[a]) > half[a]:
                t_in, t_out = 1.0, 0.0
        else:
            ta = (-half[a] - p0[a]) / d[a]
            tb = (half[a] - p0[a]) / d[a]
            t_in = max(t_in, min(ta, tb))
            t_out = min(t_out, max(ta, tb))
    if t_in <= t_out:
        return _deepest(p0, d, half)
    ts = np.empty(8)
    n = 0
    ts[n] = 0.0
    n += 1
    ts[n] = 1.0
    n += 1
    for a in range(3):
        if d[a] != 0.0:
            for sgn in (-1.0, 1.0):
                t = (sgn * half[a] - p0[a]) / d[a]
                if 0.0 < t < 1.0:
                    ts[n] = t
                    n += 1
    ts_s = np.sort(ts[:n])
    best = math.inf
    for k in range(n):
        best = min(best, _box_sq(p0, d, ts_s[k], half))
    for k in range(n - 1):
        lo, hi = ts_s[k], ts_s[k + 1]
        tm = 0.5 * (lo + hi)
        num = 0.0
        den = 0.0
        for a in range(3):
            x = p0[a] + tm * d[a]
            if x > half[a]:
                num += d[a] * (p0[a] - half[a])
                den += d[a] * d[a]
            elif x < -half[a]:
                num += d[a] * (p0[a] + half[a])
                den += d[a] * d[a]
        if den > 0.0:
            t = min(max(-num / den, lo), hi)
            best = min(best, _box_sq(p0, d, t, half))
    return math.sqrt(best)


@kernel(cache=True)
def _deepest(p0: Array, d: Array, half: Array) -> float:
    """Most negative signed distance to the box along a segment that enters it (the signed
    distance is convex along the segment: golden-section search)."""
    lo, hi = 0.0, 1.0
    x1 = hi - _GOLDEN * (hi - lo)
    x2 = lo + _GOLDEN * (hi - lo)
    f1 = _box_signed(p0, d, x1, half)
    f2 = _box_signed(p0, d, x2, half)
    while hi - lo > 1e-12:
        if f1 < f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - _GOLDEN * (hi - lo)
            f1 = _box_signed(p0, d, x1, half)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + _GOLDEN * (hi - lo)
            f2 = _box_signed(p0, d, x2, half)
    return min(f1, f2, _box_signed(p0, d, 0.0, half), _box_signed(p0, d, 1.0, half))


# -- kinematics of the bodies ------------------------------------------------------------
@kernel("void(f8[:], f8[::1], f8[:, :, ::1])",
        cache=True)
def body_frames(q: Array, chain: Array, out: Array) -> None:
    """Poses (8, 4, 4) of base_link, link_1..link_6 and tool0 in base_link for joints q (6,)
    (URDF rad). ``chain`` (130,): joint origins (6×16), axes (6×3), T_link6_tool0 (16).
    Written without temporaries: it runs for every frame of every evaluation."""
    for r in range(4):
        for c in range(4):
            out[0, r, c] = 1.0 if r == c else 0.0
    A = np.empty((3, 4))
    for k in range(6):
        o = 16 * k
        for r in range(3):             # A = out[k] · origin_k (top three rows)
            for c in range(4):
                v = out[k, r, 3] if c == 3 else 0.0
                for m in range(3):
                    v += out[k, r, m] * chain[o + 4 * m + c]
                A[r, c] = v
        x, y, z = chain[96 + 3 * k], chain[97 + 3 * k], chain[98 + 3 * k]
        cq, sq = math.cos(q[k]), math.sin(q[k])
        t = 1.0 - cq
        R00, R01, R02 = cq + x * x * t, x * y * t - z * sq, x * z * t + y * sq
        R10, R11, R12 = y * x * t + z * sq, cq + y * y * t, y * z * t - x * sq
        R20, R21, R22 = z * x * t - y * sq, z * y * t + x * sq, cq + z * z * t
        for r in range(3):             # out[k+1] = A · Rot(axis_k, q_k)
            a0, a1, a2 = A[r, 0], A[r, 1], A[r, 2]
            out[k + 1, r, 0] = a0 * R00 + a1 * R10 + a2 * R20
            out[k + 1, r, 1] = a0 * R01 + a1 * R11 + a2 * R21
            out[k + 1, r, 2] = a0 * R02 + a1 * R12 + a2 * R22
            out[k + 1, r, 3] = A[r, 3]
        out[k + 1, 3, :3] = 0.0
        out[k + 1, 3, 3] = 1.0
    for r in range(3):                 # tool0 = link_6 · T_link6_tool0
        for c in range(4):
            v = out[6, r, 3] if c == 3 else 0.0
            for m in range(3):
                v += out[6, r, m] * chain[114 + 4 * m + c]
            out[7, r, c] = v
    out[7, 3, :3] = 0.0
    out[7, 3, 3] = 1.0


@kernel(cache=True)
def _place_ends(q: Array, chain: Array, cap_body: NDArray[np.int64], cap_p: Array,
                frames: Array, ends: Array) -> None:
    """Capsule segment ends (C, 2, 3) in base_link at joints q (6,)."""
    body_frames(q, chain, frames)
    for c in range(cap_body.shape[0]):
        T = frames[cap_body[c]]
        for e in range(2):
            for r in range(3):
                ends[c, e, r] = (T[r, 0] * cap_p[c, e, 0] + T[r, 1] * cap_p[c, e, 1]
                                 + T[r, 2] * cap_p[c, e, 2] + T[r, 3])


@kernel(cache=True)
def _check_value(kind: int, a: int, b: int, ends: Array, cap_r: Array, planes: Array,
                 boxes: Array) -> float:
    """Signed distance (m) of one check (kind 0 plane, 1 box, 2 capsule) from placed ends."""
    if kind == 0:
        n0, n1, n2, dd = planes[b, 0], planes[b, 1], planes[b, 2], planes[b, 3]
        v = min(n0 * ends[a, 0, 0] + n1 * ends[a, 0, 1] + n2 * ends[a, 0, 2],
                n0 * ends[a, 1, 0] + n1 * ends[a, 1, 1] + n2 * ends[a, 1, 2]) - dd
        return v - cap_r[a, 0]
    if kind == 1:
        pb0 = np.empty(3)
        pb1 = np.empty(3)
        for r in range(3):
            pb0[r] = boxes[b, 4 * r + 3]
            pb1[r] = boxes[b, 4 * r + 3]
            for m in range(3):
                pb0[r] += boxes[b, 4 * r + m] * ends[a, 0, m]
                pb1[r] += boxes[b, 4 * r + m] * ends[a, 1, m]
        return segment_box(pb0, pb1, boxes[b, 12:15]) - cap_r[a, 0]
    e = ends
    return (_segments(e[a, 0, 0], e[a, 0, 1], e[a, 0, 2], e[a, 1, 0] - e[a, 0, 0],
                      e[a, 1, 1] - e[a, 0, 1], e[a, 1, 2] - e[a, 0, 2],
                      e[b, 0, 0], e[b, 0, 1], e[b, 0, 2], e[b, 1, 0] - e[b, 0, 0],
                      e[b, 1, 1] - e[b, 0, 1], e[b, 1, 2] - e[b, 0, 2])
            - cap_r[a, 0] - cap_r[b, 0])


@kernel(cache=True)
def frame_clearance(q: Array, chain: Array, cap_body: NDArray[np.int64], cap_p: Array,
                    cap_r: Array, planes: Array, boxes: Array, checks: NDArray[np.int64],
                    bound: float, frames: Array, ends: Array) -> tuple[float, int]:
    """Smallest check value below ``bound`` at joints q (6,) and its check index, or
    ``(bound, -1)`` if no check is below it (capsule pairs whose midpoint bound cannot go
    below are skipped, so the result is exact for the minimum only). ``cap_p`` (C, 2, 3)
    segment ends in body frames; ``cap_r`` (C, 2) radius and reach (half length + radius,
    for the bound); ``planes`` (P, 4) unit normal and offset (n·x − d);
    ``boxes`` (B, 15): the inverse box pose rows (12) and half sizes (3); ``checks`` (K, 3):
    kind, capsule, other. ``frames`` (8, 4, 4) and ``ends`` (C, 2, 3) are scratch."""
    _place_ends(q, chain, cap_body, cap_p, frames, ends)
    best = bound
    best_k = -1
    for k in range(checks.shape[0]):
        kind, a, b = checks[k, 0], checks[k, 1], checks[k, 2]
        if kind == 2:
            # midpoint bound: |m_a − m_b| − reach_a − reach_b (reach: half length + radius)
            reach = best + cap_r[a, 1] + cap_r[b, 1]
            if reach <= 0.0:
                continue
            mm = 0.0
            for r in range(3):
                m = 0.5 * (ends[a, 0, r] + ends[a, 1, r] - ends[b, 0, r] - ends[b, 1, r])
                mm += m * m
            if mm >= reach * reach:
                continue
        v = _check_value(kind, a, b, ends, cap_r, planes, boxes)
        if v < best:
            best = v
            best_k = k
    return best, best_k


@kernel(cache=True)
def path_clearance(q: Array, chain: Array, cap_body: NDArray[np.int64], cap_p: Array,
                   cap_r: Array, planes: Array, boxes: Array, checks: NDArray[np.int64],
                   frames: Array, ends: Array) -> tuple[float, int, int]:
    """(smallest check value, its frame, its check) over the frames of q (M, 6) without NaN;
    (inf, −1, −1) when nothing is checked. Each frame's search is bounded by the running
    minimum, so most pairs are skipped by their midpoint bound."""
    best, best_i, best_k = math.inf, -1, -1
    if checks.shape[0] == 0:
        return best, best_i, best_k
    for i in range(q.shape[0]):
        ok = True
        for k in range(6):
            ok = ok and not math.isnan(q[i, k])
        if ok:
            v, kc = frame_clearance(q[i], chain, cap_body, cap_p, cap_r, planes, boxes, checks,
                                    best, frames, ends)
            if kc >= 0:
                best, best_i, best_k = v, i, kc
    return best, best_i, best_k


@kernel("void(f8[:, ::1], f8[::1], i8[::1], f8[:, :, ::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], "
        "i8[:, ::1], f8[:, ::1])",
        cache=True)
def _all_checks_kernel(q: Array, chain: Array, cap_body: NDArray[np.int64], cap_p: Array,
                       cap_r: Array, planes: Array, boxes: Array, checks: NDArray[np.int64],
                       out: Array) -> None:
    frames = np.empty((8, 4, 4))
    ends = np.empty((cap_body.shape[0], 2, 3))
    for i in range(q.shape[0]):
        _place_ends(q[i], chain, cap_body, cap_p, frames, ends)
        for k in range(checks.shape[0]):
            out[i, k] = _check_value(checks[k, 0], checks[k, 1], checks[k, 2], ends, cap_r,
                                     planes, boxes)


@kernel("void(f8[:, ::1], f8[::1], i8[::1], f8[:, :, ::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], "
        "i8[:, ::1], f8[::1], i8[::1])",
        cache=True)
def _trajectory_kernel(q: Array, chain: Array, cap_body: NDArray[np.int64], cap_p: Array,
                       cap_r: Array, planes: Array, boxes: Array, checks: NDArray[np.int64],
                       value: Array, which: NDArray[np.int64]) -> None:
    frames = np.empty((8, 4, 4))
    ends = np.empty((cap_body.shape[0], 2, 3))
    for i in range(q.shape[0]):
        ok = True
        for k in range(6):
            ok = ok and not math.isnan(q[i, k])
        if not ok:
            value[i] = math.nan
            which[i] = -1
            continue
        value[i], which[i] = frame_clearance(q[i], chain, cap_body, cap_p, cap_r, planes,
                                             boxes, checks, math.inf, frames, ends)


# -- the scene ---------------------------------------------------------------------------
def chain_constants(model: RobotModel) -> Array:
    """The ``chain`` vector of :func:`body_frames` for a robot model."""
    ch = model.chain
    return np.concatenate([ch.origins.reshape(-1), ch.axes.reshape(-1),
                           ch.T_last_tool.reshape(-1)]).astype(float)


@dataclass(frozen=True)
class Scene:
    """Compiled clearance geometry of a cell, the robot and a specimen in one tool frame."""

    capsule_names: tuple[str, ...]
    cap_body: NDArray[np.int64]       # (C,) body index (cell.links.BODY_NAMES)
    cap_p: Array                      # (C, 2, 3) segment ends in the body frame, m
    cap_r: Array                      # (C,) m
    cap_reach: Array                  # (C,) m, half the segment length + the radius
    planes: Array                     # (P, 4) n, d in base_link
    plane_names: tuple[str, ...]
    boxes: Array                      # (B, 15) inverse pose rows + half sizes
    box_names: tuple[str, ...]
    checks: NDArray[np.int64]         # (K, 3) kind, capsule, other
    margin: float                     # m, from the cell
    chain: Array                      # (130,)

    def check_name(self, k: int) -> str:
        """``"forearm (link_4) vs floor"`` for check k."""
        if k < 0:
            return "none"
        kind, a, b = (int(v) for v in self.checks[k])
        other = (self.plane_names[b] if kind == PLANE else self.box_names[b] if kind == BOX
                 else self._capsule_label(b))
        return f"{self._capsule_label(a)} vs {other}"

    def _capsule_label(self, c: int) -> str:
        body = int(self.cap_body[c])
        owner = "specimen" if body == TOOL0 else BODY_NAMES[body]
        return f"{self.capsule_names[c]} ({owner})"

    @property
    def arrays(self) -> tuple:
        """Arguments of :func:`frame_clearance` after q: chain, cap_body, cap_p, (radius,
        reach) (C, 2),
        planes, boxes, checks."""
        return (self.chain, self.cap_body, self.cap_p,
                np.ascontiguousarray(np.column_stack([self.cap_r, self.cap_reach])),
                self.planes, self.boxes, self.checks)


def build_scene(cell: Cell | None = None, specimen: Specimen | None = None,
                T_EE_H: ArrayLike | None = None, model: RobotModel | None = None) -> Scene:
    """The scene of a cell (default: :func:`default_cell`), the M-20iA's capsules and, with a
    specimen and its tool frame ``T_EE_H`` (4, 4), the specimen's capsules on tool0."""
    cell = cell or default_cell()
    model = model or m20ia()
    names = [c.name for c in M20IA_CAPSULES]
    body = [c.body for c in M20IA_CAPSULES]
    ends = [[c.p0, c.p1] for c in M20IA_CAPSULES]
    radius = [c.radius for c in M20IA_CAPSULES]
    if specimen is not None:
        if T_EE_H is None:
            raise ValueError("build_scene: a specimen needs its tool frame T_EE_H")
        sc = specimen.capsules(np.asarray(T_EE_H, dtype=float))
        names += list(sc.names)
        body += [TOOL0] * len(sc.names)
        ends += [[a, b] for a, b in zip(sc.p0, sc.p1, strict=True)]
        radius += list(sc.radius)
    body_arr = np.asarray(body, dtype=np.int64)
    planes = np.array([[0.0, 0.0, 1.0, cell.floor_z]])
    boxes = []
    for bx in cell.obstacles:
        T_inv = np.linalg.inv(bx.T_baselink_box)
        boxes.append(np.r_[T_inv[:3].reshape(-1), 0.5 * np.asarray(bx.size, dtype=float)])
    checks = []
    env = [c for c in range(len(body)) if body[c] in ENVIRONMENT_BODIES]
    checks += [(PLANE, c, 0) for c in env]
    checks += [(BOX, c, b) for b in range(len(boxes)) for c in env]
    for ba, bb in SELF_PAIRS:
        checks += [(CAPSULE, a, b) for a in np.flatnonzero(body_arr == ba)
                   for b in np.flatnonzero(body_arr == bb)]
    spec = np.flatnonzero(body_arr == TOOL0)
    for bb in SPECIMEN_VS:
        checks += [(CAPSULE, a, b) for a in spec for b in np.flatnonzero(body_arr == bb)]
    cap_p = np.ascontiguousarray(np.asarray(ends, dtype=float).reshape(-1, 2, 3))
    cap_r = np.asarray(radius, dtype=float)
    return Scene(capsule_names=tuple(names), cap_body=body_arr, cap_p=cap_p, cap_r=cap_r,
                 cap_reach=0.5 * np.linalg.norm(cap_p[:, 1] - cap_p[:, 0], axis=1) + cap_r,
                 planes=planes, plane_names=("floor",),
                 boxes=np.asarray(boxes, dtype=float).reshape(-1, 15),
                 box_names=tuple(b.name for b in cell.obstacles),
                 checks=np.asarray(checks, dtype=np.int64).reshape(-1, 3), margin=cell.margin,
                 chain=chain_constants(model))


@dataclass(frozen=True)
class Clearance:
    """Clearance of a joint trajectory: per frame (N,) m (NaN where q is NaN) and the check
    that sets it; the minimum, its frame and the pair's name; ``clear`` = min ≥ margin."""

    per_frame: Array
    check: NDArray[np.int64]
    minimum: float
    frame: int
    pair: str
    margin: float

    @property
    def clear(self) -> bool:
        return bool(np.isfinite(self.minimum) and self.minimum >= self.margin)

    @property
    def depth(self) -> float:
        """Penetration depth (m, ≥ 0) at the worst frame: 0 unless the shapes overlap."""
        return max(0.0, -self.minimum) if np.isfinite(self.minimum) else float("nan")


def check_values(scene: Scene, q: ArrayLike) -> Array:
    """Every check's signed distance (N, K) m at joints q (N, 6) (no pruning; for tests and
    plots)."""
    q = np.ascontiguousarray(np.atleast_2d(np.asarray(q, dtype=float)))
    out = np.empty((len(q), len(scene.checks)))
    _all_checks_kernel(q, *scene.arrays, out)
    return out


def trajectory_clearance(scene: Scene, q: ArrayLike) -> Clearance:
    """Clearance of the joint trajectory q (N, 6) (URDF rad) in the scene, every frame."""
    q = np.ascontiguousarray(np.atleast_2d(np.asarray(q, dtype=float)))
    if q.shape[-1] != 6:
        raise ValueError(f"q: expected (N, 6), got {q.shape}")
    value = np.empty(len(q))
    which = np.empty(len(q), dtype=np.int64)
    _trajectory_kernel(q, *scene.arrays, value, which)
    known = np.isfinite(value)
    if not known.any():
        return Clearance(value, which, float("nan"), -1, "none", scene.margin)
    i = int(np.flatnonzero(known)[np.argmin(value[known])])
    return Clearance(value, which, float(value[i]), i, scene.check_name(int(which[i])),
                     scene.margin)


def min_clearance(q: ArrayLike, T_EE_H: ArrayLike | None = None,
                  specimen: Specimen | None = None, cell: Cell | None = None,
                  model: RobotModel | None = None) -> Clearance:
    """Minimum clearance of a joint trajectory q (N, 6) with the specimen on tool frame
    ``T_EE_H`` in a cell (default cell; no specimen: the robot alone). The API the controller
    and the motion planners use for clearance alarms."""
    return trajectory_clearance(build_scene(cell, specimen, T_EE_H, model), q)


def collision_hook(scene: Scene, threshold: float = 0.0):
    """A callable ``(M, 6) URDF joints → (M,) bool`` "in collision": clearance below
    ``threshold`` (m; 0: the shapes touch; pass ``scene.margin`` for a margin alarm) — the
    ``clearance`` hook of the simulated controller (``instruments.fanuc.sim``). NaN joints count
    as in collision."""

    def in_collision(q: ArrayLike) -> NDArray[np.bool_]:
        return ~(trajectory_clearance(scene, q).per_frame >= threshold)

    return in_collision
