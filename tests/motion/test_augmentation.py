"""Ramp-up / slow-down augmentation: closed-form profile and seeded property tests.

Discrete tolerance used for "continuous velocity and acceleration at the join": with first
differences v_k = (x_{k+1} - x_k)/dt and second differences a_k = (v_k - v_{k-1})/dt, a C2
signal has |a_{k+1} - a_k| <= 3 dt max|x'''| (each a_k is x'' at a point of [t_{k-1}, t_{k+1}]).
Where the boundary derivatives are estimated exactly (cubic motion) that bound is asserted with
the analytic jerk; for general smooth motion the change of a_k across the join must not exceed
3x the largest change within the 6 frames on either side. A broken join (acceleration not
matched) is shown to violate the same check.
"""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import exp_so3, make_pose
from humrep_lab.motion.augmentation import (
    augment,
    boundary_derivatives,
    ramp_coefficients,
    ramp_profile,
)
from humrep_lab.motion.smoothing import continuous_rotvecs
from humrep_lab.motion.trajectory import Trajectory
from tests.tolerances import CHAIN, CLOSED_FORM

DT = 1.0 / 200.0
SEEDS = range(12)


def _cubic_case(rng: np.random.Generator, n: int = 80, fixed_axis: bool = True
                ) -> tuple[Trajectory, np.ndarray, np.ndarray]:
    """Position and rotation angle cubic in t. Returns (traj, position coefficients (4, 3),
    angle coefficients (4,)) with x(t) = sum c_k t^k; rotation exp(angle(t) axis) R0."""
    t = 0.3 + np.arange(n) * DT
    cp = rng.normal(size=(4, 3)) * np.array([[0.3], [1.0], [5.0], [20.0]])
    ca = rng.normal(size=4) * np.array([0.3, 3.0, 10.0, 20.0])
    P = np.stack([t**k for k in range(4)], axis=1)
    p = P @ cp
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    R0 = exp_so3(rng.uniform(-2, 2, 3))
    if fixed_axis:
        w = (P @ ca)[:, None] * axis
    else:
        w = P @ (rng.normal(size=(4, 3)) * np.array([[0.3], [2.0], [10.0], [30.0]]))
    T = make_pose(exp_so3(w) @ R0, p)
    return Trajectory(times=t, T_lab_humerus=T), cp, ca


