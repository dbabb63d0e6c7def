"""Branch following and turn unwrapping on hand-built solution arrays."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.mapping.paths import follow_branches, unwrap_into_limits
from humrep_lab.robot import m20ia

LIMITS = m20ia().limits


def wrap(a):
    """Angles into (-π, π]."""
    return np.pi - np.remainder(np.pi - a, 2.0 * np.pi)


def dual(p):
    """The other wrist solution of the same pose in URDF joints: q4 + π, −q5, q6 + π."""
    d = p.copy()
    d[..., 3] = wrap(p[..., 3] + np.pi)
    d[..., 4] = -p[..., 4]
    d[..., 5] = wrap(p[..., 5] + np.pi)
    return d


def smooth_path(m, centre, amp, freq, phase=0.0):
    t = np.linspace(0.0, 1.0, m)[:, None]
    return wrap(np.asarray(centre) + np.asarray(amp) * np.sin(2 * np.pi * freq * t + phase))


def labelled(paths):
    """(M, 8, 6) solutions as the IK lays them out: per arm a (0-3), slot a holds the wrist
    solution with q5 <= 0 and slot a + 4 the one with q5 > 0, whatever the physical path."""
    m = paths[0].shape[0]
    q8 = np.empty((m, 8, 6))
    for a, p in enumerate(paths):
        d = dual(p)
        neg = (p[:, 4] <= 0)[:, None]
        q8[:, a] = np.where(neg, p, d)
        q8[:, a + 4] = np.where(neg, d, p)
    return q8


@pytest.fixture
def four_arms(rng):
    """Four physical paths; arm 0's q5 crosses 0 twice (two label swaps), arm 2 once."""
    arms = []
    for a in range(4):
        centre = rng.uniform(-1.0, 1.0, 6)
        amp = np.full(6, 0.3)
        if a == 0:
            centre[4], amp[4] = 0.05, 0.4          # crosses q5 = 0 twice
        elif a == 2:
            centre[4], amp[4] = 0.0, 0.5           # crosses once (half a period)
        else:
            centre[4], amp[4] = 1.0, 0.2           # never crosses
        # J4/J6 also cross ±π on arm 0
        if a == 0:
            centre[3], centre[5] = 3.0, -3.0
        arms.append(smooth_path(60, centre, amp, 1.0 if a != 2 else 0.5, phase=0.3))
    return arms


def test_hand_built_swaps_are_followed(four_arms):
    q8 = labelled(four_arms)
    # the labels really swap (the raw slots are not continuous) on arms 0 and 2
    raw_step = np.abs(wrap(np.diff(q8, axis=0))).max(axis=(0, 2))
    assert raw_step[0] > 3.0 and raw_step[2] > 3.0 and raw_step[1] < 0.2
    out = follow_branches(q8)
    assert out.shape == q8.shape
    for a, p in enumerate(four_arms):
        start_neg = p[0, 4] <= 0
        first, second = (a, a + 4) if start_neg else (a + 4, a)
        np.testing.assert_array_equal(out[:, first], p)
        np.testing.assert_array_equal(out[:, second], dual(p))
        # every output path is continuous modulo 2π
        assert np.abs(wrap(np.diff(out[:, a], axis=0))).max() < 0.2
        assert np.abs(wrap(np.diff(out[:, a + 4], axis=0))).max() < 0.2


def test_batch_dims_and_subsets_match(four_arms, rng):
    q8 = labelled(four_arms)
    other = labelled([p[::-1].copy() for p in four_arms])
    batch = follow_branches(np.stack([q8, other]))
    np.testing.assert_array_equal(batch[0], follow_branches(q8))
    np.testing.assert_array_equal(batch[1], follow_branches(other))
    # a (shoulder, elbow) pair alone, as evaluate(branch=...) uses it
    full = follow_branches(q8)
    for a in range(4):
        np.testing.assert_array_equal(follow_branches(q8[:, [a, a + 4]]), full[:, [a, a + 4]])


