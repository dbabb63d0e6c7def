"""Controller-model check on a real mapped trajectory: what the robot would do with a TP program.

Run: ``.venv/bin/python benchmarks/bench_controller_model.py``. CMU 14_14 jumping jacks, right
humerus, resampled to 200 Hz, 0-3 s, mapped with ``map_trajectory`` on the first virtual tool
frame. Programs: ``J`` moves with ``sec`` timing and CNT100 through every 5th frame (25 ms, what
the study's 20 % subsampling gives) and through every frame (5 ms), each simulated with the
default settings and with ``round_time_to_itp=False``. One JSON line per case:

- programmed vs achieved duration (s) and their ratio;
- joint tracking error (deg, controller convention) against the mapped joint trajectory at the
  mapped frames' instants, three ways: ``unscaled`` (same clock), ``uniform`` (the run's clock
  scaled by achieved / programmed) and ``warped`` (each frame placed by the model's own
  schedule, segment start times plus the τ/2 filter lag: the path error alone);
- peak joint speed ratio achieved / mapped, per joint;
- wall time per simulated second.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(__file__))

from pathlib import Path

import numpy as np
from _common import best_time, emit, machine

from humrep_lab.mapping.optimize import map_trajectory
from humrep_lab.mapping.toolframes import virtual_toolframes
from humrep_lab.motion.io import read_trajectory
from humrep_lab.motion.kinematics import resample
from humrep_lab.robot import urdf_to_fanuc
from instruments.fanuc.controller_model import ControllerRun, ControllerSettings, simulate
from instruments.fanuc.tp import JointPosition, Motion, TPProgram

REALDATA = Path(__file__).resolve().parents[2] / "shared" / "realdata"
AMC = REALDATA / "cmu-jumpingjacks" / "14_14.amc"


def mapped_trial() -> tuple[np.ndarray, np.ndarray]:
    """(times (N,) s, q (N, 6) URDF rad) of the mapped jumping jacks, 200 Hz, 0-3 s."""
    traj = resample(read_trajectory(AMC, side="right"), 200.0)
    keep = traj.times - traj.times[0] <= 3.0 + 1e-9
    times = traj.times[keep] - traj.times[0]
    res = map_trajectory(times, traj.T_lab_humerus[keep], virtual_toolframes().T_EE_H[0])
    if not res.feasible:
        raise SystemExit(f"mapping not feasible: {res.reasons}")
    return times, res.q


def program(times: np.ndarray, q: np.ndarray, step: int) -> tuple[TPProgram, np.ndarray]:
    """J moves with sec timing and CNT100 through every ``step``-th frame (and the last); the
    robot starts at frame 0 (the reference's INIT program). Returns the kept indices too."""
    idx = np.arange(0, len(times), step)
    if idx[-1] != len(times) - 1:
        idx = np.append(idx, len(times) - 1)
    J = np.degrees(urdf_to_fanuc(q[idx]))
    dt = np.diff(times[idx])
    positions = {k: JointPosition(k, tuple(float(v) for v in J[k])) for k in range(1, len(idx))}
    body = tuple(Motion("J", k, round(float(dt[k - 1]), 6), "sec", 100, line=k)
                 for k in range(1, len(idx)))
    return TPProgram(f"JJ_STEP{step}", body, positions), idx


def tracking(run: ControllerRun, times: np.ndarray, q: np.ndarray, idx: np.ndarray
             ) -> dict[str, float]:
    """Max and RMS joint error (deg) of the run against the mapped frames, three clocks."""
    ref = np.degrees(urdf_to_fanuc(q))
    got = np.degrees(urdf_to_fanuc(run.q))
    lag = run.settings.accel_time_s / 2
    prog_t = run.programmed_point_times                        # at kept points
    sched_t = np.append(run.segment_start_times,
                        run.segment_start_times[-1] + run.segment_command_s[-1])
    clocks = {
        "unscaled": times,
        "uniform": times * run.achieved_duration_s / run.programmed_duration_s,
        "warped": np.interp(times, times[idx[0]] + prog_t, sched_t) + lag,
    }
    out: dict[str, float] = {}
    for name, t_run in clocks.items():
        at = np.stack([np.interp(t_run, run.times, got[:, j]) for j in range(6)], axis=1)
        err = np.abs(at - ref)
        out[f"max_err_{name}_deg"] = round(float(err.max()), 3)
        out[f"rms_err_{name}_deg"] = round(float(np.sqrt(np.mean(err ** 2))), 3)
    return out


def main() -> None:
    times, q = mapped_trial()
    ref_speed = np.max(np.abs(np.gradient(urdf_to_fanuc(q), times, axis=0)), axis=0)
    print(f"# {machine()}", flush=True)
    for step in (5, 1):
        prog, idx = program(times, q, step)
        for label, st in (("itp_rounding", ControllerSettings()),
                          ("no_rounding", ControllerSettings(round_time_to_itp=False))):
            secs, run = best_time(lambda p=prog, s=st: simulate(p, start_joints_urdf=q[0],
                                                                settings=s), repeat=3)
            peak = np.max(np.abs(urdf_to_fanuc(run.qd)), axis=0)
            stretched = {tag: sum(tag in t for t in run.segment_limited_by)
                         for tag in ("itp_rounding", "min_segment", "acceleration",
                                     "joint_velocity", "joint_velocity_samples")}
            emit(f"controller_model/cmu_14_14_jj/every_{step}th_frame/{label}",
                 len(prog.motions()), secs,
                 segment_ms=round(1000 * float(np.median(run.segment_programmed_s)), 3),
                 programmed_s=round(run.programmed_duration_s, 4),
                 achieved_s=round(run.achieved_duration_s, 4),
                 slowdown=round(run.slowdown, 4),
                 **tracking(run, times, q, idx),
                 peak_speed_ratio=[round(float(v), 3) for v in peak / ref_speed],
                 peak_velocity_utilisation=round(float(run.peak_velocity_utilisation().max()), 3),
                 segments_limited_by=stretched,
                 seconds_per_simulated_s=round(secs / run.achieved_duration_s, 6),
                 warnings=len(run.warnings))


if __name__ == "__main__":
    main()