def _jumps(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    v = np.diff(x, axis=0) / DT
    a = np.diff(v, axis=0) / DT
    return np.abs(np.diff(v, axis=0)), np.abs(np.diff(a, axis=0))


def _rot_chart(T: np.ndarray, k: int) -> np.ndarray:
    """Rotation vectors of R_i R_k^T (spatial, chart at frame k), continuous."""
    R = T[:, :3, :3]
    return continuous_rotvecs(R @ R[k].T)


# -- the closed-form profile -------------------------------------------------------------------
@pytest.mark.parametrize("seed", SEEDS)
def test_ramp_profile_boundary_conditions(seed: int) -> None:
    rng = np.random.default_rng(seed)
    v0, a0 = rng.normal(size=6), 20 * rng.normal(size=6)
    for tf in (-0.15, 0.05):
        d, v, a = ramp_profile(v0, a0, tf, np.array([0.0, tf, 2 * tf]))
        np.testing.assert_allclose(d[0], 0.0, atol=CLOSED_FORM)
        np.testing.assert_allclose(v[0], v0, atol=CHAIN)
        np.testing.assert_allclose(a[0], a0, atol=1e-12)
        scale = np.abs(v0).max() + np.abs(a0).max() * abs(tf)
        np.testing.assert_allclose(v[1], 0.0, atol=1e-13 * scale)      # at rest at tf
        np.testing.assert_allclose(a[1], 0.0, atol=1e-12 * scale / abs(tf))
        np.testing.assert_allclose(d[2], d[1], atol=CLOSED_FORM)            # held beyond tf
        # displacement is the integral of the velocity (trapezoid on a fine grid)
        tt = np.linspace(0.0, tf, 20001)
        _, vv, _ = ramp_profile(v0, a0, tf, tt)
        integral = np.trapezoid(vv, tt, axis=0)
        np.testing.assert_allclose(d[1], integral, atol=1e-9 * scale)


def test_ramp_coefficients_closed_form() -> None:
    b2, b3 = ramp_coefficients(1.0, 0.0, 1.0)
    assert (float(b2), float(b3)) == pytest.approx((-3.0, 2.0), abs=CLOSED_FORM)  # 1 - 3t^2 + 2t^3
    with pytest.raises(ValueError, match="non-zero"):
        ramp_coefficients(1.0, 0.0, 0.0)


@pytest.mark.parametrize("seed", SEEDS)
def test_boundary_derivatives_exact_for_cubics(seed: int) -> None:
    rng = np.random.default_rng(seed)
    c = rng.normal(size=(4, 2))
    for dt in (DT, -DT):
        s = np.arange(7) * dt
        x = np.stack([s**k for k in range(4)], axis=1) @ c
        v, a = boundary_derivatives(x, dt)
        np.testing.assert_allclose(v, c[1], rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(a, 2 * c[2], rtol=1e-6, atol=1e-7)


# -- properties of augment -------------------------------------------------------------------
@pytest.mark.parametrize("n", [10, 30])
@pytest.mark.parametrize("seed", SEEDS)
def test_augment_length_times_and_original_frames_unchanged(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    tr, _, _ = _cubic_case(rng, fixed_axis=bool(seed % 2))
    out = augment(tr, n)
    N = len(tr)
    assert len(out) == N + 2 * n
    assert np.array_equal(out.T_lab_humerus[n:n + N], tr.T_lab_humerus)   # bit for bit
    assert np.array_equal(out.times[n:n + N], tr.times)
    assert out.times[0] == pytest.approx(tr.times[0] - n * DT, abs=1e-12)
    assert out.times[-1] == pytest.approx(tr.times[-1] + n * DT, abs=1e-12)
    np.testing.assert_allclose(np.diff(out.times), DT, rtol=1e-9)
    R = out.T_lab_humerus[:, :3, :3]
    np.testing.assert_allclose(np.swapaxes(R, 1, 2) @ R, np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_array_equal(out.T_lab_humerus[:, 3], np.broadcast_to([0, 0, 0, 1.0],
                                                                           (len(out), 4)))


@pytest.mark.parametrize("n", [10, 30])
@pytest.mark.parametrize("seed", SEEDS)
def test_augment_starts_and_ends_at_rest(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    tr, cp, ca = _cubic_case(rng)
    out = augment(tr, n)
    T = out.T_lab_humerus
    for end, nxt, k_chart in ((0, 1, n), (-1, -2, n + len(tr) - 1)):
        x = np.concatenate([T[:, :3, 3], _rot_chart(T, k_chart)], axis=1)
        v_fd = np.abs(x[nxt] - x[end]) / DT
        # analytic: the velocity has a double root at tf, so over the last interval it is at
        # most 3 |v0| / n^2 + |a0| dt / n (for a0 = 0: v = v0 (1 - 3 s^2 + 2 s^3))
        t_b = tr.times[0] if end == 0 else tr.times[-1]
        v0 = np.concatenate([cp[1] + 2 * cp[2] * t_b + 3 * cp[3] * t_b**2,
                             [0, 0, 0]])
        a0 = np.concatenate([2 * cp[2] + 6 * cp[3] * t_b, [0, 0, 0]])
        bound = 3 * np.abs(v0) / n**2 + np.abs(a0) * DT / n + 1e-9
        assert np.all(v_fd[:3] <= bound[:3]), (v_fd, bound)
        ang_v0 = abs(ca[1] + 2 * ca[2] * t_b + 3 * ca[3] * t_b**2)
        ang_a0 = abs(2 * ca[2] + 6 * ca[3] * t_b)
        assert np.linalg.norm(v_fd[3:]) <= 3 * ang_v0 / n**2 + ang_a0 * DT / n + 1e-9


@pytest.mark.parametrize("seed", SEEDS)
def test_augment_join_is_c2_with_analytic_jerk_bound(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 30
    tr, cp, ca = _cubic_case(rng)
    out = augment(tr, n)
    T = out.T_lab_humerus
    for J, tf in ((n, -n * DT), (n + len(tr) - 1, n * DT)):   # first / last original frame
        seg = slice(J - 6, J + 7)
        t_b = out.times[J]
        # position per component; rotation: the angle about the fixed axis
        for x, c in ((T[seg, :3, 3], cp), (_rot_chart(T, J)[seg], ca[:, None])):
            v0 = c[1] + 2 * c[2] * t_b + 3 * c[3] * t_b**2
            a0 = 2 * c[2] + 6 * c[3] * t_b
            b2, b3 = ramp_coefficients(v0, a0, tf)
            jerk_ramp = np.maximum(np.abs(2 * b2), np.abs(2 * b2 + 6 * b3 * tf))
            jmax = np.maximum(6 * np.abs(c[3]), jerk_ramp)
            _, da = _jumps(x)       # rotation: each component is axis_i * angle(t), |axis_i| <= 1
            assert np.all(da <= 3 * DT * jmax * (1 + 1e-6) + 1e-6), (da.max(0), jmax)


def _join_ratio(x: np.ndarray, J: int) -> tuple[float, float]:
    """(jump across the join, largest jump elsewhere within 6 frames) of second differences."""
    _, da = _jumps(x[J - 8:J + 9])
    da = np.linalg.norm(da, axis=1)
    # da[i] compares a at J-8+i+1 and J-8+i+2: joins touch i = 5, 6, 7
    at = da[5:8].max()
    around = np.concatenate([da[:4], da[9:]]).max()
    return float(at), float(around)


@pytest.mark.parametrize("seed", SEEDS)
def test_augment_join_continuous_for_general_motion(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 10
    t = np.arange(150) * DT
    f = rng.uniform(0.5, 2.0, size=(2, 3))
    ph = rng.uniform(0, 2 * np.pi, size=(2, 3))
    p = 0.2 * np.sin(2 * np.pi * f[0] * t[:, None] + ph[0])
    w = 0.8 * np.sin(2 * np.pi * f[1] * t[:, None] + ph[1])
    tr = Trajectory(times=t, T_lab_humerus=make_pose(exp_so3(w), p))
    out = augment(tr, n)
    T = out.T_lab_humerus
    for J in (n, n + len(tr) - 1):
        for x in (T[:, :3, 3], _rot_chart(T, J)):
            at, around = _join_ratio(x, J)
            assert at <= 3.0 * around + 1e-9, (at, around)


def test_join_check_detects_an_acceleration_discontinuity(rng: np.random.Generator) -> None:
    """Negative control: a ramp that ignores the boundary acceleration fails the check."""
    n = 10
    t = np.arange(150) * DT
    p = 0.2 * np.sin(2 * np.pi * 1.5 * t[:, None] + np.array([0.3, 1.0, 2.0]))
    v0 = 0.2 * 2 * np.pi * 1.5 * np.cos(np.array([0.3, 1.0, 2.0]))
    d, _, _ = ramp_profile(v0, np.zeros(3), -n * DT, -np.arange(n, 0, -1) * DT)
    x = np.concatenate([p[0] + d, p])
    at, around = _join_ratio(x, n)
    assert at > 3.0 * around


def test_augment_thorax_held_and_errors(rng: np.random.Generator) -> None:
    tr, _, _ = _cubic_case(rng, n=40)
    Th = np.repeat(make_pose(exp_so3(rng.normal(size=3)), rng.normal(size=3))[None], 40, 0)
    out = augment(tr.replace(T_lab_thorax=Th), 5)
    assert out.T_lab_thorax is not None and len(out.T_lab_thorax) == 50
    np.testing.assert_array_equal(out.T_lab_thorax[:5], np.repeat(Th[:1], 5, 0))
    assert augment(tr, 0) is tr
    with pytest.raises(InputFormatError, match="augment"):
        augment(tr, -1)
    T = tr.T_lab_humerus.copy()
    T[1, 0, 3] = np.nan
    with pytest.raises(InputFormatError, match="NaN"):
        augment(tr.replace(T_lab_humerus=T), 5)
    with pytest.raises(InputFormatError, match="at least 4 frames"):
        augment(Trajectory(times=tr.times[:3], T_lab_humerus=tr.T_lab_humerus[:3]), 5)