def test_nan_frames_do_not_swap_or_spread(four_arms):
    q8 = labelled(four_arms)
    q8[20, 1] = np.nan
    q8[20, 5] = np.nan                        # arm 1 unreachable at frame 20
    out = follow_branches(q8)
    assert np.isnan(out[20, [1, 5]]).all()
    keep = np.r_[0:20, 21:60]
    np.testing.assert_array_equal(out[keep][:, [1, 5]], q8[keep][:, [1, 5]])  # no swap
    np.testing.assert_array_equal(out[:, [0, 2, 3, 4, 6, 7]],
                                  follow_branches(labelled(four_arms))[:, [0, 2, 3, 4, 6, 7]])


def paths_from_fanuc(j_deg):
    """URDF (M, 1, 6) from FANUC degrees (M, 6), J3 wrapped like the IK: θ2 + wrap(J3)."""
    j = np.radians(np.asarray(j_deg, dtype=float))
    q = wrap(j)
    q[:, 2] = q[:, 1] + wrap(j[:, 2])
    return q[:, None, :]


def ramp(m, a, b):
    return np.linspace(a, b, m)


def test_unwrap_shifts_whole_turns_into_limits():
    m = 40
    j = np.zeros((m, 6))
    j[:, 0] = ramp(m, -20, 30)
    j[:, 1] = -80.0                       # J2 far from 0: the J3 conventions differ a lot
    j[:, 2] = ramp(m, 200, 260)           # FANUC J3: fits at turn 0 (13° margin), better −1
    j[:, 3] = ramp(m, 150, 190)           # J4 crosses 180: turn 0 (10° margin), not −1
    j[:, 4] = ramp(m, -30, 30)
    j[:, 5] = ramp(m, 170, 300)           # J6 beyond 270 at turn 0: must move a turn down
    out = unwrap_into_limits(paths_from_fanuc(j), LIMITS)[:, 0]
    got = np.degrees(out)
    got[:, 2] -= got[:, 1]                # back to FANUC J3
    want = j.copy()
    want[:, 2] -= 360.0                   # −160…−100: 25° from −185 beats 13° from 273.12
    want[:, 5] -= 360.0                   # −190…−60
    np.testing.assert_allclose(got, want, atol=1e-9)


def test_unwrap_keeps_an_in_limit_path_and_treats_paths_independently():
    m = 30
    a = np.zeros((m, 6))
    a[:, 3] = ramp(m, 150, 190)
    a[:, 5] = ramp(m, -175, -185)         # crosses −180 downwards, fine at turn 0
    b = np.zeros((m, 6))
    b[:, 5] = ramp(m, 170, 300)
    paths = np.concatenate([paths_from_fanuc(a), paths_from_fanuc(b)], axis=1)  # (M, 2, 6)
    out = np.degrees(unwrap_into_limits(paths, LIMITS))
    np.testing.assert_allclose(out[:, 0, 3], a[:, 3], atol=1e-9)
    np.testing.assert_allclose(out[:, 0, 5], a[:, 5], atol=1e-9)
    np.testing.assert_allclose(out[:, 1, 5], b[:, 5] - 360.0, atol=1e-9)
    # batch dimension in front: same answer
    batched = unwrap_into_limits(np.stack([paths, paths]), LIMITS)
    np.testing.assert_allclose(np.degrees(batched[1]), out, atol=1e-9)
    # the input is not modified
    assert np.degrees(paths[-1, 1, 5]) == pytest.approx(-60.0)


def test_unwrap_with_unreachable_frames_does_not_raise():
    m = 10
    j = np.zeros((m, 6))
    j[:, 5] = ramp(m, 100, 120)
    paths = np.concatenate([paths_from_fanuc(j), paths_from_fanuc(j)], axis=1)
    paths[4, 1] = np.nan
    out = unwrap_into_limits(paths, LIMITS)
    np.testing.assert_allclose(np.degrees(out[:, 0, 5]), j[:, 5], atol=1e-9)
    assert np.isnan(out[4, 1]).all()
    # the frames before the gap keep their turn (no shift is "best" for a path with a gap)
    want = paths_from_fanuc(j)[:4, 0]
    np.testing.assert_allclose(out[:4, 1], want, atol=1e-12)
