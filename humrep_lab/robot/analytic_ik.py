"""Analytic inverse kinematics of the M-20iA (ortho-parallel basis + spherical wrist).

Closed-form solution of Brandstötter, Angerer & Hofbaur (2014), compiled per pose in
:mod:`humrep_lab.robot.opw`; here the turn variants and status bits, vectorized. Every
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

from humrep_lab.geometry import check_poses, inv
from humrep_lab.robot.model import RobotModel
from humrep_lab.robot.opw import SingularityTolerances, opw_vectors, solve_branches

__all__ = ["OUT_OF_LIMITS", "SINGULAR", "UNREACHABLE", "BranchSolutions", "IKSolutions",
           "SingularityTolerances", "ik", "ik_branches"]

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


def _principal_solutions(model: RobotModel, T_base_tool0: ArrayLike,
                         tol: SingularityTolerances | None
                         ) -> tuple[Array, NDArray[np.bool_], NDArray[np.bool_]]:
    """URDF joints, joint-major (6, N, 2 wrist, 2 shoulder, 2 elbow), at turn 0 (FANUC J3 in
    (−π, π]; NaN where unreachable), and the singular and unreachable masks (N, 2, 2, 2)."""
    T = check_poses(T_base_tool0, "T_base_tool0").reshape(-1, 4, 4)
    T_root_tool = np.ascontiguousarray(inv(model.chain.T_base_root) @ T)
    return solve_branches(T_root_tool, *opw_vectors(model, tol))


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
    return BranchSolutions(q=np.moveaxis(q, 0, -1).reshape(n, N_BRANCHES, 6),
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
