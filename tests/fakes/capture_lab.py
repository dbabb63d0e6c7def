"""A synthetic capture with known clocks and geometry: the in-test producer for the recorder,
the reader, the clock synchronization and replay (and the recording benchmark).

Ground truth (for tests only): the robot runs joints ``q(τ)`` (smooth sines) on true time τ
(0 at the trigger edge); the hemisphere ``HS`` sits rigidly on the flange (``T_EE_HS``), the
humerus in it (``T_HS_H``); the tracker (frame ``OT``, pose ``T_R_OT`` in the robot base) samples
at ``tracker_hz`` on a clock running ``1 + tracker_drift`` fast, starting at the trigger; the
controller streams every 8 ms of its own clock ``t_ctrl = ctrl_offset_s + (1 + ctrl_drift) τ``
and stamps the trigger edge on it; host receive times are ``host_trigger_s + τ + latency``.
The desired trial is the humerus of the *commanded* joints ``q(τ + lag)`` in the lab
(``T_R_MC``), so the achieved robot lags the trial by ``robot_lag_s``.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from humrep_lab.geometry import exp_so3, make_pose
from humrep_lab.geometry.se3 import inv
from humrep_lab.recording.schemas import SessionEvent, StaticTransform, SyncEdge
from humrep_lab.robot import fk, m20ia
from instruments.fanuc.interface import JointSamples
from instruments.optotrak.interface import RigidBodyPose, TrackerFrame, TriggerEdge

Q0 = np.array([0.1, 0.2, -0.1, 0.3, -0.6, 0.4])
AMP = np.array([0.25, 0.15, 0.2, 0.5, 0.4, 0.6])
FREQ = np.array([0.45, 0.6, 0.7, 0.9, 1.1, 0.8])
PHASE = np.array([0.0, 1.0, 2.0, 0.5, 1.5, 2.5])


def joints(tau: np.ndarray, motion: float = 1.0) -> np.ndarray:
    """True joints (N, 6) rad at true times τ (N,) s (``motion`` scales the amplitudes)."""
    tau = np.asarray(tau, dtype=float)[:, None]
    return Q0 + motion * AMP * np.sin(2 * np.pi * FREQ * tau + PHASE)


def _pose(rotvec, p) -> np.ndarray:
    return make_pose(exp_so3(np.asarray(rotvec, float)), np.asarray(p, float))


@dataclass(frozen=True)
class LabTruth:
    duration_s: float = 3.0
    tracker_hz: float = 383.0               # Certus, 6 hemisphere + 4 probe markers: 4600/12
    ctrl_period_s: float = 0.008
    tracker_drift: float = 2e-4             # tracker clock 200 ppm fast
    ctrl_drift: float = -1e-4
    ctrl_offset_s: float = 5321.7           # controller clock at the trigger edge
    host_trigger_s: float = 1000.0
    tracker_latency_s: float = 0.002
    ctrl_latency_s: float = 0.005
    robot_lag_s: float = 0.03
    noise_m: float = 5e-5
    noise_rad: float = np.radians(0.02)
    motion: float = 1.0                     # 0: the robot stands still
    ctrl_stamps_trigger: bool = True        # the controller stamps the trigger edge
    T_R_OT: np.ndarray = field(default_factory=lambda: _pose([0.1, -0.2, 2.9], [2.4, 0.3, 0.2]))
    T_EE_HS: np.ndarray = field(default_factory=lambda: _pose([0.0, 0.3, 0.0], [0.0, 0.02, 0.12]))
    T_HS_H: np.ndarray = field(default_factory=lambda: _pose([0.2, 0.0, 0.1], [0.0, 0.0, 0.15]))
    T_R_MC: np.ndarray = field(default_factory=lambda: _pose([0.0, 0.0, 0.4], [0.2, 0.1, -0.3]))
    hemisphere_markers: np.ndarray = field(default_factory=lambda: np.array(
        [[0.05, 0, 0], [0, 0.05, 0], [-0.05, 0, 0], [0, -0.05, 0], [0, 0, 0.05],
         [0.03, 0.03, 0.03]]))
    probe_markers: np.ndarray = field(default_factory=lambda: np.array(
        [[1.2, 0.1, 0.3], [1.25, 0.1, 0.3], [1.2, 0.15, 0.3], [1.2, 0.1, 0.35]]))

    @property
    def T_EE_H(self) -> np.ndarray:
        return self.T_EE_HS @ self.T_HS_H


def make_items(truth: LabTruth | None = None, seed: int = 7, page: int = 4,
               dropout_every: int = 97) -> list:
    """The records a session would hand to the recorder, in arrival order (host time)."""
    tr = truth or LabTruth()
    rng = np.random.default_rng(seed)
    model = m20ia()
    items: list[tuple[float, object]] = []
    # trigger: the box's host stamp, the controller's stamp of the same edge
    items.append((tr.host_trigger_s, TriggerEdge(0, tr.host_trigger_s)))
    if tr.ctrl_stamps_trigger:
        items.append((tr.host_trigger_s + tr.ctrl_latency_s,
                      SyncEdge("controller", 0, tr.host_trigger_s + tr.ctrl_latency_s,
                               tr.ctrl_offset_s)))
    items.append((tr.host_trigger_s, StaticTransform("R", "OT", tr.T_R_OT, tr.host_trigger_s)))
    # tracker frames
    n = int(tr.duration_s * tr.tracker_hz)
    k = np.arange(n)
    t_dev = k / tr.tracker_hz
    tau = t_dev / (1 + tr.tracker_drift)
    T_OT_HS = inv(tr.T_R_OT) @ fk(model, joints(tau, tr.motion), tr.T_EE_HS)
    noise = make_pose(exp_so3(rng.normal(0, tr.noise_rad, (n, 3))),
                      rng.normal(0, tr.noise_m, (n, 3)))
    T_meas = T_OT_HS @ noise
    mk_hs = np.einsum("nij,kj->nki", T_OT_HS[:, :3, :3], tr.hemisphere_markers) \
        + T_OT_HS[:, None, :3, 3]
    markers = np.concatenate([mk_hs, np.broadcast_to(tr.probe_markers, (n, 4, 3))], axis=1)
    markers = markers + rng.normal(0, tr.noise_m, markers.shape)
    t_host = tr.host_trigger_s + tau + tr.tracker_latency_s + rng.exponential(0.0005, n)
    probe_pose = np.eye(4)
    probe_pose[:3, 3] = tr.probe_markers[0]
    for i in range(n):
        m = markers[i].copy()
        flags = np.zeros(len(m), np.uint8)
        hs = RigidBodyPose(T_meas[i], 5e-5, 6)
        if dropout_every and i % dropout_every == 5:       # an occluded frame
            m[:6] = np.nan
            flags[:6] = 1
            hs = RigidBodyPose(np.full((4, 4), np.nan), float("nan"), 0)
        items.append((t_host[i], TrackerFrame(int(k[i]), float(t_dev[i]), float(t_host[i]), m,
                                              flags, {"hemisphere": hs,
                                                      "probe": RigidBodyPose(probe_pose, 4e-5,
                                                                             4)})))
    # controller stream, from 0.1 s before the trigger, in pages
    t_ctrl = np.arange(tr.ctrl_offset_s - 0.1, tr.ctrl_offset_s + tr.duration_s
                       * (1 + tr.ctrl_drift), tr.ctrl_period_s)
    tau_c = (t_ctrl - tr.ctrl_offset_s) / (1 + tr.ctrl_drift)
    q = joints(tau_c, tr.motion)
    th = tr.host_trigger_s + tau_c + tr.ctrl_latency_s + rng.exponential(0.001, len(t_ctrl))
    for s in range(0, len(t_ctrl), page):
        sl = slice(s, s + page)
        items.append((th[sl][-1], JointSamples(np.arange(len(t_ctrl))[sl], t_ctrl[sl],
                                               th[sl], q[sl])))
    items.append((tr.host_trigger_s + 0.01, SessionEvent("program_started",
                                                         tr.host_trigger_s + 0.01, "MAIN")))
    items.sort(key=lambda x: x[0])
    return [it for _, it in items]


def desired_trial_parquet(truth: LabTruth | None = None, rate_hz: float = 200.0) -> bytes:
    """The desired trial (humerus of the commanded joints, lab frame) as Parquet bytes."""
    from humrep_lab.motion.io import write_trajectory
    from humrep_lab.motion.trajectory import Trajectory

    tr = truth or LabTruth()
    t = np.arange(0.2, tr.duration_s - 0.3, 1 / rate_hz)
    T = inv(tr.T_R_MC) @ fk(m20ia(), joints(t + tr.robot_lag_s, tr.motion), tr.T_EE_H)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "trial.parquet"
        write_trajectory(Trajectory(times=t - t[0], T_lab_humerus=T, activity="JJ",
                                    humerus_length=0.3, trial="synthetic"), p)
        return p.read_bytes()


def attachments(truth: LabTruth | None = None) -> dict[str, bytes]:
    """What a session attaches: the trial, the mapping report, the calibration, a program."""
    tr = truth or LabTruth()
    mapping = {"placement": {"T_R_MC": tr.T_R_MC.tolist()}, "T_EE_H": tr.T_EE_H.tolist()}
    calib = {"T_R_OT": tr.T_R_OT.tolist(), "T_HS_H": tr.T_HS_H.tolist(),
             "T_EE_HS": tr.T_EE_HS.tolist()}
    return {"trial.parquet": desired_trial_parquet(tr),
            "mapping.json": json.dumps(mapping).encode(),
            "calibration.json": json.dumps(calib).encode(),
            "MAIN.LS": b"/PROG  MAIN\r\n/MN\r\n/END\r\n"}

