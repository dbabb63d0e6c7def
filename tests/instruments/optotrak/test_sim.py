"""The simulated tracker against its own ground truth, computed independently here."""

from __future__ import annotations

import math

import numpy as np
import pytest

from humrep_lab.robot import fk, m20ia
from instruments.optotrak.interface import TrackerSettings
from instruments.optotrak.sim import (
    SimScene,
    SimTrackerKnobs,
    SimulatedTracker,
    SwayingRobot,
    digitizing_scene,
)
from tests.fakes.clock import ManualClock

RATE = 100.0


def make(knobs=None, scene=None, seed=3, robot=None):
    clock = ManualClock(t=2.0)
    scene = scene or digitizing_scene()
    sim = SimulatedTracker(robot or SwayingRobot(), clock, scene=scene, knobs=knobs,
                           rng=np.random.default_rng(seed), sleep=clock.sleep)
    sim.configure(TrackerSettings(n_markers=scene.n_markers, frame_rate_hz=RATE,
                                  rigid_bodies=scene.definitions()))
    sim.start()
    return sim, clock, scene


def run(sim, clock, seconds):
    clock.t += seconds
    return sim.get_frames(0.0)


def true_markers(scene, robot, t_lab):
    """Markers and normals in OT from the chain, written out here once more."""
    q = np.array([robot.true_joints_at(t) for t in t_lab])
    T_OT_HS = np.linalg.inv(scene.T_R_OT) @ fk(m20ia(), q) @ scene.T_EE_HS
    hs = scene.hemisphere
    P = [T_OT_HS[:, None, :3, :3] @ hs.markers_m[None, :, :, None]]
    P = P[0][..., 0] + T_OT_HS[:, None, :3, 3]
    N = (T_OT_HS[:, None, :3, :3] @ hs.normals[None, :, :, None])[..., 0]
    T_OT_P = scene.probe_path(t_lab)
    Pp = (T_OT_P[:, None, :3, :3] @ scene.probe.markers_m[None, :, :, None])[..., 0] \
        + T_OT_P[:, None, :3, 3]
    Np = (T_OT_P[:, None, :3, :3] @ scene.probe.normals[None, :, :, None])[..., 0]
    return np.concatenate([P, Pp], 1), np.concatenate([N, Np], 1)


def test_noise_free_markers_follow_the_calibration_chain():
    robot = SwayingRobot()
    sim, clock, scene = make(SimTrackerKnobs(noise_rms_m=0.0, visibility_cone_deg=90.0),
                             robot=robot)
    frames = run(sim, clock, 3.0)
    t_lab = sim.truth.lab_time(np.array([f.frame_number for f in frames]), RATE)
    P, _ = true_markers(scene, robot, t_lab)
    X = np.array([f.markers_m for f in frames])
    seen = np.isfinite(X).all(-1)
    assert seen.mean() > 0.5
    np.testing.assert_allclose(X[seen], P[seen], atol=1e-12)
    T = np.array([f.bodies["hemisphere"].T_OT_body for f in frames])
    ok = np.isfinite(T).all(axis=(1, 2))
    np.testing.assert_allclose(T[ok], sim.truth.T_OT_HS(t_lab)[ok], atol=1e-9)


def test_noise_has_the_stated_rms_and_poses_average_it():
    robot = SwayingRobot()
    sim, clock, scene = make(SimTrackerKnobs(noise_rms_m=1e-4), robot=robot)
    frames = run(sim, clock, 10.0)
    t_lab = sim.truth.lab_time(np.array([f.frame_number for f in frames]), RATE)
    P, _ = true_markers(scene, robot, t_lab)
    X = np.array([f.markers_m for f in frames])
    seen = np.isfinite(X).all(-1)
    err = np.linalg.norm(X[seen] - P[seen], axis=-1)
    n = err.size
    assert n > 5000
    # the RMS of n 3D distances has a relative standard error of about 1/sqrt(6 n)
    assert np.sqrt(np.mean(err ** 2)) == pytest.approx(1e-4, rel=5 / math.sqrt(6 * n))
    T = np.array([f.bodies["hemisphere"].T_OT_body for f in frames])
    ok = np.isfinite(T).all(axis=(1, 2))
    d = np.linalg.norm(T[ok, :3, 3] - sim.truth.T_OT_HS(t_lab)[ok, :3, 3], axis=-1)
    assert 0 < np.sqrt(np.mean(d ** 2)) < 1e-4     # a fit of ≥ 3 markers beats one marker


