"""library map: unique output names, the motion-convert options, the progress line with ETA."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from humrep_lab.cli import main
from humrep_lab.geometry import rot_z
from humrep_lab.mapping.library import unique_names

from .test_library import downward, write_trial


def test_unique_names_disambiguate_formats_then_folders():
    root = Path("/data")
    paths = [root / "14_14.amc", root / "14_14.c3d", root / "a" / "x.csv", root / "b" / "x.csv",
             root / "solo.smoothFrames.txt"]
    names = unique_names(paths, root)
    assert names[root / "14_14.amc"] == "14_14_amc" and names[root / "14_14.c3d"] == "14_14_c3d"
    assert names[root / "a" / "x.csv"] == "a_x_csv" and names[root / "b" / "x.csv"] == "b_x_csv"
    assert names[root / "solo.smoothFrames.txt"] == "solo"
    assert len(set(names.values())) == len(paths)


def test_library_keeps_both_trials_of_one_stem(tmp_path, capsys):
    trials = tmp_path / "trials"
    trials.mkdir()
    n = 80
    t = np.arange(n) / 100.0
    T = downward(n, [0.3, 0.2, 1.0], [0.05, -0.03, 0.08])
    write_trial(trials / "lift.csv", t, T)
    spiked = T.copy()
    spiked[40, :3, :3] = spiked[40, :3, :3] @ rot_z(np.radians(170.0))
    write_trial(trials / "lift.parquet", t, spiked)
    out = tmp_path / "out"
    code = main(["library", "map", str(trials), "--out", str(out), "--toolframes", "3",
                 "--jobs", "1", "--despike"])
    err = capsys.readouterr().err
    assert "ETA" in err and "[2/2 100%" in err
    assert code == 0
    a = json.loads((out / "lift_csv.mapping.json").read_text())
    b = json.loads((out / "lift_parquet.mapping.json").read_text())
    assert a["file"].endswith("lift.csv") and b["file"].endswith("lift.parquet")
    ops = {op["op"]: op for op in b["preparation"]["operations"]}
    assert ops["despike"]["frames_repaired"] == [40]
    assert ops["window"]["start_s"] == 0.0                  # the whole trial: no window
    lib = json.loads((out / "library.json").read_text())
    assert lib["preparation"]["despike"] is True
    assert sorted(lib["output_names"].values()) == ["lift_csv", "lift_parquet"]
