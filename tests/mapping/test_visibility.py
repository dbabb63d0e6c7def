"""The hemisphere must stay visible to the tracker: the compiled constraint in the placement
search, held to a plain numpy recomputation written here the way the simulated tracker decides
(markers in the tracker frame, LED normal within the cone of the direction to the camera, in
front of the camera)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from humrep_lab.cell.cell import Cell, cell_toml
from humrep_lab.cell.visibility import (
    Visibility,
    default_min_visible,
    hemisphere_toml,
    load_hemisphere,
    read_pose,
    trajectory_visibility,
)
from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import inv, make_pose
from humrep_lab.mapping.evaluate import FlangeMotion, evaluate, flange_in_base
from humrep_lab.mapping.optimize import (
    MappingSettings,
    _constraint_table,
    map_trajectory,
    settings_dict,
)
from humrep_lab.mapping.sweep import map_toolframes
from humrep_lab.motion.formats.seed import read_joint_table, write_tool_frames
from humrep_lab.robot import fk
from humrep_lab.robot.conventions import to_xyzwpr
from instruments.optotrak.sim import hemisphere_body, look_at

from .conftest import MODEL
from .test_mapping_cli import run, strict_json, write_trial

CONE = math.radians(60.0)
# acos near 0 or π magnifies round-off to ~sqrt(eps); 1e-7 rad is far above both that and the
# ~1e-14 rad of composing a few 4x4 products
ANGLE_TOL = 1e-7


def reference_counts_and_margin(vis: Visibility, T_R_EE: np.ndarray, k_needed: int,
                                cone: float = CONE) -> tuple[np.ndarray, np.ndarray]:
    """Visible markers per frame and the (cone − k-th best angle) margin, from scratch: in the
    tracker frame, as the simulated tracker computes it."""
    T_OT_HS = inv(vis.T_R_OT) @ T_R_EE @ vis.T_EE_HS
    counts, margins = [], []
    for T in T_OT_HS:
        P = vis.markers_m @ T[:3, :3].T + T[:3, 3]
        N = vis.normals @ T[:3, :3].T
        to_cam = -P / np.linalg.norm(P, axis=1, keepdims=True)
        cosang = np.sum(N * to_cam, axis=1)
        front = P[:, 2] < 0
        counts.append(int(np.sum(front & (cosang >= math.cos(cone)))))
        ang = np.where(front, np.arccos(np.clip(cosang, -1, 1)), np.pi)
        margins.append(cone - np.sort(ang)[k_needed - 1])
    return np.array(counts), np.array(margins)


@pytest.fixture(scope="module")
def free(smooth):
    return map_trajectory(smooth.times, smooth.T_MC_H, smooth.T_EE_H)


@pytest.fixture(scope="module")
def facing_away(smooth, free):
    """A hemisphere whose dome points horizontally (on average) at the free optimum, and a
    tracker 2.5 m on the side it points away from: the free mapping hides it in every frame."""
    T = fk(MODEL, free.q)
    u = T[:, :3, :3].mean(axis=0).T @ np.array([-1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    a = np.cross(u, [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    T_EE_HS = make_pose(np.column_stack([a, np.cross(u, a), u]), 0.08 * u)
    T_R_HS = T @ T_EE_HS
    axis = T_R_HS[:, :3, 2].mean(axis=0)
    h = np.array([axis[0], axis[1], 0.0]) / np.linalg.norm(axis[:2])
    c = T_R_HS[:, :3, 3].mean(axis=0)
    camera = c - 2.5 * h
    camera[2] = 1.7
    hs = hemisphere_body()
    return Visibility(look_at(camera, c), T_EE_HS, hs.markers_m, hs.normals)


@pytest.fixture(scope="module")
def constrained(smooth, facing_away):
    return map_trajectory(smooth.times, smooth.T_MC_H, smooth.T_EE_H, visibility=facing_away)


def test_kernel_matches_the_reference(smooth, facing_away):
    motion = FlangeMotion.from_humerus(smooth.times, smooth.T_MC_H, smooth.T_EE_H)
    rng = np.random.default_rng(7)
    X = np.column_stack([rng.uniform(-np.pi, np.pi, 12), rng.uniform(0.6, 1.4, 12),
                         rng.uniform(-0.5, 0.5, 12), rng.uniform(0.0, 1.0, 12)])
    ev = evaluate(MODEL, motion, X, visibility=facing_away)
    assert np.all(ev.visibility == ev.visibility[:, :1])       # the same for every branch
    T_R_EE = flange_in_base(motion, X)
    for p in range(len(X)):
        _, ref = reference_counts_and_margin(facing_away, T_R_EE[p], 4)
        assert ev.visibility[p, 0] == pytest.approx(ref.min(), abs=ANGLE_TOL)
        assert ref[ev.visibility_frame[p, 0]] == pytest.approx(ref.min(), abs=ANGLE_TOL)
        check = trajectory_visibility(facing_away, T_R_EE[p])
        np.testing.assert_allclose(check.margin_per_frame, ref, atol=ANGLE_TOL)
    assert (ev.visibility.min() < 0) and (ev.visibility.max() > 0)   # both sides sampled


def test_free_optimum_hides_the_hemisphere_in_every_frame(free, facing_away, smooth):
    counts, _ = reference_counts_and_margin(facing_away, fk(MODEL, free.q), 4)
    assert np.all(counts < 4)
    assert free.visibility is None and free.feasible
    check = trajectory_visibility(facing_away, fk(MODEL, free.q))
    assert not check.visible
    text = check.describe(smooth.times)
    assert text.startswith(f"hemisphere visible on {counts[check.frame]} of 7 markers at t = "
                           f"{smooth.times[check.frame]:.3f} s")
    assert "4 needed" in text


def test_constrained_optimum_is_visible_at_every_frame(constrained, free, facing_away):
    assert constrained.feasible, constrained.reasons
    counts, margin = reference_counts_and_margin(facing_away, fk(MODEL, constrained.q), 4)
    assert np.all(counts >= 4)
    assert margin.min() >= math.radians(facing_away.margin_deg) - ANGLE_TOL
    assert constrained.visibility.visible
    assert constrained.visibility.min_margin == pytest.approx(margin.min(), abs=ANGLE_TOL)
    assert constrained.max_pos_err_mm < 1e-6             # still tracked exactly


def test_impossible_visibility_is_diagnosed(smooth, facing_away):
    hs = hemisphere_body()     # all 7 LEDs within 10°: the ring is 35° off the pole
    vis = Visibility(facing_away.T_R_OT, facing_away.T_EE_HS, hs.markers_m, hs.normals,
                     cone_deg=10.0, min_visible=7, margin_deg=0.0)
    r = map_trajectory(smooth.times, smooth.T_MC_H, smooth.T_EE_H, visibility=vis)
    assert not r.feasible
    msg = [m for m in r.reasons if m.startswith("hemisphere visible on ")]
    assert len(msg) == 1 and "of 7 markers at t = " in msg[0] and "7 needed" in msg[0]
    counts, _ = reference_counts_and_margin(vis, fk(MODEL, r.q), 7, math.radians(10.0))
    assert f"visible on {counts[r.visibility.frame]} of 7" in msg[0]


def test_off_changes_nothing(smooth, facing_away, free):
    motion = FlangeMotion.from_humerus(smooth.times, smooth.T_MC_H, smooth.T_EE_H)
    X = np.array([[0.3, 1.0, 0.1, 0.5], [2.0, 1.2, -0.2, 0.3]])
    off = evaluate(MODEL, motion, X)
    on = evaluate(MODEL, motion, X, visibility=facing_away)
    assert np.all(np.isinf(off.visibility)) and np.all(off.visibility_frame == -1)
    for name in ("q", "utilisation", "cost", "peak", "position_margin", "reach_margin",
                 "clearance", "start_position"):
        np.testing.assert_array_equal(getattr(off, name), getattr(on, name))
    s = MappingSettings()
    g_off = _constraint_table(off, s)
    g_on = _constraint_table(on, MappingSettings(visibility=facing_away))
    np.testing.assert_array_equal(g_off[..., :20], g_on[..., :20])
    assert np.all(g_off[..., 20] == -1.0)
    again = map_trajectory(smooth.times, smooth.T_MC_H, smooth.T_EE_H, visibility=None)
    np.testing.assert_array_equal(again.x, free.x)
    np.testing.assert_array_equal(again.q, free.q)
    assert json.dumps(settings_dict(MappingSettings(visibility=facing_away)))


def test_map_toolframes_passes_visibility(smooth, facing_away, constrained):
    sweep = map_toolframes(smooth.times, smooth.T_MC_H, smooth.T_EE_H[None], ("tf",),
                           visibility=facing_away)
    np.testing.assert_array_equal(sweep.chosen.x, constrained.x)
    assert sweep.chosen.visibility.visible


def test_description_defaults_and_errors(facing_away):
    assert [default_min_visible(k) for k in (3, 4, 6, 7, 12)] == [3, 3, 3, 4, 6]
    assert facing_away.min_visible == 4
    hs = hemisphere_body()
    with pytest.raises(InputFormatError, match="T_R_OT"):
        Visibility(np.eye(3), np.eye(4), hs.markers_m, hs.normals)
    with pytest.raises(InputFormatError, match="min_visible"):
        Visibility(np.eye(4), np.eye(4), hs.markers_m, hs.normals, min_visible=8)
    with pytest.raises(InputFormatError, match="markers"):
        Visibility(np.eye(4), np.eye(4), hs.markers_m[:2], hs.normals[:2])


def test_files_round_trip(tmp_path, facing_away):
    p = tmp_path / "hs.toml"
    p.write_text(hemisphere_toml(facing_away))
    back = load_hemisphere(p, facing_away.T_R_OT)
    for name in ("T_R_OT", "T_EE_HS", "markers_m", "normals"):
        np.testing.assert_array_equal(getattr(back, name), getattr(facing_away, name))
    assert (back.cone_deg, back.min_visible, back.margin_deg) == (60.0, 4, 5.0)
    m = tmp_path / "ot.csv"
    write_tool_frames(m, facing_away.T_R_OT)
    np.testing.assert_array_equal(read_pose(m), facing_away.T_R_OT)
    w = tmp_path / "ot_xyzwpr.csv"
    w.write_text("x_mm,y_mm,z_mm,w_deg,p_deg,r_deg\n"
                 + ",".join(repr(float(v)) for v in to_xyzwpr(facing_away.T_R_OT)) + "\n")
    np.testing.assert_allclose(read_pose(w), facing_away.T_R_OT, atol=1e-12)
    bad = tmp_path / "bad.toml"
    bad.write_text("[hemisphere]\nmarkers_m = [[0, 0, 1]]\n")
    with pytest.raises(InputFormatError, match="missing"):
        load_hemisphere(bad, np.eye(4))


def test_cli_tracker_pose_and_hemisphere(tmp_path, capsys, smooth, facing_away, constrained):
    trial = write_trial(tmp_path / "reach.csv", smooth.times, smooth.T_MC_H)
    tf = tmp_path / "tf.csv"
    write_tool_frames(tf, smooth.T_EE_H)
    hs = tmp_path / "hs.toml"
    hs.write_text(hemisphere_toml(facing_away))
    ot = tmp_path / "ot.csv"
    write_tool_frames(ot, facing_away.T_R_OT)
    out = tmp_path / "out"
    code, _, _ = run(capsys, "map", trial, "--toolframe", tf, "--out", out,
                     "--tracker-pose", ot, "--hemisphere", hs, "--json")
    assert code == 0
    report = strict_json((out / "reach.mapping.json").read_text())
    v = report["visibility"]
    assert v["visible"] and v["markers"] == 7 and v["min_visible"] == 4
    _, q = read_joint_table(out / "reach.joints.parquet")
    counts, margin = reference_counts_and_margin(facing_away, fk(MODEL, q), 4)
    assert v["fewest_visible_markers"] == counts.min() >= 4
    assert v["min_margin_deg"] == pytest.approx(np.degrees(margin.min()), abs=1e-3)
    assert report["settings"]["visibility"]["min_visible"] == 4
    # the tracker pose from the cell file instead
    cell = tmp_path / "cell.toml"
    cell.write_text(cell_toml(Cell(T_R_OT=facing_away.T_R_OT)))
    out2 = tmp_path / "out2"
    code, text, _ = run(capsys, "map", trial, "--toolframe", tf, "--out", out2,
                        "--cell", cell, "--hemisphere", hs)
    assert code == 0 and "hemisphere: worst frame" in text
    assert strict_json((out2 / "reach.mapping.json").read_text())["visibility"]["visible"]
    # without visibility the report says so
    code, _, _ = run(capsys, "map", trial, "--toolframe", tf, "--out", tmp_path / "o3",
                     "--json")
    assert strict_json((tmp_path / "o3" / "reach.mapping.json").read_text())[
        "visibility"] is None


@pytest.mark.parametrize("extra", [["--tracker-pose", "OT"], ["--hemisphere", "HS"]])
def test_cli_incomplete_visibility_is_exit_2(tmp_path, capsys, smooth, facing_away, extra):
    trial = write_trial(tmp_path / "reach.csv", smooth.times, smooth.T_MC_H)
    tf = tmp_path / "tf.csv"
    write_tool_frames(tf, smooth.T_EE_H)
    (tmp_path / "HS").write_text(hemisphere_toml(facing_away))
    write_tool_frames(tmp_path / "OT", facing_away.T_R_OT)
    extra = [str(tmp_path / e) if e in ("OT", "HS") else e for e in extra]
    code, _, err = run(capsys, "map", trial, "--toolframe", tf, "--out", tmp_path / "o",
                       *extra)
    assert code == 2 and len(err.strip().splitlines()) == 1
