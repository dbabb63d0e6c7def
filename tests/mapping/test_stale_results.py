"""Stale results never reach the robot: a run's outputs are one unit vouched for by a manifest.

The scenarios are the ones a fault campaign found: an infeasible ``map`` into a folder holding an
earlier feasible run, joints copied in from another run, a run killed while writing (kill -9:
no cleanup code runs), a failed ``program`` over an earlier valid one, and commands whose output
is their own input.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from humrep_lab.cli import main
from humrep_lab.fileio import atomic_write, is_temporary, remove_orphans
from humrep_lab.manifest import StaleResultError, read_manifest
from humrep_lab.mapping.library import find_trials
from humrep_lab.motion import Trajectory
from humrep_lab.motion.formats.seed import write_tool_frames
from humrep_lab.motion.io import write_trajectory

REPO = Path(__file__).resolve().parents[2]


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def trial(path: Path, times, T) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_trajectory(Trajectory(times=times, T_lab_humerus=T), path)
    return path


@pytest.fixture
def case(tmp_path, smooth, vigorous):
    """The same trial name twice: feasible (a/) and too fast to place (b/), one tool frame."""
    tf = tmp_path / "tf.csv"
    write_tool_frames(tf, smooth.T_EE_H)
    fast = vigorous.slowed(1.0 / 3.0)
    return {"tf": tf, "out": tmp_path / "out", "prog": tmp_path / "prog",
            "good": trial(tmp_path / "a" / "S01_JJ_01.csv", smooth.times, smooth.T_MC_H),
            "bad": trial(tmp_path / "b" / "S01_JJ_01.csv", fast.times, fast.T_MC_H)}


def test_infeasible_map_retires_the_earlier_unit_and_program_refuses_it(case, capsys):
    out = case["out"]
    assert run(capsys, "map", case["good"], "--toolframe", case["tf"], "--out", out)[0] == 0
    man = read_manifest(out, "S01_JJ_01", kind="map")
    assert man.feasible and set(man.files) == {
        "S01_JJ_01.joints.txt", "S01_JJ_01.joints.parquet", "S01_JJ_01.mapping.json"}
    code, _, err = run(capsys, "program", out, "--out", case["prog"])
    assert code == 0, err
    assert (case["prog"] / "S01_JJ_01.LS").exists()

    # the same name, now infeasible: no earlier joints survive beside the new report
    assert run(capsys, "map", case["bad"], "--toolframe", case["tf"], "--out", out)[0] == 1
    assert sorted(p.name for p in out.iterdir()) == ["S01_JJ_01.manifest.json",
                                                      "S01_JJ_01.mapping.json"]
    assert read_manifest(out, "S01_JJ_01", kind="map").feasible is False
    code, _, err = run(capsys, "program", out, "--out", case["prog"])
    assert code == 2 and "not feasible" in err and err.count("\n") == 1
    # ... and the program from the earlier run is gone: `program check` cannot pass it
    assert not (case["prog"] / "S01_JJ_01.LS").exists()
    assert not (case["prog"] / "S01_JJ_01_INIT.LS").exists()
    code, _, err = run(capsys, "program", "check", case["prog"] / "S01_JJ_01.LS")
    assert code == 2 and "S01_JJ_01.LS" in err


def test_joints_from_another_run_or_a_half_replaced_unit_are_refused(case, capsys, tmp_path):
    out, other = case["out"], tmp_path / "other"
    for d in (out, other):
        assert run(capsys, "map", case["good"], "--toolframe", case["tf"], "--out", d)[0] == 0
    # joints of a different run (here: the same trial at another placement) copied in
    rep = json.loads((other / "S01_JJ_01.mapping.json").read_text())
    q = np.loadtxt(other / "S01_JJ_01.joints.txt", delimiter=",")
    from humrep_lab.motion.formats.seed import write_joint_table
    write_joint_table(out / "S01_JJ_01.joints.parquet", np.arange(len(q)) * 0.01, q[::-1])
    code, _, err = run(capsys, "program", out, "--out", case["prog"])
    assert code == 2 and "S01_JJ_01.joints.parquet" in err and "differs" in err
    # a bare joints file of a map run is checked against the same manifest
    code, _, err = run(capsys, "program", out / "S01_JJ_01.joints.parquet",
                       "--out", case["prog"])
    assert code == 2 and "differs" in err
    # the manifest gone (a run killed between retiring it and writing the new one)
    (other / "S01_JJ_01.manifest.json").unlink()
    code, _, err = run(capsys, "program", other, "--out", case["prog"])
    assert code == 2 and "no manifest" in err
    assert rep["feasible"] is True


def test_a_failed_program_retires_the_earlier_program(case, capsys, tmp_path):
    out = case["out"]
    assert run(capsys, "map", case["good"], "--toolframe", case["tf"], "--out", out)[0] == 0
    assert run(capsys, "program", out, "--out", case["prog"])[0] == 0
    ls = case["prog"] / "S01_JJ_01.LS"
    assert run(capsys, "program", "check", ls)[0] == 0
    # an edited program of ours no longer matches its manifest
    ls.write_bytes(ls.read_bytes().replace(b"CNT100", b"CNT50 "))
    code, _, err = run(capsys, "program", "check", ls)
    assert code == 2 and "differs" in err
    # a program run that fails (here: the input was corrupted) leaves no program behind
    (out / "S01_JJ_01.mapping.json").write_text("{}")
    code, _, err = run(capsys, "program", out, "--out", case["prog"])
    assert code == 2 and "S01_JJ_01.mapping.json" in err
    assert sorted(p.name for p in case["prog"].iterdir()) == []


def test_long_trial_names_give_valid_programs_with_the_init_suffix(smooth, capsys, tmp_path):
    tf = tmp_path / "tf.csv"
    write_tool_frames(tf, smooth.T_EE_H)
    name = "UEK_015_JJ_free_very_long_trial_name_from_the_lab_01"
    t = trial(tmp_path / f"{name}.csv", smooth.times, smooth.T_MC_H)
    assert run(capsys, "map", t, "--toolframe", tf, "--out", tmp_path / "m")[0] == 0
    code, out, err = run(capsys, "program", tmp_path / "m", "--out", tmp_path / "p")
    assert code == 0, err
    files = json.loads(out)["files"]
    assert all(len(Path(f).stem) <= 36 for f in files) and files[0].endswith("_INIT.LS")
    for f in files:
        assert run(capsys, "program", "check", tmp_path / "p" / f)[0] == 0


KILLER = """
import os, signal, sys
from humrep_lab.fileio import atomic_write
with atomic_write(sys.argv[1]) as f:
    f.write("half a result")
    f.flush()
    os.kill(os.getpid(), signal.SIGKILL)
