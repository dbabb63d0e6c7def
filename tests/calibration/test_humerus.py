"""Humerus digitizing on constructed bones with a known frame: exact noiseless recovery, the
ISB convention, honest propagated uncertainty, anatomical range checks, outliers, the guided
collection state, points files, and the check/re-map against a mapped tool frame."""

from __future__ import annotations

import contextlib
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from humrep_lab.calibration.frames import CalibrationError, frame_errors
from humrep_lab.calibration.humerus import (
    DigitizingSession,
    HumerusSettings,
    calibrate_humerus,
    compare_tool_frames,
    read_points,
    remap_warm_start,
    write_points,
)
from humrep_lab.calibration.simcapture import (
    SimHumerus,
    default_humerus,
    default_truth,
    simulate_digitizing,
)
from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import exp_so3, make_pose
from humrep_lab.robot.conventions import from_xyzwpr


def split(labels, pts):
    lab = np.asarray(labels)
    return pts[lab == "head"], pts[lab == "medial"], pts[lab == "lateral"]


def test_noiseless_exact_and_convention(rng):
    bone = default_humerus()
    X = default_truth().T_EE_HS
    r = calibrate_humerus(*split(*simulate_digitizing(bone, rng, probe_sigma_m=0.0)), T_EE_HS=X)
    dt, dr = frame_errors(r.T_HS_H, bone.T_HS_H)
    assert dt < 1e-12 and dr < 1e-12
    assert r.head.radius == pytest.approx(bone.head_radius_m, abs=1e-12)
    assert np.abs(r.T_EE_H - X @ bone.T_HS_H).max() < 1e-12
    assert np.abs(from_xyzwpr(r.xyzwpr) - r.T_EE_H).max() < 1e-12
    # ISB (z = shaft, proximal; x toward the lateral epicondyle for a right arm; y anterior)
    H = np.linalg.inv(r.T_HS_H)
    em, el = H[:3, :3] @ r.EM_HS + H[:3, 3], H[:3, :3] @ r.EL_HS + H[:3, 3]
    assert em[0] < 0 < el[0] and em[2] < 0 and abs(em[1]) < 1e-12 and abs(el[1]) < 1e-12
    assert r.accepted, r.reasons


def test_left_arm_mirror(rng):
    bone = default_humerus()
    head, med, lat = split(*simulate_digitizing(bone, rng, probe_sigma_m=0.0))
    left = calibrate_humerus(head, lat, med, settings=HumerusSettings(side="left"))
    dt, dr = frame_errors(left.T_HS_H, bone.T_HS_H)   # epicondyles swapped + left = same axes
    assert dt < 1e-12 and dr < 1e-12


def test_noise_within_propagated_uncertainty(rng):
    bone = default_humerus()
    X = default_truth().T_EE_HS
    cov_X = np.diag([np.radians(0.01)] * 3 + [1e-5] * 3) ** 2
    errs, sig = [], []
    for _ in range(20):
        r = calibrate_humerus(*split(*simulate_digitizing(bone, rng)), T_EE_HS=X,
                              cov_T_EE_HS=cov_X)
        errs.append(r.T_EE_H[:3, 3] - (X @ bone.T_HS_H)[:3, 3])
        sig.append(r.sigma_T_EE_H[:3])
    ratio = np.sqrt(np.mean(np.square(errs), axis=0)) / np.mean(sig, axis=0)
    # the frames' T_EE_HS is fixed here (exact), so its covariance only inflates sigma
    assert np.all((ratio > 0.4) & (ratio < 1.5)), ratio
    assert np.all(np.asarray(sig) > 0)


def test_range_checks_and_too_few_points(rng):
    big = SimHumerus(T_HS_H=default_humerus().T_HS_H, head_radius_m=0.045)
    r = calibrate_humerus(*split(*simulate_digitizing(big, rng)))
    assert not r.accepted and any("head radius" in x for x in r.reasons)
    head, med, lat = split(*simulate_digitizing(default_humerus(), rng))
    with pytest.raises(CalibrationError, match="medial: 2 points"):
        calibrate_humerus(head, med[:2], lat)
    with pytest.raises(CalibrationError, match="head"):
        calibrate_humerus(head[:10], med, lat)


