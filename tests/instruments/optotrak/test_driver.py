"""The OAPI driver on the fake function table: set-up transcript, conversions, duplicate
frames, overruns, timeouts, state guards and shutdown after errors."""

from __future__ import annotations

import numpy as np
import pytest

from instruments.optotrak import oapi
from instruments.optotrak.driver import TrackerState
from instruments.optotrak.errors import (
    OapiError,
    OapiTimeout,
    TrackerConfigError,
    TrackerStateError,
)
from instruments.optotrak.interface import (
    FRAME_BUFFER_OVERRUN,
    FRAME_DATA_MISSED,
    FRAME_GAP_BEFORE,
    FRAME_OVERRUN,
    FRAME_TOOL_CONFIG_CHANGED,
    MARKER_MISSING,
    Tracker,
    TrackerSettings,
)
from tests.fakes.oapi import FakeOapi

from .conftest import BODY_M, body_pose

pytestmark = pytest.mark.timeout(60)


def settings(body=None, **kw) -> TrackerSettings:
    return TrackerSettings(n_markers=6, rigid_bodies=(body,) if body else (), **kw)


def frames_until(driver, n: int, timeout_s: float = 10.0, stop_at: int | None = None):
    """Collect frames until ``n`` have arrived, or frame ``stop_at`` (generous timeout)."""
    out = []
    while len(out) < n:
        got = driver.get_frames(timeout_s)
        assert got, f"no frame within {timeout_s} s after {len(out)}"
        out += got
        if stop_at is not None and any(f.frame_number == stop_at for f in got):
            break
    return out


def frame_number(driver, n: int, timeout_s: float = 10.0):
    """Frames up to the one numbered ``n``; returns that frame."""
    for f in frames_until(driver, 10**9, timeout_s, stop_at=n):
        if f.frame_number == n:
            return f
    raise AssertionError(f"frame {n} not delivered")


def test_setup_transcript(fake, make_driver, body):
    d = make_driver(strober_ports=(6, 0, 0, 0))
    assert isinstance(d, Tracker)
    d.configure(settings(body, frame_rate_hz=200.0, marker_rate_hz=2500.0))
    d.start()
    d.stop()
    d.close()
    flags = oapi.OPTOTRAK_QUATERN_RIGID_FLAG | oapi.OPTOTRAK_RETURN_QUATERN_FLAG
    calls = [c for c in fake.calls if not c[0].startswith("DataGet")]
    assert calls == [
        ("OptotrakSetProcessingFlags", (oapi.OPTO_USE_INTERNAL_NIF,)),
        ("TransputerDetermineSystemCfg", ("transputer_discovery.log",)),
        ("TransputerLoadSystem", ("system",)),
        ("TransputerInitializeSystem", (oapi.OPTO_LOG_ERRORS_FLAG,)),
        ("OptotrakSetProcessingFlags", (0x1 | 0x2 | 0x4,)),
        ("OptotrakLoadCameraParameters", ("standard",)),
        ("OptotrakSetStroberPortTable", (6, 0, 0, 0)),
        ("OptotrakSetupCollection", (6, 200.0, 2500.0, 30, 160, 0, pytest.approx(0.35),
                                     7.0, 99999.0, 0.0, oapi.OPTOTRAK_NO_FIRE_MARKERS_FLAG)),
        ("RigidBodyAdd", (0, 3, 4, (BODY_M * 1000).round(4).tolist(), None, flags)),
        ("RigidBodyChangeSettings", (0, 3, 60, 0.25, 1.0, 1.0, 1.0, flags)),
        ("OptotrakActivateMarkers", ()),
        ("OptotrakDeActivateMarkers", ()),
        ("OptotrakStopCollection", ()),
        ("TransputerShutdownSystem", ()),
    ]
    assert fake.state == "off"


def test_external_trigger_sets_its_collection_flag(fake, make_driver):
    d = make_driver(external_trigger=True)
    d.configure(settings())
    (flags,) = [a[-1] for n, a in fake.calls if n == "OptotrakSetupCollection"]
    assert flags == oapi.OPTOTRAK_NO_FIRE_MARKERS_FLAG | oapi.OPTOTRAK_EXTERNAL_TRIGGER_FLAG


