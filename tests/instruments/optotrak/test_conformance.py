"""One behavioural suite for every Tracker: the simulator and the driver on the fake OAPI."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from instruments.optotrak import oapi
from instruments.optotrak.driver import OptotrakDriverSettings, OptotrakTracker
from instruments.optotrak.errors import TrackerConfigError, TrackerError, TrackerStateError
from instruments.optotrak.interface import MARKER_MISSING, Tracker, TrackerSettings
from instruments.optotrak.sim import SimulatedTracker, SwayingRobot, digitizing_scene
from instruments.simclock import SimClock
from tests.fakes.oapi import FakeOapi

from .conftest import BODY_M, body_markers_mm, body_pose

pytestmark = pytest.mark.timeout(60)


def _sim():
    scene = digitizing_scene()
    t = SimulatedTracker(SwayingRobot(), SimClock(), scene=scene,
                         rng=np.random.default_rng(5))
    return t, TrackerSettings(n_markers=scene.n_markers, frame_rate_hz=100.0,
                              rigid_bodies=scene.definitions()), lambda: None


def _driver():
    from instruments.optotrak.interface import RigidBodyDefinition
    loose = np.array([[10.0, 20.0, -2500.0], [-30.0, 5.0, -2450.0]])
    fake = FakeOapi(np.vstack([loose, body_markers_mm(body_pose())]), realtime=True)
    fake.missing_always = {1}
    s = OptotrakDriverSettings(settle_s=0.0, call_timeout_s=5.0)
    t = OptotrakTracker(oapi.Oapi(fake.table, timeout_s=5.0), s)
    body = RigidBodyDefinition("probe", BODY_M, 2)
    return t, TrackerSettings(n_markers=6, frame_rate_hz=100.0, rigid_bodies=(body,)), \
        fake.release


@pytest.fixture(params=["sim", "driver-on-fake-oapi"])
def tracker(request):
    t, settings, release = _sim() if request.param == "sim" else _driver()
    yield t, settings
    release()
    with contextlib.suppress(TrackerError):
        t.close()
    if isinstance(t, OptotrakTracker):
        t.oapi.close()


def frames_for(t, n, timeout_s=10.0):
    out = []
    while len(out) < n:
        got = t.get_frames(timeout_s)
        assert got, "no frame in time"
        out += got
    return out


def test_is_a_tracker(tracker):
    t, _ = tracker
    assert isinstance(t, Tracker)


def test_calls_out_of_order_are_refused(tracker):
    t, settings = tracker
    with pytest.raises(TrackerStateError):
        t.get_frames(0.01)
    with pytest.raises(TrackerStateError):
        t.start()
    with pytest.raises(TrackerConfigError):
        t.configure(TrackerSettings(n_markers=settings.n_markers, frame_rate_hz=1e4))
    t.configure(settings)
    with pytest.raises(TrackerStateError):
        t.get_frames(0.01)


def test_frames(tracker):
    t, settings = tracker
    t.configure(settings)
    t.start()
    frames = frames_for(t, 20)
    numbers = np.array([f.frame_number for f in frames])
    assert (np.diff(numbers) > 0).all()                    # each frame once, oldest first
    for f in frames:
        assert f.t_device_s == pytest.approx(f.frame_number / settings.frame_rate_hz)
        assert f.markers_m.shape == (settings.n_markers, 3)
        assert f.marker_flags.shape == (settings.n_markers,)
        missing = np.isnan(f.markers_m).any(axis=1)
        assert (np.isnan(f.markers_m).all(axis=1) == missing).all()
        assert ((f.marker_flags & MARKER_MISSING).astype(bool) == missing).all()
        assert (np.abs(f.markers_m[~missing]) < 10.0).all()   # metres, not millimetres
        assert set(f.bodies) == {b.name for b in settings.rigid_bodies}
        for pose in f.bodies.values():
            T = pose.T_OT_body
            assert T.shape == (4, 4)
            if np.isfinite(T).all():
                np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6)
                assert pose.rms_error_m >= 0 and pose.n_markers_used >= 3
            else:
                assert np.isnan(T).all()
    assert any(np.isfinite(f.bodies[settings.rigid_bodies[0].name].T_OT_body).all()
               for f in frames)


def test_stop_restart_close(tracker):
    t, settings = tracker
    t.configure(settings)
    t.start()
    first = frames_for(t, 3)
    t.stop()
    with pytest.raises(TrackerStateError):
        t.get_frames(0.01)
    t.start()
    later = frames_for(t, 3)
    # whether the device's counter restarts with a new activation is not known: only order
    assert np.all(np.diff([f.frame_number for f in first]) > 0)
    assert np.all(np.diff([f.frame_number for f in later]) > 0)
    t.close()
    t.close()
    with pytest.raises(TrackerStateError):
        t.start()
