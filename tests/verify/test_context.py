"""The report's context: joints against their limits (closed forms on a ramp), the mapping and
program summaries, and the report section that shows them."""

from __future__ import annotations

import json

import numpy as np
import pytest

from humrep_lab.robot.model import m20ia
from humrep_lab.verify.context import joint_summary, write_context


def test_joint_summary_of_a_ramp_is_its_closed_form():
    lim = m20ia().limits
    t = np.linspace(0.0, 1.0, 101)
    speed = 0.5 * lim.velocity                       # half of every limit (J3 as well, below)
    q = np.outer(t, speed) + np.array([0.1, 0.2, -0.1, 0.0, 0.3, -0.2])
    q[:, 2] = 0.0                                   # URDF θ3 held: FANUC J3 = θ3 − θ2 moves
    s = joint_summary(t, q)
    for j, name in enumerate(("J1", "J2", "J4", "J5", "J6")):
        k = (0, 1, 3, 4, 5)[j]
        assert s[name]["peak_speed_utilisation"] == pytest.approx(0.5, abs=1e-4)
        assert s[name]["peak_speed_deg_s"] == pytest.approx(np.degrees(speed[k]), abs=1e-3)
        assert s[name]["min_deg"] == pytest.approx(np.degrees(q[0, k]), abs=1e-4)
        assert s[name]["max_deg"] == pytest.approx(np.degrees(q[-1, k]), abs=1e-4)
        margin = min(q[:, k].min() - lim.lower[k], lim.upper[k] - q[:, k].max())
        assert s[name]["min_margin_deg"] == pytest.approx(np.degrees(margin), abs=1e-4)
    # FANUC J3 = θ3 − θ2 moves at θ2's speed
    assert s["J3"]["peak_speed_deg_s"] == pytest.approx(np.degrees(speed[1]), abs=1e-3)
    assert s["J3"]["min_deg"] == pytest.approx(-np.degrees(q[-1, 1]), abs=1e-4)


def test_report_shows_joints_mapping_and_program(tmp_path):
    from tests.verify.test_report import make_verification  # a complete verification folder

    d = tmp_path / "v"
    make_verification(d, base=1.0, kinetics=False, variables=("position",))
    (tmp_path / "m.mapping.json").write_text(json.dumps({
        "toolframe_index": 4, "toolframe_label": "midshaft clamp, 0 deg",
        "max_vel_utilisation": 0.61, "placement": {"yaw_deg": 12.0, "T_R_MC": np.eye(4).tolist()}}))
    (tmp_path / "P.program.json").write_text(json.dumps({
        "name": "P", "points_kept": 77, "frames": 400,
        "waypoint_choice": {"reason": "uniform: ok"}}))
    t = np.linspace(0, 2, 201)
    q = np.column_stack([0.3 * np.sin(2 * t)] + [np.full_like(t, 0.1)] * 5)
    doc = write_context(d, joints=(t, q), mapping=tmp_path / "m.mapping.json",
                        program=tmp_path / "P.program.json")
    assert doc["mapping"]["toolframe"] == "4: midshaft clamp, 0 deg"
    assert "T_R_MC" not in doc["mapping"]["placement"]
    assert doc["program"]["points_kept"] == 77 and doc["program"]["waypoints"] == "uniform: ok"
    from humrep_lab.verify.report import trial_report

    page = trial_report(d, tmp_path / "r").read_text()
    assert "Joints against their limits" in page and "midshaft clamp, 0 deg" in page
    assert "uniform: ok" in page and (tmp_path / "r" / "joints.png").is_file()
    # without a context the report says so instead
    (d / "context.json").unlink()
    assert "no context.json" in trial_report(d, tmp_path / "r2").read_text()
