"""Pivot calibration: closed-form known answers, noise, degenerate swivels, an independent
nonlinear reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from humrep_lab.geometry.pivot import PivotError, pivot_calibration

TIP = np.array([0.010, -0.140, -0.020])        # probe frame, m
PIVOT = np.array([0.05, -0.10, -2.30])         # tracker frame, m


def swivel(rng, n, span_deg=25.0, axes=(1, 1, 0.3)):
    rv = rng.uniform(-1, 1, (n, 3)) * np.radians(span_deg) * np.asarray(axes)
    R = Rotation.from_rotvec(rv).as_matrix()
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = PIVOT - R @ TIP
    return T


def test_exact_poses_give_the_exact_answer(rng):
    T = swivel(rng, 50)
    r = pivot_calibration(T)
    # lstsq error bound: ~ n·eps·condition·|x|
    bound = 3 * 50 * np.finfo(float).eps * r.condition * 2.5
    np.testing.assert_allclose(r.tip_probe_m, TIP, atol=bound)
    np.testing.assert_allclose(r.pivot_m, PIVOT, atol=bound)
    assert r.rms_m < bound and r.passed and r.reason == ""
    assert r.n_poses == 50 and 15 < r.rotation_span_deg < 45


def test_nan_poses_are_left_out(rng):
    T = swivel(rng, 20)
    T[3] = np.nan
    r = pivot_calibration(T)
    assert r.n_poses == 19 and r.passed


def test_noise_gives_the_expected_residual(rng):
    n, sigma = 2000, 0.1e-3 / math.sqrt(3)        # 0.1 mm 3D RMS on the probe position
    T = swivel(rng, n)
    T[:, :3, 3] += rng.normal(0, sigma, (n, 3))
    r = pivot_calibration(T)
    # E|r|² = σ²(3n − 6)/n for 6 unknowns fitted to 3n equations
    expected = sigma * math.sqrt((3 * n - 6) / n)
    assert r.rms_m == pytest.approx(expected, rel=5 / math.sqrt(6 * n))
    assert r.passed
    # the tip is found far better than one pose's noise: σ·sqrt(cond²/n) scale
    assert np.linalg.norm(r.tip_probe_m - TIP) < 10 * sigma * r.condition / math.sqrt(n)


def test_agrees_with_a_nonlinear_reference(rng):
    n, sigma = 200, 0.3e-3
    T = swivel(rng, n)
    T[:, :3, 3] += rng.normal(0, sigma, (n, 3))
    r = pivot_calibration(T)

    def spread(tip):  # tip positions' deviation from their mean (a different formulation)
        P = T[:, :3, :3] @ tip + T[:, :3, 3]
        return (P - P.mean(0)).ravel()

    ref = least_squares(spread, np.zeros(3), xtol=1e-15, ftol=1e-15, gtol=1e-15).x
    np.testing.assert_allclose(r.tip_probe_m, ref, atol=1e-9)


def test_too_little_rotation_fails_with_reasons(rng):
    T = swivel(rng, 100, span_deg=5.0)
    r = pivot_calibration(T)
    assert not r.passed and "swivel the probe more" in r.reason


def test_one_axis_only_is_ill_conditioned(rng):
    T = swivel(rng, 100, span_deg=30.0, axes=(1, 0, 0))
    r = pivot_calibration(T)
    assert not r.passed and "two axes" in r.reason and r.condition > 1e4


def test_a_noisy_probe_fails_the_threshold(rng):
    T = swivel(rng, 100)
    T[:, :3, 3] += rng.normal(0, 1e-3, (100, 3))
    r = pivot_calibration(T, threshold_m=0.5e-3)
    assert not r.passed and "RMS residual" in r.reason


def test_too_few_poses():
    with pytest.raises(PivotError, match="2 usable poses"):
        pivot_calibration(np.tile(np.eye(4), (2, 1, 1)))
