"""``humrep map --warm-start`` (re-optimize from a previous report for a physical tool frame)
and ``--pos-tol-mm/--rot-tol-deg`` (shave speed peaks within a pose tolerance)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from humrep_lab.cli import main
from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import exp_so3, log_so3, make_pose
from humrep_lab.mapping.optimize import apply_tolerance
from humrep_lab.mapping.report import read_warm_start
from humrep_lab.motion import Trajectory
from humrep_lab.motion.formats.seed import read_joints, write_tool_frames
from humrep_lab.motion.io import write_trajectory
from humrep_lab.robot import fk

from .conftest import MODEL, hand_utilisation


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def first_mapping(tmp_path_factory, smooth):
    d = tmp_path_factory.mktemp("warm")
    trial = d / "trial.csv"
    write_trajectory(Trajectory(times=smooth.times, T_lab_humerus=smooth.T_MC_H), trial)
    tf = d / "virtual.csv"
    write_tool_frames(tf, smooth.T_EE_H)
    assert main(["map", str(trial), "--toolframe", str(tf), "--out", str(d / "a"),
                 "--json"]) == 0
    return d, trial


def test_warm_start_report_round_trip(first_mapping, smooth_mapped):
    d, _ = first_mapping
    x, branch = read_warm_start(d / "a" / "trial.mapping.json")
    report = json.loads((d / "a" / "trial.mapping.json").read_text())
    assert branch == report["branch"]["index"]
    assert np.degrees(x[0]) == pytest.approx(report["placement"]["yaw_deg"], abs=1e-9)
    np.testing.assert_allclose(x[1:], report["placement"]["centroid_in_base_m"], atol=1e-12)


def test_warm_start_for_a_physical_tool_frame(capsys, first_mapping, smooth):
    d, trial = first_mapping
    phys = smooth.T_EE_H @ make_pose(exp_so3(np.radians([1.5, -1.0, 1.0])),
                                     [0.004, -0.003, 0.002])
    tf = d / "physical.csv"
    write_tool_frames(tf, phys)
    code, out, _ = run(capsys, "map", trial, "--toolframe", tf, "--out", d / "b", "--json",
                       "--warm-start", d / "a" / "trial.mapping.json")
    assert code == 0
    line = json.loads(out.strip().splitlines()[-1])
    assert line["feasible"] and line["max_pos_err_mm"] < 1e-6
    warm = json.loads((d / "b" / "trial.mapping.json").read_text())
    cold = json.loads((d / "a" / "trial.mapping.json").read_text())
    assert warm["evaluations"] < cold["evaluations"] / 2          # no grid: a local refinement
    shift = np.abs(np.subtract(warm["placement"]["centroid_in_base_m"],
                               cold["placement"]["centroid_in_base_m"])).max()
    assert shift <= 0.05 + 1e-9                                    # stays inside the warm box
    q = read_joints(d / "b" / "trial.joints.txt")
    T = np.array(warm["placement"]["T_R_MC"]) @ smooth.T_MC_H
    T_fk = fk(MODEL, q, phys)
    assert np.abs(T_fk[:, :3, 3] - T[:, :3, 3]).max() < 1e-6       # tracks the humerus exactly


def test_bad_warm_start_files(tmp_path):
    with pytest.raises(InputFormatError, match="no such file"):
        read_warm_start(tmp_path / "missing.json")
    bad = tmp_path / "bad.mapping.json"
    bad.write_text('{"placement": {"yaw_deg": 0}}')
    with pytest.raises(InputFormatError, match="not a mapping report"):
        read_warm_start(bad)
    bad.write_text('{"placement": {"yaw_deg": 0, "centroid_in_base_m": [1, 0, 0]},'
                   ' "branch": {"index": 9}}')
    with pytest.raises(InputFormatError, match="out of range"):
        read_warm_start(bad)


def test_apply_tolerance_lowers_the_peak_within_the_tolerance(vigorous):
    from humrep_lab.mapping.optimize import map_trajectory

    exact = map_trajectory(vigorous.times, vigorous.T_MC_H, vigorous.T_EE_H)
    shaved = apply_tolerance(exact, vigorous.T_MC_H, pos_tol_mm=2.0, rot_tol_deg=1.0)
    assert shaved.tolerance_mm_deg == (2.0, 1.0)
    np.testing.assert_array_equal(shaved.exact_peak_utilisation, exact.peak_utilisation)
    u = hand_utilisation(shaved.q, vigorous.times)                 # independent speeds
    np.testing.assert_allclose(shaved.peak_utilisation, u.max(axis=0), atol=1e-9)
    assert shaved.max_utilisation < exact.max_utilisation - 1e-3
    T_des = shaved.T_R_MC @ vigorous.T_MC_H                        # independent FK check
    T = fk(MODEL, shaved.q, shaved.T_EE_H)
    dp = np.linalg.norm(T[:, :3, 3] - T_des[:, :3, 3], axis=1).max() * 1e3
    dw = np.degrees(np.linalg.norm(log_so3(np.swapaxes(T_des[:, :3, :3], 1, 2)
                                           @ T[:, :3, :3]), axis=1).max())
    assert dp <= 2.0 + 1e-6 and dw <= 1.0 + 1e-6
    assert shaved.max_pos_err_mm == pytest.approx(dp, abs=1e-6)


def test_tolerance_options_in_the_report(capsys, first_mapping):
    d, trial = first_mapping
    code, _, _ = run(capsys, "map", trial, "--toolframe", d / "virtual.csv",
                       "--out", d / "c", "--pos-tol-mm", "1.5", "--rot-tol-deg", "0.5",
                       "--json")
    assert code == 0
    report = json.loads((d / "c" / "trial.mapping.json").read_text())
    assert report["tolerance"]["pos_mm"] == 1.5 and report["tolerance"]["rot_deg"] == 0.5
    assert report["max_pos_err_mm"] <= 1.5 + 1e-6
    exact_peak = max(report["tolerance"]["exact_peak_vel_utilisation"].values())
    assert report["max_vel_utilisation"] <= exact_peak + 1e-9
    code, _, err = run(capsys, "map", trial, "--toolframe", d / "virtual.csv", "--out",
                       d / "d", "--rot-tol-deg", "x")
    assert code == 2 and err.count("\n") == 1 and "tolerance" in err


def test_slsqp_after_the_grid_is_feasible_and_comparable(smooth, smooth_mapped):
    from humrep_lab.mapping.optimize import MappingSettings, map_trajectory

    r = map_trajectory(smooth.times, smooth.T_MC_H, smooth.T_EE_H,
                       settings=MappingSettings(local_solver="slsqp"))
    assert r.feasible and r.max_pos_err_mm < 1e-6
    assert r.cost <= smooth_mapped.cost * 1.1            # within 10 % of the COBYLA optimum
    with pytest.raises(ValueError, match="local_solver"):
        MappingSettings(local_solver="newton")
