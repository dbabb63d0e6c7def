"""Cell TOML (round trip, defaults, errors) and the specimen as one description."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from humrep_lab.cell.cell import Box, Cell, Pedestal, cell_toml, default_cell, load_cell
from humrep_lab.cell.prosthesis import ProsthesisModel
from humrep_lab.cell.specimen import Specimen
from humrep_lab.errors import InputFormatError
from humrep_lab.verify import kinetics


def test_default_cell_is_floor_mounted_with_50_mm_margin():
    c = default_cell()
    assert c.floor_z == 0.0 and c.pedestal is None and c.keep_out == () and c.margin == 0.05
    assert c.obstacles == () and c.T_R_OT is None


def test_toml_round_trip(tmp_path):
    T = np.eye(4)
    T[:3, 3] = [2.5, 0.1, 0.4]
    cell = Cell(name='bench "2"', floor_z=-0.6, pedestal=Pedestal((0.8, 0.7), (0.05, 0.0)),
                keep_out=(Box("table", (1.3, 0.0, -0.2), (0.8, 1.2, 0.8), math.radians(30)),
                          Box("stand", (0.0, -1.5, 0.3), (0.4, 0.4, 1.8))),
                margin=0.07, T_R_OT=tuple(tuple(r) for r in T))
    path = tmp_path / "cell.toml"
    path.write_text(cell_toml(cell))
    back = load_cell(path)
    assert back.name == cell.name and back.floor_z == cell.floor_z
    assert back.pedestal == cell.pedestal and back.margin == cell.margin
    assert back.T_R_OT == cell.T_R_OT
    for a, b in zip(back.keep_out, cell.keep_out, strict=True):
        assert (a.name, a.center, a.size) == (b.name, b.center, b.size)
        assert a.yaw == pytest.approx(b.yaw, abs=4 * np.finfo(float).eps)
    ped = back.obstacles[0]
    assert ped.name == "pedestal" and ped.size == (0.8, 0.7, 0.6) and ped.center[2] == -0.3


@pytest.mark.parametrize(("text", "field"), [
    ("[cell]\nfloor_z_m = 0.2\n", "cell.floor_z_m"),
    ("[cell]\nmargin_m = -1\n", "cell.margin_m"),
    ("[cell]\nmargin_m = 'x'\n", "cell.margin_m"),
    ("[cell]\nfloor_z_m = -0.5\n[[cell.keep_out]]\ncenter_m = [1, 2]\nsize_m = [1, 1, 1]\n",
     "cell.keep_out[0].center_m"),
    ("[cell]\nfloor_z_m = -0.5\n[[cell.keep_out]]\ncenter_m = [1, 2, 0]\nsize_m = [1, 0, 1]\n",
     "keep_out.size_m"),
    ("[cell]\n[cell.pedestal]\nsize_m = [1, 1]\n", "cell.floor_z_m"),
    ("[cell]\nflor_z_m = -0.5\n", "cell"),
    ("[cell]\n[cell.tracker]\nT_R_OT = [[1, 0, 0]]\n", "cell.tracker.T_R_OT"),
])
def test_bad_cell_files_name_the_field(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputFormatError, match=re.escape(f"bad.toml: field {field}")):
        load_cell(path)


def test_missing_and_broken_files(tmp_path):
    with pytest.raises(InputFormatError, match="no such file"):
        load_cell(tmp_path / "none.toml")
    (tmp_path / "x.toml").write_text("[cell\n")
    with pytest.raises(InputFormatError, match="not valid TOML"):
        load_cell(tmp_path / "x.toml")
    (tmp_path / "y.toml").write_text("name = 'no table'\n")
    with pytest.raises(InputFormatError, match="no \\[cell\\] table"):
        load_cell(tmp_path / "y.toml")


def test_kinetics_uses_the_cell_prosthesis():
    """One description: verify.kinetics re-exports the model that the specimen carries."""
    assert kinetics.ProsthesisModel is ProsthesisModel
    sp = Specimen.for_activity("JL", 0.31)
    pm = ProsthesisModel.for_activity("JL", 0.31)
    assert sp.prosthesis == pm and sp.mass == pm.mass
    np.testing.assert_array_equal(sp.inertia, pm.inertia)


@pytest.mark.parametrize("activity", ["JJ", "JL", "JO"])
def test_specimen_capsules_are_the_prosthesis_cylinders(activity):
    """Each prosthesis capsule's axis is its cylinder's: centred on the segment CoM (from the
    GH centre), along the segment axis, as long as the cylinder, radius = diameter / 2; the
    tool frame moves them rigidly."""
    sp = Specimen.for_activity(activity, 0.30)
    pm = sp.prosthesis
    caps = {name: (a, b, r) for name, a, b, r in sp.capsules_H()}
    segs = pm.segments()
    assert {f"prosthetic_{s.name}" for s in segs} <= set(caps)
    assert ("prosthetic_jug" in caps) == (activity == "JL")
    for s in segs:
        a, b, r = caps[f"prosthetic_{s.name}"]
        np.testing.assert_allclose(0.5 * (a + b), pm.interface_offset + s.com, atol=1e-15)
        np.testing.assert_allclose(np.linalg.norm(b - a), s.length, rtol=1e-14)
        np.testing.assert_allclose(np.cross(b - a, s.R[:, 2]), 0.0, atol=1e-15)
        assert r == s.diameter / 2
    # the hand's far end is at the elbow + forearm + hand along the forearm direction
    a, b, _ = caps["prosthetic_hand"]
    far = max((a, b), key=lambda p: p @ pm.forearm_direction)
    np.testing.assert_allclose(far, [0, 0, -0.30] + pm.forearm_direction
                               * (pm.forearm_length + pm.hand_length), atol=1e-14)
    rng = np.random.default_rng(3)
    from humrep_lab.geometry import exp_so3, make_pose
    T = make_pose(exp_so3(rng.normal(size=3)), rng.normal(size=3))
    moved = sp.capsules(T)
    k = moved.names.index("prosthetic_hand")
    np.testing.assert_allclose(moved.p0[k], T[:3, :3] @ a + T[:3, 3], atol=1e-14)
    assert moved.names[:2] == ("clamp_post", "clamp")
