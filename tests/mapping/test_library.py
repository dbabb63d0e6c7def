"""Library mode: the tool-frame recommendation and ``humrep library map`` on a small folder."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pandas as pd
import pytest

from humrep_lab import __version__
from humrep_lab.cli import main
from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import make_pose, rot_y
from humrep_lab.mapping.library import find_trials, map_library, recommend
from humrep_lab.motion import Trajectory
from humrep_lab.motion.io import write_trajectory

B = np.array


def brute_force(feasible):
    """Smallest set covering the most trials, by trying every subset (reference)."""
    n_tf = feasible.shape[1]
    best_cov = int(feasible.any(axis=1).sum())
    for size in range(n_tf + 1):
        for combo in itertools.combinations(range(n_tf), size):
            if int(feasible[:, list(combo)].any(axis=1).sum()) == best_cov:
                return size, best_cov
    raise AssertionError


def test_recommend_beats_greedy_and_skips_an_uncoverable_trial():
    # greedy would take tf0 (4 trials) and then still need tf1 and tf2; {tf1, tf2} covers all
    f = B([[1, 1, 0, 0],
           [1, 1, 0, 0],
           [1, 0, 1, 0],
           [1, 0, 1, 0],
           [0, 1, 0, 0],
           [0, 0, 1, 0],
           [0, 0, 0, 0]], dtype=bool)                     # last trial: no tool frame works
    chosen, covered = recommend(f)
    assert sorted(chosen) == [1, 2] and covered == 6


def test_recommend_small_cases():
    assert recommend(np.zeros((3, 4), dtype=bool)) == ([], 0)
    one = B([[0, 1, 0], [0, 1, 1], [0, 1, 0]], dtype=bool)
    assert recommend(one) == ([1], 3)
    # ties: the first of the equally good sets
    tie = B([[1, 1], [1, 1]], dtype=bool)
    assert recommend(tie) == ([0], 2)


def test_recommend_greedy_beyond_the_exact_size():
    eye = np.eye(5, dtype=bool)                          # needs all 5 tool frames
    chosen, covered = recommend(eye)
    assert sorted(chosen) == [0, 1, 2, 3, 4] and covered == 5
    chosen, covered = recommend(eye, exact_up_to=1)
    assert sorted(chosen) == [0, 1, 2, 3, 4] and covered == 5


def test_recommend_matches_brute_force(rng):
    for _ in range(30):
        f = rng.random((6, 5)) < 0.3
        chosen, covered = recommend(f)
        size, best_cov = brute_force(f)
        assert covered == best_cov
        assert int(f[:, chosen].any(axis=1).sum()) == covered
        if size <= 3:                                    # exact range: optimal size
            assert len(chosen) == size
        assert len(set(chosen)) == len(chosen)


def write_trial(path, times, T, humerus_length=0.30):
    write_trajectory(Trajectory(times=times, T_lab_humerus=T, humerus_length=humerus_length),
                     path)


def downward(n, p0, dp):
    """Humerus shaft pointing down, translating by dp over the trial."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    R = np.broadcast_to(np.diag([1.0, -1.0, -1.0]), (n, 3, 3))
    return make_pose(R, np.asarray(p0) + s * np.asarray(dp))


@pytest.fixture(scope="module")
def library(tmp_path_factory, smooth):
    trials = tmp_path_factory.mktemp("trials")
    (trials / "sub").mkdir()
    n = 80
    t = np.arange(n) / 100.0
    write_trial(trials / "a_reach.csv", smooth.times[:100], smooth.T_MC_H[:100])
    write_trial(trials / "sub" / "b_lift.smoothFrames.txt", t,
                downward(n, [0.3, 0.2, 1.0], [0.05, -0.03, 0.08]))
    write_trial(trials / "c_far.csv", t, downward(n, [0.0, 0.0, 1.0], [5.0, 0.0, 0.0]))
    # a 2.8 Hz ±30° swing about the GH centre: only some clamp positions keep it within the
    # limits and clear of the floor (at 3 Hz the only fast-enough placement hit the floor)
    swing = rot_y(np.radians(30.0) * np.sin(2 * np.pi * 2.8 * t)) @ rot_y(np.radians(100.0))
    write_trial(trials / "e_swing.csv", t, make_pose(swing, np.broadcast_to([0.3, 0.2, 1.0],
                                                                             (n, 3))))
    (trials / "d_broken.csv").write_text("# format: \"humrep-trajectory\"\nt,hum_px\n0,oops\n")
    (trials / "notes.txt.bak").write_text("not a trial")
    out = tmp_path_factory.mktemp("library_out")
    return trials, out


@pytest.fixture(scope="module")
def library_run(library):
    trials, out = library
    code = main(["library", "map", str(trials), "--out", str(out), "--toolframes", "3",
                 "--jobs", "2"])
    return code, out


def test_find_trials(library):
    trials, _ = library
    names = [p.name for p in find_trials(trials)]
    assert names == ["a_reach.csv", "c_far.csv", "d_broken.csv", "e_swing.csv",
                     "b_lift.smoothFrames.txt"]
    with pytest.raises(InputFormatError):
        find_trials(trials / "a_reach.csv")


