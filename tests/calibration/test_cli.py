"""``humrep calibrate frames|humerus``: the simulated lab end to end with the truth error stated
outside the estimator, recomputation from the recorded capture/points, exit codes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from humrep_lab.cli import main


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


GOAL_MM, GOAL_DEG = 0.2, 0.1      # the goal at 0.1 mm tracker noise


@pytest.fixture(scope="module")
def sim_frames(tmp_path_factory):
    """The simulated lab end to end: plan (6 stations, ~10 s of motion) → the FANUC driver on
    the simulated controller while the simulated Optotrak captures → identify."""
    d = tmp_path_factory.mktemp("frames")
    assert main(["calibrate", "frames", "--sim", "--stations", "6", "--out", str(d),
                 "--json"]) == 0
    return d


@pytest.mark.timeout(300)
def test_frames_sim_and_recompute(capsys, sim_frames, tmp_path):
    rep = json.loads((sim_frames / "frames.json").read_text())
    assert rep["accepted"] and rep["humrep_lab_version"]
    assert rep["inputs"]["source"] == "instruments" and rep["inputs"]["stations"] == 6
    # the error against the simulator's truth is within 4 of the reported sigmas (norms of
    # 3-vectors: exceeded with probability < 1e-9 for Gaussian errors) and within the goal
    for f in ("T_R_OT", "T_EE_HS"):
        s_mm, s_deg = rep["sigma_summary"][f"{f}_mm"], rep["sigma_summary"][f"{f}_deg"]
        assert rep["truth_error_mm"][f] <= 4 * s_mm and 4 * s_mm <= GOAL_MM, (f, rep)
        assert rep["truth_error_deg"][f] <= 4 * s_deg and 4 * s_deg <= GOAL_DEG, (f, rep)
    truth = json.loads((sim_frames / "sim_truth.json").read_text())
    assert "note" in truth and "truth" not in json.dumps(rep["inputs"])
    assert rep["motion_seconds"] > 0.8 * rep["plan"]["duration_s"]
    assert rep["inputs"]["captures"].endswith("capture.parquet")
    assert len(rep["inputs"]["sha256"]) == 64
    assert (sim_frames / "HUMREP_CAL.LS").is_file() and rep["plan"]["duration_s"] < 120
    code, out, _ = run(capsys, "calibrate", "frames", "--captures",
                       sim_frames / "capture.parquet", "--out", tmp_path, "--json")
    assert code == 0
    line = json.loads(out.strip().splitlines()[-1])
    assert line["accepted"] and "truth_error_mm" not in line    # no truth in a recording
    again = json.loads((tmp_path / "frames.json").read_text())
    assert np.array_equal(again["T_R_OT"], rep["T_R_OT"])      # same data, same answer


def test_frames_rejected_and_bad_input(capsys, tmp_path, plan, truth, rng):
    from humrep_lab.calibration.capture import write_capture
    from humrep_lab.calibration.simcapture import simulate_capture

    cap = simulate_capture(plan.q, truth, rng, frames_per_station=5, noise_m=2.5e-3)
    write_capture(cap, tmp_path / "noisy.parquet")
    code, out, _ = run(capsys, "calibrate", "frames", "--captures", tmp_path / "noisy.parquet",
                       "--out", tmp_path, "--json")
    assert code == 1
    assert json.loads(out.strip().splitlines()[-1])["accepted"] is False
    code, _, err = run(capsys, "calibrate", "frames", "--captures", tmp_path / "none.parquet",
                       "--out", tmp_path)
    assert code == 2 and "no such file" in err and len(err.strip().splitlines()) == 1


@pytest.mark.timeout(300)
def test_humerus_live_sim_and_points(capsys, sim_frames, tmp_path):
    """Live digitizing on the simulated lab (the robot moved to the digitizing pose through
    the driver, the simulated operator stroking the true head and touching the epicondyles),
    with the frames calibration's T_EE_HS; then recomputed from the points file."""
    code, out, _ = run(capsys, "calibrate", "humerus", "--live", "--sim", "--frames",
                       sim_frames / "frames.json", "--out", tmp_path / "a", "--json",
                       "--pivot-seconds", "4")
    assert code == 0
    line = json.loads(out.strip().splitlines()[-1])
    assert line["accepted"] and len(line["sigma_xyzwpr_mm_deg"]) == 6
    a = json.loads((tmp_path / "a" / "humerus.json").read_text())
    # the probe was pivot-calibrated first, and its estimate (not the simulator's tip) is the
    # tip every point used; the estimate is within 5 of its standard errors of the truth
    probe = json.loads((tmp_path / "a" / "probe.json").read_text())
    assert probe["passed"] and line["probe_rms_mm"] == probe["rms_mm"]
    assert a["inputs"]["tip_offset_m"] == probe["tip_probe_m"]
    assert a["inputs"]["probe"]["tip_probe_m"] == probe["tip_probe_m"]
    truth = json.loads((tmp_path / "a" / "sim_truth.json").read_text())
    assert a["probe_truth_error_mm"] <= 5 * probe["tip_sigma_mm"]
    assert a["inputs"]["tip_offset_m"] != truth["tip_probe_m"]
    assert a["inputs"]["live"] and a["inputs"]["counts"] == {"head": 100, "medial": 5,
                                                             "lateral": 5}
    s = np.asarray(a["sigma_T_HS_H_mm_deg"])
    assert a["truth_error_mm"] <= 4 * np.linalg.norm(s[:3])
    assert a["truth_error_deg"] <= 4 * np.linalg.norm(s[3:])
    code, out, _ = run(capsys, "calibrate", "humerus", "--points", tmp_path / "a" / "points.csv",
                       "--frames", sim_frames / "frames.json", "--out", tmp_path / "b", "--json")
    assert code == 0
    b = json.loads((tmp_path / "b" / "humerus.json").read_text())
    assert np.allclose(a["T_EE_H"], b["T_EE_H"], atol=1e-12, rtol=0)
    assert (tmp_path / "b" / "toolframe.csv").is_file()
    code, _, err = run(capsys, "calibrate", "humerus", "--live", "--out", tmp_path / "c")
    assert code == 2 and "--live" in err
