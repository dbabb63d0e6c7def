"""Kinetics benchmark: interface loads of a 4 s trial at 200 Hz and the desired/achieved comparison.

Budget: verification and kinetics together should take under 0.5 s per trial. The kinetics part
measured here is two :func:`interface_loads` calls (desired and achieved) and one
:func:`kinetic_errors`. Cases:

- a synthetic jumping-jack-like 4 s trial (801 frames, arm swing at 0.8 Hz, JJ model, L = 0.30 m);
- the "achieved" version of it: the desired poses with 0.5 mm / 0.2° white noise, re-smoothed by
  the reference Gaussian (15/10/7), compared with :func:`kinetic_errors`;
- the real CMU 14_14 jumping jacks (0-4 s, resampled to 200 Hz, Gaussian-smoothed) with each
  activity's model (JJ, JL, JO; IR has the JO model), when ../shared/realdata is present.

One JSON line per case: ``{"name", "size" (frames), "seconds" (best of 7), ...peak loads}``.
Loads are in N and N·m.

Run: ``.venv/bin/python benchmarks/bench_verify_kinetics.py``
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))

import numpy as np
from _common import best_time, emit

from humrep_lab.geometry import exp_so3, make_pose
from humrep_lab.motion.activities import window
from humrep_lab.motion.io import read_trajectory
from humrep_lab.motion.kinematics import resample
from humrep_lab.motion.smoothing import smooth_gaussian
from humrep_lab.motion.trajectory import Trajectory
from humrep_lab.verify.kinetics import Loads, ProsthesisModel, interface_loads, kinetic_errors

FS = 200.0
DURATION = 4.0
TARGET_S = 0.5
REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"


def _synthetic() -> Trajectory:
    t = np.arange(int(DURATION * FS) + 1) / FS
    f = 0.8
    ang = 1.3 * (1 - np.cos(2 * np.pi * f * t))                        # 0..2.6 rad abduction
    w = np.stack([ang, 0.2 * np.sin(2 * np.pi * f * t), 0.3 * np.sin(4 * np.pi * f * t)], 1)
    p = np.stack([0.05 * np.sin(2 * np.pi * f * t), 0.02 * np.sin(4 * np.pi * f * t),
                  1.4 + 0.12 * np.sin(4 * np.pi * f * t)], 1)
    return Trajectory(times=t, T_lab_humerus=make_pose(exp_so3(w), p), activity="JJ",
                      humerus_length=0.30)


def _peaks(loads: Loads) -> dict[str, float]:
    return {k: round(v, 3) for k, v in loads.peaks().items()}


def main() -> None:
    rng = np.random.default_rng(20201118)
    traj = _synthetic()
    n = len(traj)
    model = ProsthesisModel.for_activity("JJ", 0.30)

    sec, loads = best_time(lambda: interface_loads(traj.times, traj.T_lab_humerus, model))
    emit("interface_loads_4s_200hz_synthetic_jj", n, sec, mass_kg=round(model.mass, 5),
         **_peaks(loads))

    T = traj.T_lab_humerus
    noisy = make_pose(exp_so3(np.radians(0.2) * rng.normal(size=(n, 3))) @ T[:, :3, :3],
                      T[:, :3, 3] + 5e-4 * rng.normal(size=(n, 3)))
    achieved_traj = smooth_gaussian(traj.replace(T_lab_humerus=noisy), pad_mode="odd")

    def compare() -> dict:
        des = interface_loads(traj.times, traj.T_lab_humerus, model)
        ach = interface_loads(achieved_traj.times, achieved_traj.T_lab_humerus, model)
        return kinetic_errors(des, ach, window=(10, n - 10), activity="JJ")

    sec, err = best_time(compare)
    emit("kinetics_desired_vs_achieved_4s_200hz", n, sec, target_seconds=TARGET_S,
         under_target=sec < TARGET_S,
         **{f"{q}_{k}": round(err[q][k], 3) for q in ("axial_force", "bending_moment",
                                                     "torsional_moment")
            for k in ("mae_pct", "error_at_peak_pct")})

    amc = REALDATA / "cmu-jumpingjacks" / "14_14.amc"
    if amc.exists():
        real = smooth_gaussian(resample(window(read_trajectory(amc), 0.0, DURATION), FS))
        assert real.humerus_length is not None
        for act in ("JJ", "JL", "JO"):          # IR has the JO model (90°, no jug)
            m = ProsthesisModel.for_activity(act, real.humerus_length)
            sec, loads = best_time(lambda m=m: interface_loads(real.times, real.T_lab_humerus, m))
            emit(f"interface_loads_cmu_14_14_4s_model_{act}", len(real), sec,
                 humerus_length_m=round(real.humerus_length, 4), mass_kg=round(m.mass, 5),
                 **_peaks(loads))


if __name__ == "__main__":
    main()
