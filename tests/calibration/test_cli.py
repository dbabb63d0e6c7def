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


@pytest.fixture(scope="module")
def sim_frames(tmp_path_factory):
    d = tmp_path_factory.mktemp("frames")
    assert main(["calibrate", "frames", "--sim", "--out", str(d), "--frames-per-station",
                 "10", "--json"]) == 0
    return d


def test_frames_sim_and_recompute(capsys, sim_frames, tmp_path):
    rep = json.loads((sim_frames / "frames.json").read_text())
    assert rep["accepted"] and rep["humrep_lab_version"]
    assert max(rep["truth_error_mm"].values()) < 0.2
    assert max(rep["truth_error_deg"].values()) < 0.1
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


def test_frames_rejected_and_bad_input(capsys, tmp_path):
    code, out, _ = run(capsys, "calibrate", "frames", "--sim", "--noise-mm", "1.5",
                       "--frames-per-station", "5", "--out", tmp_path, "--json")
    assert code == 1
    assert json.loads(out.strip().splitlines()[-1])["accepted"] is False
    code, _, err = run(capsys, "calibrate", "frames", "--captures", tmp_path / "none.parquet",
                       "--out", tmp_path)
    assert code == 2 and "no such file" in err and len(err.strip().splitlines()) == 1


def test_humerus_sim_and_points(capsys, sim_frames, tmp_path):
    code, out, _ = run(capsys, "calibrate", "humerus", "--sim", "--frames",
                       sim_frames / "frames.json", "--out", tmp_path / "a", "--json")
    assert code == 0
    line = json.loads(out.strip().splitlines()[-1])
    assert line["accepted"] and line["truth_error_mm"] < 1.0
    assert len(line["sigma_xyzwpr_mm_deg"]) == 6
    code, out, _ = run(capsys, "calibrate", "humerus", "--points", tmp_path / "a" / "points.csv",
                       "--frames", sim_frames / "frames.json", "--out", tmp_path / "b", "--json")
    assert code == 0
    a = json.loads((tmp_path / "a" / "humerus.json").read_text())
    b = json.loads((tmp_path / "b" / "humerus.json").read_text())
    assert np.allclose(a["T_EE_H"], b["T_EE_H"], atol=1e-15, rtol=0)
    assert (tmp_path / "b" / "toolframe.csv").is_file()
    code, _, err = run(capsys, "calibrate", "humerus", "--live", "--out", tmp_path / "c")
    assert code == 2 and "--live" in err