def test_markers_hide_beyond_the_visibility_cone():
    robot = SwayingRobot(amplitude=(0.3, 0.2, 0.2, 0.8, 0.6, 0.8))
    cone = 50.0
    sim, clock, scene = make(SimTrackerKnobs(noise_rms_m=0.0, visibility_cone_deg=cone),
                             robot=robot)
    frames = run(sim, clock, 8.0)
    t_lab = sim.truth.lab_time(np.array([f.frame_number for f in frames]), RATE)
    P, N = true_markers(scene, robot, t_lab)
    to_cam = -P / np.linalg.norm(P, axis=-1, keepdims=True)
    angle = np.degrees(np.arccos(np.clip((N * to_cam).sum(-1), -1, 1)))
    seen = np.array([np.isfinite(f.markers_m).all(-1) for f in frames])
    clear = np.abs(angle - cone) > 1e-6
    assert (seen[clear] == (angle[clear] <= cone)).all()
    assert seen.any() and (~seen).any()


def test_dropouts_happen_at_the_stated_rate():
    p = 0.2
    sim, clock, _ = make(SimTrackerKnobs(dropout_prob=p, visibility_cone_deg=90.0))
    base, bclock, _ = make(SimTrackerKnobs(dropout_prob=0.0, visibility_cone_deg=90.0))
    seen = np.array([np.isfinite(f.markers_m).all(-1) for f in run(sim, clock, 10.0)])
    could = np.array([np.isfinite(f.markers_m).all(-1) for f in run(base, bclock, 10.0)])
    n = could.sum()
    lost = 1 - seen[could].mean()
    assert lost == pytest.approx(p, abs=5 * math.sqrt(p * (1 - p) / n))
    assert not seen[~could].any()


def test_blackout_on_request():
    sim, clock, _ = make()
    run(sim, clock, 1.0)
    sim.blackout(0.5)
    frames = run(sim, clock, 1.0)
    t_lab = sim.truth.lab_time(np.array([f.frame_number for f in frames]), RATE)
    dark = (t_lab >= 3.0) & (t_lab < 3.5)
    assert dark.sum() == pytest.approx(50, abs=1)
    X = np.array([f.markers_m for f in frames])
    assert np.isnan(X[dark]).all() and np.isfinite(X[~dark]).any(axis=(1, 2)).all()
    assert all(np.isnan(f.bodies["hemisphere"].T_OT_body).all()
               for f, d in zip(frames, dark, strict=True) if d)


def test_the_tracker_clock_drifts():
    drift = 2e-3
    sim, clock, _ = make(SimTrackerKnobs(clock_drift=drift, clock_offset_s=1.25))
    first = run(sim, clock, 0.01)
    frames = run(sim, clock, 50.0)
    # 50 s of lab time are 50.1 s of tracker time: 5010 frames, give or take one
    assert len(frames) == pytest.approx(50.0 * RATE * (1 + drift), abs=1)
    assert frames[0].frame_number == first[-1].frame_number + 1
    assert np.all(np.diff([f.frame_number for f in frames]) == 1)


def test_same_seed_same_frames():
    a, ca, _ = make(seed=9)
    b, cb, _ = make(seed=9)
    fa, fb = run(a, ca, 1.0), run(b, cb, 1.0)
    np.testing.assert_array_equal(np.array([f.markers_m for f in fa]),
                                  np.array([f.markers_m for f in fb]))


def test_without_a_probe_only_the_hemisphere():
    sim, clock, scene = make(scene=SimScene())
    f = run(sim, clock, 0.1)[-1]
    assert scene.n_markers == 7 and f.markers_m.shape == (7, 3) and set(f.bodies) == {
        "hemisphere"}


def test_the_lab_factory_takes_clock_then_robot():
    from instruments.optotrak.interface import Tracker
    from instruments.optotrak.sim import lab_tracker_factory

    clock = ManualClock(t=1.0)
    t = lab_tracker_factory(clock, SwayingRobot(), seed=1)
    assert isinstance(t, Tracker) and t.clock is clock and t.scene.probe is not None
