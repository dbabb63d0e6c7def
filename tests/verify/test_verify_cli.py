"""``humrep verify`` through its own ``register``: files, JSON contract, exit codes, errors."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pandas as pd
import pytest

from humrep_lab.errors import HumrepError
from humrep_lab.geometry import exp_so3, interpolate_poses, inv, make_pose, rot_z
from humrep_lab.motion.io import write_trajectory
from humrep_lab.motion.trajectory import Trajectory
from humrep_lab.verify.cli import register
from humrep_lab.verify.signals import AXES, VARIABLES

KEYS = {"desired", "achieved", "frames", "window", "alignment", "axes", "nmae_percent",
        "goals_percent", "pass", "settings", "humrep_lab_version"}


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="humrep")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


def desired_traj() -> Trajectory:
    t = np.arange(600) / 200.0
    w = np.stack([0.9 * np.sin(2 * np.pi * 0.8 * t), 0.3 * np.sin(2 * np.pi * 1.3 * t),
                  0.2 * np.cos(2 * np.pi * 0.5 * t)], axis=1)
    p = np.stack([0.15 * np.sin(2 * np.pi * 0.8 * t), 0.05 * np.cos(2 * np.pi * 1.1 * t),
                  1.3 + 0.1 * np.sin(2 * np.pi * 1.6 * t)], axis=1)
    tho = np.tile(make_pose(np.column_stack([[0, 1, 0], [0, 0, 1], [1, 0, 0]]), [0, 0, 1.2]),
                  (len(t), 1, 1))
    return Trajectory(times=t, T_lab_humerus=make_pose(exp_so3(w), p), T_lab_thorax=tho)


@pytest.fixture
def files(tmp_path):
    d = desired_traj()
    write_trajectory(d, tmp_path / "UEK_001_JJ_01.parquet")
    ta = np.arange(0.0, 3.2, 0.008)
    G = make_pose(rot_z(0.5), [0.3, 0.1, 0.0])
    Ta = inv(G) @ interpolate_poses(d.times, d.T_lab_humerus, ta - 0.03)
    write_trajectory(Trajectory(times=ta, T_lab_humerus=Ta), tmp_path / "tracked.csv")
    return tmp_path


def test_trajectory_run_writes_the_contract(files, capsys):
    out = files / "out"
    rc = run(["verify", "--desired", str(files / "UEK_001_JJ_01.parquet"),
              "--achieved", str(files / "tracked.csv"), "--out", str(out), "--json"])
    assert rc == 0
    line = json.loads(capsys.readouterr().out.strip())
    assert line["all_pass"] and set(line["pass"]) == set(VARIABLES)
    doc = json.loads((out / "verification.json").read_text())
    assert set(doc) >= KEYS
    assert set(doc["window"]) == {"start_s", "end_s"}
    assert set(doc["alignment"]) == {"offset_s", "rate", "yaw_deg", "translation_m",
                                     "correlation"}
    assert len(doc["alignment"]["translation_m"]) == 3
    assert doc["alignment"]["offset_s"] == pytest.approx(0.03, abs=1e-3)
    assert doc["alignment"]["yaw_deg"] == pytest.approx(np.degrees(0.5), abs=0.05)
    assert doc["axes"] == "thorax"
    assert set(doc["nmae_percent"]) == set(VARIABLES)
    for var in VARIABLES:
        assert set(doc["nmae_percent"][var]) == {*AXES, "magnitude_of_difference",
                                                 "difference_of_magnitudes"}
    assert doc["goals_percent"] == {"pose": 5, "velocity": 10, "acceleration": 15}
    sig = pd.read_parquet(out / "signals.parquet")
    # the whole compared record, the statistics window marked (the trimmed ends for plots)
    assert int(sig["in_window"].sum()) == doc["frames"] and len(sig) > doc["frames"]
    win = sig[sig["in_window"]]
    expected = {"t"} | {f"{s}_{v}_{a}" for s in ("desired", "achieved") for v in VARIABLES
                        for a in AXES} | {f"{s}_hum_r{i}{j}" for s in ("desired", "achieved")
                                          for i in (1, 2, 3) for j in (1, 2, 3)} | {
        f"{s}_hum_p{c}" for s in ("desired", "achieved") for c in "xyz"}
    assert expected <= set(sig.columns)
    assert win["t"].iloc[0] == pytest.approx(doc["window"]["start_s"])
    assert win["t"].iloc[-1] == pytest.approx(doc["window"]["end_s"])
    # humerus poses in the file are rotations in the lab
    R = sig[[f"achieved_hum_r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]].to_numpy()
    R = R.reshape(-1, 3, 3)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-9)


def test_joint_parquet_needs_mapping_then_works(files, capsys):
    from humrep_lab.robot import fk, m20ia

    t = np.arange(0.0, 3.2, 0.008)
    q = np.array([0.1, 0.3, -0.2, 0.4, -0.6, 0.5]) + 0.2 * np.sin(
        2 * np.pi * np.outer(t, [0.5, 0.7, 0.9, 1.1, 0.6, 0.8]))
    frame = pd.DataFrame({"t": t, **{f"q{k + 1}": q[:, k] for k in range(6)},
                          **{f"qd{k + 1}": 0 * q[:, k] for k in range(6)}})
    frame.to_parquet(files / "sim.parquet", index=False)
    T_R_MC = make_pose(rot_z(0.8), [1.2, -0.3, -0.9])
    T_EE_H = make_pose(np.eye(3), [0.0, 0.0, 0.2])
    T_lab = inv(T_R_MC) @ fk(m20ia(), q, T_EE_H)
    td = np.arange(0, 3.0, 0.005)
    write_trajectory(Trajectory(times=td, T_lab_humerus=interpolate_poses(t, T_lab, td + 0.1)),
                     files / "des.parquet")
    args = ["verify", "--desired", str(files / "des.parquet"), "--achieved",
            str(files / "sim.parquet"), "--out", str(files / "o2")]
    with pytest.raises(HumrepError, match="--mapping"):
        run(args)
    (files / "m.mapping.json").write_text(json.dumps(
        {"placement": {"T_R_MC": T_R_MC.tolist()}, "T_EE_H": T_EE_H.tolist()}))
    assert run([*args, "--mapping", str(files / "m.mapping.json")]) == 0
    text = capsys.readouterr().out
    assert "position" in text and "wrote" in text
    doc = json.loads((files / "o2" / "verification.json").read_text())
    assert doc["axes"] == "lab" and doc["alignment"]["offset_s"] == pytest.approx(0.1, abs=1e-3)


def test_failed_goal_exits_1(files, capsys):
    d = desired_traj()
    scaled = make_pose(exp_so3(0.7 * np.stack([0.9 * np.sin(2 * np.pi * 0.8 * d.times),
                                               0 * d.times, 0 * d.times], 1)),
                       d.T_lab_humerus[:, :3, 3] * 0.8)
    write_trajectory(Trajectory(times=d.times, T_lab_humerus=scaled), files / "bad.csv")
    rc = run(["verify", "--desired", str(files / "UEK_001_JJ_01.parquet"), "--achieved",
              str(files / "bad.csv"), "--out", str(files / "o3"), "--json"])
    assert rc == 1
    assert not json.loads(capsys.readouterr().out)["all_pass"]
    assert (files / "o3" / "verification.json").exists()


def test_bad_inputs_are_humrep_errors(files):
    with pytest.raises(HumrepError, match="no such file"):
        run(["verify", "--desired", str(files / "nope.csv"), "--achieved",
             str(files / "tracked.csv"), "--out", str(files / "o4")])
    with pytest.raises(HumrepError, match="no such file"):
        run(["verify", "--desired", str(files / "UEK_001_JJ_01.parquet"), "--achieved",
             str(files / "tracked.csv"), "--mapping", str(files / "none.json"),
             "--out", str(files / "o4")])
    (files / "junk.json").write_text("{}")
    with pytest.raises(HumrepError, match="not a mapping report"):
        run(["verify", "--desired", str(files / "UEK_001_JJ_01.parquet"), "--achieved",
             str(files / "tracked.csv"), "--mapping", str(files / "junk.json"),
             "--out", str(files / "o4")])
    assert not (files / "o4").exists()
