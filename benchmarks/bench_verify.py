"""Benchmark of the kinematic verification (`humrep verify`): one 4 s trial, CMU 14_14 jumping
jacks 0-4 s at 200 Hz against a perturbed copy at 125 Hz (20 ms late, 1 % slow, 0.1 mm / 0.05 deg
noise). Cases: the achieved in the lab (no frame fit), in another frame (yaw + translation fit),
and the filtered/alignment-only timings. Prints one JSON line per case (seconds, nMAE, alignment).

Target: verification + kinetics under 0.5 s per trial (kinetics is timed by its own benchmark).

Long trials (``verify/long_<s>s``): a synthetic non-periodic humerus motion (smoothed Gaussian
noise, seeded; 200 Hz) of 30 s, 2 min and 10 min against a copy at 125 Hz, 20 ms late and 1 %
slow, verified in the lab frame with the free rate fit (``estimate_rate``, which also recovers
the offset and rate): the cost must grow linearly with the duration (it was
quadratic: 30 s took 16 s and 120 s 202 s before the windowed alignment).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import best_time, emit, machine

from humrep_lab.geometry import exp_so3, interpolate_poses, inv, make_pose, rot_z
from humrep_lab.motion.activities import window
from humrep_lab.motion.io import read_trajectory
from humrep_lab.motion.kinematics import resample
from humrep_lab.motion.trajectory import Trajectory
from humrep_lab.verify.verification import VerifySettings, verify

REAL = Path(__file__).resolve().parents[2] / "shared" / "realdata" / "cmu-jumpingjacks"


def cases():
    raw = read_trajectory(REAL / "14_14.amc")
    d = resample(window(raw, 0.0, 4.0), 200.0)
    d = d.replace(times=d.times - d.times[0], activity="JJ")
    rng = np.random.default_rng(20201118)
    delay, rate = 0.020, 1.01
    ta = np.arange(-0.2, d.times[-1] * rate + 0.2, 0.008)
    Ta = interpolate_poses(d.times, d.T_lab_humerus, (ta - delay) / rate)
    noise = make_pose(exp_so3(rng.normal(0, np.radians(0.05), (len(ta), 3))),
                      rng.normal(0, 1e-4, (len(ta), 3)))
    lab = Trajectory(times=ta, T_lab_humerus=Ta @ noise, source="perturbed-lab")
    G = make_pose(rot_z(0.9), [0.7, -0.4, 0.1])
    other = Trajectory(times=ta, T_lab_humerus=inv(G) @ Ta @ noise, source="perturbed-frame")
    return d, {"lab_no_frame_fit": (lab, VerifySettings(frame_fit="none")),
               "other_frame_yaw_fit": (other, VerifySettings()),
               "other_frame_fixed_rate": (other, VerifySettings(estimate_rate=False))}, \
        delay, rate


def long_trial(duration_s: float, delay: float = 0.020, rate: float = 1.01):
    """(desired, achieved) of ``duration_s`` of smoothed-noise motion (module docstring)."""
    from scipy.ndimage import gaussian_filter1d

    rng = np.random.default_rng(20201118)
    t = np.arange(int(duration_s * 200.0) + 1) / 200.0
    x = gaussian_filter1d(rng.normal(size=(len(t), 6)), 30.0, axis=0)
    x /= x.std(0)
    d = Trajectory(times=t, T_lab_humerus=make_pose(exp_so3(0.4 * x[:, 3:]),
                                                     0.1 * x[:, :3] + [0.0, 0.0, 1.4]),
                   activity="JJ")
    ta = np.arange(-0.2, t[-1] * rate + 0.2, 0.008)
    Ta = interpolate_poses(d.times, d.T_lab_humerus, np.clip((ta - delay) / rate, 0, t[-1]))
    return d, Trajectory(times=ta, T_lab_humerus=Ta, source="perturbed-lab")


def main() -> None:
    long_only = "--long" in sys.argv
    for duration in (30.0, 120.0, 600.0):
        d, ach = long_trial(duration)
        # the free rate fit (estimate_rate): the full search, and offset and rate to recover
        free = VerifySettings(frame_fit="none", estimate_rate=True)
        sec, r = best_time(lambda d=d, ach=ach, s=free: verify(d, ach, settings=s), repeat=1)
        emit(f"verify/long_{duration:g}s", len(d), sec, achieved_frames=len(ach),
             seconds_per_trial_second=round(sec / duration, 4),
             offset_err_ms=round((r.alignment.offset_s - 0.020) * 1e3, 4),
             rate_err_percent=round((r.alignment.rate - 1.01) * 100, 6), **machine())
    if long_only:
        return
    d, runs, delay, rate = cases()
    for name, (ach, settings) in runs.items():
        sec, r = best_time(lambda ach=ach, settings=settings: verify(d, ach, settings=settings),
                           repeat=5)
        nm = r.nmae_percent
        emit(f"verify/{name}", len(d), sec, achieved_frames=len(ach), frames=r.frames,
             offset_err_ms=round((r.alignment.offset_s - delay) * 1e3, 4),
             rate_err_percent=round((r.alignment.rate - rate) * 100, 5),
             yaw_deg=round(r.alignment.yaw_deg, 4), correlation=round(r.alignment.correlation, 6),
             nmae_magnitude_of_difference={v: round(nm[v]["magnitude_of_difference"], 3)
                                           for v in nm},
             nmae_difference_of_magnitudes={v: round(nm[v]["difference_of_magnitudes"], 3)
                                            for v in nm},
             nmae_max_axis={v: round(max(nm[v][a] for a in ("ML", "AP", "IS")), 3) for v in nm},
             passed=dict(r.passed), target_s=0.5, **machine())


if __name__ == "__main__":
    main()
