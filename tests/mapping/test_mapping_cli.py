"""``humrep map``: the JSON contract, exit codes, outputs and bad input; the JSON report."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from humrep_lab import __version__
from humrep_lab.cli import main
from humrep_lab.geometry import make_pose
from humrep_lab.mapping.report import trial_name, write_outputs
from humrep_lab.mapping.sweep import map_toolframes
from humrep_lab.motion import Trajectory
from humrep_lab.motion.formats.seed import read_joints, write_tool_frames
from humrep_lab.motion.io import write_trajectory
from humrep_lab.robot import fk

from .conftest import MODEL, hand_utilisation

CONTRACT = {"file", "frames", "seconds", "feasible", "cost", "max_vel_utilisation",
            "max_pos_err_mm", "max_rot_err_deg", "toolframe_index"}


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def strict_json(text: str):
    """json.loads that refuses NaN/Infinity (not JSON)."""
    def bad(name):
        raise ValueError(f"non-JSON constant {name}")
    return json.loads(text, parse_constant=bad)


def no_temp_files(folder: Path) -> None:
    left = [p.name for p in folder.iterdir() if p.name.startswith(".") or p.suffix == ".tmp"]
    assert left == []


def write_trial(path: Path, times, T, humerus_length=None) -> Path:
    write_trajectory(Trajectory(times=times, T_lab_humerus=T, humerus_length=humerus_length),
                     path)
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory, smooth, vigorous):
    d = tmp_path_factory.mktemp("map_inputs")
    tf = d / "tf.csv"
    write_tool_frames(tf, smooth.T_EE_H)
    fast = vigorous.slowed(1.0 / 3.0)
    n = 60
    far = make_pose(np.broadcast_to(np.diag([1.0, -1.0, -1.0]), (n, 3, 3)),
                    np.c_[np.linspace(0.0, 5.0, n), np.zeros(n), np.ones(n)])
    return {
        "tf": tf,
        "trial": write_trial(d / "S01_reach_01.csv", smooth.times, smooth.T_MC_H),
        "trial_sf": write_trial(d / "S01_reach_02.smoothFrames.txt", smooth.times,
                                smooth.T_MC_H),
        "fast": write_trial(d / "fast.csv", fast.times, fast.T_MC_H),
        "far": write_trial(d / "far.csv", np.arange(n) / 100.0, far),
        "dir": d,
    }


@pytest.fixture(scope="module")
def mapped_json(files, tmp_path_factory):
    """`humrep map TRIAL --toolframe TF --out DIR --json`, run once."""
    out = tmp_path_factory.mktemp("map_out")
    code = main(["map", str(files["trial"]), "--toolframe", str(files["tf"]), "--out", str(out),
                 "--json"])
    return code, out


def test_json_contract(files, smooth, capsys, tmp_path):
    code, out, err = run(capsys, "map", files["trial"], "--toolframe", files["tf"],
                         "--out", tmp_path, "--json")
    assert code == 0, err
    line = strict_json(out.strip().splitlines()[-1])
    assert set(line) == CONTRACT
    assert line["file"] == str(files["trial"])
    assert line["frames"] == len(smooth.times)
    assert line["feasible"] is True
    assert line["toolframe_index"] == 0
    assert line["max_pos_err_mm"] < 1e-6 and line["max_rot_err_deg"] < 1e-6
    assert 0 < line["max_vel_utilisation"] <= 1.0
    assert line["cost"] > 0 and line["seconds"] > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "S01_reach_01.joints.parquet", "S01_reach_01.joints.txt", "S01_reach_01.manifest.json",
        "S01_reach_01.mapping.json"]


def test_joints_file_replays_the_trial(files, smooth, mapped_json):
    code, out = mapped_json
    assert code == 0
    q = read_joints(out / "S01_reach_01.joints.txt")
    assert q.shape == (len(smooth.times), 6)
    report = strict_json((out / "S01_reach_01.mapping.json").read_text())
    T_R_MC = np.array(report["placement"]["T_R_MC"])
    np.testing.assert_allclose(T_R_MC[2, :3], [0.0, 0.0, 1.0], atol=1e-12)
    # the written joints (URDF rad, repr precision) put the humerus where the report says
    np.testing.assert_allclose(fk(MODEL, q) @ smooth.T_EE_H, T_R_MC @ smooth.T_MC_H,
                               atol=1e-9)
    u = hand_utilisation(q, smooth.times)
    assert report["max_vel_utilisation"] == pytest.approx(u.max(), abs=1e-6)
    for j in range(6):
        assert report["peak_vel_utilisation"][f"J{j + 1}"] == pytest.approx(u[:, j].max(),
                                                                             abs=1e-6)
    no_temp_files(out)


def test_report_contents(files, mapped_json):
    _, out = mapped_json
    report = strict_json((out / "S01_reach_01.mapping.json").read_text())
    assert report["humrep_lab_version"] == __version__
    s = report["settings"]
    assert s["max_utilisation"] == 1.0 and s["cost"]["multiplier"] == 7.0
    assert s["workspace"]["lower"] == [0.3, -1.5, -0.8]
    assert report["feasible"] is True and report["reasons"] == []
    assert report["min_slowdown"] == 1.0
    assert report["frames"] == 150 and report["duration_s"] == pytest.approx(1.49)
    assert report["outputs"] == ["S01_reach_01.joints.txt", "S01_reach_01.joints.parquet",
                                 "S01_reach_01.mapping.json", "S01_reach_01.manifest.json"]
    assert report["feasible_toolframes"] == [0]
    assert len(report["sweep"]) == 1 and report["sweep"][0]["feasible"] is True
    assert report["branch"]["index"] == 4 * report["branch"]["wrist"] \
        + 2 * report["branch"]["shoulder"] + report["branch"]["elbow"]
    assert "URDF" in report["joints_convention"]
    assert set(report["peak_time_s"]) == {f"J{k}" for k in range(1, 7)}


def test_text_output_and_smooth_frames_input(files, capsys, tmp_path):
    code, out, err = run(capsys, "map", files["trial_sf"], "--toolframe", files["tf"],
                         "--out", tmp_path)
    assert code == 0, err
    assert out.startswith("S01_reach_02.smoothFrames.txt: feasible")
    assert (tmp_path / "S01_reach_02.joints.txt").is_file()


def test_virtual_toolframes_added_to_the_sweep(files, capsys, tmp_path):
    code, out, err = run(capsys, "map", files["trial"], "--toolframe", files["tf"],
                         "--toolframes", 3, "--out", tmp_path, "--json")
    assert code == 0, err
    line = strict_json(out.strip().splitlines()[-1])
    report = strict_json((tmp_path / "S01_reach_01.mapping.json").read_text())
    assert len(report["sweep"]) == 4
    assert report["sweep"][1]["label"] == "virtual: proximal clamp, 0 deg"
    assert line["toolframe_index"] == report["toolframe_index"]
    assert line["toolframe_index"] in report["feasible_toolframes"]
    # the chosen frame is the cheapest feasible one
    costs = {k: x["cost"] for k, x in enumerate(report["sweep"]) if x["feasible"]}
    assert costs[line["toolframe_index"]] == min(costs.values())


def test_infeasible_exit_1_and_no_joints_written(files, capsys, tmp_path):
    code, out, err = run(capsys, "map", files["fast"], "--toolframe", files["tf"],
                         "--out", tmp_path, "--json")
    assert code == 1
    assert "Traceback" not in err
    line = strict_json(out.strip().splitlines()[-1])
    assert set(line) == CONTRACT and line["feasible"] is False
    assert line["max_vel_utilisation"] > 1.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fast.manifest.json",
                                                           "fast.mapping.json"]
    report = strict_json((tmp_path / "fast.mapping.json").read_text())
    assert report["feasible"] is False
    assert report["outputs"] == ["fast.mapping.json", "fast.manifest.json"]
    assert any("speed" in x for x in report["reasons"])
    assert report["min_slowdown"] == pytest.approx(report["max_vel_utilisation"], abs=1e-4)


def test_infeasible_text_output_names_the_slowdown(files, capsys, tmp_path):
    code, out, _ = run(capsys, "map", files["fast"], "--toolframe", files["tf"],
                       "--out", tmp_path)
    assert code == 1
    assert "NOT feasible" in out and "slow-down" in out


def test_out_of_reach_report_is_valid_json(files, capsys, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")            # no numpy All-NaN warning on stderr either
        code, out, err = run(capsys, "map", files["far"], "--toolframe", files["tf"],
                             "--out", tmp_path, "--json")
    assert code == 1, err
    assert "Traceback" not in err
    line = strict_json(out.strip().splitlines()[-1])
    assert line["feasible"] is False and line["max_vel_utilisation"] is None
    report = strict_json((tmp_path / "far.mapping.json").read_text())
    assert any("out of reach" in x for x in report["reasons"])
    assert report["min_slowdown"] is None
    assert not (tmp_path / "far.joints.txt").exists()
    no_temp_files(tmp_path)


def bad_case(kind: str, files: dict, d: Path) -> list[str]:
    trial, tf = str(files["trial"]), str(files["tf"])
    if kind == "non-rigid tool frame":
        p = d / "scaled.csv"
        T = np.eye(4)
        T[:3, :3] *= 1.05
        p.write_text(",".join(repr(v) for v in T.ravel()) + "\n")
        return [trial, "--toolframe", str(p)]
    if kind == "NaN frame":
        lines = files["trial"].read_text().splitlines()
        k = next(i for i, ln in enumerate(lines) if ln and ln[0].isdigit()) + 10
        cells = lines[k].split(",")
        cells[2] = "nan"                                  # hum_py of one frame
        lines[k] = ",".join(cells)
        p = d / "nan_trial.csv"
        p.write_text("\n".join(lines) + "\n")
        return [str(p), "--toolframe", tf]
    if kind == "NaN frame smoothFrames":
        lines = files["trial_sf"].read_text().splitlines()
        cells = lines[7].split(",")
        cells[5] = "NaN"
        lines[7] = ",".join(cells)
        p = d / "nan_trial.smoothFrames.txt"
        p.write_text("\n".join(lines) + "\n")
        return [str(p), "--toolframe", tf]
    if kind == "empty trial":
        p = d / "empty.csv"
        p.write_text("")
        return [str(p), "--toolframe", tf]
    if kind == "empty smoothFrames":
        p = d / "empty.smoothFrames.txt"
        p.write_text("")
        return [str(p), "--toolframe", tf]
    if kind == "empty tool frame":
        p = d / "empty_tf.csv"
        p.write_text("\n")
        return [trial, "--toolframe", str(p)]
    if kind == "missing trial":
        return [str(d / "nope.csv"), "--toolframe", tf]
    if kind == "missing tool frame":
        return [trial, "--toolframe", str(d / "nope_tf.csv")]
    if kind == "no tool frame":
        return [trial]
    if kind == "toolframes not a multiple of 3":
        return [trial, "--toolframes", "4"]
    if kind == "two frames":
        p = write_trial(d / "two.csv", np.array([0.0, 0.01]),
                        np.stack([np.eye(4), np.eye(4)]))
        return [str(p), "--toolframe", tf]
    raise AssertionError(kind)


BAD = ["non-rigid tool frame", "NaN frame", "NaN frame smoothFrames", "empty trial",
       "empty smoothFrames", "empty tool frame", "missing trial", "missing tool frame",
       "no tool frame", "toolframes not a multiple of 3", "two frames"]


@pytest.mark.parametrize("kind", BAD)
def test_bad_input_is_one_line_exit_2(kind, files, capsys, tmp_path):
    inputs = tmp_path / "in"
    inputs.mkdir()
    out_dir = tmp_path / "out"
    argv = bad_case(kind, files, inputs)
    code, out, err = run(capsys, "map", *argv, "--out", out_dir, "--json")
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    assert not out_dir.exists() or list(out_dir.iterdir()) == []


def test_write_outputs_directly_is_atomic_and_strict(smooth, tmp_path):
    sweep = map_toolframes(smooth.times, smooth.T_MC_H, smooth.T_EE_H[None], ("measured",))
    report = write_outputs(sweep, "a/b/UEK_015_JJ_01.smoothFrames.txt", tmp_path)
    assert report["file"] == "a/b/UEK_015_JJ_01.smoothFrames.txt"
    text = (tmp_path / "UEK_015_JJ_01.mapping.json").read_text()
    assert strict_json(text) == json.loads(json.dumps(report))
    no_temp_files(tmp_path)
    # infeasible results: the joints are written only on request
    forced = write_outputs(sweep, "x.csv", tmp_path, write_joints_when_infeasible=True)
    assert forced["outputs"][0] == "x.joints.txt"


@pytest.mark.parametrize(("path", "name"), [
    ("a/b/UEK_015_JJ_01.smoothFrames.txt", "UEK_015_JJ_01"),
    ("t._V3D.c3d.txt", "t"), ("t.csv", "t"), ("t.parquet", "t"), ("dir/t.amc", "t"),
    ("t.c3d", "t"), ("t.txt", "t"), (".csv", ".csv")])
def test_trial_name(path, name):
    assert trial_name(path) == name


def test_out_of_reach_text_output(files, capsys, tmp_path):
    code, out, _ = run(capsys, "map", files["far"], "--toolframe", files["tf"], "--out", tmp_path)
    assert code == 1
    assert "NOT feasible" in out and "out of reach" in out
    assert "slow-down" not in out                 # no slow-down fixes an unreachable trial
