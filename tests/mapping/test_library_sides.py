"""Left and right arms in one library: ``library map --to-right`` mirrors the left arms (so that
axial rotation and torsion keep their meaning across trials); without it, pooling unmirrored
left arms with right arms warns and the report says which trial is which."""

from __future__ import annotations

import json

import numpy as np
import pytest

from humrep_lab.cli import main
from humrep_lab.demo import bundled_trial
from humrep_lab.motion.activities import window
from humrep_lab.motion.formats.seed import read_joints
from humrep_lab.motion.io import read_trajectory, write_trajectory
from humrep_lab.motion.mirror import MIRROR_OPERATION, mirror_to_right


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    """A folder with the bundled jumping jacks' right and left humerus (0.3 s each), and a
    folder with the left one already mirrored (the reference for ``--to-right``)."""
    both = tmp_path_factory.mktemp("both")
    left = window(read_trajectory(bundled_trial(), side="left"), 0.0, 0.3)
    right = window(read_trajectory(bundled_trial(), side="right"), 0.0, 0.3)
    assert left.side == "left" and right.side == "right"
    write_trajectory(right, both / "jj_right.parquet")
    write_trajectory(left, both / "jj_left.parquet")
    ref = tmp_path_factory.mktemp("mirrored")
    write_trajectory(mirror_to_right(left), ref / "jj_left.parquet")
    return both, ref


def _run(trials, out, *extra):
    code = main(["library", "map", str(trials), "--out", str(out), "--toolframes", "3",
                 "--jobs", "1", *extra])
    return code, json.loads((out / "library.json").read_text())


def test_unmirrored_pooling_warns_and_reports_the_sides(arms, tmp_path, capsys):
    both, _ = arms
    _, report = _run(both, tmp_path / "plain")
    err = capsys.readouterr().err
    assert "1 left-arm and 1 right-arm trials pooled" in err and "--to-right" in err
    assert report["sides"] == {"right": 1, "left_unmirrored": 1, "mirrored": 0}
    rows = {r["name"]: r for r in report["trials"]}
    assert rows["jj_left"]["side"] == "left" and rows["jj_left"]["mirrored"] is False
    assert rows["jj_right"]["side"] == "right" and rows["jj_right"]["mirrored"] is False
    assert report["preparation"]["to_right"] is False


def test_to_right_maps_the_mirrored_left_arm(arms, tmp_path, capsys):
    both, ref = arms
    _, report = _run(both, tmp_path / "mirrored", "--to-right")
    assert "pooled" not in capsys.readouterr().err
    assert report["sides"] == {"right": 2, "left_unmirrored": 0, "mirrored": 1}
    rows = {r["name"]: r for r in report["trials"]}
    assert rows["jj_left"]["mirrored"] is True and rows["jj_right"]["mirrored"] is False
    mapping = json.loads((tmp_path / "mirrored" / "jj_left.mapping.json").read_text())
    assert mapping["preparation"]["operations"][0] == MIRROR_OPERATION
    # the same joints as mapping the trial mirrored beforehand; not those of the left arm
    _run(ref, tmp_path / "reference")
    _run(both, tmp_path / "plain")
    got = read_joints(tmp_path / "mirrored" / "jj_left.joints.txt")
    want = read_joints(tmp_path / "reference" / "jj_left.joints.txt")
    plain = read_joints(tmp_path / "plain" / "jj_left.joints.txt")
    np.testing.assert_array_equal(got, want)       # one computation on identical floats
    assert np.abs(got - plain).max() > np.radians(1.0)
