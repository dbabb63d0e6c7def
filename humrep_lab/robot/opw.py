"""Compiled closed-form OPW inverse kinematics of the M-20iA (Brandstötter et al. 2014).

The one implementation of the analytic solution: :func:`solve_branches` gives all 8 principal
branches of a pose stack (what :mod:`humrep_lab.robot.analytic_ik` builds its 64 turn slots
and status bits from), :func:`solve_arm` one arm of one pose, for compiled loops such as the
placement search (:mod:`humrep_lab.mapping.evaluate`, ~100 evaluations of 15–600 frames,
where vectorized numpy spent its time in per-call overhead). Values shared by the branches of
a pose (wrist centre, per shoulder side the arm angles) are computed once.

Conventions: poses are ``base_link`` → ``tool0`` (the OPW root, see
``RobotModel.chain.T_base_root``); an *arm* is (shoulder, elbow), 0/1 each; the two wrist
solutions of an arm are returned as rows 0 (θ5 ≥ 0 in OPW angles) and 1 (the flip
θ4 + π, −θ5, θ6 − π). Joints are URDF radians, each wrapped into (−π, π] except J3, which is
θ2 + the FANUC J3 = θ3 − θ2 wrapped into (−π, π].

Parameter vectors (:func:`opw_vectors`): ``geometry = (a1, a2, b, c1, c2, c3, c4, atan2(a2,
c3))`` m (and rad), ``offsets``/``signs`` (6,), ``tol = (wrist |sin θ5|, shoulder m, elbow
1 − |cos|)``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from humrep_lab.kernels import kernel
from humrep_lab.robot.model import OPWParameters, RobotModel

Array = NDArray[np.float64]
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class SingularityTolerances:
    """Where a solution counts as singular (each default stated once, here)."""

    wrist: float = 1e-6      # |sin θ5| below this: J4 and J6 axes aligned
    shoulder: float = 1e-6   # m, wrist centre distance from the J1 axis
    elbow: float = 1e-9      # 1 - |cos| of the elbow angle: arm fully stretched or folded


def opw_vectors(model: RobotModel, tol: SingularityTolerances | None = None
                ) -> tuple[Array, Array, Array, Array]:
    """(geometry, offsets, signs, tol) arrays of a model for :func:`solve_arm`."""
    return _vectors(model.opw, tol or SingularityTolerances())


@functools.lru_cache(maxsize=8)
def _vectors(prm: OPWParameters, tol: SingularityTolerances
             ) -> tuple[Array, Array, Array, Array]:
    return (np.array([prm.a1, prm.a2, prm.b, prm.c1, prm.c2, prm.c3, prm.c4,
                      math.atan2(prm.a2, prm.c3)]),
            np.asarray(prm.offsets, dtype=float), np.asarray(prm.signs, dtype=float),
            np.array([tol.wrist, tol.shoulder, tol.elbow]))


@kernel(cache=True, error_model="numpy", inline="always")
def wrap(x: float) -> float:
    """An angle (rad) into (−π, π] (the formula of :func:`humrep_lab.geometry.wrap_angle`)."""
    return x - TWO_PI * math.ceil((x - math.pi) / TWO_PI)


@kernel(cache=True, error_model="numpy", inline="always")
def _acos(x: float) -> float:
    """arccos that tolerates rounding just outside [−1, 1] and gives NaN beyond it."""
    if abs(x) <= 1.0 + 1e-12:
        return math.acos(min(1.0, max(-1.0, x)))
    return math.nan


@kernel(cache=True, error_model="numpy", inline="always")
def _centre(T: Array, geometry: Array) -> tuple[float, float, float, float, float]:
    """Wrist centre of ``T``: (cx, cy, cx² + cy², horizontal reach nx1, height above J2)."""
    a1, b, c1, c4 = geometry[0], geometry[2], geometry[3], geometry[6]
    cx = T[0, 3] - c4 * T[0, 2]
    cy = T[1, 3] - c4 * T[1, 2]
    cz = T[2, 3] - c4 * T[2, 2]
    rho2 = cx * cx + cy * cy
    d = rho2 - b * b
    nx1 = (math.sqrt(d) if d >= 0.0 else math.nan) - a1
    return cx, cy, rho2, nx1, cz - c1


@kernel(cache=True, error_model="numpy", inline="always")
def _wrist_centre(T: Array, geometry: Array) -> tuple[float, float, float, float, float]:
    """Shared by every branch of a pose: (nx1, tmp1, tmp2, tmp3, |c_xy|) of the wrist centre."""
    cx, cy, rho2, nx1, tmp3 = _centre(T, geometry)
    return (nx1, math.atan2(cy, cx), math.atan2(geometry[2], nx1 + geometry[0]), tmp3,
            math.sqrt(rho2))


@kernel(cache=True, error_model="numpy", inline="always")
def reach_margin_pose(T: Array, geometry: Array, shoulder: int) -> float:
    """Distance (m) of the wrist centre of ``T`` (4, 4, ``base_link`` → ``tool0``) inside the
    reachable shell of one shoulder side; negative when out of reach (too far or too close),
    and continuous, so an optimizer can be steered back into the workspace."""
    a1, a2, c2, c3 = geometry[0], geometry[1], geometry[4], geometry[5]
    _, _, _, nx1, dz = _centre(T, geometry)
    s = math.hypot(nx1 + 2.0 * a1 * shoulder, dz)
    kappa = math.hypot(a2, c3)
    return min(c2 + kappa - s, s - abs(c2 - kappa))


@kernel(cache=True, error_model="numpy", inline="always")
def _shoulder(geometry: Array, nx1: float, tmp1: float, tmp2: float, tmp3: float,
              shoulder: int) -> tuple[float, float, float, float, float, float, float]:
    """Per shoulder side: (θ1, sin θ1, cos θ1, α, acos β, cos and acos of the elbow angle)."""
    a1, a2, c2, c3 = geometry[0], geometry[1], geometry[4], geometry[5]
    kappa2 = a2 * a2 + c3 * c3
    if shoulder == 0:
        th1 = tmp1 - tmp2
        nx = nx1
        alpha = math.atan2(nx1, tmp3)
    else:
        th1 = tmp1 + tmp2 - math.pi
        nx = nx1 + 2.0 * a1
        alpha = -math.atan2(nx1 + 2.0 * a1, tmp3)
    s2 = nx * nx + tmp3 * tmp3
    sq = math.sqrt(s2)
    cos_b = (s2 + c2 * c2 - kappa2) / (2.0 * sq * c2) if sq > 0.0 else math.nan
    cos_e = (s2 - c2 * c2 - kappa2) / (2.0 * c2 * math.sqrt(kappa2))
    return th1, math.sin(th1), math.cos(th1), alpha, _acos(cos_b), cos_e, _acos(cos_e)


@kernel(cache=True, error_model="numpy", inline="always")
def _arm(T: Array, geometry: Array, offsets: Array, signs: Array, tol: Array,
         th1: float, s1: float, co1: float, alpha: float, acb: float, cos_e: float,
         ace: float, rho: float, elbow: int, out: Array) -> tuple[bool, bool]:
    """Both wrist solutions of one (shoulder, elbow) into ``out`` (2, 6): see solve_arm."""
    off3 = geometry[7]
    if elbow == 0:
        th2, th3 = alpha - acb, ace - off3
    else:
        th2, th3 = alpha + acb, -ace - off3
    if math.isnan(th1 + th2 + th3):
        out[:, :] = math.nan
        return False, False
    # Wrist: M = (Rz(θ1) Ry(θ2+θ3))ᵀ R = Rz(θ4) Ry(θ5) Rz(θ6) (ZYZ)
    s23, c23 = math.sin(th2 + th3), math.cos(th2 + th3)
    xx, xy, xz = co1 * c23, s1 * c23, -s23
    zx, zy, zz = co1 * s23, s1 * s23, c23
    m13 = xx * T[0, 2] + xy * T[1, 2] + xz * T[2, 2]
    m23 = -s1 * T[0, 2] + co1 * T[1, 2]
    m31 = zx * T[0, 0] + zy * T[1, 0] + zz * T[2, 0]
    m32 = zx * T[0, 1] + zy * T[1, 1] + zz * T[2, 1]
    m33 = min(1.0, max(-1.0, zx * T[0, 2] + zy * T[1, 2] + zz * T[2, 2]))
    sin5 = math.hypot(m13, m23)         # accurate near θ5 = 0, unlike sqrt(1 − m33²)
    th5 = math.atan2(sin5, m33)
    wrist_sing = sin5 < tol[0]
    if wrist_sing:
        # Only θ4 ± θ6 is defined there: take θ4 = 0 and put the whole turn into θ6.
        m11 = xx * T[0, 0] + xy * T[1, 0] + xz * T[2, 0]
        m21 = -s1 * T[0, 0] + co1 * T[1, 0]
        th4 = 0.0
        th6 = math.atan2(m21, m11 if m33 > 0.0 else -m11)
    else:
        th4 = math.atan2(m23, m13)
        th6 = math.atan2(m32, -m31)
    singular = wrist_sing or rho < tol[1] or abs(1.0 - abs(cos_e)) < tol[2]
    for w in range(2):
        flip = float(w)
        th = (th1, th2, th3, th4 + math.pi * flip, th5 - 2.0 * th5 * flip,
              th6 - math.pi * flip)
        for k in range(6):
            out[w, k] = wrap((th[k] + offsets[k]) * signs[k])
        out[w, 2] = out[w, 1] + wrap(out[w, 2] - out[w, 1])          # FANUC J3 in (−π, π]
    return True, singular


@kernel("UniTuple(b1, 2)(f8[:, ::1], f8[::1], f8[::1], f8[::1], f8[::1], i8, i8, f8[:, ::1])",
        cache=True, error_model="numpy")
def solve_arm(T: Array, geometry: Array, offsets: Array, signs: Array, tol: Array,
              shoulder: int, elbow: int, out: Array) -> tuple[bool, bool]:
    """Both wrist solutions of one arm of ``T`` (4, 4) into ``out`` (2, 6) URDF rad.

    Returns (reachable, singular); unreachable rows are all NaN. ``singular`` covers the
    wrist (J4 ∥ J6), the shoulder (wrist centre on the J1 axis) and a stretched or folded elbow.
    """
    nx1, tmp1, tmp2, tmp3, rho = _wrist_centre(T, geometry)
    th1, s1, co1, alpha, acb, cos_e, ace = _shoulder(geometry, nx1, tmp1, tmp2, tmp3, shoulder)
    return _arm(T, geometry, offsets, signs, tol, th1, s1, co1, alpha, acb, cos_e, ace, rho,
                elbow, out)


@kernel("Tuple((f8[:, :, :, :, ::1], b1[:, :, :, ::1], b1[:, :, :, ::1]))(f8[:, :, ::1], "
        "f8[::1], f8[::1], f8[::1], f8[::1])",
        cache=True, error_model="numpy")
def solve_branches(T_root_tool: Array, geometry: Array, offsets: Array, signs: Array,
                   tol: Array) -> tuple[Array, NDArray[np.bool_], NDArray[np.bool_]]:
    """The 8 principal solutions of N poses ``base_link → tool0`` (N, 4, 4).

    Returns joints **joint-major** (6, N, 2 wrist, 2 shoulder, 2 elbow) URDF rad (NaN where
    unreachable; joint-major so that per-joint arrays are contiguous for the slot assembly),
    and the singular and unreachable masks (N, 2, 2, 2).
    """
    n = T_root_tool.shape[0]
    q = np.empty((6, n, 2, 2, 2))
    singular = np.zeros((n, 2, 2, 2), dtype=np.bool_)
    unreachable = np.zeros((n, 2, 2, 2), dtype=np.bool_)
    two = np.empty((2, 6))
    for i in range(n):
        T = T_root_tool[i]
        nx1, tmp1, tmp2, tmp3, rho = _wrist_centre(T, geometry)
        for s in range(2):
            th1, s1, co1, alpha, acb, cos_e, ace = _shoulder(geometry, nx1, tmp1, tmp2, tmp3,
                                                             s)
            for e in range(2):
                ok, sing = _arm(T, geometry, offsets, signs, tol, th1, s1, co1, alpha, acb,
                                cos_e, ace, rho, e, two)
                for w in range(2):
                    for k in range(6):
                        q[k, i, w, s, e] = two[w, k]
                    singular[i, w, s, e] = sing
                    unreachable[i, w, s, e] = not ok
    return q, singular, unreachable
