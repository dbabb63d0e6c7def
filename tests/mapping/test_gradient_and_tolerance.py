"""Analytic placement derivatives against finite differences, gradient refinement, and peak
shaving within a pose tolerance (checked with an independent FK)."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.errors import HumrepError
from humrep_lab.geometry import log_so3, make_pose, rot_y
from humrep_lab.mapping.evaluate import FlangeMotion, evaluate, flange_in_base
from humrep_lab.mapping.gradient import GradientProblem, placement_jacobian
from humrep_lab.mapping.optimize import MappingSettings
from humrep_lab.mapping.tolerance import shave_peaks
from humrep_lab.robot import fanuc_to_urdf, fk, m20ia, velocity_utilisation

MODEL = m20ia()
T_EE_H = make_pose(rot_y(np.pi / 2), [0.0, 0.05, 0.18])


def joint_path(n: int = 120, rate: float = 100.0, speed: float = 1.0):
    """A smooth known joint path (URDF) around a comfortable pose, and its times."""
    t = np.arange(n) / rate
    base = np.radians([10.0, 20.0, -10.0, 30.0, -60.0, 45.0])
    amp = np.radians([15.0, 10.0, 12.0, 25.0, 20.0, 30.0])
    freq = np.array([0.7, 0.9, 1.1, 1.3, 0.8, 1.2]) * speed
    j = base + amp * np.sin(2 * np.pi * freq * t[:, None])
    return t, fanuc_to_urdf(j)


@pytest.fixture(scope="module")
def motion():
    t, q = joint_path()
    T_R_EE = fk(MODEL, q)
    T_R_H = T_R_EE @ T_EE_H
    # Use the robot base as the "lab": the identity placement is yaw 0 with the centroid left
    # where it is, and there the exact-IK path is q itself.
    fm = FlangeMotion.from_humerus(t, T_R_H, T_EE_H)
    return q, fm, np.r_[0.0, fm.centroid]


def test_placement_jacobian_matches_finite_differences(motion):
    q, fm, x = motion
    x = x + np.array([0.05, 0.01, -0.02, 0.01])
    branch = _branch_of(fm, x, q)
    ev = evaluate(MODEL, fm, x[None], branch=branch)
    qx = ev.q[0, :, 0]
    D = placement_jacobian(MODEL, qx, flange_in_base(fm, x[None])[0], x)
    h = 1e-6
    for k in range(4):
        e = np.zeros(4)
        e[k] = h
        qp = evaluate(MODEL, fm, (x + e)[None], branch=branch).q[0, :, 0]
        qm = evaluate(MODEL, fm, (x - e)[None], branch=branch).q[0, :, 0]
        np.testing.assert_allclose(D[:, :, k], (qp - qm) / (2 * h), atol=2e-6)


def _branch_of(fm, x, q) -> int:
    ev = evaluate(MODEL, fm, x[None])
    d = np.abs(ev.q[0, 0] - q[0]).max(axis=-1)
    return int(np.argmin(np.where(np.isnan(d), np.inf, d)))


def test_cost_and_constraint_gradients_match_finite_differences(motion):
    q, fm, x = motion
    s = MappingSettings()
    branch = _branch_of(fm, x, q)
    prob = GradientProblem(MODEL, fm, branch, s)
    st = prob.state(x)
    assert np.isfinite(st.f) and st.f > 0
    h = 1e-6
    for k in range(4):
        e = np.zeros(4)
        e[k] = h
        a, b = prob.state(x + e), prob.state(x - e)
        fd = (a.f - b.f) / (2 * h)
        assert st.grad[k] == pytest.approx(fd, rel=1e-5, abs=1e-6)
        np.testing.assert_allclose(st.g_jac[:, k], (a.g - b.g) / (2 * h), atol=1e-5)
    # the objective is the same cost the evaluator reports
    ev = evaluate(MODEL, fm, x[None], s.cost, branch)
    assert st.f == pytest.approx(float(ev.cost[0, 0]), rel=1e-12)


def test_gradient_refinement_lowers_the_cost_and_stays_feasible(motion):
    q, fm, x = motion
    s = MappingSettings()
    branch = _branch_of(fm, x, q)
    prob = GradientProblem(MODEL, fm, branch, s)
    x_new = prob.solve(x, max_iter=30)
    start, end = prob.state(x), prob.state(x_new)
    assert np.all(end.g >= -1e-9)
    assert end.f <= start.f + 1e-9
    assert prob.evals < 80


def _humerus_error(q, T_R_H):
    T = fk(MODEL, q, T_EE_H)
    dp = np.linalg.norm(T[:, :3, 3] - T_R_H[:, :3, 3], axis=1)
    dw = np.linalg.norm(log_so3(np.swapaxes(T_R_H[:, :3, :3], 1, 2) @ T[:, :3, :3]), axis=1)
    return dp, dw


def test_shaving_lowers_the_peak_within_the_tolerance():
    t, q = joint_path(n=150, rate=100.0, speed=1.5)
    T_R_H = fk(MODEL, q) @ T_EE_H
    res = shave_peaks(MODEL, q, t, T_R_H, T_EE_H, pos_tol_mm=2.0, rot_tol_deg=1.0)
    u_before = velocity_utilisation(np.diff(q, axis=0) / np.diff(t)[:, None], MODEL.limits)
    u_after = velocity_utilisation(np.diff(res.q, axis=0) / np.diff(t)[:, None], MODEL.limits)
    np.testing.assert_allclose(res.peak_before, u_before.max(axis=0), atol=1e-12)
    np.testing.assert_allclose(res.peak_after, u_after.max(axis=0), atol=1e-12)
    assert res.iterations >= 1
    assert u_after.max() < u_before.max() - 1e-3
    dp, dw = _humerus_error(res.q, T_R_H)                  # independent FK check
    assert dp.max() <= 2.0e-3 + 1e-9 and np.degrees(dw.max()) <= 1.0 + 1e-9
    assert res.max_pos_err_mm == pytest.approx(dp.max() * 1e3, abs=1e-9)
    np.testing.assert_allclose(res.q[[0, -1]], q[[0, -1]], atol=0)   # ends stay exact


def test_larger_tolerance_never_gives_a_higher_peak():
    t, q = joint_path(n=100, rate=100.0, speed=1.5)
    T_R_H = fk(MODEL, q) @ T_EE_H
    peaks = [shave_peaks(MODEL, q, t, T_R_H, T_EE_H, pos_tol_mm=tol, rot_tol_deg=tol / 2)
             .peak_after.max() for tol in (0.2, 1.0, 4.0)]
    assert peaks[0] >= peaks[1] - 1e-6 >= peaks[2] - 2e-6


def test_bad_tolerance_is_an_error():
    t, q = joint_path(n=10)
    T_R_H = fk(MODEL, q) @ T_EE_H
    with pytest.raises(HumrepError, match="pose tolerance"):
        shave_peaks(MODEL, q, t, T_R_H, T_EE_H, pos_tol_mm=0.0, rot_tol_deg=0.0)
    with pytest.raises(HumrepError, match="pose tolerance"):
        shave_peaks(MODEL, q, t, T_R_H, T_EE_H, pos_tol_mm=-1.0, rot_tol_deg=1.0)


def test_identity_placement_reproduces_the_generating_path(motion):
    q, fm, x = motion
    ev = evaluate(MODEL, fm, x[None], branch=_branch_of(fm, x, q))
    np.testing.assert_allclose(ev.q[0, :, 0], q, atol=1e-9)
