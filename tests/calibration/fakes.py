"""Small in-test fakes of the RobotController and Tracker Protocols on one virtual clock.

The controller "executes" uploaded programs with the controller model from where the robot
stands; the tracker sees the robot through a true calibration (markers with noise, LEDs facing
away lost, Kabsch pose) on its own clock (an offset the code under test never learns). Time is
virtual: every ``status()`` advances it by ``step_s``; the joint stream and the tracker return
everything that happened since their last read. Not the engineers' simulators (13/14): these
keep the run tests in virtual time (the simulated lab end to end, in real time, is
``test_simlab.py``); the tracker uses the simulated tracker's body and optics.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from humrep_lab.calibration.simcapture import CaptureTruth
from humrep_lab.errors import HumrepError
from humrep_lab.robot import fk, m20ia
from instruments.fanuc.controller_model import simulate
from instruments.fanuc.interface import (
    ControllerStatus,
    JointSamples,
    ProgramState,
    UploadResult,
)
from instruments.fanuc.ls import load_ls
from instruments.optotrak.interface import (
    RigidBodyDefinition,
    RigidBodyPose,
    TrackerFrame,
    TrackerSettings,
)
from instruments.optotrak.sim import SimTrackerKnobs, fit_bodies, observe_markers


@dataclass
class FakeLab:
    truth: CaptureTruth
    q0: np.ndarray
    rng: np.random.Generator
    noise_m: float = 1e-4
    step_s: float = 0.2
    t: float = 0.0
    tracker_offset_s: float = 1234.5          # the tracker's clock vs the controller's
    segments: list = field(default_factory=list)   # (t0, times, q) of executed programs
    end_t: float = 0.0

    def q_at(self, t: np.ndarray) -> np.ndarray:
        q = np.tile(self.q0, (len(t), 1))
        for t0, times, qs in self.segments:
            after = t >= t0
            tt = np.clip(t[after] - t0, times[0], times[-1])
            q[after] = np.column_stack([np.interp(tt, times, qs[:, j]) for j in range(6)])
        return q


class FakeController:
    def __init__(self, lab: FakeLab, *, alarm_after_s: float | None = None,
                 alarm_in: str = "") -> None:
        self.lab = lab
        self.programs: dict[str, object] = {}
        self.state = ProgramState.IDLE
        self.alarm_after_s = alarm_after_s    # alarm this long into program ``alarm_in``
        self.alarm_in = alarm_in
        self.run_start = 0.0
        self.aborted = 0
        self.ran: list[str] = []
        self.streams: list[FakeStream] = []

    def upload(self, ls_path: Path) -> UploadResult:
        prog = load_ls(ls_path)
        self.programs[prog.name] = prog
        return UploadResult(prog.name, "MD:", Path(ls_path).stat().st_size, True)

    def run(self, name: str, *, confirm: bool) -> None:
        if not confirm:
            raise HumrepError("run refused: not confirmed")
        lab = self.lab
        q_now = lab.q_at(np.array([lab.t]))[0]
        res = simulate(self.programs[name], start_joints_urdf=q_now)
        lab.segments.append((lab.t, res.times, res.q))
        lab.end_t = lab.t + float(res.times[-1])
        self.state = ProgramState.RUNNING
        self.ran.append(name)
        self.run_start = lab.t

    def pause(self) -> None: ...

    def resume(self) -> None: ...

    def abort(self) -> None:
        self.aborted += 1
        self.state = ProgramState.ABORTED

    def status(self) -> ControllerStatus:
        lab = self.lab
        if self.state == ProgramState.RUNNING:
            lab.t += lab.step_s
            if (self.alarm_after_s is not None and self.ran[-1] == self.alarm_in
                    and lab.t - self.run_start >= self.alarm_after_s):
                self.state = ProgramState.ALARM
                return ControllerStatus(self.state, error_code=15017,
                                        error_text="MOTN-017 Limit error")
            if lab.t >= lab.end_t:
                self.state = ProgramState.IDLE
        return ControllerStatus(self.state, controller_time_s=lab.t)

    def open_joint_stream(self) -> FakeStream:
        s = FakeStream(self.lab)
        self.streams.append(s)
        return s

    def close(self) -> None: ...


class FakeStream:
    period_s = 0.008

    def __init__(self, lab: FakeLab) -> None:
        self.lab = lab
        self.next_t = lab.t
        self.seq = 0
        self.closed = False

    def read(self, timeout_s: float) -> JointSamples:
        t = np.arange(self.next_t, self.lab.t, self.period_s)
        self.next_t = self.next_t + len(t) * self.period_s
        seq = np.arange(self.seq, self.seq + len(t))
        self.seq += len(t)
        return JointSamples(seq=seq, t_controller_s=t, t_host_s=t, q=self.lab.q_at(t))

    def close(self) -> None:
        self.closed = True


class FakeTracker:
    rate_hz = 100.0

    def __init__(self, lab: FakeLab) -> None:
        self.lab = lab
        self.body = lab.truth.scene.hemisphere        # the simulated tracker's geometry
        self.markers_HS, self.normals_HS = self.body.markers_m, self.body.normals
        self.running = False
        self.next_frame = 0
        self.stopped = 0

    def settings(self) -> TrackerSettings:
        body = RigidBodyDefinition("hemisphere", self.markers_HS, first_marker=1,
                                   normals_body=self.normals_HS)
        return TrackerSettings(n_markers=1 + len(self.markers_HS), frame_rate_hz=self.rate_hz,
                               rigid_bodies=(body,))

    def configure(self, settings: TrackerSettings) -> None:
        self.configured = settings

    def start(self) -> None:
        self.running = True
        self.next_frame = int(np.ceil((self.lab.t + self.lab.tracker_offset_s) * self.rate_hz))

    def stop(self) -> None:
        self.running = False
        self.stopped += 1

    def get_frames(self, timeout_s: float) -> list[TrackerFrame]:
        if not self.running:
            return []
        last = int(np.floor((self.lab.t + self.lab.tracker_offset_s) * self.rate_hz))
        nums = np.arange(self.next_frame, last + 1)
        self.next_frame = last + 1
        if len(nums) == 0:
            return []
        t_dev = nums / self.rate_hz
        q = self.lab.q_at(t_dev - self.lab.tracker_offset_s)
        T = np.linalg.inv(self.lab.truth.T_R_OT) @ fk(m20ia(), q) @ self.lab.truth.T_EE_HS
        meas = observe_markers([T], [self.body], SimTrackerKnobs(noise_rms_m=self.lab.noise_m),
                               self.lab.rng)
        d = self.body.definition(0)
        T_meas = fit_bodies(meas, [d])[d.name][0]
        out = []
        for k, n in enumerate(nums):
            m = np.vstack([[np.nan, np.nan, np.nan], meas[k]])     # marker 0: another body
            out.append(TrackerFrame(
                frame_number=int(n), t_device_s=float(t_dev[k]), t_host_s=0.0, markers_m=m,
                marker_flags=np.zeros(len(m), np.uint8),
                bodies={"hemisphere": RigidBodyPose(T_meas[k], float("nan"),
                                                    int(np.isfinite(meas[k, :, 0]).sum()))}))
        return out

    def close(self) -> None: ...
