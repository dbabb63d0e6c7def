"""Fast constructed captures and digitized points with a known answer (tests, benchmarks).

Built on the simulated tracker's own geometry and optics (:mod:`instruments.optotrak.sim`: its
scene's ``T_R_OT``, ``T_EE_HS`` and hemisphere body, :func:`~instruments.optotrak.sim.
observe_markers` for noise, visibility and dropouts, :func:`~instruments.optotrak.sim.
fit_bodies` for the 6D pose), without real time, sockets or a controller: the robot simply
rests at each station for a number of tracker frames, optionally with joint zero offsets the
estimator does not know. The end-to-end path through the instruments is
:mod:`humrep_lab.calibration.simlab`. The truth is returned separately and never written into
the capture.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.calibration.capture import FrameCapture
from humrep_lab.robot import fk, m20ia
from instruments.optotrak.sim import (
    HEAD_POLE_H,
    SimHumerus,
    SimScene,
    SimTrackerKnobs,
    default_humerus,
    fit_bodies,
    observe_markers,
)

Array = NDArray[np.float64]

__all__ = ["CaptureTruth", "SimHumerus", "default_humerus", "default_truth",
           "simulate_capture", "simulate_digitizing"]


@dataclass(frozen=True, eq=False)
class CaptureTruth:
    """The constructed lab's truth: the simulated tracker's scene and the robot's true joint
    zero offsets (rad, URDF; the controller reports q, the arm stands at q + offsets). Never
    seen by the estimator."""

    scene: SimScene = field(default_factory=SimScene)
    joint_offsets: Array = field(default_factory=lambda: np.zeros(6))

    @property
    def T_R_OT(self) -> Array:
        return self.scene.T_R_OT

    @property
    def T_EE_HS(self) -> Array:
        return self.scene.T_EE_HS


def default_truth() -> CaptureTruth:
    """The simulated tracker's default scene (:class:`instruments.optotrak.sim.SimScene`)."""
    return CaptureTruth()


def simulate_capture(q_stations: ArrayLike, truth: CaptureTruth, rng: np.random.Generator, *,
                     frames_per_station: int = 10, noise_m: float = 1e-4,
                     frame_rate_hz: float = 100.0, dwell_gap_s: float = 2.0) -> FrameCapture:
    """Capture of the robot resting at ``q_stations`` (S, 6) rad URDF, each for
    ``frames_per_station`` tracker frames; markers with the simulated tracker's optics and
    noise of 3D RMS ``noise_m`` (its other knobs at their defaults). Kinematics perfect but
    for ``truth.joint_offsets``."""
    q = np.asarray(q_stations, dtype=float)
    sc = truth.scene
    knobs = replace(SimTrackerKnobs(), noise_rms_m=noise_m)
    T_OT_HS = (np.linalg.inv(sc.T_R_OT) @ fk(m20ia(), q + truth.joint_offsets)
               @ sc.T_EE_HS)                                      # (S, 4, 4)
    S, F = len(q), frames_per_station
    meas = observe_markers([np.repeat(T_OT_HS, F, axis=0)], [sc.hemisphere], knobs, rng)
    d = sc.hemisphere.definition(0)
    T_meas = fit_bodies(meas, [d])[d.name][0]
    station = np.repeat(np.arange(S), F)
    t = (np.repeat(np.arange(S) * dwell_gap_s, F)
         + np.tile(np.arange(F) / frame_rate_hz, S))
    return FrameCapture(station=station, t=t, q=np.repeat(q, F, axis=0), T_OT_HS=T_meas,
                        markers_OT=meas, markers_HS=sc.hemisphere.markers_m.copy(),
                        source="sim", meta={"noise_m": noise_m, "frames_per_station": F})


def simulate_digitizing(bone: SimHumerus, rng: np.random.Generator, *, n_head: int = 100,
                        n_epicondyle: int = 6, cap_deg: float = 60.0, probe_sigma_m: float = 3e-4,
                        T_OT_HS: ArrayLike | None = None) -> tuple[list[str], Array]:
    """Probe points (landmarks, tips (N, 3)): the head cap about the head's proximal-medial
    pole, each epicondyle touched ``n_epicondyle`` times, Gaussian tip noise. Tips are in HS, or
    in OT when ``T_OT_HS`` (4, 4) is given (the hemisphere's pose while digitizing)."""
    H = bone.T_HS_H
    pole = HEAD_POLE_H                                       # in H: up and medial (right arm)
    a = rng.uniform(np.cos(np.radians(cap_deg)), 1.0, n_head)
    phi = rng.uniform(0, 2 * np.pi, n_head)
    e1 = np.cross(pole, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(pole, e1)
    r = np.sqrt(1 - a * a)
    dirs = (a[:, None] * pole + (r * np.cos(phi))[:, None] * e1
            + (r * np.sin(phi))[:, None] * e2)
    head_H = bone.head_radius_m * dirs
    em_H, el_H = np.asarray(bone.EM_H, float), np.asarray(bone.EL_H, float)
    pts_H = np.vstack([head_H, np.repeat([em_H], n_epicondyle, 0), np.repeat([el_H],
                                                                           n_epicondyle, 0)])
    pts = pts_H @ H[:3, :3].T + H[:3, 3] + probe_sigma_m * rng.standard_normal(pts_H.shape)
    if T_OT_HS is not None:
        T = np.asarray(T_OT_HS, dtype=float)
        pts = pts @ T[:3, :3].T + T[:3, 3]
    labels = ["head"] * n_head + ["medial"] * n_epicondyle + ["lateral"] * n_epicondyle
    return labels, pts
