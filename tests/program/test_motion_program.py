"""Motion programs from mapped trajectories: waypoints, timing, TP programs, and the
``humrep program``, ``program check`` and ``simulate`` commands."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from humrep_lab.cli import main
from humrep_lab.errors import HumrepError
from humrep_lab.geometry import log_so3, make_pose, rot_y
from humrep_lab.manifest import write_manifest
from humrep_lab.motion.formats.seed import write_joints, write_tool_frames
from humrep_lab.program.motion_program import ProgramSettings, build_program, to_tp
from humrep_lab.robot import fanuc_to_urdf, fk, m20ia, velocity_utilisation
from instruments.fanuc.ls import parse_ls, validate, write_ls
from instruments.fanuc.tp import Instruction

MODEL = m20ia()
T_EE_H = make_pose(rot_y(np.pi / 2), [0.0, 0.05, 0.18])


def mapped(n: int = 400, rate: float = 200.0):
    """A smooth joint trajectory (URDF) as a mapping would give, and its times."""
    t = np.arange(n) / rate
    base = np.radians([10.0, 20.0, -10.0, 30.0, -60.0, 45.0])
    amp = np.radians([15.0, 10.0, 12.0, 25.0, 20.0, 30.0])
    freq = np.array([0.7, 0.9, 1.1, 1.3, 0.8, 1.2])
    return t, fanuc_to_urdf(base + amp * np.sin(2 * np.pi * freq * t[:, None]))


@pytest.fixture(scope="module")
def program():
    t, q = mapped()
    mp = build_program(t, q, T_EE_H, 0.3, "TEST_PROG", ProgramSettings(min_segment_s=0.0))
    return t, q, mp


def test_default_segments_are_never_shorter_than_the_planner_line_time():
    from instruments.fanuc.controller_model import ControllerSettings, simulate

    t, q = mapped()
    line = ControllerSettings().min_segment_s
    mp = build_program(t, q, T_EE_H, 0.3, "TEST_PROG")
    assert ProgramSettings().min_segment == line
    assert mp.durations_s.min() >= line - 1e-12
    # whole ticks without drift: every waypoint within half a tick of its recorded time
    cum = np.concatenate([[0.0], np.cumsum(mp.durations_s)])
    assert np.abs(cum - (mp.times - mp.times[0])).max() <= 0.004 + 1e-12
    assert mp.timing_error_s <= 0.004 + 1e-12
    # and the planner's own model then predicts no line falls behind for processing
    run = simulate(to_tp(mp)[0])
    assert not any("min_segment" in tags for tags in run.segment_limited_by)
    dense = build_program(t, q, T_EE_H, 0.3, "TEST_PROG", ProgramSettings(min_segment_s=0.0))
    assert dense.durations_s.min() < line


def test_j_move_path_errors_follow_joint_interpolation():
    from humrep_lab.program.subsample import path_errors

    t, q = mapped()
    mp = build_program(t, q, T_EE_H, 0.3, "TEST_PROG")
    idx = mp.indices
    err = mp.subsample.errors.path
    # independent: one frame between two waypoints, joints interpolated by hand, then FK
    k = int(np.flatnonzero(np.diff(idx) > 1)[len(idx) // 2])
    i = idx[k] + 1
    w = (t[i] - t[idx[k]]) / (t[idx[k + 1]] - t[idx[k]])
    q_i = (1 - w) * q[idx[k]] + w * q[idx[k + 1]]
    T_hat, T_true = fk(MODEL, q_i, T_EE_H), fk(MODEL, q[i], T_EE_H)
    assert err[i, 0] == pytest.approx(np.linalg.norm(T_hat[:3, 3] - T_true[:3, 3]), rel=1e-9)
    np.testing.assert_array_equal(err[idx], 0.0)
    # not the straight-line (Cartesian) interpolation
    cart = path_errors(t, fk(MODEL, q, T_EE_H), 0.3, idx)
    assert np.abs(cart - err).max() > 1e-5


def test_waypoints_and_timing(program):
    t, q, mp = program
    n = len(t)
    assert len(mp.q) == n - int(np.floor(0.8 * n))
    assert mp.indices[0] == 0 and mp.indices[-1] == n - 1
    np.testing.assert_array_equal(mp.q, q[mp.indices])
    ticks = mp.durations_s / 0.008
    np.testing.assert_allclose(ticks, np.round(ticks), atol=1e-9)          # whole ITP ticks
    cum = np.cumsum(mp.durations_s)
    assert np.abs(cum - (t[mp.indices[1:]] - t[0])).max() <= mp.timing_error_s + 1e-12
    assert mp.timing_error_s <= 0.008                                       # bounded drift
    # no segment is faster than the joint speed limits allow
    u = velocity_utilisation(np.diff(mp.q, axis=0) / mp.durations_s[:, None], MODEL.limits)
    assert u.max() <= 1.0 + 1e-9


def test_tp_programs(program):
    _, _, mp = program
    main_p, init = to_tp(mp)
    assert init.name == "TEST_PROG_INIT" and main_p.name == "TEST_PROG"
    assert isinstance(main_p.body[0], Instruction) and main_p.body[0].text == "UTOOL_NUM=1"
    motions = main_p.motions()
    assert len(motions) == len(mp.q)
    assert motions[0].cnt is None and motions[0].unit == "%"            # settle on the start
    assert motions[-1].cnt is None                                       # end at rest
    assert all(m.cnt == 100 and m.unit == "sec" and m.kind == "J" for m in motions[1:-1])
    np.testing.assert_allclose([m.speed for m in motions[1:]], mp.durations_s, atol=1e-9)
    # positions in the controller's convention: J3 = θ3 - θ2, degrees
    j = main_p.joint_targets_deg()
    q_back = fanuc_to_urdf(np.radians(j))
    np.testing.assert_allclose(q_back, mp.q, atol=np.radians(1e-6))
    np.testing.assert_allclose(init.joint_targets_deg()[0], j[0], atol=0)
    assert validate(main_p, init=init).ok
    assert parse_ls(write_ls(main_p)) == main_p                          # round trip


def test_speed_timing_like_the_reference():
    t, q = mapped(200)
    mp = build_program(t, q, T_EE_H, 0.3, "SPEED_PROG",
                       ProgramSettings(timing="speed", speed_multiplier=1.2))
    main_p, _ = to_tp(mp)
    motions = main_p.motions()[1:]
    assert all(m.kind == "L" and m.unit == "deg/sec" for m in motions)
    R = fk(MODEL, mp.q, T_EE_H)[:, :3, :3]
    dangle = np.degrees(np.linalg.norm(log_so3(R[1:] @ np.swapaxes(R[:-1], 1, 2)), axis=1))
    expected = np.maximum(np.round(1.2 * dangle / np.diff(mp.times)), 1.0)
    np.testing.assert_allclose([m.speed for m in motions], expected, atol=0)


def test_uniform_and_settings_errors():
    t, q = mapped(101)
    mp = build_program(t, q, T_EE_H, 0.3, "UNI", ProgramSettings(uniform=True))
    assert set(np.diff(mp.indices)) == {5}
    with pytest.raises(HumrepError, match="keep"):
        ProgramSettings(keep=1.5)
    with pytest.raises(HumrepError, match="cnt"):
        ProgramSettings(cnt=120)
    with pytest.raises(HumrepError, match="joints"):
        build_program(t, q[:, :5], T_EE_H, 0.3, "BAD")
    with pytest.raises(HumrepError):
        build_program(t, q, T_EE_H, 0.3, "1BAD NAME")


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def mapping_dir(tmp_path_factory):
    """A folder laid out like `humrep map` output: joints parquet + mapping report."""
    d = tmp_path_factory.mktemp("mapping")
    t, q = mapped()
    pd.DataFrame({"t": t, **{f"q{k + 1}": q[:, k] for k in range(6)}}).to_parquet(
        d / "trial.joints.parquet", index=False)
    write_joints(d / "trial.joints.txt", q)
    (d / "trial.mapping.json").write_text(json.dumps({
        "file": "trial.csv", "T_EE_H": T_EE_H.tolist(), "humerus_length_m": 0.3,
        "feasible": True, "placement": {"T_R_MC": np.eye(4).tolist()}}))
    write_manifest(d, "trial", "map",
                   ["trial.joints.parquet", "trial.joints.txt", "trial.mapping.json"],
                   feasible=True, settings={})
    return d


def test_program_command_writes_valid_programs(capsys, mapping_dir, tmp_path):
    code, out, _ = run(capsys, "program", mapping_dir, "--out", tmp_path, "--name", "JJ_TEST")
    assert code == 0
    summary = json.loads(out)
    assert summary["valid"] and summary["files"] == ["JJ_TEST_INIT.LS", "JJ_TEST.LS"]
    raw = (tmp_path / "JJ_TEST.LS").read_bytes()
    assert b"\r\n" in raw and b"\n" not in raw.replace(b"\r\n", b"")     # CRLF only
    report = json.loads((tmp_path / "JJ_TEST.program.json").read_text())
    assert report["points_kept"] == summary["points_kept"] == len(report["indices"])
    assert report["settings"]["keep"] == 0.2 and "humrep_lab_version" in report

    code, out, _ = run(capsys, "program", "check", tmp_path / "JJ_TEST.LS")
    assert code == 0 and json.loads(out)["valid"]
    # a tampered program (J5 beyond its 140° limit) fails the check with exit code 1
    text = (tmp_path / "JJ_TEST.LS").read_text()
    bad = tmp_path / "BROKEN.LS"
    start = text.index("J5=")
    end = text.index("deg", start)
    tampered = text[:start] + "J5=  170.000000 " + text[end:]
    bad.write_text(tampered.replace("/PROG  JJ_TEST", "/PROG  BROKEN"))
    code, out, _ = run(capsys, "program", "check", bad)
    assert code == 1 and not json.loads(out)["valid"]

    code, out, _ = run(capsys, "simulate", tmp_path / "JJ_TEST.LS", "--out",
                       tmp_path / "achieved.parquet", "--json")
    assert code == 0
    sim = json.loads(out)
    assert sim["achieved_duration_s"] >= sim["programmed_duration_s"] - 0.05
    assert "tracking_vs_mapped" in sim and "tracking_vs_mapped_time_scaled" in sim
    achieved = pd.read_parquet(tmp_path / "achieved.parquet")
    assert list(achieved.columns[:7]) == ["t", "q1", "q2", "q3", "q4", "q5", "q6"]
    np.testing.assert_allclose(np.diff(achieved["t"].to_numpy()), 0.008, atol=1e-9)


def test_program_from_a_bare_joints_file(capsys, mapping_dir, tmp_path):
    tf = tmp_path / "tf.csv"
    write_tool_frames(tf, T_EE_H[None])
    code, out, _ = run(capsys, "program", mapping_dir / "trial.joints.txt", "--rate", "200",
                       "--toolframe", tf, "--out", tmp_path, "--uniform", "--keep", "0.25")
    assert code == 0 and json.loads(out)["valid"]


@pytest.mark.parametrize("argv", [
    ["program", "/nonexistent/dir.joints.parquet", "--out", "{tmp}"],
    ["program", "{tmp}", "--out", "{tmp}"],                      # folder without a report
    ["program", "check"],
    ["program", "check", "/nonexistent.LS"],
    ["simulate", "/nonexistent.LS", "--out", "{tmp}/x.parquet"],
])
def test_bad_input_is_one_line_and_exit_2(capsys, tmp_path, argv):
    code, out, err = run(capsys, *[a.replace("{tmp}", str(tmp_path)) for a in argv])
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("error:")



def test_min_segment_drops_close_waypoints_and_keeps_the_ends():
    from humrep_lab.program.motion_program import spaced

    times = np.arange(20) * 0.005
    idx = np.array([0, 1, 2, 6, 7, 12, 13, 19])
    out = spaced(times, idx, 0.024)
    assert out[0] == 0 and out[-1] == 19
    assert np.all(np.diff(times[out]) >= 0.024 - 1e-12)
    assert set(out) <= set(idx)
    t, q = mapped()
    mp = build_program(t, q, T_EE_H, 0.3, "SPACED", ProgramSettings(min_segment_s=0.024))
    assert np.diff(mp.times).min() >= 0.024 - 1e-12
    np.testing.assert_array_equal(mp.subsample.indices, mp.indices)   # errors of what is kept
    with pytest.raises(HumrepError, match="min_segment_s"):
        ProgramSettings(min_segment_s=-0.01)


def test_speed_timing_in_mm_per_second_like_the_linear_writer():
    t, q = mapped(200)
    mp = build_program(t, q, T_EE_H, 0.3, "LIN_PROG",
                       ProgramSettings(timing="speed", speed_unit="mm/sec"))
    main_p, _ = to_tp(mp)
    motions = main_p.motions()[1:]
    assert all(m.kind == "L" and m.unit == "mm/sec" for m in motions)
    p = fk(MODEL, mp.q, T_EE_H)[:, :3, 3]
    expected = np.maximum(np.round(1000 * np.linalg.norm(np.diff(p, axis=0), axis=1)
                                   / np.diff(mp.times)), 1.0)
    np.testing.assert_allclose([m.speed for m in motions], expected, atol=0)
    with pytest.raises(HumrepError, match="speed_unit"):
        ProgramSettings(speed_unit="in/sec")  # type: ignore[arg-type]


def test_program_check_names_the_lines_the_model_predicts_to_fall_behind(capsys, mapping_dir,
                                                                         tmp_path):
    code, _, _ = run(capsys, "program", mapping_dir, "--out", tmp_path, "--name", "DENSE",
                     "--min-segment-ms", "0", "--waypoints", "nonuniform")
    assert code == 0
    code, out, _ = run(capsys, "program", "check", tmp_path / "DENSE.LS")
    doc = json.loads(out)
    assert code == 0 and doc["valid"]                   # a warning, not an error
    behind = doc["predicted"]["lines_behind"]
    assert behind and doc["predicted"]["achieved_s"] > doc["predicted"]["programmed_s"]
    # every named line is one of the short segments (< the 24 ms line time)
    from instruments.fanuc.ls import load_ls

    prog = load_ls(tmp_path / "DENSE.LS")
    by_line = {m.line: m for m in prog.motions()}
    assert any(f"line {behind[0]}:" in w and "line processing" in w for w in doc["warnings"])
    assert min(by_line[n].speed for n in behind) < 0.024
    # the default program asks for nothing the model cannot do: no line falls behind
    code, _, _ = run(capsys, "program", mapping_dir, "--out", tmp_path, "--name", "SPACED")
    code, out, _ = run(capsys, "program", "check", tmp_path / "SPACED.LS")
    spaced_doc = json.loads(out)
    assert not [w for w in spaced_doc["warnings"] if "line processing" in w]


def test_waypoints_are_chosen_by_predicted_replay(capsys, mapping_dir, tmp_path):
    from humrep_lab.program.choose import CANDIDATES, choose_waypoints, predicted_score

    t, q = mapped()
    mp, choice = choose_waypoints(t, q, T_EE_H, 0.3, "CHOSEN")
    table = choice["candidates"]
    assert set(table) <= set(CANDIDATES) and len(table) >= 2
    assert table[choice["chosen"]]["score"] == min(v["score"] for v in table.values())
    assert choice["chosen"] in choice["reason"]
    # the record is the chosen program's own prediction (recomputed independently)
    again = predicted_score(t, q, mp, MODEL)
    assert again["score"] == table[choice["chosen"]]["score"]
    # scored at its worst line time, the planner's among them
    from humrep_lab.program.choose import LINE_TIMES_S
    from instruments.fanuc.controller_model import ControllerSettings

    assert LINE_TIMES_S[0] == ControllerSettings().min_segment_s
    assert all(v["score"] >= v["planner_score"] for v in table.values())
    code, out, _ = run(capsys, "program", mapping_dir, "--out", tmp_path, "--name", "AUTO")
    assert code == 0 and json.loads(out)["waypoints"].startswith(choice["chosen"])
    doc = json.loads((tmp_path / "AUTO.program.json").read_text())
    assert doc["waypoint_choice"]["chosen"] == choice["chosen"]
