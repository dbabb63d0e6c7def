"""C3D reader: HDM05 markers agree with the HDM05 skeleton; pyomeca box lift; gaps; errors."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.errors import InputFormatError
from humrep_lab.geometry.fits import kabsch
from humrep_lab.motion.formats.asf_amc import read_amc_skeleton, skeleton_trajectory
from humrep_lab.motion.formats.c3d import (
    fill_gaps,
    read_c3d_markers,
    read_c3d_motion,
    read_c3d_trajectory,
)
from humrep_lab.motion.trajectory import Trajectory

HDM = "hdm05-jog-c3d/HDM_dg_06-03_03_120"


def elevation_deg(traj: Trajectory) -> np.ndarray:
    """Angle between the shaft pointing distally (-z humerus) and -y of the ISB thorax."""
    c = np.einsum("ni,ni->n", -traj.T_lab_humerus[:, :3, 2], -traj.T_lab_thorax[:, :3, 1])
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


@pytest.fixture(scope="module")
def hdm_c3d(realdata):
    return read_c3d_motion(realdata / f"{HDM}.c3d", side="right")


@pytest.fixture(scope="module")
def hdm_amc(realdata):
    return read_amc_skeleton(realdata / f"{HDM}.amc")


@pytest.fixture(scope="module")
def boxlift(realdata):
    return read_c3d_motion(realdata / "pyomeca-boxlift" / "markers_analogs.c3d")


def test_markers_in_metres(realdata, hdm_c3d):
    import ezc3d

    raw = ezc3d.c3d(str(realdata / f"{HDM}.c3d"))["data"]["points"]
    md = hdm_c3d.markers
    k = md.labels.index("RELB")
    np.testing.assert_allclose(md.points[:, k], raw[:3, k].T / 1000.0)
    assert md.raw_labels[k] == "Daniel:RELB" and md.rate == 120.0


def test_hdm05_c3d_and_amc_humerus_agree(hdm_c3d, hdm_amc):
    """Same take, two readers: one rigid alignment (Kabsch on GH + elbow) of the skeleton
    onto the markers; elbow within 2 cm on average, shaft direction within a few degrees."""
    assert hdm_c3d.profile == "plug-in-gait" and not hdm_c3d.gaps
    amc = skeleton_trajectory(hdm_amc, side="right")
    c3d = hdm_c3d.trajectory
    assert len(amc) == len(c3d) == 202
    gh_a, el_a = hdm_amc.start["rhumerus"], hdm_amc.end["rhumerus"]
    fit = kabsch(np.concatenate([gh_a, el_a]), np.concatenate([hdm_c3d.gh, hdm_c3d.elbow]))
    def moved(p):
        return p @ fit.R.T + fit.t
    elbow_err = np.linalg.norm(moved(el_a) - hdm_c3d.elbow, axis=1)
    gh_err = np.linalg.norm(moved(gh_a) - hdm_c3d.gh, axis=1)
    assert elbow_err.mean() < 0.02  # measured 11.6 mm
    assert gh_err.mean() < 0.025  # measured 12.7 mm
    # the lab frames already agree (AMC y-up rotated to z-up): a translation alone aligns them
    d = hdm_c3d.elbow - el_a
    assert np.linalg.norm(d - d.mean(0), axis=1).mean() < 0.02  # measured 11.0 mm
    for axis, tol in ((2, 5.0), (1, 6.0)):  # shaft (z) and anterior (y) axes
        a = amc.T_lab_humerus[:, :3, axis] @ fit.R.T
        ang = np.degrees(np.arccos(np.clip(np.sum(a * c3d.T_lab_humerus[:, :3, axis], 1), -1, 1)))
        assert ang.mean() < tol  # measured 2.4 and 2.6 deg
    ea, ec = elevation_deg(amc), elevation_deg(c3d)
    assert np.abs(ea - ec).mean() < 5.0
    assert c3d.humerus_length == pytest.approx(amc.humerus_length, abs=0.03)


def test_boxlift_plausible(boxlift):
    assert boxlift.profile == "s2m-shoulder"
    traj = boxlift.trajectory
    assert len(traj) == 580 and traj.rate == pytest.approx(100.0)
    assert 0.25 <= traj.humerus_length <= 0.40  # measured 0.289 m
    assert np.isfinite(traj.T_lab_humerus).all() and np.isfinite(traj.T_lab_thorax).all()
    # rigid humerus: GH-elbow distance constant
    np.testing.assert_allclose(np.linalg.norm(boxlift.gh - boxlift.elbow, axis=1),
                               traj.humerus_length, atol=1e-9)
    elev = elevation_deg(traj)
    assert 85.0 <= elev.max() <= 115.0  # measured 104.9 deg, box on the shelf
    assert elev[:20].mean() < 35.0 and elev[-20:].mean() < 35.0  # arm down before and after
    md = boxlift.markers
    box = np.nanmean(md.points[:, [i for i, lab in enumerate(md.raw_labels)
                                   if lab.startswith("boite:")], 2], axis=1)
    assert elev[np.nanargmax(box)] > 80.0  # arm raised while the box is highest
    # GH is a few cm from the acromion marker; the SCoRE fit is consistent to < 1.5 cm
    assert 0.02 < boxlift.info["gh_to_acromion_m"] < 0.08
    assert boxlift.info["score_rms_m"] < 0.015
    # only the redundant SCAP_CP has long gaps, and they are explained
    assert not boxlift.unexplained_gaps
    assert {g.marker for g in boxlift.gaps if not g.filled} == {"SCAP_CP"}


def test_boxlift_trajectory_and_side(realdata):
    path = realdata / "pyomeca-boxlift" / "markers_analogs.c3d"
    assert read_c3d_trajectory(path).subject == "Daphnee"
    with pytest.raises(InputFormatError, match="right arm only"):
        read_c3d_motion(path, side="left")


def _write_c3d(path, labels, pts_m, rate=120.0):
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = list(labels)
    data = np.ones((4, len(labels), pts_m.shape[0]))
    data[:3] = np.transpose(np.nan_to_num(pts_m * 1000.0), (2, 1, 0))
    c["data"]["points"] = data
    c.write(str(path))


def test_long_gap_raises_with_list_short_gap_filled(tmp_path, hdm_c3d):
    md = hdm_c3d.markers
    pts = md.points.copy()
    k = md.labels.index("RELB")
    pts[50:80, k] = 0.0  # 0.25 s gap (zeros = missing)
    pts[100:105, md.labels.index("C7")] = 0.0  # 5 frames, filled
    f = tmp_path / "gap.c3d"
    _write_c3d(f, md.raw_labels, pts)
    with pytest.raises(InputFormatError, match=r"RELB 0\.42-0\.67 s \(30 frames\)"):
        read_c3d_trajectory(f)
    traj = read_c3d_trajectory(f, on_long_gap="nan")
    assert np.isnan(traj.T_lab_humerus[50:80, :3, :3]).all()
    assert np.isfinite(traj.T_lab_humerus[100:105]).all()
    mo = read_c3d_motion(f)
    assert [(g.marker, g.n_frames, g.filled) for g in mo.gaps] == [
        ("C7", 5, True), ("RELB", 30, False)]


def test_missing_markers_listed(tmp_path):
    f = tmp_path / "few.c3d"
    _write_c3d(f, ["S:C7", "S:RSHO", "S:RELB"], np.random.default_rng(1).normal(size=(5, 3, 3)))
    with pytest.raises(InputFormatError, match="plug-in-gait lacks T10, CLAV") as ei:
        read_c3d_trajectory(f)
    assert "s2m-shoulder lacks STER" in str(ei.value)


def test_unreadable_file(tmp_path):
    bad = tmp_path / "bad.c3d"
    bad.write_bytes(b"not a c3d file at all" * 10)
    with pytest.raises(InputFormatError):
        read_c3d_markers(bad)
    with pytest.raises(InputFormatError, match="no such file"):
        read_c3d_markers(tmp_path / "none.c3d")


def test_fill_gaps_rules():
    x = np.arange(30.0)[:, None] * [1.0, 2.0, 3.0]
    x[[0, 5, 6, 20, 21, 22, 23, 29]] = np.nan
    y, runs = fill_gaps(x, 3)
    assert runs == [(0, 1, False), (5, 7, True), (20, 24, False), (29, 30, False)]
    np.testing.assert_allclose(y[5:7], [[5, 10, 15], [6, 12, 18]])
    assert np.isnan(y[[0, 20, 29]]).all()
    assert fill_gaps(np.zeros((0, 3)), 3)[1] == []
