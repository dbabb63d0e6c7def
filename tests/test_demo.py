"""``humrep demo``: the whole offline chain on the bundled trial, and its argument check."""

from __future__ import annotations

import json

from humrep_lab.cli import main


def test_demo_runs_the_chain_and_writes_every_stage(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--offline", "--out", str(out), "--toolframes", "6", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["toolframes"] == 6 and summary["feasible_toolframes"] >= 1
    assert summary["max_pos_err_mm"] < 1e-6                      # exact IK tracking
    assert summary["program"]["points"] > 2
    assert summary["program"]["waypoints"] in ("nonuniform+min_segment", "nonuniform", "uniform")
    assert summary["program"]["waypoint_choice"].startswith(summary["program"]["waypoints"])
    assert summary["program"]["predicted_s"] >= summary["program"]["programmed_s"] - 0.05
    assert set(summary["verification"]["nmae_percent"]) == {
        "position", "orientation", "linear_velocity", "angular_velocity",
        "linear_acceleration", "angular_acceleration"}
    assert summary["kinetics"]["axial_force"]["desired_peak"] > 1.8 * 9.81   # > the arm's weight
    # one plant, not the planner's constants; at most 3 refinements, each with its metrics
    its = summary["refinement"]["iterations"]
    assert 1 <= len(its) <= 4 and summary["plant"]["seed"] is not None
    assert summary["plant"]["min_segment_s"] != 0.024 or summary["plant"]["accel_time_s"] != 0.096
    assert all(set(it["nmae_percent"]) == set(summary["verification"]["nmae_percent"])
               for it in its)
    assert "PREDICTED" in summary["predicted_vs_measured"]
    # the summary's verdict is the verification's, with the reasons when it fails
    v = summary["verification"]
    assert summary["goals_met"] == (not summary["goals_failed"])
    assert all(var in summary["goals_failed"] for var, ok in v["pass"].items() if not ok)
    assert v["clock"] in ("offset_only", "drift_fit") and v["calibration_error"] is not None
    page = (out / "report" / "index.html").read_text()
    assert "<title>Verification of cmu_14_14_JJ</title>" in page   # titled by the trial
    assert "Goal for the loads" in page and "Tempo error" in page
    assert (out / "report" / "humerothoracic_angles.png").is_file()
    # joints against their limits, the mapping and the program in the report
    assert (out / "report" / "joints.png").is_file() and "Joints against their limits" in page
    ctx = json.loads((out / "verification" / "context.json").read_text())
    assert set(ctx["joints"]) == {"J1", "J2", "J3", "J4", "J5", "J6"}
    assert all(0 < j["peak_speed_utilisation"] <= 1.0 + 1e-9 for j in ctx["joints"].values())
    assert ctx["mapping"]["toolframe"] == summary["chosen_toolframe"]
    assert ctx["program"]["points_kept"] == summary["program"]["points"]
    kin = json.loads((out / "verification" / "kinetics.json").read_text())
    assert set(kin["pass"]) == {"axial_force", "bending_moment", "torsional_moment"}
    for name in ("cmu_14_14_JJ.mapping.json", "CMU14_14_JJ.LS", "CMU14_14_JJ_INIT.LS",
                 "verification/verification.json", "verification/kinetics.json",
                 "report/index.html"):
        assert (out / name).is_file(), name


def test_demo_refuses_a_tool_frame_count_that_is_not_a_multiple_of_three(capsys):
    assert main(["demo", "--offline", "--toolframes", "5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "multiple of 3" in err
