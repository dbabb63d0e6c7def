"""Temporal alignment of long trials (the windowed, linear-time search): the same answers as the
full grid search, known delays and rates recovered, rates near the search bound, partial
overlaps, and a cost that grows linearly (counted in rows processed, not timed)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

import humrep_lab.verify.align as align
from humrep_lab.verify.align import align_time

GROUPS = [[0, 1, 2], [3, 4, 5]]


def random_motion(duration_s: float, seed: int = 3, rate_hz: float = 200.0):
    """Six smooth, non-periodic channels (smoothed Gaussian noise, 0.15 s kernel) on a fine grid,
    and an evaluator at arbitrary times (linear interpolation of the fine grid)."""
    rng = np.random.default_rng(seed)
    t = np.arange(-2.0 * duration_s, 3.0 * duration_s, 1.0 / rate_hz)
    x = gaussian_filter1d(rng.normal(size=(len(t), 6)), 0.15 * rate_hz, axis=0)
    x /= x.std(0)

    def at(times):
        return np.stack([np.interp(times, t, x[:, c]) for c in range(6)], axis=1)
    return at


@pytest.mark.parametrize("offset, rate", [(-0.4, 0.93), (1.7, 1.085)])
def test_long_trial_delay_and_rate_recovered(offset, rate):
    f = random_motion(45.0)
    t_d = np.arange(0.0, 45.0, 0.01)
    t_a = np.arange(-1.0, 45.0 * rate + offset + 1.0, 0.008)
    r = align_time(t_d, f(t_d), t_a, f((t_a - offset) / rate), groups=GROUPS)
    # the linear interpolation of the signal model limits the precision (0.5 ms grid of a
    # 0.15 s kernel): far below a sample of either record
    assert abs(r.offset_s - offset) < 2e-4
    assert abs(r.rate - rate) < 2e-6
    assert r.correlation > 0.9999


def test_windowed_search_agrees_with_the_full_grid_search(monkeypatch, rng):
    f = random_motion(25.0, seed=11)
    offset, rate = 0.213, 0.987
    t_d = np.arange(0.0, 25.0, 0.005)
    t_a = np.arange(0.0, 26.0, 0.008)
    a = f((t_a - offset) / rate) + rng.normal(0.0, 0.02, (len(t_a), 6))
    windowed = align_time(t_d, f(t_d), t_a, a, groups=GROUPS)
    monkeypatch.setattr(align, "COARSE_SPAN_S", 1e9)      # the full O(N^2) grid search
    full = align_time(t_d, f(t_d), t_a, a, groups=GROUPS)
    # both end in the same fine optimisation: the same optimum within its tolerance
    assert windowed.offset_s == pytest.approx(full.offset_s, abs=1e-5)
    assert windowed.rate == pytest.approx(full.rate, abs=1e-7)
    assert abs(windowed.offset_s - offset) < 1e-3 and abs(windowed.rate - rate) < 1e-5


def test_partial_overlap_of_a_long_trial():
    f = random_motion(50.0, seed=5)
    offset, rate = -12.0, 1.02           # the achieved record starts 12 s into the desired trial
    t_d = np.arange(0.0, 50.0, 0.01)
    t_a = np.arange(0.0, 40.0, 0.01)
    r = align_time(t_d, f(t_d), t_a, f((t_a - offset) / rate), groups=GROUPS)
    assert abs(r.offset_s - offset) < 1e-3 and abs(r.rate - rate) < 1e-5


def test_cost_is_linear_in_the_trial_length(monkeypatch):
    """Counted, not timed: rows resampled and correlated by the coarse search and the window
    growth, per second of trial, for 30, 90 and 270 s (a quadratic search triples per step)."""
    counted = []
    xcorr, interp = align._Record.xcorr, align.interp_rows

    def counting_xcorr(self, d, min_count):
        counted.append(len(d) + self.na)
        return xcorr(self, d, min_count)

    def counting_interp(t, x, t_new):
        counted.append(len(t_new))
        return interp(t, x, t_new)

    monkeypatch.setattr(align._Record, "xcorr", counting_xcorr)
    monkeypatch.setattr(align, "interp_rows", counting_interp)
    per_second = []
    for duration in (30.0, 90.0, 270.0):
        f = random_motion(duration, seed=2, rate_hz=50.0)
        t_d = np.arange(0.0, duration, 0.02)
        t_a = np.arange(0.0, duration * 1.01 + 0.5, 0.02)
        counted.clear()
        r = align_time(t_d, f(t_d), t_a, f(t_a / 1.01), groups=GROUPS)
        assert abs(r.rate - 1.01) < 1e-5
        per_second.append(sum(counted) / duration)
    assert per_second[1] < 1.2 * per_second[0] and per_second[2] < 1.2 * per_second[1]
