"""Smoothing: closed-form cases for the Gaussian (Matlab smoothdata) and Butterworth filters."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import exp_so3, log_so3, make_pose
from humrep_lab.motion.smoothing import (
    butterworth_filter,
    butterworth_poses,
    continuous_rotvecs,
    gaussian_filter,
    gaussian_kernel,
    smooth_butterworth,
    smooth_gaussian,
)
from humrep_lab.motion.trajectory import Trajectory
from tests.tolerances import CLOSED_FORM

FS = 200.0


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    return make_pose(exp_so3(rng.uniform(-2, 2, 3)), rng.uniform(-1, 1, 3))


def _linear(rng: np.random.Generator, n: int = 120, rate: float = 1.5
            ) -> tuple[Trajectory, np.ndarray, np.ndarray]:
    """Constant linear and angular velocity in the first frame's axes (relative motion linear
    in t); the rotation reaches ``rate * t_end`` rad, beyond pi for the defaults."""
    t = np.arange(n) / FS
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    v = rng.uniform(-0.5, 0.5, 3)
    D = make_pose(exp_so3((rate * t)[:, None] * axis * 4.0), t[:, None] * v)
    T0 = _random_pose(rng)
    return Trajectory(times=t, T_lab_humerus=T0 @ D), T0, D


# -- kernel ---------------------------------------------------------------------------------
@pytest.mark.parametrize("w", [1, 3, 5, 15, 16, 31])
def test_gaussian_kernel_sums_to_one_and_sigma_is_w_over_5(w: int) -> None:
    g = gaussian_kernel(w)
    assert g.shape == (w,)
    assert g.sum() == pytest.approx(1.0, abs=1e-14)
    c = w // 2                                      # centre sample (offset 0)
    if w >= 3:
        # g[c+1]/g[c] = exp(-1 / (2 sigma^2))  ->  sigma
        sigma = np.sqrt(-1.0 / (2.0 * np.log(g[c + 1] / g[c])))
        assert sigma == pytest.approx(w / 5.0, rel=1e-12)
    if w % 2:
        np.testing.assert_allclose(g, g[::-1], atol=CLOSED_FORM)  # symmetric: zero phase
    else:
        assert g[0] == pytest.approx(g[-2] * np.exp(-0.5 * ((c ** 2 - (c - 2) ** 2)
                                                             / (w / 5) ** 2)), rel=1e-12)


def test_gaussian_kernel_rejects_bad_window() -> None:
    for w in (0, -3, 2.5):
        with pytest.raises(InputFormatError, match="gauss_window"):
            gaussian_kernel(w)  # type: ignore[arg-type]


def test_gaussian_filter_shrinks_and_renormalises_at_the_ends() -> None:
    x = np.arange(10.0)
    g = gaussian_kernel(3)
    y = gaussian_filter(x, 3)
    assert y[0] == pytest.approx((g[1] * 0 + g[2] * 1) / (g[1] + g[2]), abs=1e-14)
    np.testing.assert_allclose(y[1:-1], x[1:-1], atol=1e-13)   # linear kept inside


def test_gaussian_filter_constant_and_linear(rng: np.random.Generator) -> None:
    n, w = 200, 15
    c = rng.normal(size=(1, 4))
    np.testing.assert_allclose(gaussian_filter(np.repeat(c, n, 0), w), np.repeat(c, n, 0),
                               atol=1e-13)                  # everywhere, ends included
    lin = np.arange(n)[:, None] * rng.normal(size=(1, 3)) + rng.normal(size=(1, 3))
    y = gaussian_filter(lin, w)
    np.testing.assert_allclose(y[w // 2:-(w // 2)], lin[w // 2:-(w // 2)], atol=1e-11)
    assert np.abs(y[0] - lin[0]).max() > 1e-3               # shrinking end window biases


# -- Butterworth -----------------------------------------------------------------------------
def _amplitude(x: np.ndarray, f: float, t: np.ndarray) -> float:
    A = np.stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)], axis=1)
    coef, *_ = np.linalg.lstsq(A, x, rcond=None)
    return float(np.hypot(*coef))


@pytest.mark.parametrize("order", [2, 4])
@pytest.mark.parametrize("f", [0.5, 1.0, 12.0, 20.0, 40.0])
def test_butterworth_gain_is_the_analytic_squared_response(order: int, f: float) -> None:
    fc = 6.0
    t = np.arange(4000) / FS
    x = np.sin(2 * np.pi * f * t)
    y = butterworth_filter(x, FS, fc, order)
    mid = slice(1000, 3000)                                 # away from the end transients
    gain = _amplitude(y[mid], f, t[mid])
    # digital Butterworth (bilinear transform): |H|^2 = 1 / (1 + (tan(pi f/fs)/tan(pi fc/fs))^2n)
    ratio = np.tan(np.pi * f / FS) / np.tan(np.pi * fc / FS)
    expected = 1.0 / (1.0 + ratio ** (2 * order))           # filtfilt squares |H|
    assert gain == pytest.approx(expected, rel=1e-3, abs=1e-9)
    if f <= 1.0:
        assert gain == pytest.approx(1.0, abs=2e-3)
    if f >= 20.0:
        assert gain < 0.01


def test_butterworth_half_gain_at_cutoff() -> None:
    t = np.arange(4000) / FS
    y = butterworth_filter(np.sin(2 * np.pi * 6.0 * t), FS, 6.0, 4)
    assert _amplitude(y[1000:3000], 6.0, t[1000:3000]) == pytest.approx(0.5, abs=1e-3)


def test_butterworth_rejects_bad_settings() -> None:
    x = np.zeros(100)
    with pytest.raises(InputFormatError, match="Nyquist"):
        butterworth_filter(x, FS, 100.0)
    with pytest.raises(InputFormatError, match="too few"):
        butterworth_filter(np.zeros(15), FS, 6.0, 4)


@pytest.mark.parametrize("kind", ["gauss", "butter"])
def test_zero_phase_no_lag_of_a_peak(kind: str) -> None:
    t = np.arange(600) / FS
    x = np.exp(-0.5 * ((t - 1.3735) / 0.08) ** 2)
    y = gaussian_filter(x, 15) if kind == "gauss" else butterworth_filter(x, FS, 6.0, 4)
    assert int(np.argmax(y)) == int(np.argmax(x))
    # the centroid, finer than a sample, does not move either
    assert (t * y).sum() / y.sum() == pytest.approx((t * x).sum() / x.sum(), abs=1e-6)


# -- rotation vectors ------------------------------------------------------------------------
def test_continuous_rotvecs_unwrap_beyond_pi(rng: np.random.Generator) -> None:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    for angle in (np.linspace(0, 5 * np.pi, 301), 4.0 * np.sin(np.linspace(0, 20, 300))):
        w = angle[:, None] * axis
        got = continuous_rotvecs(exp_so3(w))
        np.testing.assert_allclose(got, w, atol=1e-9)
        assert np.abs(np.linalg.norm(log_so3(exp_so3(w)), axis=1)).max() <= np.pi + 1e-12


# -- trajectories ----------------------------------------------------------------------------
def test_constant_pose_unchanged_everywhere(rng: np.random.Generator) -> None:
    T = _random_pose(rng)
    tr = Trajectory(times=np.arange(50) / FS, T_lab_humerus=np.repeat(T[None], 50, 0))
    for out in (smooth_gaussian(tr), smooth_gaussian(tr, pad_mode="odd"),
                smooth_butterworth(tr, 6.0)):
        assert np.isfinite(out.T_lab_humerus).all()        # zero rotation vector: no NaN
        np.testing.assert_allclose(out.T_lab_humerus, np.broadcast_to(T, (len(out), 4, 4)),
                                   atol=1e-13)


def test_gaussian_hold_mode_length_times_and_linear_interior(rng: np.random.Generator) -> None:
    tr, T0, _ = _linear(rng)
    n = len(tr)
    out = smooth_gaussian(tr)                               # 15 / 10 / 7
    assert len(out) == n + 6
    np.testing.assert_array_equal(out.times[3:-3], tr.times)   # original times exactly
    np.testing.assert_allclose(np.diff(out.times), 1 / FS, rtol=1e-9)
    # linear relative motion (rotation beyond pi, so the unwrapping is exercised) is kept
    # exactly away from the held ends: original frames 7 .. n-8 (window 15 -> 7 samples)
    inner = out.T_lab_humerus[3 + 7:3 + n - 7]
    np.testing.assert_allclose(inner, tr.T_lab_humerus[7:n - 7], atol=1e-12)
    # the ends slow down towards the held poses: the first output step (padded samples 7->8,
    # data from sample 10) is the data step times the kernel weight at offsets >= 3
    g = gaussian_kernel(15)
    step_out = np.linalg.norm(out.T_lab_humerus[1, :3, 3] - out.T_lab_humerus[0, :3, 3])
    step_in = np.linalg.norm(tr.T_lab_humerus[1, :3, 3] - tr.T_lab_humerus[0, :3, 3])
    assert step_out / step_in == pytest.approx(g[7 + 3:].sum(), rel=1e-9)
    np.testing.assert_allclose(out.T_lab_humerus[0], T0, atol=1e-2)


def test_gaussian_odd_mode_keeps_linear_motion_to_the_ends(rng: np.random.Generator) -> None:
    tr, _, _ = _linear(rng)
    out = smooth_gaussian(tr, pad_mode="odd")
    assert len(out) == len(tr)
    np.testing.assert_allclose(out.T_lab_humerus, tr.T_lab_humerus, atol=1e-12)


def test_butterworth_trajectory_keeps_slow_motion_and_kills_noise(rng: np.random.Generator
                                                                  ) -> None:
    n = 1000
    t = np.arange(n) / FS
    p = np.stack([0.2 * np.sin(2 * np.pi * 0.5 * t), 0.1 * t, 0 * t], axis=1)
    w = np.stack([0 * t, 0 * t, 1.2 * np.sin(2 * np.pi * 0.4 * t)], axis=1)
    noise = 1e-3 * rng.normal(size=(n, 3))
    T = make_pose(exp_so3(w + noise), p + noise)
    out = smooth_butterworth(Trajectory(times=t, T_lab_humerus=T), 6.0, 4)
    mid = slice(100, -100)
    rms_p = np.sqrt(np.mean((out.T_lab_humerus[mid, :3, 3] - p[mid]) ** 2))
    rms_w = np.sqrt(np.mean((log_so3(out.T_lab_humerus[mid, :3, :3]) - w[mid]) ** 2))
    # white noise of 1e-3 rms keeps ~sqrt(2 * 6 / 200) of its rms below 6 Hz: about 2.4e-4
    assert rms_p < 3.5e-4 and rms_w < 3.5e-4
    np.testing.assert_array_equal(out.times, t)


def test_a_batch_of_pose_sequences_filters_as_each_one_alone(rng: np.random.Generator) -> None:
    n = 300
    t = np.arange(n) / FS
    seqs = np.stack([make_pose(exp_so3(rng.uniform(-1, 1, 3) * np.sin(2 * np.pi * f * t)[:, None]),
                               0.1 * np.sin(2 * np.pi * f * t)[:, None] * rng.normal(size=3))
                     for f in (0.5, 1.0, 2.0)])
    batch = butterworth_poses(seqs, FS, 6.0, 4)
    for T, got in zip(seqs, batch, strict=True):
        want = smooth_butterworth(Trajectory(times=t, T_lab_humerus=T), 6.0, 4).T_lab_humerus
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    # the first pose is the default reference: given explicitly, the same result
    np.testing.assert_allclose(butterworth_poses(seqs[0], FS, 6.0, 4, reference=seqs[0, 0]),
                               batch[0], rtol=0, atol=1e-12)


def test_the_filter_design_is_not_shared_with_its_callers() -> None:
    from humrep_lab.motion.smoothing import butterworth_sos

    first = butterworth_sos(FS, 6.0, 4)
    want = first.copy()
    first[:] = 0.0                     # a caller spoiling its copy does not spoil the next
    np.testing.assert_array_equal(butterworth_sos(FS, 6.0, 4), want)


def test_nan_frames_are_refused_with_their_indices(rng: np.random.Generator) -> None:
    tr, _, _ = _linear(rng, n=60)
    T = tr.T_lab_humerus.copy()
    T[[5, 6, 40], 0, 3] = np.nan
    bad = tr.replace(T_lab_humerus=T)
    for fn in (smooth_gaussian, lambda x: smooth_butterworth(x, 6.0)):
        with pytest.raises(InputFormatError, match=r"3 of 60 frames are NaN.*5, 6, 40"):
            fn(bad)


def test_orientation_only_thorax_keeps_nan_translation(rng: np.random.Generator) -> None:
    tr, _, _ = _linear(rng, n=60)
    Th = np.repeat(_random_pose(rng)[None], 60, 0)
    Th[:, :3, 3] = np.nan
    out = smooth_gaussian(tr.replace(T_lab_thorax=Th))
    assert out.T_lab_thorax is not None
    assert np.isnan(out.T_lab_thorax[:, :3, 3]).all()
    np.testing.assert_allclose(out.T_lab_thorax[:, :3, :3],
                               np.broadcast_to(Th[0, :3, :3], (len(out), 3, 3)), atol=1e-13)


def test_non_uniform_sampling_is_refused(rng: np.random.Generator) -> None:
    tr, _, _ = _linear(rng, n=60)
    t = tr.times.copy()
    t[30:] += 0.002
    with pytest.raises(InputFormatError, match="uniform sampling"):
        smooth_gaussian(tr.replace(times=t))
