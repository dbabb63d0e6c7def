"""Verification that cannot flatter: a slow replay fails on its tempo, a clock drift inside
the physical bound is fitted, a known frame is not fitted (its residual is reported)."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.geometry import interpolate_poses, make_pose, rot_z
from humrep_lab.motion.trajectory import Trajectory
from humrep_lab.verify.verification import TEMPO_GOAL_PERCENT, VerifySettings, summary, verify
from tests.verify.test_metrics import _desired


def _replay(d: Trajectory, rate: float, delay: float = 0.03, G=None) -> Trajectory:
    """The desired motion replayed ``rate`` times slower (achieved clock), ``delay`` s late,
    sampled at 125 Hz; optionally seen in another frame ``G`` (lab in that frame)."""
    span = d.times[-1] * rate + delay + 0.2
    ta = np.arange(0.0, span, 0.008)
    t_d = np.clip((ta - delay) / rate, d.times[0], d.times[-1])
    T = interpolate_poses(d.times, d.T_lab_humerus, t_d)
    if G is not None:
        T = G @ T
    return Trajectory(times=ta, T_lab_humerus=T, source="replay")


NO_FILTER = dict(cutoff_hz=None, frame_fit="none")


def test_an_eight_percent_slow_replay_fails_whatever_its_shape():
    d = _desired()
    r = verify(d, _replay(d, 1.08), settings=VerifySettings(**NO_FILTER))
    assert r.tempo is not None and r.tempo.clock == "offset_only"
    assert r.tempo.error_percent == pytest.approx(8.0, abs=0.05)    # measured, not absorbed
    assert not r.tempo.passed and not r.all_passed
    assert r.alignment.rate == 1.0                                  # compared on its own clock
    assert not r.passed["position"]                                 # and the shape fails too
    doc = summary(r)
    assert doc["tempo"]["pass"] is False and doc["all_pass"] is False
    # the old free rate fit would have passed it: the flattering number, labelled as such
    free = verify(d, _replay(d, 1.08), settings=VerifySettings(estimate_rate=True, **NO_FILTER))
    assert free.passed["position"] and free.tempo.clock == "rate_fit"
    assert not free.all_passed                                      # the tempo still fails


def test_a_clock_drift_inside_the_bound_is_fitted_and_passes():
    d = _desired()
    r = verify(d, _replay(d, 1.0003), settings=VerifySettings(**NO_FILTER))
    assert r.tempo.clock == "drift_fit"
    assert r.alignment.rate == pytest.approx(1.0003, abs=2e-5)
    assert r.all_passed and abs(r.tempo.error_percent) < TEMPO_GOAL_PERCENT


def test_a_slightly_slow_replay_within_the_tempo_goal_is_compared_offset_only():
    d = _desired()
    r = verify(d, _replay(d, 1.005), settings=VerifySettings(**NO_FILTER))
    assert r.tempo.clock == "offset_only" and r.tempo.passed
    assert r.tempo.error_percent == pytest.approx(0.5, abs=0.02)
    assert r.alignment.rate == 1.0


def test_known_frames_are_not_fitted_and_their_residual_is_the_calibration_error():
    d = _desired()
    G = make_pose(rot_z(np.radians(2.0)), [0.004, 0.0, 0.0])       # a 2 deg, 4 mm mistake
    r = verify(d, _replay(d, 1.0, G=G), settings=VerifySettings(**NO_FILTER))
    cal = r.calibration_error
    assert cal is not None and cal["yaw_deg"] == pytest.approx(-2.0, abs=0.01)
    assert r.alignment.yaw_deg == 0.0                               # nothing absorbed
    fitted = verify(d, _replay(d, 1.0, G=G), settings=VerifySettings(cutoff_hz=None))
    assert fitted.calibration_error is None
    assert fitted.alignment.yaw_deg == pytest.approx(-2.0, abs=0.01)
    assert (fitted.nmae_percent["position"]["magnitude_of_difference"]
            < r.nmae_percent["position"]["magnitude_of_difference"])
