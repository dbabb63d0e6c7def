"""Temporal (offset, rate) and spatial (yaw + translation) alignment: known answers."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.geometry import exp_so3, make_pose, rot_z
from humrep_lab.motion.smoothing import smooth_butterworth
from humrep_lab.motion.trajectory import Trajectory
from humrep_lab.verify.align import align_time, fit_yaw_translation
from humrep_lab.verify.signals import VerificationError


def signal(t: np.ndarray) -> np.ndarray:
    """Six smooth, non-periodic-looking channels (m-ish and rad-ish)."""
    return np.stack([0.2 * np.sin(2 * np.pi * 1.1 * t) + 0.05 * np.sin(2 * np.pi * 2.7 * t + 1),
                     0.1 * np.cos(2 * np.pi * 0.7 * t), 0.03 * t + 0.02 * np.sin(6.2 * np.pi * t),
                     np.sin(2 * np.pi * 0.9 * t + 0.3), 0.5 * np.cos(2 * np.pi * 1.6 * t),
                     0.2 * np.sin(2 * np.pi * 0.4 * t) ** 2], axis=1)


GROUPS = [[0, 1, 2], [3, 4, 5]]
T_D = np.arange(0.0, 4.0, 0.005)      # desired: 200 Hz, 4 s


def test_identical_signals_give_zero_offset_and_unit_rate():
    r = align_time(T_D, signal(T_D), T_D, signal(T_D), groups=GROUPS)
    assert abs(r.offset_s) < 1e-6
    assert abs(r.rate - 1.0) < 1e-7
    assert r.correlation == pytest.approx(1.0, abs=1e-12)


def test_known_delay_and_rate_error_are_recovered():
    offset, rate = 0.037, 1.015
    t_a = np.arange(-0.5, 5.0, 0.008)                  # achieved: 125 Hz, longer record
    a = signal((t_a - offset) / rate)                  # tau = offset + rate t
    r = align_time(T_D, signal(T_D), t_a, a, groups=GROUPS)
    assert abs(r.offset_s - offset) < 1e-3
    assert abs(r.rate - rate) < 5e-4
    # in fact far better on clean signals
    assert abs(r.offset_s - offset) < 1e-5 and abs(r.rate - rate) < 1e-6
    assert r.achieved_time(1.0) == pytest.approx(offset + rate, abs=1e-5)


def test_delay_with_noise_and_partial_overlap(rng):
    offset, rate = -0.12, 0.97
    t_a = np.arange(0.0, 3.6, 0.008)                   # covers only part of the desired
    a = signal((t_a - offset) / rate) + rng.normal(0, 1e-3, (len(t_a), 6))
    r = align_time(T_D, signal(T_D), t_a, a, groups=GROUPS)
    assert abs(r.offset_s - offset) < 1e-3
    assert abs(r.rate - rate) < 5e-4


def test_fixed_rate_searches_the_offset_only():
    t_a = np.arange(0.0, 4.5, 0.008)
    r = align_time(T_D, signal(T_D), t_a, signal(t_a - 0.0213), groups=GROUPS,
                   estimate_rate=False)
    assert r.rate == 1.0
    assert abs(r.offset_s - 0.0213) < 1e-5


def test_no_overlap_or_constant_signal_is_an_error():
    with pytest.raises(VerificationError, match="do not vary"):
        align_time(T_D, np.ones((len(T_D), 2)), T_D, signal(T_D)[:, :2])
    with pytest.raises(VerificationError, match="at least 3 frames"):
        align_time(T_D[:2], signal(T_D[:2]), T_D, signal(T_D))
    with pytest.raises(VerificationError, match="overlaps less than"):
        align_time(T_D, signal(T_D), T_D[:20], signal(T_D[:20]), min_overlap=0.9)


def _random_poses(rng, n: int) -> np.ndarray:
    return make_pose(exp_so3(rng.normal(0, 1.0, (n, 3))), rng.normal(0, 0.3, (n, 3)))


def test_yaw_translation_fit_recovers_a_known_transform(rng):
    T_d = _random_poses(rng, 50)
    G = make_pose(rot_z(-2.3), [0.4, -1.1, 0.25])
    T_a = np.linalg.inv(G) @ T_d                       # achieved frame: G @ T_a = T_d
    fa = fit_yaw_translation(T_d, T_a)
    assert fa.yaw_rad == pytest.approx(-2.3, abs=1e-12)
    np.testing.assert_allclose(fa.translation_m, [0.4, -1.1, 0.25], atol=1e-12)
    np.testing.assert_allclose(fa.T, G, atol=1e-12)
    assert fa.rms_position_m < 1e-12 and fa.rms_rotation_rad < 1e-6


def test_yaw_fit_with_noise_is_close(rng):
    T_d = _random_poses(rng, 400)
    G = make_pose(rot_z(0.6), [1.0, 2.0, -0.5])
    noise = make_pose(exp_so3(rng.normal(0, 1e-3, (400, 3))), rng.normal(0, 1e-4, (400, 3)))
    fa = fit_yaw_translation(T_d, np.linalg.inv(G) @ T_d @ noise)
    assert abs(fa.yaw_rad - 0.6) < 2e-4
    np.testing.assert_allclose(fa.translation_m, [1.0, 2.0, -0.5], atol=2e-4)


def test_yaw_fit_single_pose_uses_the_orientation():
    T_d = make_pose(exp_so3([0.3, -0.2, 1.0]), [0.1, 0.2, 0.3])
    G = make_pose(rot_z(1.0), [0.0, 0.0, 0.0])
    fa = fit_yaw_translation(T_d[None], (np.linalg.inv(G) @ T_d)[None])
    assert fa.yaw_rad == pytest.approx(1.0, abs=1e-12)


def test_butterworth_does_not_shift_the_signal():
    t = np.arange(0.0, 4.0, 0.008)
    p = np.stack([0.2 * np.sin(2 * np.pi * 1.3 * t), 0.1 * np.cos(2 * np.pi * 0.8 * t),
                  0.05 * np.sin(2 * np.pi * 2.1 * t)], axis=1)
    w = np.stack([0.8 * np.sin(2 * np.pi * 0.9 * t), 0.3 * np.sin(2 * np.pi * 1.7 * t),
                  0.2 * np.cos(2 * np.pi * 0.6 * t)], axis=1)
    raw = Trajectory(times=t, T_lab_humerus=make_pose(exp_so3(w), p))
    filt = smooth_butterworth(raw, 8.0, 4)
    # zero phase: the filtered poses coincide with the raw ones (pass band) and xcorr lag is 0
    np.testing.assert_allclose(filt.T_lab_humerus[50:-50], raw.T_lab_humerus[50:-50],
                               atol=2e-4)
    sig = lambda T: np.concatenate([T[:, :3, 3], T[:, 2, :3]], axis=1)  # noqa: E731
    r = align_time(t, sig(raw.T_lab_humerus), t, sig(filt.T_lab_humerus),
                   groups=[[0, 1, 2], [3, 4, 5]])
    assert abs(r.offset_s) < 1e-4 and abs(r.rate - 1) < 1e-4     # << one 8 ms sample
