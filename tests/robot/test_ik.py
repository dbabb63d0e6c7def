"""Analytic IK: FK∘IK round trips on every valid branch, completeness against a numerical IK,
the slot layout, limits, singularities and unreachable poses."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.geometry import log_so3
from humrep_lab.robot import (
    OUT_OF_LIMITS,
    SINGULAR,
    UNREACHABLE,
    IKSolutions,
    fanuc_to_urdf,
    fk,
    ik,
    jacobian,
    m20ia,
    within_position_limits,
)
from humrep_lab.robot.analytic_ik import N_SLOTS

MODEL = m20ia()


def random_joints(rng: np.random.Generator, n: int) -> np.ndarray:
    return fanuc_to_urdf(rng.uniform(MODEL.limits.lower, MODEL.limits.upper, (n, 6)))


def angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(np.angle(np.exp(1j * (a - b))))


@pytest.fixture(scope="module")
def sampled():
    rng = np.random.default_rng(7)
    q = random_joints(rng, 10_000)
    T = fk(MODEL, q)
    return q, T, ik(MODEL, T)


def test_fk_of_every_valid_solution_reproduces_the_pose(sampled):
    _, T, sol = sampled
    assert sol.q.shape == (10_000, N_SLOTS, 6) and sol.status.shape == (10_000, N_SLOTS)
    valid = sol.valid
    assert valid.sum() > 50_000          # ~9 valid solutions per pose on average
    Tq = fk(MODEL, sol.q[valid])
    Tt = np.broadcast_to(T[:, None], (*valid.shape, 4, 4))[valid]
    pos_err = np.abs(Tq[:, :3, 3] - Tt[:, :3, 3]).max()
    rot_err = np.linalg.norm(log_so3(np.swapaxes(Tt[:, :3, :3], 1, 2) @ Tq[:, :3, :3]), axis=1)
    assert pos_err < 1e-9, f"position error {pos_err:.2e} m"
    assert rot_err.max() < 1e-9, f"rotation error {rot_err.max():.2e} rad"


def test_every_reachable_slot_reproduces_the_pose_even_outside_limits(sampled):
    _, T, sol = sampled
    reach = (sol.status & (UNREACHABLE | SINGULAR)) == 0
    Tq = fk(MODEL, sol.q[reach])
    Tt = np.broadcast_to(T[:, None], (*reach.shape, 4, 4))[reach]
    assert np.abs(Tq - Tt).max() < 1e-9


def test_the_generating_configuration_is_among_the_solutions(sampled):
    q, _, sol = sampled
    d = angle_diff(sol.q, q[:, None, :]).max(axis=-1)
    d = np.where(np.isnan(d), np.inf, d)
    # exact same numbers (not just modulo 2π) in one valid slot, unless q is singular
    exact = np.abs(sol.q - q[:, None, :]).max(axis=-1)
    exact = np.where(sol.valid, np.nan_to_num(exact, nan=np.inf), np.inf)
    regular = ~(sol.status & SINGULAR).all(axis=1)
    assert (d.min(axis=1) < 1e-8).all()
    assert (exact.min(axis=1)[regular] < 1e-8).all()


def test_status_out_of_limits_agrees_with_limit_check(sampled):
    _, _, sol = sampled
    reach = (sol.status & UNREACHABLE) == 0
    inside = within_position_limits(sol.q[reach], MODEL.limits)
    flagged = (sol.status[reach] & OUT_OF_LIMITS) == 0
    np.testing.assert_array_equal(inside, flagged)


def test_turn_variants_differ_by_full_turns(sampled):
    _, _, sol = sampled
    for branch in range(8):
        s0 = IKSolutions.slot(branch)
        for t3, t4, t6 in np.ndindex(2, 2, 2):
            s = IKSolutions.slot(branch, t3, t4, t6)
            d = sol.q[:, s] - sol.q[:, s0]
            ok = ~np.isnan(d).any(axis=1)
            np.testing.assert_allclose(np.abs(d[ok][:, 2]), 2 * np.pi * t3, atol=1e-12)
            np.testing.assert_allclose(np.abs(d[ok][:, 3]), 2 * np.pi * t4, atol=1e-12)
            np.testing.assert_allclose(np.abs(d[ok][:, 5]), 2 * np.pi * t6, atol=1e-12)
            np.testing.assert_array_equal(d[ok][:, [0, 1, 4]], 0.0)
    assert (IKSolutions.branch_of(np.arange(N_SLOTS)) == np.repeat(np.arange(8), 8)).all()


def test_branches_are_distinct_configurations(sampled):
    _, _, sol = sampled
    base = sol.q[:, ::8]                     # turn variant 0 of each branch
    regular = ~(sol.status[:, ::8] & (SINGULAR | UNREACHABLE)).any(axis=1)
    b = base[regular]
    assert len(b) > 1000
    for i in range(8):
        for j in range(i + 1, 8):
            assert (angle_diff(b[:, i], b[:, j]).max(axis=1) > 1e-6).all()


def test_turn_zero_is_the_principal_angle(sampled):
    _, _, sol = sampled
    base = sol.q[:, ::8]
    ok = ~np.isnan(base).any(axis=-1)
    j3 = (base[..., 2] - base[..., 1])[ok]
    for values in (j3, base[..., 3][ok], base[..., 5][ok]):
        assert (values > -np.pi).all() and (values <= np.pi + 1e-12).all()


def test_completeness_against_numerical_ik(rng):
    """Damped Newton from random starts only ever converges to one of the analytic branches."""
    q_true = random_joints(rng, 40)
    T = fk(MODEL, q_true)
    sol = ik(MODEL, T)
    reach = (sol.status & (UNREACHABLE | SINGULAR)) == 0
    q = rng.uniform(-np.pi, np.pi, (40, 6))
    for _ in range(200):
        Tq = fk(MODEL, q)
        e_p = T[:, :3, 3] - Tq[:, :3, 3]
        e_w = log_so3(T[:, :3, :3] @ np.swapaxes(Tq[:, :3, :3], 1, 2))
        e = np.concatenate([e_p, e_w], axis=1)
        J = jacobian(MODEL, q, frame="local_world_aligned")
        lam2 = 1e-6
        dq = np.linalg.solve(J @ np.swapaxes(J, 1, 2) + lam2 * np.eye(6), e[..., None])
        q = q + (np.swapaxes(J, 1, 2) @ dq)[..., 0]
    converged = np.linalg.norm(e, axis=1) < 1e-10
    assert converged.sum() >= 20
    for k in np.flatnonzero(converged):
        d = angle_diff(sol.q[k], q[k]).max(axis=-1)
        d = np.where(reach[k], np.nan_to_num(d, nan=np.inf), np.inf)
        assert d.min() < 1e-6, f"numerical solution {q[k]} is not an analytic branch"


def test_unreachable_pose_has_no_solution():
    T = np.eye(4)
    T[:3, 3] = [3.0, 0.0, 0.0]              # beyond the 1.81 m reach
    sol = ik(MODEL, T)
    assert sol.q.shape == (1, N_SLOTS, 6)
    assert (sol.status[0] & UNREACHABLE).all()
    assert np.isnan(sol.q).all()


def test_nan_pose_is_unreachable():
    T = np.full((2, 4, 4), np.nan)
    sol = ik(MODEL, T)
    assert (sol.status & UNREACHABLE).all() and not sol.valid.any()


def test_wrist_singular_pose_is_flagged_but_reproduces():
    q = fanuc_to_urdf(np.radians([10.0, 20.0, -10.0, 30.0, 0.0, 40.0]))   # θ5 = 0
    T = fk(MODEL, q)
    sol = ik(MODEL, T)
    sing = (sol.status[0] & SINGULAR) != 0
    assert sing.any()
    reach = (sol.status[0] & UNREACHABLE) == 0
    both = sing & reach
    np.testing.assert_allclose(fk(MODEL, sol.q[0][both]), np.broadcast_to(T, (both.sum(), 4, 4)),
                               atol=1e-9)


def test_shoulder_singular_pose_is_flagged():
    # wrist centre on the J1 axis: arm folded over the base
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])          # tool pointing down
    T[:3, 3] = [0.0, 0.0, 0.1 + 0.5]
    sol = ik(MODEL, T)
    reach = (sol.status[0] & UNREACHABLE) == 0
    assert reach.any()
    assert ((sol.status[0][reach] & SINGULAR) != 0).all()


def test_single_pose_and_empty_stack_shapes():
    assert ik(MODEL, fk(MODEL, np.zeros(6))).q.shape == (1, N_SLOTS, 6)
    empty = ik(MODEL, np.zeros((0, 4, 4)))
    assert empty.q.shape == (0, N_SLOTS, 6) and empty.status.shape == (0, N_SLOTS)
    with pytest.raises(ValueError, match=r"T_base_tool0: expected \(\.\.\., 4, 4\)"):
        ik(MODEL, np.eye(3))


def test_ik_branches_are_the_turn_zero_slots(sampled):
    from humrep_lab.robot.analytic_ik import ik_branches

    _, T, sol = sampled
    br = ik_branches(MODEL, T[:500])
    np.testing.assert_array_equal(br.q, sol.q[:500, ::8])
    np.testing.assert_array_equal(br.unreachable, (sol.status[:500, ::8] & UNREACHABLE) != 0)
    np.testing.assert_array_equal(br.singular, (sol.status[:500, ::8] & SINGULAR) != 0)
