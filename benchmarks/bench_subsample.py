"""Subsampling benchmark: speed against the reference O(N^2) loop, and subsampling error on real
trials, non-uniform versus uniform at 20 % (target: 10 000 frames under 0.5 s).

Cases, one JSON line each (``{"name", "size" (frames), "seconds", ...}``):

* ``nonuniform/synthetic_<N>``: ``subsample_nonuniform`` on a synthetic 200 Hz arm swing (0.8 Hz,
  0.2 mm / 0.05 deg noise) for N = 2 000, 5 000, 10 000, 20 000 (best of 3), with the scaling
  exponent between sizes;
* ``reference/synthetic_<N>``: ``benchmarks/reference_subsample.py`` on the same input in the
  same run (N = 2 000, and 10 000 when the N^2 extrapolation stays under 2 minutes), with
  ``speedup`` and ``identical_indices``;
* ``real/<trial>``: CMU 14_14 jumping jacks 0-3.8 s, CMU 09_06 run, HDM05 jog (C3D), pyomeca
  box lift (C3D); right humerus resampled to 200 Hz. Max and RMS of the shape errors (§7.5) and
  of the time-parameterized path errors for non-uniform and uniform (every 5th) selections, the
  agreement with the reference, and the ITP (8 ms) timing error of the non-uniform durations.

Run: ``.venv/bin/python benchmarks/bench_subsample.py``
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))

import numpy as np
from _common import best_time, emit, machine
from reference_subsample import reference_subsample

from humrep_lab.geometry import exp_so3, make_pose
from humrep_lab.motion.io import read_trajectory
from humrep_lab.motion.kinematics import resample
from humrep_lab.program.subsample import (
    humerus_signals,
    quantize_durations,
    subsample,
    subsample_nonuniform,
)

FS = 200.0
KEEP = 0.2
REALDATA = Path(__file__).resolve().parents[2] / "shared" / "realdata"
TRIALS = {
    "cmu_14_14_jumpingjacks": (REALDATA / "cmu-jumpingjacks" / "14_14.amc", 3.8),
    "cmu_09_06_run": (REALDATA / "cmu-run" / "09_06-run.amc", None),
    "hdm05_jog_c3d": (REALDATA / "hdm05-jog-c3d" / "HDM_dg_06-03_03_120.c3d", None),
    "pyomeca_boxlift": (REALDATA / "pyomeca-boxlift" / "markers_analogs.c3d", None),
}
L_SYNTH = 0.30


def synthetic(n: int, rng: np.random.Generator) -> np.ndarray:
    """A jumping-jack-like humerus swing (poses in the lab frame) at 200 Hz with sensor noise."""
    t = np.arange(n) / FS
    f = 0.8
    w = np.stack([1 - np.cos(2 * np.pi * f * t), 0.2 * np.sin(2 * np.pi * f * t),
                  0.1 * np.sin(4 * np.pi * f * t)], 1)
    p = np.stack([0.15 * np.sin(2 * np.pi * f * t), 0.05 * np.sin(4 * np.pi * f * t),
                  1.4 + 0.1 * np.cos(2 * np.pi * f * t)], 1)
    w += np.radians(0.05) * rng.normal(size=w.shape)
    p += 0.2e-3 * rng.normal(size=p.shape)
    return make_pose(exp_so3(w), p)


def _round(d: dict[str, float]) -> dict[str, float]:
    return {k: round(v, 4) for k, v in d.items()}


def speed() -> None:
    rng = np.random.default_rng(20201118)
    sizes = (2000, 5000, 10000, 20000)
    poses = {n: synthetic(n, rng) for n in sizes}
    fast: dict[int, tuple[float, np.ndarray]] = {}
    for n in sizes:
        sec, idx = best_time(lambda n=n: subsample_nonuniform(poses[n], L_SYNTH, KEEP), repeat=3)
        fast[n] = (sec, idx)
        extra = {}
        if n != sizes[0]:
            extra["scaling_exponent_vs_2000"] = round(math.log(sec / fast[2000][0])
                                                      / math.log(n / 2000), 2)
        emit(f"nonuniform/synthetic_{n}", n, sec, kept=len(idx), target_seconds=0.5,
             under_target=sec < 0.5 if n == 10000 else None, **extra, **machine())
    ref_seconds = {}
    for n in (2000, 10000):
        if n != 2000:
            predicted = ref_seconds[2000] * (n / 2000) ** 2
            if predicted > 120:
                emit(f"reference/synthetic_{n}", n, float("nan"), skipped=True,
                     predicted_seconds=round(predicted, 1))
                continue
        signals = humerus_signals(poses[n], L_SYNTH)
        t0 = time.perf_counter()
        ref = reference_subsample(*signals, KEEP)
        ref_seconds[n] = time.perf_counter() - t0
        emit(f"reference/synthetic_{n}", n, ref_seconds[n],
             identical_indices=bool(np.array_equal(ref, fast[n][1])),
             speedup=round(ref_seconds[n] / fast[n][0], 1), fast_seconds=round(fast[n][0], 4))
    if len(ref_seconds) == 2:
        emit("reference/scaling", 10000, ref_seconds[10000],
             scaling_exponent=round(math.log(ref_seconds[10000] / ref_seconds[2000])
                                    / math.log(5), 2))


def load(path: Path, seconds: float | None):
    traj = resample(read_trajectory(path, side="right"), FS)
    if seconds is not None:
        keep = traj.times - traj.times[0] <= seconds + 1e-9
        traj = traj.replace(times=traj.times[keep], T_lab_humerus=traj.T_lab_humerus[keep],
                            T_lab_thorax=None, events={})
    return traj


def real() -> None:
    for name, (path, seconds) in TRIALS.items():
        if not path.exists():
            emit(f"real/{name}", 0, float("nan"), skipped=True, reason=f"{path} not found")
            continue
        traj = load(path, seconds)
        L = traj.humerus_length_or_default
        T = traj.T_lab_humerus
        t = traj.times
        sec, non = best_time(lambda t=t, T=T, L=L: subsample(t, T, L), repeat=3)
        uni = subsample(t, T, L, method="uniform")
        ref = reference_subsample(*humerus_signals(T, L), KEEP)
        q = quantize_durations(np.diff(traj.times[non.indices]))
        emit(f"real/{name}", len(T), sec, humerus_length_m=round(L, 4),
             identical_to_reference=bool(np.array_equal(ref, non.indices)),
             kept_nonuniform=len(non.indices), kept_uniform=len(uni.indices),
             nonuniform=_round(non.errors.summary()), uniform=_round(uni.errors.summary()),
             itp_max_time_error_ms=round(1e3 * q.max_time_error_s, 3),
             itp_final_time_error_ms=round(1e3 * float(q.time_error_s[-1]), 3))


def main() -> None:
    speed()
    real()


if __name__ == "__main__":
    main()
