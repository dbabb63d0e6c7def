"""Sphere, plane, circle and robot-world/hand-eye fits: known answers, noiseless recovery, noise
behaviour against the reported uncertainty, outliers, empty and degenerate input."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.geometry import exp_so3, inv, make_pose, rot_z
from humrep_lab.geometry.fits import (
    DegenerateFitError,
    fit_circle,
    fit_plane,
    fit_robot_world_hand_eye,
    fit_sphere,
    rotation_spread,
)

EPS = np.finfo(float).eps


def cap_points(rng, n, centre, radius, half_angle_deg=90.0):
    """Points on a spherical cap about +z (uniform in area)."""
    cmin = np.cos(np.radians(half_angle_deg))
    z = rng.uniform(cmin, 1.0, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    s = np.sqrt(1 - z * z)
    return np.asarray(centre) + radius * np.column_stack([s * np.cos(phi), s * np.sin(phi), z])


# --- sphere ------------------------------------------------------------------------------------

def test_sphere_noiseless_exact(rng):
    c, r = np.array([0.3, -0.2, 1.1]), 0.024
    P = cap_points(rng, 50, c, r, 60)
    fit = fit_sphere(P)
    tol = 100 * EPS * fit.condition * (np.abs(c).max() + r)
    assert np.abs(fit.centre - c).max() < tol
    assert abs(fit.radius - r) < tol
    assert fit.rms < tol and fit.inliers.all() and fit.n_points == 50


def test_sphere_noise_matches_reported_uncertainty(rng):
    c, r, sigma = np.array([0.0, 0.0, 0.0]), 0.025, 1e-4
    errs, stds = [], []
    for _ in range(40):
        P = cap_points(rng, 100, c, r, 70) + sigma * rng.standard_normal((100, 3))
        fit = fit_sphere(P, reject_k=None)
        errs.append(fit.centre - c)
        stds.append(fit.centre_std)
        assert fit.rms == pytest.approx(sigma, rel=0.3)   # radial residual ~ the noise
    errs, stds = np.array(errs), np.array(stds)
    ratio = np.sqrt(np.mean(errs**2, axis=0)) / stds.mean(axis=0)
    # 40 repeats: the empirical RMS is within ~±25 % of the true sigma (chi distribution)
    assert np.all((ratio > 0.6) & (ratio < 1.5)), ratio


def test_sphere_geometric_removes_small_cap_bias(rng):
    c, r = np.zeros(3), 0.15
    P = cap_points(rng, 400, c, r, 15) + 1e-4 * rng.standard_normal((400, 3))
    fit = fit_sphere(P, reject_k=None)
    assert abs(fit.radius - r) < abs(fit.algebraic_radius - r)
    assert fit.condition > fit_sphere(cap_points(rng, 400, c, r, 90)).condition


def test_sphere_rejects_outliers(rng):
    c, r = np.array([0.1, 0.2, 0.3]), 0.025
    P = cap_points(rng, 100, c, r, 80) + 5e-5 * rng.standard_normal((100, 3))
    P[[3, 40, 77]] += [[0.004, 0, 0], [0, -0.006, 0], [0, 0, 0.01]]
    P[10] = np.nan
    fit = fit_sphere(P)
    assert not fit.inliers[[3, 40, 77, 10]].any()
    assert fit.inliers.sum() >= 94
    assert np.linalg.norm(fit.centre - c) < 5 * np.linalg.norm(fit.centre_std) + 1e-6
    naive = fit_sphere(P, reject_k=None)
    assert np.linalg.norm(naive.centre - c) > np.linalg.norm(fit.centre - c)


@pytest.mark.parametrize("n", [0, 1, 3])
def test_sphere_too_few_points(n):
    with pytest.raises(DegenerateFitError, match="at least 4"):
        fit_sphere(np.zeros((n, 3)))


def test_sphere_coplanar_and_bad_shape(rng):
    P = np.column_stack([rng.normal(size=(20, 2)), np.zeros(20)])
    with pytest.raises(DegenerateFitError, match="one plane"):
        fit_sphere(P)
    with pytest.raises(ValueError, match=r"expected \(N, 3\)"):
        fit_sphere(np.zeros((5, 2)))


# --- plane -------------------------------------------------------------------------------------

def test_plane_known_answer_and_noise(rng):
    R = exp_so3([0.3, -0.5, 0.2])
    uv = rng.uniform(-0.2, 0.2, (200, 2))
    P = (np.column_stack([uv, np.zeros(200)]) @ R.T) + [1.0, 2.0, 3.0]
    fit = fit_plane(P)
    assert abs(abs(fit.normal @ R[:, 2]) - 1) < 1e-14
    assert fit.rms < 1e-14 and fit.condition >= 1.0
    noisy = fit_plane(P + 1e-4 * rng.standard_normal(P.shape))
    assert fit.n_points == 200
    tilt = np.arccos(min(1.0, abs(noisy.normal @ R[:, 2])))
    assert tilt < 5 * np.linalg.norm(noisy.normal_std)
    assert noisy.rms == pytest.approx(1e-4, rel=0.2)


def test_plane_degenerate():
    with pytest.raises(DegenerateFitError, match="at least 3"):
        fit_plane(np.zeros((0, 3)))
    with pytest.raises(DegenerateFitError, match="one line"):
        fit_plane(np.outer(np.linspace(0, 1, 10), [1.0, 2.0, 3.0]))


# --- circle ------------------------------------------------------------------------------------

def test_circle_known_answer_and_axis_sign(rng):
    R = exp_so3([0.4, 0.1, -0.7])
    c = np.array([0.5, -0.1, 0.9])
    th = np.linspace(0.0, np.radians(120.0), 60)
    local = 0.8 * np.column_stack([np.cos(th), np.sin(th), np.zeros_like(th)])
    P = local @ R.T + c
    fit = fit_circle(P)
    assert np.abs(fit.centre - c).max() < 1e-12
    assert fit.radius == pytest.approx(0.8, abs=1e-12)
    assert np.abs(fit.normal - R[:, 2]).max() < 1e-12      # positive rotation about +axis
    assert fit.arc_deg == pytest.approx(120.0, abs=1e-9)
    rev = fit_circle(P[::-1])
    assert np.abs(rev.normal + R[:, 2]).max() < 1e-12


def test_circle_noise_and_wobble(rng):
    th = np.linspace(0.0, np.pi / 2, 100)
    P = np.column_stack([np.cos(th), np.sin(th), np.zeros_like(th)])
    fit = fit_circle(P + 1e-4 * rng.standard_normal(P.shape))
    assert np.linalg.norm(fit.centre) < 5 * np.linalg.norm(fit.centre_std)
    assert fit.plane_rms == pytest.approx(1e-4, rel=0.3)
    assert np.degrees(np.arccos(fit.normal[2])) < 0.05   # kinematics.md §4.5: ~0.006 deg


def test_circle_degenerate():
    with pytest.raises(DegenerateFitError):
        fit_circle(np.zeros((2, 3)))
    with pytest.raises(DegenerateFitError, match="one line"):
        fit_circle(np.outer(np.arange(5.0), [0, 0, 1]))


# --- robot-world / hand-eye ----------------------------------------------------------------------

def random_setup(rng, n):
    X = make_pose(exp_so3(rng.normal(size=3)), 0.1 * rng.normal(size=3))
    Z = make_pose(exp_so3(rng.normal(size=3)), rng.normal(size=3))
    A = make_pose(exp_so3(0.6 * rng.normal(size=(n, 3))), 0.3 * rng.normal(size=(n, 3)))
    B = inv(Z) @ A @ X                               # A X = Z B
    return A, B, X, Z


def test_hand_eye_noiseless_exact(rng):
    A, B, X, Z = random_setup(rng, 12)
    fit = fit_robot_world_hand_eye(A, B)
    tol = 1e3 * EPS * fit.condition_rotation * fit.condition_translation
    assert np.abs(fit.X - X).max() < tol and np.abs(fit.Z - Z).max() < tol
    assert fit.rms_rotation < tol and fit.rms_translation < tol and fit.n_poses == 12


def test_hand_eye_noise_small_and_nan_ignored(rng):
    A, B, X, Z = random_setup(rng, 30)
    Bn = B @ make_pose(exp_so3(np.radians(0.02) * rng.normal(size=(30, 3))),
                       1e-4 * rng.normal(size=(30, 3)))
    Bn[4] = np.nan
    fit = fit_robot_world_hand_eye(A, Bn)
    assert fit.n_poses == 29
    assert np.linalg.norm(fit.X[:3, 3] - X[:3, 3]) < 1e-3
    assert np.linalg.norm(fit.Z[:3, 3] - Z[:3, 3]) < 1e-3
    assert fit.rms_translation < 1e-3


def test_hand_eye_one_axis_is_degenerate(rng):
    _, _, X, Z = random_setup(rng, 1)
    A = make_pose(rot_z(np.linspace(0, 2, 10)), np.tile([1.0, 0.0, 0.0], (10, 1)))
    B = inv(Z) @ A @ X
    with pytest.raises(DegenerateFitError, match="one axis"):
        fit_robot_world_hand_eye(A, B)
    largest, ratio, axis = rotation_spread(A[:, :3, :3])
    assert ratio < 1e-12 and abs(abs(axis[2]) - 1) < 1e-12 and largest == pytest.approx(1.0)


def test_hand_eye_too_few_and_bad_shapes(rng):
    A, B, _, _ = random_setup(rng, 2)
    with pytest.raises(DegenerateFitError, match="at least 3"):
        fit_robot_world_hand_eye(A, B)
    with pytest.raises(DegenerateFitError, match="at least 3"):
        fit_robot_world_hand_eye(np.zeros((0, 4, 4)), np.zeros((0, 4, 4)))
    with pytest.raises(ValueError, match="same number"):
        fit_robot_world_hand_eye(A, B[:1])
