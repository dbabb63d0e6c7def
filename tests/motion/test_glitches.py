"""Glitch detection and repair: synthetic spikes at known frames, and the real trials."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.geometry import exp_so3, log_so3, make_pose, rot_z
from humrep_lab.motion.glitches import GlitchSettings, despike, detect_glitches
from humrep_lab.motion.prepare import ConvertSettings, prepare
from humrep_lab.motion.trajectory import Trajectory


def _smooth(n=400, rate=120.0):
    """A humerus swinging at 1 Hz (±40° elevation, ±60° twist: ≤ 380 deg/s)."""
    t = np.arange(n) / rate
    w = np.stack([np.radians(40) * np.sin(2 * np.pi * t), np.zeros(n),
                  np.radians(60) * np.sin(2 * np.pi * t + 1.0)], axis=1)
    p = np.stack([0.1 * np.sin(2 * np.pi * t), np.zeros(n), 1.4 + 0.02 * t], axis=1)
    return Trajectory(times=t, T_lab_humerus=make_pose(exp_so3(w), p))


def _spiked(traj, frames, angle_deg=170.0):
    T = traj.T_lab_humerus.copy()
    for i in frames:
        T[i, :3, :3] = T[i, :3, :3] @ rot_z(np.radians(angle_deg))     # twist flip
    return traj.replace(T_lab_humerus=T)


def test_clean_motion_has_no_glitch():
    assert detect_glitches(_smooth()).clean


def test_single_and_double_frame_spikes_are_found_at_their_frames():
    clean = _smooth()
    bad = _spiked(clean, [50, 200, 201])
    r = detect_glitches(bad)
    assert [(g.start, g.end) for g in r.glitches] == [(50, 50), (200, 201)]
    assert r.frames == (50, 200, 201) and r.jumps == ()
    # the flip plus at most one frame of the motion itself (380 deg/s / 120 Hz = 3.2 deg)
    assert r.glitches[0].jump_deg == pytest.approx(170.0, abs=3.2)
    assert "frame 50" in r.describe()[0] and "frames 200-201" in r.describe()[1]
    fixed, record = despike(bad, r)
    assert record["frames_repaired"] == [50, 200, 201]
    assert detect_glitches(fixed).clean
    # repaired frames: within the interpolation error of a smooth motion (h^2/8 * |accel|);
    # every other frame untouched, bit for bit
    err = np.linalg.norm(log_so3(np.swapaxes(fixed.T_lab_humerus[:, :3, :3], 1, 2)
                                 @ clean.T_lab_humerus[:, :3, :3]), axis=1)
    assert err.max() < np.radians(0.5)
    keep = np.setdiff1d(np.arange(len(clean)), [50, 200, 201])
    np.testing.assert_array_equal(fixed.T_lab_humerus[keep], bad.T_lab_humerus[keep])


def test_a_real_step_is_a_jump_not_a_glitch():
    clean = _smooth()
    T = clean.T_lab_humerus.copy()
    T[300:, :3, :3] = T[300:, :3, :3] @ rot_z(np.radians(90.0))       # never comes back
    r = detect_glitches(clean.replace(T_lab_humerus=T))
    assert r.glitches == () and r.jumps == (299,)
    fixed, record = despike(clean.replace(T_lab_humerus=T), r)
    assert record["frames_repaired"] == [] and record["jumps_not_repaired"] == [299]
    np.testing.assert_array_equal(fixed.T_lab_humerus, T)


def test_speed_threshold_is_a_setting():
    fast = _smooth(rate=120.0)
    r = detect_glitches(fast, GlitchSettings(max_angular_speed_deg_s=100.0,
                                             max_angular_acc_deg_s2=1e9))
    assert not r.clean and r.glitches == ()        # fast throughout: jumps, no spike


def test_despike_in_convert_is_recorded_in_the_provenance():
    bad = _spiked(_smooth(), [120])
    out, prov = prepare(bad, ConvertSettings(despike=True, start_s=0.0))
    ops = [op["op"] for op in prov["operations"]]
    assert ops[:2] == ["window", "despike"]
    rec = prov["operations"][1]
    assert rec["frames_repaired"] == [120] and rec["glitches"][0]["start"] == 120
    assert detect_glitches(out).clean


def test_real_trials_have_no_false_glitch(realdata):
    from humrep_lab.motion.io import read_trajectory

    files = [realdata / "cmu-jumpingjacks" / "14_14.amc", realdata / "cmu-run" / "09_06-run.amc",
             realdata / "hdm05-jog-c3d" / "HDM_dg_06-03_03_120.c3d",
             realdata / "pyomeca-boxlift" / "markers_analogs.c3d"]
    for f in files:
        traj = read_trajectory(f, side="right")
        assert detect_glitches(traj).clean, f.name
        # a one-frame twist flip injected into the real trial is found at its frame
        k = len(traj) // 2
        r = detect_glitches(_spiked(traj, [k], 150.0))
        assert r.frames == (k,), (f.name, r.describe())
