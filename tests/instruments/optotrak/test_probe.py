"""Probe work on the simulator: pivot calibration end to end, surface points at a rate."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from humrep_lab.geometry.pivot import pivot_calibration
from instruments.optotrak.errors import TrackerError
from instruments.optotrak.interface import TrackerSettings
from instruments.optotrak.probe import collect_surface_points
from instruments.optotrak.sim import (
    SimTrackerKnobs,
    SimulatedTracker,
    SwayingRobot,
    digitizing_scene,
    probe_body,
    tracing_probe,
)
from tests.fakes.clock import ManualClock

RATE = 100.0


def started(scene, knobs=None, seed=4):
    clock = ManualClock(t=1.0)
    sim = SimulatedTracker(SwayingRobot(), clock, scene=scene, knobs=knobs,
                           rng=np.random.default_rng(seed), sleep=clock.sleep)
    sim.configure(TrackerSettings(n_markers=scene.n_markers, frame_rate_hz=RATE,
                                  rigid_bodies=scene.definitions()))
    sim.start()
    return sim


def test_pivot_calibration_on_the_simulator():
    scene = digitizing_scene()
    sim = started(scene)
    sim.clock.t += 12.0
    frames = sim.get_frames(0.0)
    assert len(frames) >= 1200
    T = np.array([f.bodies["probe"].T_OT_body for f in frames])
    r = pivot_calibration(T)
    assert r.passed, r.reason
    # 4 markers with 0.1 mm 3D noise: each pose's tip error is a fraction of a millimetre,
    # averaged over 1200 poses the tip is found to well under 0.1 mm
    assert np.linalg.norm(r.tip_probe_m - scene.tip_probe_m) < 1e-4
    pivot_true = scene.probe_path(np.array([0.0]))[0] @ np.append(scene.tip_probe_m, 1)
    assert np.linalg.norm(r.pivot_m - pivot_true[:3]) < 1e-4


def tracing_scene():
    _probe, tip = probe_body()
    path = tracing_probe([0.0, 0.0, -2.2], 0.03, tip, period_s=4.0)
    return digitizing_scene(probe_path=path), tip


def test_points_at_a_rate_until_max_points():
    scene, tip = tracing_scene()
    sim = started(scene)
    got = collect_surface_points(sim, "probe", tip, rate_hz=20.0, max_points=40)
    assert got.stopped_by == "max_points" and got.points_m.shape == (40, 3)
    assert np.all(np.diff(got.t_device_s) >= 1 / 20.0 - 1e-9)
    assert np.all(np.diff(got.t_device_s) < 1 / 20.0 + 1.5 / RATE)
    # on the traced circle, within the probe's noise
    r = np.linalg.norm(got.points_m[:, :2], axis=1)
    np.testing.assert_allclose(r, 0.03, atol=1e-3)
    np.testing.assert_allclose(got.points_m[:, 2], -2.2, atol=1e-3)


def test_max_seconds_and_stop_event_and_reference_frame():
    scene, tip = tracing_scene()
    sim = started(scene)
    got = collect_surface_points(sim, "probe", tip, rate_hz=10.0, max_seconds=1.0,
                                 reference="hemisphere")
    assert got.stopped_by == "max_seconds" and got.frame == "hemisphere"
    assert 9 <= len(got.points_m) <= 10
    t_lab = sim.truth.lab_time(got.frame_numbers, RATE)
    tip_OT = sim.truth.T_OT_probe(t_lab) @ np.append(tip, 1)
    truth = np.linalg.solve(sim.truth.T_OT_HS(t_lab), tip_OT[..., None])[:, :3, 0]
    np.testing.assert_allclose(got.points_m, truth, atol=1.5e-3)
    ev = threading.Event()
    ev.set()
    assert collect_surface_points(sim, "probe", tip, stop=ev).stopped_by == "stop"


def test_undetermined_probe_frames_are_skipped():
    scene, tip = tracing_scene()
    sim = started(scene, SimTrackerKnobs(dropout_prob=0.5))
    got = collect_surface_points(sim, "probe", tip, rate_hz=50.0, max_points=20)
    assert got.skipped_frames > 0 and np.isfinite(got.points_m).all()


def test_a_stop_condition_is_required():
    scene, tip = tracing_scene()
    with pytest.raises(TrackerError, match="max_points, max_seconds or stop"):
        collect_surface_points(started(scene), "probe", tip)
