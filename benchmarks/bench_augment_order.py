"""Ramp augmentation and smoothing: ours (smooth with odd padding, then augment) against the
study's order (augment, then smooth with the reference's stationary padding), for the jogging
(30 frames) and internal-rotation (10 frames) ramps, on the bundled CMU 14_14 jumping jacks and
the CMU 09_06 run (if ../shared/realdata or $HUMREP_REALDATA is there), both at 200 Hz.

Per case, one JSON line: how far each order moves the recorded frames from the smoothed
recording (mm, deg; what the robot is meant to replay), the speed at the first and last frame
(m/s, deg/s; the robot must start and stop at rest) and the largest jump of linear and angular
acceleration between consecutive frames at the junctions (m/s^2, deg/s^2; a kink the ramp
would add).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit, machine

from humrep_lab.geometry import log_so3
from humrep_lab.motion.activities import window
from humrep_lab.motion.augmentation import augment
from humrep_lab.motion.io import read_trajectory
from humrep_lab.motion.kinematics import kinematics, resample
from humrep_lab.motion.smoothing import smooth_gaussian

REPO = Path(__file__).resolve().parents[1]
REAL = Path(os.environ.get("HUMREP_REALDATA") or REPO.parent / "shared" / "realdata")


def trials():
    jj = read_trajectory(REPO / "humrep_lab" / "data" / "cmu_14_14" / "14_14.amc", side="right")
    yield "cmu_14_14_jj", resample(window(jj, 0.0, 3.8), 200.0)
    run = REAL / "cmu-run" / "09_06-run.amc"
    if run.exists():
        yield "cmu_09_06_run", resample(read_trajectory(run, side="right"), 200.0)


def figures(out, smooth_only, offset: int, n: int) -> dict:
    T = out.T_lab_humerus[offset:offset + len(smooth_only)]
    S = smooth_only.T_lab_humerus
    dev_mm = 1e3 * np.linalg.norm(T[:, :3, 3] - S[:, :3, 3], axis=1).max()
    dev_deg = np.degrees(np.linalg.norm(
        log_so3(np.swapaxes(S[:, :3, :3], 1, 2) @ T[:, :3, :3]), axis=1)).max()
    k = kinematics(out)
    lin = np.linalg.norm(np.diff(k.a_lab, axis=0), axis=1)
    ang = np.degrees(np.linalg.norm(np.diff(k.alpha_lab, axis=0), axis=1))
    ends = np.r_[0:offset + 3, offset + len(smooth_only) - 3:len(out) - 1]
    return {"recorded_frames_moved_mm": round(float(dev_mm), 4),
            "recorded_frames_moved_deg": round(float(dev_deg), 4),
            "end_speed_m_s": round(float(max(k.speed[0], k.speed[-1])), 5),
            "end_angular_speed_deg_s": round(float(np.degrees(max(k.angular_speed[0],
                                                                  k.angular_speed[-1]))), 4),
            "junction_accel_jump_m_s2": round(float(lin[ends].max()), 3),
            "junction_alpha_jump_deg_s2": round(float(ang[ends].max()), 1),
            "frames": len(out), "ramp_frames": n}


def main() -> None:
    for name, traj in trials():
        smooth_odd = smooth_gaussian(traj, 15, 10, 7, "odd")
        for activity, n in (("JO", 30), ("IR", 10)):
            ours = augment(smooth_odd, n)
            emit(f"augment_order/{name}/{activity}/ours_smooth_then_augment", len(traj), 0.0,
                 **figures(ours, smooth_odd, n, n), **machine())
            study = smooth_gaussian(augment(traj, n), 15, 10, 7, "hold")
            emit(f"augment_order/{name}/{activity}/study_augment_then_smooth", len(traj), 0.0,
                 **figures(study, smooth_odd, n + 3, n), **machine())


if __name__ == "__main__":
    main()
