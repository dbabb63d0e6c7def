"""The joint acceleration capability learned from runs (``program/capability.py``): against
plants whose filter (hence limit ``v_max / τ``) the test knows and the estimator does not."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.motion.trajectory import Trajectory
from humrep_lab.program.capability import (
    CapabilitySettings,
    estimate_capability,
    peak_acceleration,
)
from humrep_lab.program.motion_program import build_program, to_tp
from humrep_lab.program.refine import Desired, RefineSettings, refine
from humrep_lab.robot import fk, m20ia
from instruments.fanuc.controller_model import ControllerSettings, simulate
from tests.program.test_motion_program import T_EE_H, mapped

MODEL = m20ia()
C = CapabilitySettings()


def _refined(speed: float, tau: float):
    """The synthetic sinusoids ``speed`` x faster (accelerations x speed²), refined (3) on a
    plant with filter ``tau``: (capability dict of the last iteration, desired peak, limit)."""
    t, q = mapped(500)
    t = t / speed
    trial = Trajectory(times=t, T_lab_humerus=fk(MODEL, q, T_EE_H), activity="JJ",
                       source="synthetic", humerus_length=0.3)
    desired = Desired(times=t, q=q, T_EE_H=T_EE_H, humerus_length=0.3)
    plant = ControllerSettings(accel_time_s=tau)

    def execute(p):
        run = simulate(to_tp(p)[0], settings=plant)
        return run.times, run.q

    # the estimator's subject is the runs, not where their programs came from: one learning
    # step per run (no virtual iterations) keeps the test short
    its = refine(trial, np.eye(4), desired, build_program(t, q, T_EE_H, 0.3, "CAP"), execute,
                 RefineSettings(virtual_iterations=0))
    truth = MODEL.limits.velocity / tau          # the plant's limit: the test's knowledge only
    return its[-1].metrics["capability"], peak_acceleration(t, q), truth


def test_long_filter_plant_limit_found_within_the_estimates_uncertainty():
    # desired J4 2.4x, J3 1.6x the plant's limit (128 ms filter)
    cap, D, truth = _refined(2.0, 0.128)
    assert cap["acceleration_limited"] and cap["runs"] >= C.min_runs
    limited = [j["joint"] - 1 for j in cap["joints"] if j["limited"]]
    assert 3 in limited
    for j in cap["joints"]:
        if j["saturated"]:
            # the plant's ITP check keeps every tick's acceleration within its limit, and the
            # estimate is a level held for two samples (no one-tick excursion): â <= L; a
            # saturated level is reached by >= 2 runs within c of each other: â >= (1 - c) L
            # (measured here 0.98 and 1.00 of the truth on J3, J4)
            est = j["limit_rad_s2"]
            assert (1 - C.consistency) * truth[j["joint"] - 1] <= est \
                <= truth[j["joint"] - 1] * (1 + 1e-3)
            assert j["spread_rad_s2"] <= C.consistency * est + 1e-9
    F = cap["slow_down"]
    # its own inequality, smallest F: equality on the worst limited joint
    ratios = np.array([cap["joints"][j]["ratio"] for j in limited])
    assert np.all(ratios / F ** 2 <= 1 / (1 + C.margin) + 1e-3)
    assert np.max(ratios) / F ** 2 == pytest.approx(1 / (1 + C.margin), rel=1e-3)
    # slowed by F the desired is within the plant's true limit on those joints
    assert np.all(D[limited] / F ** 2 <= truth[limited])
    assert cap["loads_scale"] == pytest.approx(1 / F ** 2, rel=1e-3)
    assert "--slow-down" in cap["recommendation"]


def test_no_alarm_when_the_desired_is_within_a_short_filter_plants_limit():
    # desired at most 0.81x the limit of a 64 ms plant (whose ripple still reaches it)
    cap, D, truth = _refined(1.65, 0.064)
    assert np.all(truth > D)
    assert not cap["acceleration_limited"]
    assert cap["slow_down"] is None and cap["recommendation"] is None


def test_estimate_needs_repeated_saturation_at_the_top_level():
    v = MODEL.limits.velocity
    D = 1.5 * v / 0.1
    one = estimate_capability(D, [v / 0.1], v)
    assert not one.limited.any()                      # one run: no evidence of a limit
    peaks = np.array([v / 0.1, 0.97 * v / 0.1])
    peaks[:, 0] *= 0.5                                # J1 only attenuated: below the level
    cap = estimate_capability(D, peaks, v)
    assert cap.saturated.tolist() == [False, True, True, True, True, True]
    assert cap.limited[1:].all() and not cap.limited[0]
    np.testing.assert_allclose(cap.spread[1:], 0.03 * v[1:] / 0.1)
    assert cap.slow_down == pytest.approx(np.sqrt(1.5 * (1 + C.margin)))
    # within (1 + c) of the estimate: saturated but not limited
    assert not estimate_capability(1.05 * v / 0.1, peaks, v).limited.any()


def test_no_false_alarm_on_the_real_box_lift(realdata):
    """The pyomeca box lift on plant 1 (125 ms): this mapping asks for at most 0.77 x its limit."""
    from instruments.fanuc.plant import random_plant
    from tests.program.test_refine import real_boxlift

    traj, r, desired = real_boxlift(realdata)
    length = desired.humerus_length
    plant = random_plant(1).controller_settings()

    def execute(p):
        run = simulate(to_tp(p)[0], settings=plant)
        return run.times, run.q

    its = refine(traj, r.T_R_MC, desired, build_program(r.times, r.q, r.T_EE_H, length, "BL"),
                 execute, RefineSettings(virtual_iterations=0))
    truth = MODEL.limits.velocity / plant.accel_time_s
    assert np.max(peak_acceleration(r.times, r.q) / truth) < 0.8     # measured 0.77
    for it in its:
        assert not it.metrics["capability"]["acceleration_limited"]


def test_cli_prints_the_recommendation_and_keeps_the_exit_code(tmp_path, capsys):
    import json

    import pandas as pd

    from humrep_lab.cli import main
    from humrep_lab.manifest import write_manifest
    from humrep_lab.motion.io import write_trajectory
    from instruments.fanuc.plant import PlantConstants, save_plant

    t, q = mapped(500)
    t = t / 2.0                                   # desired J4 2.4x a 128 ms plant's limit
    trial = Trajectory(times=t, T_lab_humerus=fk(MODEL, q, T_EE_H), activity="JJ",
                       source="synthetic", humerus_length=0.3)
    write_trajectory(trial, tmp_path / "trial_JJ.parquet")
    pd.DataFrame({"t": t, **{f"q{k + 1}": q[:, k] for k in range(6)}}).to_parquet(
        tmp_path / "trial.joints.parquet", index=False)
    (tmp_path / "trial.mapping.json").write_text(json.dumps({
        "T_EE_H": T_EE_H.tolist(), "humerus_length_m": 0.3, "feasible": True,
        "placement": {"T_R_MC": np.eye(4).tolist()}}))
    write_manifest(tmp_path, "trial", "map", ["trial.joints.parquet", "trial.mapping.json"],
                   feasible=True, settings={})
    assert main(["program", str(tmp_path), "--out", str(tmp_path / "prog"),
                 "--name", "CAP", "--waypoints", "nonuniform"]) == 0
    save_plant(PlantConstants(min_segment_s=0.024, accel_time_s=0.128, lookahead=4,
                              cnt_overlap_scale=1.0, fine_settle_s=0.016,
                              round_time_to_itp=True), tmp_path / "plant.toml")
    capsys.readouterr()
    code = main(["program", "refine", "--desired", str(tmp_path / "trial_JJ.parquet"),
                 "--mapping", str(tmp_path / "trial.mapping.json"),
                 "--program", str(tmp_path / "prog" / "CAP.LS"),
                 "--plant", str(tmp_path / "plant.toml"), "--virtual-iterations", "0",
                 "--out", str(tmp_path / "ref")])
    out = capsys.readouterr().out
    doc = json.loads((tmp_path / "ref" / "refine.json").read_text())
    assert code == (0 if doc["goals_met"] else 1)          # unchanged by the recommendation
    cap = doc["capability"]
    assert cap["acceleration_limited"] and cap["slow_down"] > 1
    line = next(x for x in out.splitlines() if x.startswith("capability: "))
    assert f"--slow-down {np.ceil(cap['slow_down'] * 100 - 1e-9) / 100:.2f}" in line
    assert "not applied" in line
