"""Motion benchmark: read, smooth and augment a 60 s trial at 200 Hz (target: under 1 s).

A synthetic 60 s trial (12 000 frames; jumping-jack-like arm swing at 0.8 Hz with 1 mm / 0.1°
white noise) is written to a temporary folder as ``.smoothFrames.txt`` and CSV, then read,
smoothed (Gaussian 15/10/7 and Butterworth 6 Hz order 4) and augmented (30 frames). A real
CMU trial (14_14.amc, 38.8 s at 120 Hz, resampled to 200 Hz) is run through the same pipeline
when ../shared/realdata is present. One JSON line per case:
``{"name", "size" (frames), "seconds" (best of 3), "quality": {...}}``.

Run: ``.venv/bin/python benchmarks/bench_motion.py``
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))

import numpy as np
from _common import best_time, emit

from humrep_lab.geometry import exp_so3, log_so3, make_pose
from humrep_lab.motion.augmentation import augment
from humrep_lab.motion.io import read_trajectory, write_trajectory
from humrep_lab.motion.kinematics import kinematics, resample
from humrep_lab.motion.smoothing import smooth_butterworth, smooth_gaussian
from humrep_lab.motion.trajectory import Trajectory

FS = 200.0
DURATION = 60.0
REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"


def _synthetic(rng: np.random.Generator) -> tuple[Trajectory, np.ndarray, np.ndarray]:
    n = int(DURATION * FS)
    t = np.arange(n) / FS
    f = 0.8
    ang = 1.0 * (1 - np.cos(2 * np.pi * f * t))                      # 0..2 rad elevation
    w = np.stack([ang, 0.2 * np.sin(2 * np.pi * f * t), 0.1 * np.sin(4 * np.pi * f * t)], 1)
    p = np.stack([0.15 * np.sin(2 * np.pi * f * t), 0.05 * np.sin(4 * np.pi * f * t),
                  1.4 + 0.1 * np.cos(2 * np.pi * f * t)], 1)
    T_true = make_pose(exp_so3(w), p)
    noisy = make_pose(exp_so3(w + np.radians(0.1) * rng.normal(size=w.shape)),
                      p + 1e-3 * rng.normal(size=p.shape))
    return Trajectory(times=t, T_lab_humerus=noisy, activity="JJ_free"), T_true, t


def _errors(T: np.ndarray, T_true: np.ndarray) -> dict[str, float]:
    mid = slice(200, len(T_true) - 200)
    dp = np.linalg.norm(T[mid, :3, 3] - T_true[mid, :3, 3], axis=1)
    dR = np.linalg.norm(log_so3(T[mid, :3, :3] @ np.swapaxes(T_true[mid, :3, :3], 1, 2)), axis=1)
    return {"rms_pos_mm": float(1e3 * np.sqrt(np.mean(dp**2))),
            "rms_rot_deg": float(np.degrees(np.sqrt(np.mean(dR**2))))}


def main() -> None:
    rng = np.random.default_rng(20201118)
    traj, T_true, _ = _synthetic(rng)
    n = len(traj)
    raw_err = _errors(traj.T_lab_humerus, T_true)
    with tempfile.TemporaryDirectory() as tmp:
        sf = Path(tmp) / "UEK_000_JJ_free_01.smoothFrames.txt"
        csv = Path(tmp) / "UEK_000_JJ_free_01.csv"
        sec, _ = best_time(lambda: write_trajectory(traj, sf))
        emit("write_smoothFrames_60s", n, sec, bytes=sf.stat().st_size)
        write_trajectory(traj, csv)
        sec, back = best_time(lambda: read_trajectory(sf))
        emit("read_smoothFrames_60s", n, sec,
              max_pose_diff=float(np.abs(back.T_lab_humerus - traj.T_lab_humerus).max()))
        sec, back = best_time(lambda: read_trajectory(csv))
        emit("read_csv_60s", n, sec,
              max_pose_diff=float(np.abs(back.T_lab_humerus - traj.T_lab_humerus).max()))

        sec, sm = best_time(lambda: smooth_gaussian(traj))
        q = _errors(sm.T_lab_humerus[3:-3], T_true)
        emit("smooth_gaussian_15_10_7_60s", n, sec, frames_out=len(sm),
              raw_rms_pos_mm=raw_err["rms_pos_mm"], raw_rms_rot_deg=raw_err["rms_rot_deg"], **q)
        sec, sb = best_time(lambda: smooth_butterworth(traj, 6.0, 4))
        emit("smooth_butterworth_6hz_o4_60s", n, sec, **_errors(sb.T_lab_humerus, T_true))
        sec, au = best_time(lambda: augment(sm, 30))
        kin = kinematics(au)
        emit("augment_30_60s", n, sec, frames_out=len(au),
              end_speed_m_s=float(max(kin.speed[0], kin.speed[-1])),
              end_angular_speed_deg_s=float(np.degrees(max(kin.angular_speed[0],
                                                          kin.angular_speed[-1]))))

        def pipeline() -> Trajectory:
            tr = read_trajectory(sf)
            return augment(smooth_gaussian(tr, pad_mode="odd"), 30)

        sec, out = best_time(pipeline)
        emit("read_smooth_augment_60s_smoothFrames", n, sec, frames_out=len(out),
              target_seconds=1.0, under_target=sec < 1.0)

        def pipeline_csv() -> Trajectory:
            tr = read_trajectory(csv)
            return augment(smooth_gaussian(tr, pad_mode="odd"), 30)

        sec, out = best_time(pipeline_csv)
        emit("read_smooth_augment_60s_csv", n, sec, frames_out=len(out),
              target_seconds=1.0, under_target=sec < 1.0)

    from humrep_lab.demo import bundled_trial
    from humrep_lab.motion.formats.asf_amc import read_amc_skeleton

    # the 3.7 MB AMC of the jumping jacks alone (was a timed assert in tests: < 1.5 s)
    amc = bundled_trial()
    sec, sm = best_time(lambda: read_amc_skeleton(amc), repeat=3)
    emit("read_amc_skeleton_cmu_14_14", len(sm.root_position), sec,
         megabytes=round(amc.stat().st_size / 1e6, 2), target_seconds=1.5,
         under_target=sec < 1.5)

    amc = REALDATA / "cmu-jumpingjacks" / "14_14.amc"
    if amc.exists():
        def real() -> Trajectory:
            tr = resample(read_trajectory(amc), FS)
            return augment(smooth_gaussian(tr, pad_mode="odd"), 30)

        sec, out = best_time(real, repeat=2)
        emit("real_cmu_14_14_read_resample200_smooth_augment", len(out) - 60, sec,
              frames_out=len(out), duration_s=out.duration)


if __name__ == "__main__":
    main()
