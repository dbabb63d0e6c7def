"""Constructed calibration captures with a known answer (tests, benchmarks, ``--sim``).

A small stand-in for the simulated lab until the controller and tracker simulators are wired:
the robot rests at each station of a plan, a 16-LED hemisphere on the flange is seen by a
tracker whose pose in the robot frame is the *truth*, every marker coordinate gets Gaussian
noise, markers facing away from the camera are lost, and the tracker reports the hemisphere's
6D pose by Kabsch on the markers it saw (as the real tracker does). The truth is returned
separately and never written into the capture.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.calibration.capture import FrameCapture
from humrep_lab.geometry import exp_so3, make_pose, rot_y, rot_z
from humrep_lab.geometry.fits import kabsch
from humrep_lab.robot import fk, m20ia

Array = NDArray[np.float64]


def hemisphere_markers(n_rings: tuple[int, ...] = (1, 5, 10), radius_m: float = 0.05
                       ) -> tuple[Array, Array]:
    """A hemisphere body: markers (K, 3) m and outward normals (K, 3) in its frame HS.

    The dome axis is HS z; ring i sits at polar angle ``i·90°/len(n_rings)`` (the first ring
    with one marker is the pole). Default: 1 + 5 + 10 = 16 LEDs on a 50 mm radius (the study's
    16-LED hemisphere).
    """
    pts = []
    for i, count in enumerate(n_rings):
        polar = np.radians(90.0 * i / len(n_rings))
        az = 2 * np.pi * (np.arange(count) + 0.5 * i) / count
        pts.append(np.column_stack([np.sin(polar) * np.cos(az), np.sin(polar) * np.sin(az),
                                    np.full(count, np.cos(polar))]))
    normals = np.vstack(pts)
    return radius_m * normals, normals


@dataclass(frozen=True)
class SimTruth:
    """The simulated lab's true calibration (m) and the robot's true joint zero offsets (rad,
    URDF; the controller reports q, the arm stands at q + offsets): never seen by the
    estimator."""

    T_R_OT: Array
    T_EE_HS: Array
    joint_offsets: Array = field(default_factory=lambda: np.zeros(6))


def default_truth() -> SimTruth:
    """A plausible cell: the tracker 2.8 m in front of the robot, 0.4 m to its left, 0.3 m up,
    looking back at the robot (OT z toward the robot), slightly tilted; the hemisphere 0.12 m
    out along the flange axis, dome facing away from the flange, turned and tilted a little."""
    R_OT = rot_z(0.15) @ rot_y(-np.pi / 2 + 0.1)
    T_R_OT = make_pose(R_OT, [2.8, 0.4, 0.9])
    T_EE_HS = make_pose(exp_so3([0.05, -0.03, 0.4]), [0.004, -0.006, 0.12])
    return SimTruth(T_R_OT=T_R_OT, T_EE_HS=T_EE_HS)


def simulate_capture(q_stations: ArrayLike, truth: SimTruth, rng: np.random.Generator, *,
                     frames_per_station: int = 10, noise_m: float = 1e-4,
                     markers_HS: ArrayLike | None = None, normals_HS: ArrayLike | None = None,
                     max_view_angle_deg: float = 75.0, frame_rate_hz: float = 100.0,
                     dwell_gap_s: float = 2.0) -> FrameCapture:
    """Capture of the robot resting at ``q_stations`` (S, 6) rad URDF, each for
    ``frames_per_station`` tracker frames, markers with isotropic Gaussian noise ``noise_m``
    (per coordinate), lost when their normal is more than ``max_view_angle_deg`` from the
    direction to the camera (the OT origin). Robot kinematics are taken as perfect."""
    q = np.asarray(q_stations, dtype=float)
    P, Nrm = hemisphere_markers() if markers_HS is None else (
        np.asarray(markers_HS, float), np.asarray(normals_HS, float))
    model = m20ia()
    T_OT_HS = (np.linalg.inv(truth.T_R_OT) @ fk(model, q + truth.joint_offsets)
               @ truth.T_EE_HS)                                      # (S, 4, 4)
    S, F = len(q), frames_per_station
    meas, T_meas = observe_markers(np.repeat(T_OT_HS, F, axis=0), P, Nrm, rng, noise_m=noise_m,
                                   max_view_angle_deg=max_view_angle_deg)
    station = np.repeat(np.arange(S), F)
    t = (np.repeat(np.arange(S) * dwell_gap_s, F)
         + np.tile(np.arange(F) / frame_rate_hz, S))
    return FrameCapture(station=station, t=t, q=np.repeat(q, F, axis=0), T_OT_HS=T_meas,
                        markers_OT=meas, markers_HS=P, source="sim",
                        meta={"noise_m": noise_m, "frames_per_station": F})


def observe_markers(T_OT_HS: ArrayLike, markers_HS: ArrayLike, normals_HS: ArrayLike,
                    rng: np.random.Generator, *, noise_m: float, max_view_angle_deg: float = 75.0
                    ) -> tuple[Array, Array]:
    """What a tracker at the OT origin reports for true body poses (N, 4, 4): markers (N, K, 3)
    with Gaussian noise, NaN where the LED faces more than ``max_view_angle_deg`` away from the
    camera, and the body pose (N, 4, 4) by Kabsch on the seen markers (NaN below 3)."""
    T = np.asarray(T_OT_HS, dtype=float)
    P, Nrm = np.asarray(markers_HS, float), np.asarray(normals_HS, float)
    true_m = np.einsum("nij,kj->nki", T[:, :3, :3], P) + T[:, None, :3, 3]
    n_ot = np.einsum("nij,kj->nki", T[:, :3, :3], Nrm)
    to_cam = -true_m / np.linalg.norm(true_m, axis=-1, keepdims=True)
    visible = np.sum(n_ot * to_cam, axis=-1) > np.cos(np.radians(max_view_angle_deg))
    meas = true_m + noise_m * rng.standard_normal(true_m.shape)
    meas = np.where(visible[..., None], meas, np.nan)
    fit = kabsch(P, meas)
    T_meas = fit.T
    T_meas[fit.n_points < 3] = np.nan
    return meas, T_meas


@dataclass(frozen=True)
class SimHumerus:
    """A constructed humerus in the hemisphere frame (m): its true frame T_HS_H, head radius and
    epicondyle half-width (never seen by the estimator)."""

    T_HS_H: Array
    head_radius_m: float = 0.024
    epicondyle_half_width_m: float = 0.031
    length_m: float = 0.30


def default_humerus() -> SimHumerus:
    """The bone along the flange axis beyond the hemisphere, head 0.35 m out, turned a little."""
    return SimHumerus(T_HS_H=make_pose(exp_so3([0.1, -0.2, 0.3]), [0.01, -0.02, 0.35]))


def simulate_digitizing(bone: SimHumerus, rng: np.random.Generator, *, n_head: int = 100,
                        n_epicondyle: int = 6, cap_deg: float = 60.0, probe_sigma_m: float = 3e-4,
                        T_OT_HS: ArrayLike | None = None) -> tuple[list[str], Array]:
    """Probe points (landmarks, tips (N, 3)): the head cap about the head's proximal-medial
    pole, each epicondyle touched ``n_epicondyle`` times, Gaussian tip noise. Tips are in HS, or
    in OT when ``T_OT_HS`` (4, 4) is given (the hemisphere's pose while digitizing)."""
    H = bone.T_HS_H
    pole = np.array([-0.5, 0.0, np.sqrt(0.75)])             # in H: up and medial (right arm)
    a = rng.uniform(np.cos(np.radians(cap_deg)), 1.0, n_head)
    phi = rng.uniform(0, 2 * np.pi, n_head)
    e1 = np.cross(pole, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(pole, e1)
    r = np.sqrt(1 - a * a)
    dirs = (a[:, None] * pole + (r * np.cos(phi))[:, None] * e1
            + (r * np.sin(phi))[:, None] * e2)
    head_H = bone.head_radius_m * dirs
    w = bone.epicondyle_half_width_m
    em_H = np.array([-w, 0.0, -bone.length_m])               # right arm: medial is -x
    el_H = np.array([w, 0.0, -bone.length_m])
    pts_H = np.vstack([head_H, np.repeat([em_H], n_epicondyle, 0), np.repeat([el_H],
                                                                           n_epicondyle, 0)])
    pts = pts_H @ H[:3, :3].T + H[:3, 3] + probe_sigma_m * rng.standard_normal(pts_H.shape)
    if T_OT_HS is not None:
        T = np.asarray(T_OT_HS, dtype=float)
        pts = pts @ T[:3, :3].T + T[:3, 3]
    labels = ["head"] * n_head + ["medial"] * n_epicondyle + ["lateral"] * n_epicondyle
    return labels, pts