"""


def test_kill_9_while_writing_leaves_no_orphan_after_the_next_run(tmp_path):
    target = tmp_path / "S01_JJ_01.csv"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-c", KILLER, str(target)], env=env, timeout=120)
    assert proc.returncode == -signal.SIGKILL
    (orphan,) = list(tmp_path.iterdir())
    assert is_temporary(orphan) and not target.exists()
    # readers do not take it for a trial
    assert find_trials(tmp_path) == []
    # the next write into the folder removes it (its process is gone) ...
    with atomic_write(tmp_path / "next.txt") as f:
        f.write("x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["next.txt"]


def test_a_live_writers_temporary_is_left_alone(tmp_path):
    with atomic_write(tmp_path / "a.txt") as f:
        f.write("in progress")
        f.flush()
        assert remove_orphans(tmp_path) == []          # our own process: still writing
        (tmp,) = [p for p in tmp_path.iterdir()]
        assert is_temporary(tmp)
    assert (tmp_path / "a.txt").read_text() == "in progress"


def test_outputs_onto_their_input_are_refused(case, capsys):
    out = case["out"]
    assert run(capsys, "map", case["good"], "--toolframe", case["tf"], "--out", out)[0] == 0
    assert run(capsys, "program", out, "--out", case["prog"])[0] == 0
    ls = case["prog"] / "S01_JJ_01.LS"
    before = ls.read_bytes()
    code, _, err = run(capsys, "simulate", ls, "--out", ls)
    assert code == 2 and "input" in err and ls.read_bytes() == before
    src = case["good"]
    before = src.read_bytes()
    code, _, err = run(capsys, "motion", "convert", src, "--out", src)
    assert code == 2 and "input" in err and src.read_bytes() == before


def test_manifest_of_another_kind_is_refused(case, capsys):
    out = case["out"]
    assert run(capsys, "map", case["good"], "--toolframe", case["tf"], "--out", out)[0] == 0
    with pytest.raises(StaleResultError, match="expected program"):
        read_manifest(out, "S01_JJ_01", kind="program")