def test_library_outputs_are_consistent(library_run):
    code, out = library_run
    assert code == 1            # a broken and an unreachable trial: reports written, exit 1
    report = json.loads((out / "library.json").read_text(),
                        parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    s = report["summary"]
    assert s["trials"] == 5 and s["mapped"] == 4 and s["errors"] == 1
    assert s["toolframes"] == 3 and s["jobs"] == 2
    assert report["humrep_lab_version"] == __version__
    assert report["settings"]["max_utilisation"] == 1.0
    assert len(report["toolframe_labels"]) == 3

    rows = {r["name"] or r["file"]: r for r in report["trials"]}
    broken = [r for r in report["trials"] if r.get("error")]
    assert len(broken) == 1 and broken[0]["file"].endswith("d_broken.csv")
    assert "d_broken.csv" in broken[0]["error"]

    far = rows["c_far"]
    assert far["feasible_toolframes"] == []
    assert any("out of reach" in x for x in far["reasons"])

    matrix = pd.read_csv(out / "feasibility.csv", index_col="trial")
    assert sorted(matrix.index) == ["a_reach", "b_lift", "c_far", "e_swing"]
    assert list(matrix.columns) == ["tf0", "tf1", "tf2"]
    feas = matrix.notna()
    assert not feas.loc["c_far"].any()
    # the swing fits some tool frames but not all: the recommendation has to choose
    assert 0 < feas.loc["e_swing"].sum() < 3
    assert feas.loc["a_reach"].all()
    for name in ("a_reach", "b_lift", "e_swing"):
        assert rows[name]["feasible_toolframes"] == [k for k in range(3) if feas.loc[name].iloc[k]]
        vals = matrix.loc[name].dropna()
        assert ((vals > 0) & (vals <= 1.0)).all()
    # summary numbers follow from the matrix
    assert s["feasible_trials"] == int(feas.any(axis=1).sum())
    chosen = s["recommended_toolframes"]
    assert chosen
    assert s["covered_trials"] == int(feas.iloc[:, chosen].any(axis=1).sum())
    assert s["covered_trials"] == s["feasible_trials"]
    assert [r["toolframe_index"] for r in report["recommended"]] == chosen
    for rec in report["recommended"]:
        assert sorted(rec["trials"]) == sorted(feas.index[feas.iloc[:, rec["toolframe_index"]]])
    ref, cov = recommend(feas.to_numpy())
    assert len(chosen) == len(ref) and s["covered_trials"] == cov


def test_library_writes_per_trial_outputs(library_run):
    _, out = library_run
    names = {p.name for p in out.iterdir()}
    assert {"feasibility.csv", "library.json", "a_reach.mapping.json",
            "b_lift.mapping.json", "c_far.mapping.json"} <= names
    assert "c_far.joints.txt" not in names
    assert not any(n.startswith(".") or n.endswith(".tmp") for n in names)
    for name in ("a_reach", "b_lift", "e_swing"):
        rep = json.loads((out / f"{name}.mapping.json").read_text())
        assert (out / f"{name}.joints.txt").exists() == rep["feasible"]


def test_library_prints_the_summary(library, capsys, tmp_path):
    trials, _ = library
    only = tmp_path / "in"
    only.mkdir()
    (only / "a.csv").write_bytes((trials / "a_reach.csv").read_bytes())
    (only / "x.csv").write_text("")
    code = main(["library", "map", str(only), "--out", str(tmp_path / "out"),
                 "--toolframes", "3", "--jobs", "1"])
    out, err = capsys.readouterr()
    assert code == 1            # one trial could not be read
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["trials"] == 2 and summary["errors"] == 1 and summary["mapped"] == 1
    assert "error" in err and "x.csv" in err


def test_library_bad_arguments(tmp_path, capsys):
    code = main(["library", "map", str(tmp_path), "--out", str(tmp_path / "o")])
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and "no trial files" in err
    with pytest.raises(InputFormatError, match="multiple of 3"):
        map_library(tmp_path, tmp_path / "o", n_toolframes=4)
    code = main(["library", "map", str(tmp_path / "missing"), "--out", str(tmp_path / "o")])
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1


def test_rerun_with_the_output_inside_the_trials_folder(library, tmp_path):
    trials, _ = library
    only = tmp_path / "in"
    only.mkdir()
    (only / "a.csv").write_bytes((trials / "a_reach.csv").read_bytes())
    for _ in range(2):          # the second run must not take the first run's outputs as trials
        report = map_library(only, only / "out", n_toolframes=3, jobs=1)
        assert report["summary"]["trials"] == 1 and report["summary"]["errors"] == 0
    assert [p.name for p in find_trials(only)] == ["a.csv"]


def test_library_exits_0_when_every_trial_is_feasible(library, capsys, tmp_path):
    trials, _ = library
    only = tmp_path / "good"
    only.mkdir()
    (only / "a.csv").write_bytes((trials / "a_reach.csv").read_bytes())
    code = main(["library", "map", str(only), "--out", str(tmp_path / "out"),
                 "--toolframes", "3", "--jobs", "1"])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 0 and summary["feasible_trials"] == summary["trials"] == 1