@pytest.mark.parametrize("mode", ["next", "latest"])
def test_units_missing_markers_and_poses(fake, make_driver, body, mode):
    d = make_driver(read_mode=mode)
    d.configure(settings(body))
    d.start()
    fake.missing[1] = {0, 5}      # a loose marker and one of the body's
    fake.advance(1)
    f = frame_number(d, 1)
    assert f.frame_number == 1 and f.t_device_s == pytest.approx(1 / 100.0)
    assert f.markers_m.shape == (6, 3)
    assert np.isnan(f.markers_m[[0, 5]]).all() and np.isfinite(f.markers_m[1:5]).all()
    assert f.marker_flags.tolist() == [MARKER_MISSING, 0, 0, 0, 0, MARKER_MISSING]
    np.testing.assert_allclose(f.markers_m[1], [-0.030, 0.005, -2.450], atol=2e-7)
    pose = f.bodies["probe"]
    assert pose.n_markers_used == 3
    # float32 millimetres at 2.5 m: 2500 * 2**-24 mm ≈ 1.5e-7 m per coordinate
    np.testing.assert_allclose(pose.T_OT_body, body_pose(), atol=2e-6)
    assert 0.0 <= pose.rms_error_m < 1e-6

    fake.missing[2] = {2, 3, 4}   # three of the four body markers: undetermined
    fake.advance(1)
    g = frame_number(d, 2)
    assert np.isnan(g.bodies["probe"].T_OT_body).all()
    assert np.isnan(g.bodies["probe"].rms_error_m)
    assert g.bodies["probe"].n_markers_used == 1


def test_duplicate_latest_frames_are_dropped(fake, make_driver):
    d = make_driver(read_mode="latest")
    d.configure(settings())
    d.start()
    got = frames_until(d, 1)       # frame 0, the latest at activation
    for k in range(1, 6):
        fake.advance(1)
        got += frames_until(d, 1, stop_at=k)
        # the reader keeps polling the same latest frame until the next advance
        polls = d.stats.polls
        while d.stats.polls < polls + 3:
            assert not d.get_frames(0.01)
    assert [f.frame_number for f in got] == [0, 1, 2, 3, 4, 5]
    assert d.stats.duplicates_dropped >= 15
    assert d.stats.frames_missed == 0


def test_overruns_and_gaps_are_reported(fake, make_driver):
    d = make_driver(read_mode="latest")
    d.configure(settings())
    d.start()
    fake.frame_flags[1] = oapi.OPTO_BUFFER_OVERRUN_FLAG
    frame_number(d, 0)
    fake.advance(1)
    a = frame_number(d, 1)
    fake.frame_flags[5] = oapi.OPTO_FRAME_OVERRUN_FLAG
    fake.advance(4)                               # frames 2, 3, 4 never seen
    b = frame_number(d, 5)
    fake.frame_flags[6] = oapi.OPTO_TOOL_CONFIG_CHANGED_FLAG | oapi.OPTO_FRAME_DATA_MISSED_FLAG
    fake.advance(1)
    c = frame_number(d, 6)
    assert c.frame_flags == FRAME_TOOL_CONFIG_CHANGED | FRAME_DATA_MISSED
    assert d.stats.tool_config_changes == 1 and d.stats.data_missed == 1
    assert a.frame_flags == FRAME_BUFFER_OVERRUN
    assert b.frame_number == 5 and b.frame_flags == FRAME_OVERRUN | FRAME_GAP_BEFORE
    assert d.stats.buffer_overruns == 1 and d.stats.frame_overruns == 1
    assert d.stats.frames_missed == 3


def test_next_mode_drains_in_order_and_reports_a_device_buffer_overrun(fake, make_driver):
    d = make_driver()                       # read_mode="next" by default
    d.configure(settings())
    d.start()
    frame_number(d, 0)
    fake.advance(4)                         # 1..4 are buffered on the device: none is lost
    got = frames_until(d, 4, stop_at=4)
    assert [f.frame_number for f in got] == [1, 2, 3, 4] and d.stats.frames_missed == 0
    fake.buffer_frames = 3
    fake.advance(10)                        # 5..14: only the last 3 fit in the device buffer
    got = frames_until(d, 3, stop_at=14)
    assert [f.frame_number for f in got] == [12, 13, 14]
    assert got[0].frame_flags == FRAME_BUFFER_OVERRUN | FRAME_GAP_BEFORE
    assert d.stats.buffer_overruns == 1 and d.stats.frames_missed == 7
    assert "DataGetLatest3D" not in fake.names()


@pytest.mark.parametrize("mode", ["next", "latest"])
def test_a_stalled_host_in_real_time(mode, make_driver):
    """200 Hz in real time; the read loop stalls 0.25 s inside one call (a busy host)."""
    fake = FakeOapi(np.tile([0.0, 0.0, -2500.0], (6, 1)), realtime=True)
    d = make_driver(read_mode=mode, fake=fake)
    d.configure(settings(frame_rate_hz=200.0))
    d.start()
    frames_until(d, 5)
    fake.delay_once["DataGetNext3D" if mode == "next" else "DataGetLatest3D"] = 0.25
    got = frames_until(d, 100)
    numbers = np.array([f.frame_number for f in got])
    if mode == "next":     # the device buffer bridges the stall: every frame, in order
        assert np.all(np.diff(numbers) == 1) and d.stats.frames_missed == 0
    else:                  # polling the latest frame loses what happened during the stall
        assert d.stats.frames_missed >= 30
    fake.release()


