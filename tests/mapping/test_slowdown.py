"""Slow-downs: ``motion convert --slow-down F`` and ``map --slow-down auto``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from humrep_lab.cli import main
from humrep_lab.mapping.sweep import map_slowed, map_toolframes, smallest_slowdown
from humrep_lab.motion.io import write_trajectory
from humrep_lab.motion.kinematics import kinematics
from humrep_lab.motion.prepare import ConvertSettings, prepare
from humrep_lab.motion.trajectory import Trajectory

from .conftest import VIGOROUS_AMP_DEG, VIGOROUS_FREQ_HZ, joint_path, synthetic


@pytest.fixture(scope="module")
def too_fast():
    """The vigorous synthetic motion replayed 2.6× faster: over the speed limits."""
    t, q = joint_path(amp_deg=VIGOROUS_AMP_DEG, freq_hz=VIGOROUS_FREQ_HZ)
    s = synthetic(t, q)
    return s.times / 2.6, s.T_MC_H, s.T_EE_H


def test_auto_finds_the_smallest_factor_of_the_sweep(too_fast):
    times, T, tool = too_fast
    frames = np.stack([tool, tool])
    full = map_toolframes(times, T, frames, ("a", "b"))
    assert not full.feasible.any()
    bound = smallest_slowdown(full)
    assert 1.0 < bound == min(r.min_slowdown for r in full.results)
    F, slowed = map_slowed(times, T, frames, ("a", "b"), "auto")
    assert slowed.feasible.any()
    assert bound <= F <= bound * 1.03 ** 3            # grown by at most a few 3 % steps
    np.testing.assert_allclose(slowed.chosen.times, times[0] + F * (times - times[0]))
    F2, fixed = map_slowed(times, T, frames, ("a", "b"), 3.0)
    assert F2 == 3.0 and fixed.chosen.max_utilisation < slowed.chosen.max_utilisation


def test_convert_slow_down_scales_speeds_by_f_and_accelerations_by_f2(too_fast):
    times, T, _ = too_fast
    traj = Trajectory(times=times, T_lab_humerus=T)
    F = 2.5
    out, prov = prepare(traj, ConvertSettings(slow_down=F, start_s=times[0]))
    assert prov["operations"][-1]["op"] == "slow_down" and prov["operations"][-1]["factor"] == F
    a, b = kinematics(traj), kinematics(out)
    np.testing.assert_allclose(out.duration, F * traj.duration, rtol=1e-12)
    np.testing.assert_allclose(b.angular_speed, a.angular_speed / F, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(b.alpha_body, axis=1),
                               np.linalg.norm(a.alpha_body, axis=1) / F ** 2,
                               rtol=1e-9, atol=1e-9)
    with pytest.raises(ValueError, match="slow-down"):
        prepare(traj, ConvertSettings(slow_down=0.5))


def test_map_cli_slow_down_auto(too_fast, tmp_path, capsys):
    times, T, tool = too_fast
    trial = tmp_path / "fast.csv"
    write_trajectory(Trajectory(times=times, T_lab_humerus=T), trial)
    tf = tmp_path / "tf.csv"
    tf.write_text(",".join(f"{v:.17g}" for v in tool.ravel()) + "\n")
    out = tmp_path / "out"
    code = main(["map", str(trial), "--toolframe", str(tf), "--out", str(out),
                 "--slow-down", "auto"])
    text = capsys.readouterr().out
    assert code == 0 and "slowed down" in text and "1/F" not in text
    rep = json.loads((out / "fast.mapping.json").read_text())
    F = rep["slow_down"]["factor"]
    assert F > 1.0 and "1/F^2" in rep["slow_down"]["note"]
    assert rep["duration_s"] == pytest.approx(F * (times[-1] - times[0]), rel=1e-9)