def test_head_outliers_rejected(rng):
    bone = default_humerus()
    head, med, lat = split(*simulate_digitizing(bone, rng))
    head = head.copy()
    head[:4] += [[0.006, 0, 0], [0, 0.008, 0], [0, 0, -0.01], [0.005, 0.005, 0]]
    r = calibrate_humerus(head, med, lat)
    assert not r.head.inliers[:4].any()
    assert np.linalg.norm(r.GH_HS - bone.T_HS_H[:3, 3]) < 1e-3


def test_guided_collection_state(rng):
    bone = default_humerus()
    truth = default_truth()
    T_OT_HS = np.linalg.inv(truth.T_R_OT) @ make_pose(np.eye(3), [1.2, 0.0, 0.9]) @ truth.T_EE_HS
    labels, tips = simulate_digitizing(bone, rng, T_OT_HS=T_OT_HS)
    head, med, lat = split(labels, tips)
    s = DigitizingSession()
    st = {x.landmark: x for x in s.status()}
    assert st["head"].count == 0 and not s.complete
    s.add("head", head[:20], T_OT_HS)
    st = {x.landmark: x for x in s.status()}
    assert st["head"].count == 20 and 0 < st["head"].coverage <= 65
    s.add("head", head[20:], T_OT_HS)
    s.add("medial", med, T_OT_HS)
    s.add("lateral", np.vstack([lat, [[np.nan] * 3]]), T_OT_HS)
    st = {x.landmark: x for x in s.status()}
    assert st["head"].count == 100 and st["head"].complete and st["head"].coverage > 50
    assert st["lateral"].count == 6 and st["lateral"].coverage < 2.0   # scatter mm
    assert s.complete
    r = calibrate_humerus(s.points("head"), s.points("medial"), s.points("lateral"))
    assert frame_errors(r.T_HS_H, bone.T_HS_H)[0] < 2e-3
    with pytest.raises(CalibrationError, match="unknown landmark"):
        s.add("elbow", head[:1])


def test_points_file_round_trip(rng, tmp_path):
    bone = default_humerus()
    T = make_pose(exp_so3([0.2, 0.1, -0.4]), [1.0, 2.0, 0.5])
    labels, tips = simulate_digitizing(bone, rng, T_OT_HS=T)
    p = write_points(tmp_path / "pts.csv", labels, tips, np.repeat(T[None], len(tips), 0))
    got = read_points(p)
    assert sum(len(v) for v in got.values()) == len(tips)
    tips_hs = (tips - T[:3, 3]) @ T[:3, :3]          # R^T (p - t), row form
    p2 = write_points(tmp_path / "hs.csv", labels, tips_hs)
    got2 = read_points(p2)
    for k in got:
        assert np.abs(got[k] - got2[k]).max() < 1e-12


