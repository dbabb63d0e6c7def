"""The automatic calibration plan: inside the joint limits, facing the tracker, short, clear of
the cell through the hook, identifiable (checked by the conditioning), written as valid .LS
programs whose positions are the plan's stations; degenerate or too long plans refused."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.calibration.frames import DegenerateMotionError, FrameSettings
from humrep_lab.calibration.plan import (
    PlanError,
    PlanSettings,
    check_plan,
    make_plan,
    write_programs,
)
from humrep_lab.robot import fanuc_to_urdf, fk, m20ia, urdf_to_fanuc
from instruments.fanuc.controller_model import simulate
from instruments.fanuc.ls import load_ls, validate

MODEL = m20ia()


def test_default_plan_properties(plan):
    s = plan.settings
    assert len(plan.q) == s.n_stations
    fan = urdf_to_fanuc(plan.q)
    margin = np.radians(s.limit_margin_deg) - 1e-12
    assert np.all(fan >= MODEL.limits.lower + margin) and np.all(fan <= MODEL.limits.upper - margin)
    assert len(np.unique(np.round(plan.q, 9), axis=0)) == len(plan.q)
    assert 0 < plan.duration_s < 120.0
    fs = FrameSettings()
    sig = plan.predicted_sigma
    assert np.linalg.norm(sig[3:6]) < fs.max_sigma_translation_m
    assert np.degrees(np.linalg.norm(sig[0:3])) < fs.max_sigma_rotation_deg
    # the hemisphere (nominally on the flange axis) faces the tracker at every station
    T = fk(MODEL, plan.q)
    to_trk = np.asarray(s.tracker_position_R) - T[:, :3, 3]
    cosang = np.sum(T[:, :3, 2] * to_trk, axis=1) / np.linalg.norm(to_trk, axis=1)
    assert np.all(cosang > np.cos(np.radians(s.view_cone_deg + 2)))


def test_programs_validate_and_round_trip(plan, tmp_path):
    p_main, p_init = write_programs(plan, tmp_path)
    main, init = load_ls(p_main), load_ls(p_init)
    assert validate(main, init=init).ok and validate(init).ok
    q = fanuc_to_urdf(np.radians(main.joint_targets_deg()))
    assert np.abs(q - plan.q).max() < np.radians(1e-6)       # 6 decimals of a degree
    run = simulate(main, start_joints_urdf=plan.q[0])
    assert run.achieved_duration_s == pytest.approx(plan.duration_s, rel=1e-9)
    waits = [b for b in main.body if getattr(b, "text", "").startswith("WAIT")]
    assert len(waits) == len(plan.q)


def test_clearance_hook_excludes_stations():
    def clearance(q):          # "a wall" on the robot's left: J1 > 5 deg is in collision
        return np.where(q[:, 0] > np.radians(5.0), -0.01, 1.0)
    plan = make_plan(clearance=clearance)
    assert np.all(plan.q[:, 0] <= np.radians(5.0))
    with pytest.raises(PlanError, match="candidate stations"):
        make_plan(clearance=lambda q: np.zeros(len(q)))


def test_single_axis_plan_is_refused():
    s = PlanSettings(j1_deg=tuple(np.linspace(-25, 25, 9)), j23_deg=((0.0, 0.0),),
                     j4_deg=(0.0,), j5_deg=(0.0,), j6_deg=(0.0,), n_stations=8)
    with pytest.raises(DegenerateMotionError, match="one axis"):
        make_plan(s)


def test_too_long_plan_is_refused(plan):
    s = PlanSettings(max_duration_s=5.0)
    with pytest.raises(PlanError, match="robot motion"):
        check_plan(type(plan)(q=plan.q, predicted_sigma=plan.predicted_sigma,
                              condition=plan.condition, duration_s=plan.duration_s, settings=s))


def test_settings_validation():
    with pytest.raises(PlanError, match="n_stations"):
        PlanSettings(n_stations=2)
