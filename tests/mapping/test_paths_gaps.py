"""Unreachable frames inside a path: the reachable rest keeps its joints and turns."""

from __future__ import annotations

import numpy as np

from humrep_lab.mapping.evaluate import FlangeMotion
from humrep_lab.mapping.paths import unwrap_into_limits
from humrep_lab.robot import m20ia

LIMITS = m20ia().limits


def test_a_gap_does_not_void_the_rest_of_the_path():
    m = 50
    t = np.linspace(0.0, 1.0, m)
    q = np.zeros((m, 1, 6))
    q[:, 0, 5] = np.pi - 0.2 + 0.4 * t          # J6 crosses +180° (wrapped below)
    wrapped = (q + np.pi) % (2 * np.pi) - np.pi
    wrapped[20:23] = np.nan                      # three unreachable frames
    out = unwrap_into_limits(wrapped, LIMITS)
    assert np.isnan(out[20:23]).all()
    ok = ~np.isnan(out[:, 0, 0])
    assert ok.sum() == m - 3
    # continuous again: the true path up to one whole turn (chosen for the largest margin)
    shift = out[ok, 0, 5] - q[ok, 0, 5]
    np.testing.assert_allclose(shift, shift[0], atol=1e-12)
    assert abs(shift[0] / (2 * np.pi) - round(shift[0] / (2 * np.pi))) < 1e-12
    # a path with a leading gap is handled the same way
    lead = wrapped.copy()
    lead[:5] = np.nan
    out2 = unwrap_into_limits(lead, LIMITS)
    keep = ~np.isnan(out2[:, 0, 0])
    shift2 = out2[keep, 0, 5] - q[keep, 0, 5]
    np.testing.assert_allclose(shift2, shift2[0], atol=1e-12)


def test_centroid_ignores_missing_frames():
    T = np.broadcast_to(np.eye(4), (4, 4, 4)).copy()
    T[:, 0, 3] = [0.0, 1.0, np.nan, 2.0]
    fm = FlangeMotion.from_humerus(np.arange(4.0), T, np.eye(4))
    np.testing.assert_allclose(fm.centroid, [1.0, 0.0, 0.0])
