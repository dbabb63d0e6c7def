"""Removing the forward progression: accelerations and orientations unchanged, motion in place."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import make_pose, rot_x
from humrep_lab.motion import Trajectory
from humrep_lab.motion.kinematics import kinematics
from humrep_lab.motion.progression import progression_velocity, remove_progression


def running(v=(3.6, 0.4, 0.0), n=240, rate=120.0):
    t = np.arange(n) / rate
    swing = 0.15 * np.sin(2 * np.pi * 1.4 * t)
    p = np.c_[v[0] * t + swing, v[1] * t, 1.3 + 0.03 * np.sin(2 * np.pi * 2.8 * t)]
    R = rot_x(0.6 * np.sin(2 * np.pi * 1.4 * t))
    tho = make_pose(np.broadcast_to(np.eye(3), (n, 3, 3)), np.c_[v[0] * t, v[1] * t,
                                                                  np.full(n, 1.2)])
    return Trajectory(times=t, T_lab_humerus=make_pose(R, p), T_lab_thorax=tho)


def test_recovers_the_velocity_and_keeps_accelerations():
    tr = running()
    v = progression_velocity(tr)
    np.testing.assert_allclose(v, [3.6, 0.4, 0.0], atol=1e-12)      # thorax moves uniformly
    out, v2 = remove_progression(tr)
    np.testing.assert_array_equal(v, v2)
    k0, k1 = kinematics(tr), kinematics(out)
    np.testing.assert_allclose(k1.a_lab, k0.a_lab, atol=1e-9)
    np.testing.assert_allclose(k1.alpha_lab, k0.alpha_lab, atol=1e-12)
    np.testing.assert_allclose(k1.v_lab, k0.v_lab - v, atol=1e-9)
    np.testing.assert_array_equal(out.T_lab_humerus[:, :3, :3], tr.T_lab_humerus[:, :3, :3])
    span = np.ptp(out.T_lab_humerus[:, :2, 3], axis=0)
    assert span.max() < 0.4                                          # in place (was 2.4 m)
    np.testing.assert_allclose(out.T_lab_humerus[0], tr.T_lab_humerus[0], atol=0)


def test_falls_back_to_the_humerus_without_thorax_positions():
    tr = running()
    tho = tr.T_lab_thorax.copy()
    tho[:, :3, 3] = np.nan
    v = progression_velocity(tr.replace(T_lab_thorax=tho))
    assert v[0] == pytest.approx(3.6, abs=0.05) and v[2] == 0.0
    with pytest.raises(InputFormatError, match="at least 2 frames"):
        progression_velocity(Trajectory(times=np.zeros(1), T_lab_humerus=np.eye(4)[None]))


def test_real_run_is_brought_into_reach(realdata):
    from humrep_lab.motion.io import read_trajectory

    tr = read_trajectory(realdata / "cmu-run" / "09_06-run.amc")
    out, v = remove_progression(tr)
    assert np.linalg.norm(v) == pytest.approx(3.6, abs=0.3)         # the README's 3.6 m/s
    assert np.ptp(out.T_lab_humerus[:, :2, 3], axis=0).max() < 0.6
