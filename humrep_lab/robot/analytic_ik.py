"""Analytic inverse kinematics of the M-20iA (ortho-parallel basis + spherical wrist).

Closed-form solution of Brandstötter, Angerer & Hofbaur (2014), vectorized over N poses. Every
pose yields up to 8 branches (shoulder front/back × elbow × wrist flip). Three joints travel
more than a full turn in the controller's convention (J3 −185…273°, J4 ±200°, J6 ±270°), so
each branch also comes in up to 2 × 2 × 2 turn variants. The result has a fixed layout of 64
slots per pose::

    slot = 8 * branch + 4 * j3_turn + 2 * j4_turn + j6_turn
    branch = 4 * wrist + 2 * shoulder + elbow

Turn 0 is the angle in (-π, π] (for J3: FANUC's J3 = θ3 − θ2 in (-π, π]), turn 1 the same
angle ∓ 2π. Each slot has a status bit-field: ``UNREACHABLE`` (no such branch: the wrist centre
is out of reach; joints are NaN), ``OUT_OF_LIMITS`` (position limits in the controller's
convention), ``SINGULAR`` (wrist |sin θ5|, shoulder or elbow singularity within tolerance).
``status == 0`` means valid. Joints are URDF convention, rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.geometry import check_poses, inv, wrap_angle
from humrep_lab.robot.model import RobotModel

Array = NDArray[np.float64]

UNREACHABLE = np.uint8(1)
OUT_OF_LIMITS = np.uint8(2)
SINGULAR = np.uint8(4)

N_BRANCHES = 8
N_TURNS = 8
N_SLOTS = N_BRANCHES * N_TURNS
# For each (j3, j4, j6) turn variant, which of [q1..q6, q3_alt, q4_alt, q6_alt] fills q1..q6.
_SLOT_COLUMNS = np.array([[0, 1, 6 if t3 else 2, 7 if t4 else 3, 4, 8 if t6 else 5]
                          for t3 in (0, 1) for t4 in (0, 1) for t6 in (0, 1)]).ravel()


@dataclass(frozen=True)
class SingularityTolerances:
    """Where a solution counts as singular (each default stated once, here)."""

    wrist: float = 1e-6      # |sin θ5| below this: J4 and J6 axes aligned
    shoulder: float = 1e-6   # m, wrist centre distance from the J1 axis
    elbow: float = 1e-9      # 1 - |cos| of the elbow angle: arm fully stretched or folded


@dataclass(frozen=True)
class IKSolutions:
    """All analytic solutions of N poses: ``q`` (N, 64, 6) URDF rad, ``status`` (N, 64) uint8."""

    q: Array
    status: NDArray[np.uint8]

    @property
    def valid(self) -> NDArray[np.bool_]:
        """(N, 64) True where a slot is a usable solution (reachable, in limits, regular)."""
        return self.status == 0

    @staticmethod
    def slot(branch: int, j3_turn: int = 0, j4_turn: int = 0, j6_turn: int = 0) -> int:
        """Slot index of a branch (0-7) and its turn variants (0/1 each)."""
        return N_TURNS * branch + 4 * j3_turn + 2 * j4_turn + j6_turn

    @staticmethod
    def branch_of(slot: ArrayLike) -> NDArray[np.int_]:
        """Branch index (0-7) of slot indices."""
        return np.asarray(slot) // N_TURNS


def _acos(x: Array) -> Array:
    """arccos that tolerates rounding just outside [-1, 1] and gives NaN beyond it."""
    x = np.where(np.abs(x) <= 1.0 + 1e-12, np.clip(x, -1.0, 1.0), np.nan)
    return np.arccos(x)


def _opw_branches(model: RobotModel, T_root_tool: Array, tol: SingularityTolerances
                  ) -> tuple[list[Array], NDArray[np.bool_]]:
    """OPW angles per joint, each broadcastable to (N, 2 wrist, 2 shoulder, 2 elbow), before
    offsets and signs; and the singular mask (N, 2, 2, 2)."""
    prm = model.opw
    a1, a2, b, c1, c2, c3, c4 = prm.a1, prm.a2, prm.b, prm.c1, prm.c2, prm.c3, prm.c4
    R = T_root_tool[:, :3, :3]
    c = T_root_tool[:, :3, 3] - c4 * R[:, :, 2]          # wrist centre in base_link
    cx, cy, cz = c[:, 0], c[:, 1], c[:, 2]

    rho2 = cx * cx + cy * cy
    with np.errstate(invalid="ignore"):
        nx1 = np.sqrt(rho2 - b * b) - a1
    tmp1 = np.arctan2(cy, cx)
    tmp2 = np.arctan2(b, nx1 + a1)
    th1 = np.stack([tmp1 - tmp2, tmp1 + tmp2 - np.pi], axis=1)       # (N, 2): front, back

    tmp3 = cz - c1
    kappa2 = a2 * a2 + c3 * c3
    nxs = np.stack([nx1, nx1 + 2.0 * a1], axis=1)                    # horizontal reach per side
    s2 = nxs * nxs + tmp3[:, None] ** 2                              # squared shoulder->wrist
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_b = (s2 + c2 * c2 - kappa2) / (2.0 * np.sqrt(s2) * c2)
        cos_e = (s2 - c2 * c2 - kappa2) / (2.0 * c2 * np.sqrt(kappa2))
    alpha = np.stack([np.arctan2(nx1, tmp3), -np.arctan2(nx1 + 2.0 * a1, tmp3)], axis=1)
    acb, ace = _acos(cos_b), _acos(cos_e)
    off3 = np.arctan2(a2, c3)
    # (N, 2 shoulder, 2 elbow); elbow 0: θ2 = α - acos, θ3 = +acos; elbow 1: the mirror
    th2 = np.stack([alpha - acb, alpha + acb], axis=2)
    th3 = np.stack([ace - off3, -ace - off3], axis=2)
    th1e = np.broadcast_to(th1[:, :, None], th2.shape)

    # Wrist: M = (Rz(θ1) Ry(θ2+θ3))^T R = Rz(θ4) Ry(θ5) Rz(θ6) (ZYZ). The rows of the first
    # factor's transpose are the columns x, y, z below; M_ij = col_i . R[:, j].
    s1, co1 = np.sin(th1)[:, :, None], np.cos(th1)[:, :, None]     # (N, 2, 1)
    s23, c23 = np.sin(th2 + th3), np.cos(th2 + th3)
    r = [[R[:, i, j, None, None] for j in range(3)] for i in range(3)]
    xx, xy, xz = co1 * c23, s1 * c23, -s23
    zx, zy, zz = co1 * s23, s1 * s23, c23

    def m_x(j: int) -> Array:
        return xx * r[0][j] + xy * r[1][j] + xz * r[2][j]

    def m_z(j: int) -> Array:
        return zx * r[0][j] + zy * r[1][j] + zz * r[2][j]

    m13, m23 = m_x(2), -s1 * r[0][2] + co1 * r[1][2]
    m31, m32, m33 = m_z(0), m_z(1), np.clip(m_z(2), -1.0, 1.0)
    sin5 = np.hypot(m13, m23)           # accurate near θ5 = 0, unlike sqrt(1 − m33²)
    th5 = np.arctan2(sin5, m33)
    th4 = np.arctan2(m23, m13)
    th6 = np.arctan2(m32, -m31)
    wrist_sing = sin5 < tol.wrist
    if np.any(wrist_sing):
        # Only θ4 ± θ6 is defined there: take θ4 = 0 and put the whole turn into θ6.
        m11, m21 = m_x(0), -s1 * r[0][0] + co1 * r[1][0]
        th6_sing = np.arctan2(m21, np.where(m33 > 0, m11, -m11))
        th4 = np.where(wrist_sing, 0.0, th4)
        th6 = np.where(wrist_sing, th6_sing, th6)

    shoulder_sing = (np.sqrt(rho2) < tol.shoulder)[:, None, None]
    elbow_sing = (np.abs(1.0 - np.abs(cos_e)) < tol.elbow)[:, :, None]
    sing = wrist_sing | shoulder_sing | elbow_sing                 # (N, 2, 2)

    # Joints 1-3 do not depend on the wrist flip: (N, 1, 2, 2), broadcast against (N, 2, 2, 2).
    # The flipped wrist is (θ4 + π, -θ5, θ6 - π).
    th = [th1e[:, None], th2[:, None], th3[:, None],
          np.stack([th4, th4 + np.pi], axis=1), np.stack([th5, -th5], axis=1),
          np.stack([th6, th6 - np.pi], axis=1)]
    singular = np.broadcast_to(sing[:, None], (len(R), 2, 2, 2))
    return th, singular


def _principal_solutions(model: RobotModel, T_base_tool0: ArrayLike,
                         tol: SingularityTolerances | None
                         ) -> tuple[list[Array], NDArray[np.bool_], NDArray[np.bool_]]:
    """URDF joints per joint (broadcastable to (N, 2, 2, 2)) at turn 0, singular and
    unreachable masks (N, 2, 2, 2)."""
    T = check_poses(T_base_tool0, "T_base_tool0").reshape(-1, 4, 4)
    T_root_tool = inv(model.chain.T_base_root) @ T
    th, singular = _opw_branches(model, T_root_tool, tol or SingularityTolerances())
    q = [wrap_angle((th[k] + off) * sgn) for k, (off, sgn) in
         enumerate(zip(model.opw.offsets, model.opw.signs, strict=True))]
    q[2] = q[1] + wrap_angle(q[2] - q[1])                                # FANUC J3 in (-π, π]
    unreachable = np.broadcast_to(np.isnan(sum(q)), singular.shape)
    return q, singular, unreachable


@dataclass(frozen=True)
class BranchSolutions:
    """The 8 branches of N poses at turn 0 (principal angles), without limit checks.

    ``q`` (N, 8, 6) URDF rad (NaN where unreachable), ``unreachable`` and ``singular`` (N, 8).
    This is what trajectory mapping needs: it unwraps turns over time itself.
    """

    q: Array
    unreachable: NDArray[np.bool_]
    singular: NDArray[np.bool_]


def ik_branches(model: RobotModel, T_base_tool0: ArrayLike,
                tol: SingularityTolerances | None = None) -> BranchSolutions:
    """The 8 analytic branches of ``T_base_tool0`` (N, 4, 4), branch = 4·wrist + 2·shoulder +
    elbow (the same numbering as :func:`ik`)."""
    q, singular, unreachable = _principal_solutions(model, T_base_tool0, tol)
    n = len(singular)
    out = np.empty((n, 2, 2, 2, 6))
    for k in range(6):
        out[..., k] = q[k]
    out[unreachable] = np.nan
    return BranchSolutions(q=out.reshape(n, N_BRANCHES, 6),
                           unreachable=unreachable.reshape(n, N_BRANCHES).copy(),
                           singular=singular.reshape(n, N_BRANCHES).copy())


def ik(model: RobotModel, T_base_tool0: ArrayLike,
       tol: SingularityTolerances | None = None) -> IKSolutions:
    """Every analytic solution of ``T_base_tool0`` (N, 4, 4) or (4, 4) → :class:`IKSolutions`.

    A single (4, 4) pose gives N = 1. Unreachable slots hold NaN joints.
    """
    q, singular, unreachable = _principal_solutions(model, T_base_tool0, tol)
    n = len(singular)
    shape = (n, 2, 2, 2)
    j3 = q[2] - q[1]
    j3_alt = np.where(j3 > 0, j3 - 2 * np.pi, j3 + 2 * np.pi)
    q4_alt = np.where(q[3] > 0, q[3] - 2 * np.pi, q[3] + 2 * np.pi)
    q6_alt = np.where(q[5] > 0, q[5] - 2 * np.pi, q[5] + 2 * np.pi)

    # Limits per joint in the controller's convention (J3_fanuc = θ3 - θ2), NaN -> outside
    lo, hi = model.limits.lower, model.limits.upper
    with np.errstate(invalid="ignore"):
        ok = [(v >= lo[k]) & (v <= hi[k]) for k, v in
              enumerate((q[0], q[1], j3, q[3], q[4], q[5]))]
        ok3 = np.stack([ok[2], (j3_alt >= lo[2]) & (j3_alt <= hi[2])], axis=-1)
        ok4 = np.stack([ok[3], (q4_alt >= lo[3]) & (q4_alt <= hi[3])], axis=-1)
        ok6 = np.stack([ok[5], (q6_alt >= lo[5]) & (q6_alt <= hi[5])], axis=-1)
    # Pack which turn variants are inside the limits into a 6-bit key per branch, then look up
    # the OUT_OF_LIMITS bits of all 8 variants at once (cheaper than broadcasting booleans).
    ok_base = ok[0] & ok[1] & ok[4]                                 # (N, 2, 2, 2)
    key = (ok3[..., 0] | ok3[..., 1] << 1 | ok4[..., 0] << 2 | ok4[..., 1] << 3
           | ok6[..., 0] << 4 | ok6[..., 1] << 5).astype(np.uint8)
    key = np.where(ok_base, key, 0)

    # Assemble (N, 64, 6) in one gather from [q1..q6, q3_alt, q4_alt, q6_alt] per branch
    cols = np.empty((*shape, 9))
    for k, v in enumerate((*q, q[1] + j3_alt, q4_alt, q6_alt)):
        cols[..., k] = v
    cols[unreachable] = np.nan                                      # no partial solutions
    key[unreachable] = 63                                           # report UNREACHABLE only
    q_all = np.take(cols.reshape(n, N_BRANCHES, 9), _SLOT_COLUMNS, axis=2)

    base_status = np.where(unreachable, UNREACHABLE, 0).astype(np.uint8)
    base_status |= np.where(singular, SINGULAR, 0).astype(np.uint8)
    status = _LIMIT_BITS[key.reshape(n, N_BRANCHES)] | base_status.reshape(n, N_BRANCHES, 1)
    return IKSolutions(q=q_all.reshape(n, N_SLOTS, 6), status=status.reshape(n, N_SLOTS))


def _limit_bits_table() -> NDArray[np.uint8]:
    """(64, 8) OUT_OF_LIMITS bits of the 8 turn variants for every 6-bit in-limit key."""
    table = np.zeros((64, N_TURNS), dtype=np.uint8)
    for key in range(64):
        ok3, ok4, ok6 = [((key >> (2 * j)) & 1, (key >> (2 * j + 1)) & 1) for j in range(3)]
        for t in range(N_TURNS):
            t3, t4, t6 = t >> 2, (t >> 1) & 1, t & 1
            if not (ok3[t3] and ok4[t4] and ok6[t6]):
                table[key, t] = OUT_OF_LIMITS
    return table


_LIMIT_BITS = _limit_bits_table()
