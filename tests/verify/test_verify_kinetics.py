"""The kinetics step of ``humrep verify``: contract files, and loads that agree with a direct
computation from the humerus poses."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from humrep_lab.cli import main
from humrep_lab.motion.io import write_trajectory
from humrep_lab.verify.kinetics import ProsthesisModel, interface_loads

from .test_verify_cli import desired_traj


@pytest.fixture
def trial(tmp_path):
    d = desired_traj().replace(humerus_length=0.31)
    write_trajectory(d, tmp_path / "UEK_001_JJ_01.parquet")
    write_trajectory(d, tmp_path / "same.parquet")
    return d, tmp_path


def test_kinetics_files_follow_the_contract(trial, capsys):
    d, tmp = trial
    out = tmp / "out"
    rc = main(["verify", "--desired", str(tmp / "UEK_001_JJ_01.parquet"), "--achieved",
               str(tmp / "same.parquet"), "--out", str(out), "--json"])
    assert rc == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(line["kinetics_percent"]) == {"axial_force", "bending_moment",
                                             "torsional_moment"}
    frame = pd.read_parquet(out / "kinetics.parquet")
    for src in ("desired", "achieved"):
        for col in ("axial_force_N", "bending_moment_Nm", "torsional_moment_Nm"):
            assert f"{src}_{col}" in frame.columns
    doc = json.loads((out / "kinetics.json").read_text())
    assert doc["model"]["humerus_length_m"] == 0.31 and doc["activity"] == "JJ"
    for name in ("axial_force", "bending_moment", "torsional_moment"):
        e = doc["errors"][name]
        assert e["nmae_percent"] < 2.0          # same motion: only the 8 Hz filter differs
        assert e["span"] > 0
    # the desired loads are those of the trial's poses with the JJ model (interior frames: at
    # the window's two ends the differences are one-sided there, central in the full trial)
    model = ProsthesisModel.for_activity("JJ", 0.31)
    ref = interface_loads(d.times, d.T_lab_humerus, model)
    t = frame["t"].to_numpy()[2:-2]
    np.testing.assert_allclose(frame["desired_axial_force_N"].to_numpy()[2:-2],
                               np.interp(t, ref.times, ref.axial_force), rtol=1e-6, atol=1e-6)


def test_no_kinetics_option(trial):
    _, tmp = trial
    out = tmp / "out2"
    rc = main(["verify", "--desired", str(tmp / "UEK_001_JJ_01.parquet"), "--achieved",
               str(tmp / "same.parquet"), "--out", str(out), "--no-kinetics"])
    assert rc == 0
    assert not (out / "kinetics.json").exists() and (out / "verification.json").exists()


def test_a_missing_humerus_length_warns_once_and_is_recorded(tmp_path, capsys):
    """A trial without a humerus length: one warning on stderr, and 0.30 m recorded as
    assumed in every output that used it (the frame fit's weight in verification.json, the
    model in kinetics.json); with a length nothing is recorded as assumed."""
    from humrep_lab.motion.settings import DEFAULT_HUMERUS_LENGTH_M

    d = desired_traj().replace(humerus_length=None)
    write_trajectory(d, tmp_path / "UEK_002_JJ_01.parquet")
    write_trajectory(d, tmp_path / "same.parquet")
    out = tmp_path / "out"
    rc = main(["verify", "--desired", str(tmp_path / "UEK_002_JJ_01.parquet"), "--achieved",
               str(tmp_path / "same.parquet"), "--out", str(out), "--json"])
    assert rc == 0
    err = capsys.readouterr().err
    assert err.count("humerus length") == 1 and "humerus_length_assumed_m" in err
    kin = json.loads((out / "kinetics.json").read_text())
    ver = json.loads((out / "verification.json").read_text())
    assert kin["humerus_length_assumed_m"] == DEFAULT_HUMERUS_LENGTH_M
    assert kin["model"]["humerus_length_m"] == DEFAULT_HUMERUS_LENGTH_M
    assert ver["humerus_length_assumed_m"] == DEFAULT_HUMERUS_LENGTH_M   # the yaw fit's weight


def test_a_recorded_humerus_length_is_not_assumed(trial, capsys):
    _, tmp = trial
    out = tmp / "out3"
    assert main(["verify", "--desired", str(tmp / "UEK_001_JJ_01.parquet"), "--achieved",
                 str(tmp / "same.parquet"), "--out", str(out), "--json"]) == 0
    assert "humerus length" not in capsys.readouterr().err
    assert json.loads((out / "kinetics.json").read_text())["humerus_length_assumed_m"] is None
    assert json.loads((out / "verification.json").read_text())["humerus_length_assumed_m"] is None


def test_achieved_loads_are_differentiated_on_the_achieved_samples():
    """The same closed-form motion sampled at 200 Hz (desired) and at 8 ms (achieved, the
    robot's interpolation period): the loads must agree up to the discretisation error of the
    three-point derivatives and of linear interpolation between 8 ms samples, about
    (2π f h)²/8 ≈ 0.3 % of the amplitude for the motion's fastest content (f ≈ 3 Hz, the
    products of its 1.6 Hz terms). Differentiating poses interpolated onto the desired frames
    instead puts second-difference artefacts of the order of the acceleration itself into the
    loads (several % here)."""
    from humrep_lab.motion.trajectory import Trajectory
    from humrep_lab.verify.verification import VerifySettings, verify
    from humrep_lab.verify.verify_kinetics import verification_loads

    from .test_verify_cli import exp_so3, make_pose

    def motion(t):
        w = np.stack([0.9 * np.sin(2 * np.pi * 0.8 * t), 0.3 * np.sin(2 * np.pi * 1.3 * t),
                      0.2 * np.cos(2 * np.pi * 0.5 * t)], axis=1)
        p = np.stack([0.15 * np.sin(2 * np.pi * 0.8 * t), 0.05 * np.cos(2 * np.pi * 1.1 * t),
                      1.3 + 0.1 * np.sin(2 * np.pi * 1.6 * t)], axis=1)
        return make_pose(exp_so3(w), p)

    t_d = np.arange(600) / 200.0
    t_a = np.arange(0.0, 3.0, 0.008)
    d = desired_traj().replace(humerus_length=0.31)
    np.testing.assert_allclose(motion(t_d), d.T_lab_humerus, atol=1e-12)   # the same motion
    res = verify(d, Trajectory(times=t_a, T_lab_humerus=motion(t_a)),
                 settings=VerifySettings(cutoff_hz=None, frame_fit="none"))
    assert abs(res.alignment.offset_s) < 1e-4
    errs = verification_loads(res, 0.31)[3]
    for name in ("axial_force", "bending_moment", "torsional_moment"):
        assert errs[name]["error_at_peak_pct"] < 1.0, name
        assert errs[name]["mae_pct"] < 1.0, name
