"""The recorder on the simulated lab: the controller simulator's joint stream, read by the real
driver over loopback while a program runs, recorded and read back unchanged."""

from __future__ import annotations

import time

import numpy as np
import pytest

from humrep_lab.recording.reader import read_capture
from humrep_lab.recording.schemas import SessionEvent, StatusSample
from humrep_lab.recording.writer import Recorder
from instruments.fanuc.interface import JointSamples, ProgramState
from tests.instruments.conftest import write_programs


@pytest.mark.timeout(120)
def test_recording_the_simulated_controllers_stream_during_a_run(sim_lab, tmp_path):
    from instruments.fanuc.client import FanucController

    path = tmp_path / "run.mcap"
    program = write_programs(tmp_path)
    pages: list[JointSamples] = []
    with FanucController(sim_lab.driver_settings()) as c, Recorder(path) as rec:
        rec.attach(program.name, program.read_bytes(), "text/plain")
        c.upload(program)
        with c.open_joint_stream() as stream:
            c.run("T", confirm=True)
            rec.record(SessionEvent("program_started", time.monotonic(), "T"))
            deadline = time.monotonic() + 60
            state = ProgramState.RUNNING
            while time.monotonic() < deadline:
                js = stream.read(0.2)
                if len(js):
                    pages.append(js)
                    assert rec.record(js)
                status = c.status()
                rec.record(StatusSample(status, time.monotonic()))
                if status.state is not ProgramState.RUNNING and state is ProgramState.RUNNING:
                    rec.record(SessionEvent("program_ended", time.monotonic(), "T"))
                    break
                state = status.state
            js = stream.read(0.2)
            if len(js):
                pages.append(js)
                rec.record(js)
    assert pages, "no joint samples arrived"
    cap = read_capture(path)
    got = cap.joints
    assert np.array_equal(got.seq, np.concatenate([p.seq for p in pages]))
    assert np.array_equal(got.q, np.concatenate([p.q for p in pages]))
    assert np.array_equal(got.t_controller_s, np.concatenate([p.t_controller_s for p in pages]))
    assert np.array_equal(got.t_host_s, np.concatenate([p.t_host_s for p in pages]))
    assert np.ptp(got.q, axis=0).max() > np.radians(5)        # the robot moved
    assert [e.kind for e in cap.events] == ["program_started", "program_ended"]
    assert cap.status[-1].status.state is not ProgramState.RUNNING
    assert cap.attachments["T.LS"] == program.read_bytes()


@pytest.mark.timeout(120)
def test_recording_the_simulated_tracker_and_controller_together(tmp_path):
    """Both simulators on one clock (SimLab): tracker frames and the joint stream recorded by
    two acquisition threads and read back unchanged."""
    import threading

    from instruments.fanuc.client import FanucController
    from instruments.optotrak.interface import TrackerSettings
    from instruments.optotrak.sim import lab_tracker_factory
    from instruments.simlab import SimLab, SimLabSettings

    path = tmp_path / "lab.mcap"
    program = write_programs(tmp_path)
    frames = []
    with SimLab(SimLabSettings.on_free_ports(),
                tracker_factory=lambda clock, robot: lab_tracker_factory(clock, robot, seed=3)
                ) as lab, FanucController(lab.driver_settings()) as c, Recorder(path) as rec:
        tracker = lab.tracker
        scene = tracker.scene
        tracker.configure(TrackerSettings(n_markers=scene.n_markers, frame_rate_hz=100.0,
                                          rigid_bodies=scene.definitions()))
        c.upload(program)
        done = threading.Event()

        def acquire_tracker():
            while not done.is_set():
                for fr in tracker.get_frames(0.05):
                    frames.append(fr)
                    rec.record(fr)

        tracker.start()
        th = threading.Thread(target=acquire_tracker)
        th.start()
        pages = []
        try:
            with c.open_joint_stream() as stream:
                c.run("T", confirm=True)
                deadline = time.monotonic() + 60
                while time.monotonic() < deadline:
                    js = stream.read(0.2)
                    if len(js):
                        pages.append(js)
                        rec.record(js)
                    if c.status().state is not ProgramState.RUNNING and len(pages) > 10:
                        break
        finally:
            done.set()
            th.join(10)
            tracker.stop()
    cap = read_capture(path)
    assert len(cap.tracker) == len(frames) > 50
    assert np.array_equal(cap.tracker.frame_number, [f.frame_number for f in frames])
    assert np.array_equal(cap.tracker.markers_m, np.stack([f.markers_m for f in frames]),
                          equal_nan=True)
    assert sorted(cap.tracker.T_OT_body) == ["hemisphere", "probe"]
    assert np.array_equal(cap.joints.q, np.concatenate([p.q for p in pages]))
    for name in ("hemisphere", "probe"):
        T_in = np.stack([f.bodies[name].T_OT_body for f in frames])
        assert np.array_equal(np.isnan(cap.tracker.T_OT_body[name]), np.isnan(T_in))
