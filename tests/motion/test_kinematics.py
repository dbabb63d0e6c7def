"""Derived kinematics: closed-form motions, edge cases, elevation, resampling."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.errors import KinematicsError
from humrep_lab.geometry import exp_so3, make_pose, rot_x, rot_z
from humrep_lab.motion.kinematics import (
    angular_velocity,
    derivative,
    humerus_elevation,
    kinematics,
    resample,
)
from humrep_lab.motion.trajectory import Trajectory


def _nonuniform_times(rng: np.random.Generator, n: int, h: float = 0.01) -> np.ndarray:
    return np.concatenate([[0.3], 0.3 + np.cumsum(rng.uniform(0.5 * h, 1.5 * h, n - 1))])


def _traj(t: np.ndarray, R: np.ndarray, p: np.ndarray, **kw: object) -> Trajectory:
    return Trajectory(times=t, T_lab_humerus=make_pose(R, p), **kw)


def test_derivative_matches_numpy_gradient_second_order(rng: np.random.Generator) -> None:
    t = _nonuniform_times(rng, 40)
    f = rng.normal(size=(40, 3, 2))
    ref = np.gradient(f, t, axis=0, edge_order=2)
    assert np.allclose(derivative(t, f), ref, rtol=1e-12, atol=1e-9)


def test_constant_linear_acceleration_exact_including_ends(rng: np.random.Generator) -> None:
    t = _nonuniform_times(rng, 25)
    p0, v0, a = np.array([0.1, -0.2, 1.0]), np.array([0.5, 0.0, -1.5]), np.array([2.0, -9.81, 3.0])
    p = p0 + v0 * t[:, None] + 0.5 * a * t[:, None] ** 2
    R = np.broadcast_to(rot_z(0.3), (len(t), 3, 3))
    k = kinematics(_traj(t, R, p))
    assert np.abs(k.v_lab - (v0 + a * t[:, None])).max() < 1e-9
    assert np.abs(k.a_lab - a).max() < 1e-7
    assert np.abs(k.w_lab).max() < 1e-12 and np.abs(k.alpha_lab).max() < 1e-9
    # body axes: the fixed rotation R^T applied
    assert np.abs(k.v_body - (v0 + a * t[:, None]) @ rot_z(0.3)).max() < 1e-9
    assert np.abs(k.a_body - a @ rot_z(0.3)).max() < 1e-7


def test_constant_angular_velocity_fixed_axis_exact(rng: np.random.Generator) -> None:
    t = _nonuniform_times(rng, 30, h=0.02)
    w = np.array([1.0, -2.0, 4.0])  # rad/s, |w| h ~ 0.09 rad per step
    R0 = exp_so3([0.4, 0.1, -0.7])
    R = exp_so3(t[:, None] * w) @ R0
    k = kinematics(_traj(t, R, np.zeros((len(t), 3))))
    assert np.abs(k.w_lab - w).max() < 1e-9
    assert np.abs(k.alpha_lab).max() < 1e-6
    w_body = np.einsum("nji,j->ni", R, w)
    assert np.abs(k.w_body - w_body).max() < 1e-9
    assert np.abs(k.speed).max() < 1e-12
    assert np.allclose(k.angular_speed, np.linalg.norm(w), atol=1e-9)


def _two_axis_motion(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R = Rz(a) Rx(b) with a = sin(2t), b = 0.5 cos(3t); analytic lab angular velocity."""
    a, b = np.sin(2 * t), 0.5 * np.cos(3 * t)
    da, db = 2 * np.cos(2 * t), -1.5 * np.sin(3 * t)
    R = rot_z(a) @ rot_x(b)
    w = da[:, None] * np.array([0.0, 0.0, 1.0]) + db[:, None] * rot_z(a)[:, :, 0]
    return R, w


@pytest.mark.parametrize("n", [50, 100])
def test_angular_velocity_second_order_convergence(n: int) -> None:
    t = np.linspace(0.0, 2.0, n)
    R, w = _two_axis_motion(t)
    err_h = np.abs(angular_velocity(t, R) - w).max()
    t2 = np.linspace(0.0, 2.0, 2 * n - 1)
    R2, w2 = _two_axis_motion(t2)
    err_h2 = np.abs(angular_velocity(t2, R2) - w2).max()
    assert err_h < 0.02
    assert 3.0 < err_h / err_h2 < 5.0  # halving h quarters the error


def test_body_and_lab_consistent(rng: np.random.Generator) -> None:
    t = np.linspace(0.0, 2.0, 801)
    R, _ = _two_axis_motion(t)
    p = np.stack([np.sin(t), np.cos(2 * t), t**2], axis=1)
    k = kinematics(_traj(t, R, p))
    RT = np.swapaxes(R, 1, 2)
    for lab, body in [(k.v_lab, k.v_body), (k.a_lab, k.a_body), (k.w_lab, k.w_body),
                      (k.alpha_lab, k.alpha_body)]:
        assert np.abs(np.einsum("nij,nj->ni", RT, lab) - body).max() < 1e-12
        assert np.abs(np.linalg.norm(lab, axis=1) - np.linalg.norm(body, axis=1)).max() < 1e-12
    # R^T Rdot is skew, so alpha_body is also the derivative of w_body (to O(h^2))
    assert np.abs(derivative(t, k.w_body) - k.alpha_body)[5:-5].max() < 1e-3
    # the body angular velocity equals vee(R^T Rdot) from an independent matrix derivative
    Rdot = derivative(t, R)
    S = RT @ Rdot
    w_body_fd = np.stack([S[:, 2, 1], S[:, 0, 2], S[:, 1, 0]], axis=1)
    assert np.abs(w_body_fd - k.w_body).max() < 1e-3


