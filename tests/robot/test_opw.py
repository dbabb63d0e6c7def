"""The compiled OPW solver (robot.opw): one arm at a time (what the placement search calls)
agrees with all branches at once (what the analytic IK is built from), and reproduces the pose."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.geometry import inv
from humrep_lab.robot import fanuc_to_urdf, fk, m20ia
from humrep_lab.robot.analytic_ik import ik_branches
from humrep_lab.robot.opw import opw_vectors, solve_arm

MODEL = m20ia()


def _all_arms(T_root, geometry, offsets, signs, tol):
    """(N, 8, 6) joints, (N, 8) reachable and singular, in ik_branches' branch order; one
    call of the compiled solve_arm per arm, from Python (the same on the AOT and JIT paths)."""
    n = T_root.shape[0]
    q = np.empty((n, 8, 6))
    ok = np.zeros((n, 8), dtype=np.bool_)
    sing = np.zeros((n, 8), dtype=np.bool_)
    two = np.empty((2, 6))
    for i in range(n):
        for s in range(2):
            for e in range(2):
                r, g = solve_arm(T_root[i], geometry, offsets, signs, tol, s, e, two)
                for w in range(2):
                    b = 4 * w + 2 * s + e
                    q[i, b] = two[w]
                    ok[i, b], sing[i, b] = r, g
    return q, ok, sing


def solve_all(T_base_tool0):
    T_root = np.ascontiguousarray(inv(MODEL.chain.T_base_root) @ T_base_tool0)
    return _all_arms(T_root, *opw_vectors(MODEL))


@pytest.fixture(scope="module")
def poses():
    rng = np.random.default_rng(11)
    q = fanuc_to_urdf(rng.uniform(MODEL.limits.lower, MODEL.limits.upper, (3000, 6)))
    far = np.broadcast_to(np.eye(4), (20, 4, 4)).copy()
    far[:, 0, 3] = rng.uniform(2.0, 4.0, 20)                  # beyond reach
    wrist = q[:50].copy()
    wrist[:, 4] = 0.0                                         # θ5 = 0: wrist singular
    return np.concatenate([fk(MODEL, q), far, fk(MODEL, wrist)])


def test_one_arm_at_a_time_equals_all_branches(poses):
    q, ok, sing = solve_all(poses)
    ref = ik_branches(MODEL, poses)
    np.testing.assert_array_equal(~ok, ref.unreachable)
    np.testing.assert_array_equal(sing, ref.singular)
    assert sing[-50:].any(axis=1).all()                       # every θ5 = 0 pose is flagged
    assert not ok[3000:3020].any() and np.isnan(q[~ok]).all()
    np.testing.assert_array_equal(q, ref.q)                   # the same code, bit for bit


def test_every_reachable_solution_reproduces_the_pose(poses):
    q, ok, _ = solve_all(poses)
    target = np.broadcast_to(poses[:, None], (*ok.shape, 4, 4))[ok]
    np.testing.assert_allclose(fk(MODEL, q[ok]), target, atol=1e-9)


def test_turn_zero_convention():
    q, ok, _ = solve_all(fk(MODEL, fanuc_to_urdf(np.radians([[10, 20, 250, 30, 40, 50]]))))
    qv = q[ok]
    assert np.all(qv[:, [0, 1, 3, 4, 5]] > -np.pi) and np.all(qv[:, [0, 1, 3, 4, 5]] <= np.pi)
    j3 = qv[:, 2] - qv[:, 1]                                  # FANUC J3 in (−π, π]
    assert np.all(j3 > -np.pi) and np.all(j3 <= np.pi)