def test_points_file_errors(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("landmark,tip_x,tip_y,tip_z\nhead,1,2,x\n")
    with pytest.raises(InputFormatError, match=r"bad.csv:2: field tip_z"):
        read_points(bad)
    bad.write_text("landmark,tip_x,tip_y,tip_z\nelbow,1,2,3\n")
    with pytest.raises(InputFormatError, match="unknown landmark"):
        read_points(bad)
    bad.write_text("a,b\n")
    with pytest.raises(InputFormatError, match="header"):
        read_points(bad)


def test_compare_and_remap(tmp_path):
    from humrep_lab.cli import main
    from humrep_lab.motion import Trajectory
    from humrep_lab.motion.formats.seed import write_tool_frames
    from humrep_lab.motion.io import write_trajectory
    from tests.mapping.conftest import joint_path, synthetic

    syn = synthetic(*joint_path())
    trial = tmp_path / "trial.csv"
    write_trajectory(Trajectory(times=syn.times, T_lab_humerus=syn.T_MC_H), trial)
    tf = tmp_path / "virtual.csv"
    write_tool_frames(tf, syn.T_EE_H)
    assert main(["map", str(trial), "--toolframe", str(tf), "--out", str(tmp_path / "a"),
                 "--json"]) == 0
    mapping = tmp_path / "a" / "trial.mapping.json"
    digitized = syn.T_EE_H @ make_pose(exp_so3(np.radians([1.0, -0.5, 0.8])), [0.003, 0, 0.002])
    cmp = compare_tool_frames(digitized, json.loads(mapping.read_text())["T_EE_H"])
    assert cmp["remap_suggested"]
    assert cmp["position_mm"] == pytest.approx(np.linalg.norm(
        syn.T_EE_H[:3, :3] @ [0.003, 0, 0.002]) * 1e3, abs=1e-9)
    same = compare_tool_frames(syn.T_EE_H, syn.T_EE_H)
    assert not same["remap_suggested"] and same["position_mm"] == 0.0
    out = remap_warm_start(mapping, digitized)
    assert out["before"]["feasible"] and out["after"]["feasible"]
    assert set(out["after"]["peak_vel_utilisation"]) == {f"J{k}" for k in range(1, 7)}


VALID_POINTS = ("landmark,tip_x,tip_y,tip_z,hs_px,hs_py,hs_pz,hs_r11,hs_r12,hs_r13,hs_r21,hs_r22,"
                "hs_r23,hs_r31,hs_r32,hs_r33\nhead,0.1,0.2,0.3,1,2,3,1,0,0,0,1,0,0,0,1\n"
                "medial,0.0,-0.1,0.3,1,2,3,0,-1,0,1,0,0,0,0,1\n")


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(pos=st.lists(st.integers(0, len(VALID_POINTS) - 1), min_size=1, max_size=4),
       chars=st.lists(st.sampled_from(list(",.-e\n x0123456789nahi")), min_size=4, max_size=4),
       kind=st.sampled_from(["replace", "insert", "delete"]))
def test_fuzz_points_reader_only_input_format_errors(tmp_path, pos, chars, kind):
    text = list(VALID_POINTS)
    for p, c in zip(sorted(set(pos), reverse=True), chars, strict=False):
        if kind == "replace":
            text[p] = c
        elif kind == "insert":
            text.insert(p, c)
        else:
            del text[p]
    path = tmp_path / "fuzz.csv"
    path.write_text("".join(text))
    try:
        out = read_points(path)
    except InputFormatError:
        return
    assert set(out) == {"head", "medial", "lateral"}


@settings(max_examples=50, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=300))
def test_fuzz_points_random_bytes(tmp_path, data):
    path = tmp_path / "bytes.csv"
    path.write_bytes(data)
    with contextlib.suppress(InputFormatError):
        read_points(path)


class ProbeTracker:
    """A fake Tracker streaming probe and hemisphere poses: the probe tip strokes the given
    surface points (one per frame) or rests on a landmark with tip noise."""

    def __init__(self, tips_OT, T_OT_HS, tip_offset, rng, noise=0.0, dropout_every=0):
        self.tips, self.T_h, self.off, self.rng = tips_OT, T_OT_HS, tip_offset, rng
        self.noise, self.k, self.drop = noise, 0, dropout_every

    def get_frames(self, timeout_s):
        from instruments.optotrak.interface import RigidBodyPose, TrackerFrame

        out = []
        for _ in range(25):
            if self.k >= len(self.tips):
                break
            R = exp_so3(self.rng.normal(size=3))            # the probe's pose varies freely
            tip = self.tips[self.k] + self.noise * self.rng.standard_normal(3)
            T_p = make_pose(R, tip - R @ self.off)
            bodies = {"hemisphere": RigidBodyPose(self.T_h, 0.0, 16)}
            if not (self.drop and self.k % self.drop == 0):
                bodies["probe"] = RigidBodyPose(T_p, 0.0, 4)
            out.append(TrackerFrame(self.k, self.k / 100, 0.0, np.zeros((0, 3)),
                                    np.zeros(0, np.uint8), bodies))
            self.k += 1
        return out