def test_settings_are_checked_before_any_device_call(fake, make_driver):
    d = make_driver()
    with pytest.raises(TrackerConfigError, match=r"≤ 4600/\(6 markers \+ 2\) = 575.0 Hz"):
        d.configure(TrackerSettings(n_markers=6, frame_rate_hz=600.0))
    with pytest.raises(TrackerConfigError, match="duty_cycle"):
        d.configure(TrackerSettings(n_markers=6, duty_cycle=0.9))
    assert fake.calls == []
    assert d.state is TrackerState.IDLE


def test_state_guards(fake, make_driver):
    d = make_driver()
    with pytest.raises(TrackerStateError, match="cannot get frames: the tracker is idle"):
        d.get_frames(0.1)
    with pytest.raises(TrackerStateError, match="cannot start"):
        d.start()
    d.configure(settings())
    d.start()
    with pytest.raises(TrackerStateError, match="cannot configure: the tracker is running"):
        d.configure(settings())
    d.stop()
    with pytest.raises(TrackerStateError):
        d.get_frames(0.1)
    d.configure(settings(frame_rate_hz=50.0))      # re-configure without a new bring-up
    assert [n for n in fake.names() if n == "TransputerLoadSystem"] == ["TransputerLoadSystem"]
    d.close()
    d.close()                                      # idempotent
    with pytest.raises(TrackerStateError, match="closed"):
        d.start()


def test_status(fake, make_driver):
    d = make_driver()
    d.configure(settings(frame_rate_hz=150.0))
    st = d.status()
    assert st["certus"] is True and st["markers"] == 6 and st["frame_hz"] == 150.0
    assert st["state"] == "configured"
    d.start()
    with pytest.raises(TrackerStateError, match="cannot read the status: the tracker is running"):
        d.status()


def test_settings_from_toml(tmp_path):
    from instruments.optotrak.driver import OptotrakDriverSettings

    p = tmp_path / "lab.toml"
    p.write_text('[optotrak]\nlibrary = "/opt/liboapi.so"\nstrober_ports = [7, 4, 0, 0]\n'
                 'camera_file = "aligned"\n')
    s = OptotrakDriverSettings.from_toml(p)
    assert s.library == "/opt/liboapi.so" and s.strober_ports == (7, 4, 0, 0)
    assert s.camera_file == "aligned" and s.call_timeout_s == 5.0


def test_error_during_setup_faults_and_close_still_shuts_down(fake, make_driver):
    d = make_driver()
    fake.fail["OptotrakSetupCollection"] = (2004, "Frame frequency out of range")
    with pytest.raises(OapiError, match="Frame frequency out of range"):
        d.configure(settings())
    assert d.state is TrackerState.FAULT
    with pytest.raises(TrackerStateError, match="fault"):
        d.start()
    d.close()
    assert fake.names()[-1] == "TransputerShutdownSystem" and fake.state == "off"
    assert d.state is TrackerState.CLOSED


def test_error_while_running_reaches_the_consumer_and_shutdown_is_complete(fake, make_driver):
    d = make_driver()
    d.configure(settings())
    d.start()
    frames_until(d, 1)
    fake.fail["DataGetNext3D"] = (1107, "Data not available: link lost")
    with pytest.raises(OapiError, match="link lost"):
        for _ in range(100):
            d.get_frames(5.0)
    assert d.state is TrackerState.FAULT
    d.close()
    tail = [n for n in fake.names() if not n.startswith(("DataGet", "OptotrakGetError"))][-3:]
    assert tail == ["OptotrakDeActivateMarkers", "OptotrakStopCollection",
                    "TransputerShutdownSystem"]
    assert fake.state == "off"


def test_a_failing_shutdown_step_does_not_skip_the_others(fake, make_driver):
    d = make_driver()
    d.configure(settings())
    d.start()
    fake.fail["OptotrakDeActivateMarkers"] = (1, "strober not responding")
    with pytest.raises(Exception, match="strober not responding"):
        d.close()
    assert fake.state == "off" and d.state is TrackerState.CLOSED


def test_wrong_camera_file_hangs_and_is_reported_as_a_timeout(fake, make_driver):
    d = make_driver(camera_file="aligned_old", call_timeout_s=0.3)
    d.configure(settings())
    d.start()
    with pytest.raises(OapiTimeout, match="camera file 'aligned_old'"):
        for _ in range(100):
            d.get_frames(5.0)
    assert d.state is TrackerState.FAULT
    d.close()                 # the library is stuck: nothing more is sent, nothing hangs
    assert d.state is TrackerState.CLOSED
    assert d.shutdown_errors  # the steps it could not do are recorded
