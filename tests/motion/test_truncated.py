"""Truncated files are refused, not read as shorter trials: half a C3D (ezc3d reads what is
there and rewrites the frame count), a joints file cut in the middle of a number."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.errors import InputFormatError
from humrep_lab.motion.formats.c3d import read_c3d_markers
from humrep_lab.motion.formats.seed import read_joints, write_joints


def write_c3d(path, n_frames: int, n_points: int = 3, rate: float = 100.0) -> None:
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = [f"M{k}" for k in range(n_points)]
    data = np.ones((4, n_points, n_frames))
    data[:3] = np.random.default_rng(0).normal(size=(3, n_points, n_frames)) * 100.0
    c["data"]["points"] = data
    c.write(str(path))


@pytest.mark.parametrize("keep", [0.5, 0.9])
def test_truncated_c3d_is_refused(tmp_path, keep):
    full = tmp_path / "full.c3d"
    write_c3d(full, 202)
    assert read_c3d_markers(full).points.shape == (202, 3, 3)
    data = full.read_bytes()
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(InputFormatError, match=r"cut\.c3d: truncated: \d+ of the 202 frames"):
        read_c3d_markers(cut)


def test_c3d_with_its_full_length_still_reads(tmp_path):
    f = tmp_path / "one.c3d"
    write_c3d(f, 1, n_points=5)
    assert read_c3d_markers(f).points.shape == (1, 5, 3)


def test_joints_file_cut_mid_number_is_refused(tmp_path):
    q = np.random.default_rng(4).uniform(-1, 1, (20, 6))
    path = tmp_path / "a.joints.txt"
    write_joints(path, q)
    np.testing.assert_array_equal(read_joints(path), q)        # repr: exact round trip
    text = path.read_text()
    cut = tmp_path / "cut.joints.txt"
    cut.write_text(text[: len(text) - 4])                      # the last number loses digits
    with pytest.raises(InputFormatError, match=r"cut\.joints\.txt:20: .*truncated"):
        read_joints(cut)