def test_live_collection_surface_and_landmark(rng):
    from humrep_lab.calibration.humerus import CollectSettings, collect_points

    bone = default_humerus()
    T_h = make_pose(exp_so3([0.3, -0.2, 0.1]), [0.5, 1.0, 2.0])
    labels, tips = simulate_digitizing(bone, rng, probe_sigma_m=0.0, T_OT_HS=T_h)
    head, med, _ = split(labels, tips)
    off = np.array([0.0, 0.0, -0.15])
    s = DigitizingSession()
    seen = []
    n = collect_points(ProbeTracker(head, T_h, off, rng, dropout_every=7), s, "head", 60,
                       tip_offset_m=off, on_status=seen.append,
                       settings=CollectSettings(timeout_s=30, surface_spacing_m=0.001))
    assert n == 60 and seen[-1][0].count == 60
    expect = (head - T_h[:3, 3]) @ T_h[:3, :3]
    got = s.points("head")
    assert np.abs(got - expect[np.isin(np.arange(len(head)) % 7, [0], invert=True)][:60]
                  ).max() < 1e-12
    rest = np.repeat(med[:1], 100, axis=0)
    n = collect_points(ProbeTracker(rest, T_h, off, rng, noise=1e-4), s, "medial", 3,
                       tip_offset_m=off, settings=CollectSettings(timeout_s=30))
    pts = s.points("medial")
    true_hs = (med[0] - T_h[:3, 3]) @ T_h[:3, :3]
    assert n == 3 and np.linalg.norm(pts - true_hs, axis=1).max() < 3e-4


def test_digitize_live_on_the_simulated_tracker(tmp_path):
    """digitize_humerus_live against the simulated tracker in virtual time: the simulated
    operator, prompted landmark by landmark, strokes the true head and touches the true
    epicondyles of a bone on the flange; the frame lands within 4 reported sigmas of the
    truth (computed here, outside the estimator) and the files are written."""
    from humrep_lab.calibration.frames import frame_errors
    from humrep_lab.calibration.humerus import read_points
    from humrep_lab.calibration.results import digitize_humerus_live
    from instruments.optotrak.interface import TrackerSettings
    from instruments.optotrak.sim import SimulatedTracker, SwayingRobot, operator_scene
    from tests.fakes.clock import ManualClock

    clock = ManualClock(t=1.0)
    scene = operator_scene()
    robot = SwayingRobot(q0=tuple(np.radians([0.0, 10.0, -20.0, 0.0, 30.0, 0.0])),
                         amplitude=(0.0,) * 6)
    trk = SimulatedTracker(robot, clock, scene=scene, rng=np.random.default_rng(3),
                           sleep=clock.sleep)
    ts = TrackerSettings(n_markers=scene.n_markers, rigid_bodies=scene.definitions())
    prompts, status = [], []
    res, rep = digitize_humerus_live(
        trk, tmp_path, T_EE_HS=scene.T_EE_HS, tip_offset_m=scene.tip_probe_m,
        tracker_settings=ts, on_status=status.append,
        on_prompt=lambda k: (prompts.append(k), scene.operator.go(k)))
    assert prompts == ["head", "medial", "lateral", "done"] and trk.state == "configured"
    assert res.accepted, res.reasons
    assert status[-1][0].count == 100 and status[-1][2].count == 5
    bone = scene.humerus
    dt, dr = frame_errors(res.T_HS_H, bone.T_HS_H)
    assert dt <= 4 * np.linalg.norm(res.sigma_T_HS_H[:3])
    assert dr <= 4 * np.linalg.norm(res.sigma_T_HS_H[3:])
    assert abs(res.head.radius - bone.head_radius_m) <= 4 * res.head.radius_std
    pts = read_points(tmp_path / "points.csv")
    assert {k: len(v) for k, v in pts.items()} == rep["inputs"]["counts"]
    assert (tmp_path / "humerus.json").is_file() and (tmp_path / "toolframe.csv").is_file()