@pytest.mark.parametrize("n", [0, 1, 2])
def test_too_few_frames_is_a_clear_error(n: int) -> None:
    t = np.arange(n) * 0.01
    traj = _traj(t, np.broadcast_to(np.eye(3), (n, 3, 3)), np.zeros((n, 3)))
    with pytest.raises(KinematicsError, match="at least 3 frames"):
        kinematics(traj)
    with pytest.raises(KinematicsError, match="at least 3 frames"):
        derivative(t, np.zeros((n, 3)))


def test_three_frames_exact_for_quadratics() -> None:
    t = np.array([0.0, 0.1, 0.25])
    p = np.stack([t**2, -t, 3 * t**2 + t], axis=1)
    k = kinematics(_traj(t, np.broadcast_to(np.eye(3), (3, 3, 3)), p))
    assert np.abs(k.v_lab - np.stack([2 * t, -np.ones(3), 6 * t + 1], axis=1)).max() < 1e-12
    assert np.abs(k.a_lab - [2.0, 0.0, 6.0]).max() < 1e-9


def test_non_finite_pose_rejected() -> None:
    T = make_pose(np.broadcast_to(np.eye(3), (4, 3, 3)), np.zeros((4, 3)))
    T[2, 0, 3] = np.nan
    with pytest.raises(KinematicsError, match="finite"):
        kinematics(Trajectory(times=np.arange(4.0), T_lab_humerus=T))


# -- humerus elevation ---------------------------------------------------------------------
def test_elevation_against_lab_down() -> None:
    theta = np.array([0.0, 0.3, np.pi / 2, 2.5, np.pi])
    traj = _traj(np.arange(5.0), rot_x(theta), np.zeros((5, 3)))  # hanging arm: z_h = lab +z
    assert np.abs(humerus_elevation(traj) - theta).max() < 1e-12


def test_elevation_against_thorax_inferior() -> None:
    n = 4
    lean = np.array([0.0, 0.2, 0.5, 1.0])  # thorax leaning forward about lab x
    R_tho = rot_x(lean) @ rot_x(np.pi / 2)  # ISB y (up the spine) -> lab z when lean = 0
    T_tho = make_pose(R_tho, np.full((n, 3), np.nan))  # orientation-only thorax
    traj = _traj(np.arange(float(n)), np.broadcast_to(np.eye(3), (n, 3, 3)), np.zeros((n, 3)),
                 T_lab_thorax=T_tho)
    assert np.abs(humerus_elevation(traj) - lean).max() < 1e-12
    # arm raised with the thorax: elevation relative to the thorax is 0
    traj2 = traj.replace(T_lab_humerus=make_pose(rot_x(lean), np.zeros((n, 3))))
    assert np.abs(humerus_elevation(traj2)).max() < 1e-7


# -- resampling -----------------------------------------------------------------------------
def test_resample_known_motion(rng: np.random.Generator) -> None:
    t = _nonuniform_times(rng, 60, h=0.01)
    w, v = np.array([0.0, 1.5, 0.5]), np.array([0.3, -0.1, 0.2])
    R = exp_so3(t[:, None] * w)
    p = t[:, None] * v
    tho = make_pose(exp_so3(-t[:, None] * w), np.full((len(t), 3), np.nan))
    traj = _traj(t, R, p, T_lab_thorax=tho, events={"start": (0.35,), "end": (0.6,)},
                 side="left", subject="015")
    out = resample(traj, 250.0)
    assert abs(out.times[0] - t[0]) < 1e-15
    assert np.abs(np.diff(out.times) - 1 / 250).max() < 1e-12
    assert out.times[-1] <= t[-1] + 1e-12 and t[-1] - out.times[-1] < 1 / 250
    assert np.abs(out.T_lab_humerus[:, :3, 3] - out.times[:, None] * v).max() < 1e-12
    assert np.abs(out.T_lab_humerus[:, :3, :3] - exp_so3(out.times[:, None] * w)).max() < 1e-12
    assert np.abs(out.T_lab_thorax[:, :3, :3]
                  - exp_so3(-out.times[:, None] * w)).max() < 1e-12
    assert np.isnan(out.T_lab_thorax[:, :3, 3]).all()
    assert out.events == traj.events and out.side == "left" and out.subject == "015"


def test_resample_exact_grid_keeps_end_frame() -> None:
    t = np.arange(11) / 100.0
    traj = _traj(t, np.broadcast_to(np.eye(3), (11, 3, 3)), t[:, None] * [1.0, 0.0, 0.0])
    out = resample(traj, 200.0)
    assert len(out) == 21
    assert abs(out.times[-1] - 0.1) < 1e-12
    assert np.abs(out.T_lab_humerus[:, 0, 3] - out.times).max() < 1e-12


def test_resample_edge_cases() -> None:
    one = _traj(np.array([0.5]), np.eye(3)[None], np.zeros((1, 3)))
    out = resample(one, 100.0)
    assert len(out) == 1 and abs(out.times[0] - 0.5) < 1e-15
    empty = _traj(np.zeros(0), np.zeros((0, 3, 3)), np.zeros((0, 3)))
    with pytest.raises(ValueError, match="no frames"):
        resample(empty, 100.0)
    with pytest.raises(ValueError, match="rate_hz"):
        resample(one, 0.0)
    with pytest.raises(ValueError, match="rate_hz"):
        resample(one, float("nan"))
