"""Mapping benchmark on the real trials: our placement search vs the reference DF baseline.

Run: ``.venv/bin/python benchmarks/bench_mapping.py`` (single thread except the library case).
Trials (``../shared/realdata``), right humerus resampled to 200 Hz (the study's rate):
CMU 14_14 jumping jacks 0-3 s, CMU 09_06 run (1.2 s), HDM05 jog from the C3D markers (1.7 s),
pyomeca box lift 0-3 s; the two overground runs seen from a frame moving with the body's mean
horizontal velocity (accelerations unchanged). Cases per trial, one JSON line each:

- ``kernel_load``: the first evaluation in a fresh process (loads the compiled kernels from
  numba's on-disk cache; the very first run after installing compiles them, ~8 s, once).
- ``ours_36_toolframes``: the paper's 36 virtual tool frames (default fixture), total seconds
  and seconds per tool frame.
- ``ours_single`` and ``reference_df``: the same single tool frame (humerus on the flange axis,
  head 0.25 m out; the baseline's benchmark frame) and the same start-pose workspace box,
  with ``speedup`` = reference seconds / ours (best of 5 for ours, of 2 for the reference);
  ``reference_df_as_written``: the same solve with the reference's cost structure (three
  derivations per evaluation).
- ``library_all_cores``: every trial × 36 tool frames through ``map_library`` on all cores.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(__file__))

import tempfile
import time
from pathlib import Path

import numpy as np
from _common import best_time, emit
from reference_df import solve_reference_df

from humrep_lab.geometry import make_pose
from humrep_lab.mapping.library import map_library
from humrep_lab.mapping.optimize import MappingSettings, WorkspaceBox, map_trajectory
from humrep_lab.mapping.sweep import map_toolframes
from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes
from humrep_lab.motion.io import read_trajectory, write_trajectory
from humrep_lab.motion.kinematics import resample
from humrep_lab.motion.progression import remove_progression

REALDATA = Path(__file__).resolve().parents[2] / "shared" / "realdata"
TRIALS = {   # file, seconds kept, overground (forward progression removed)
    "cmu_14_14_jumpingjacks": (REALDATA / "cmu-jumpingjacks" / "14_14.amc", 3.0, False),
    "cmu_09_06_run": (REALDATA / "cmu-run" / "09_06-run.amc", None, True),
    "hdm05_jog_c3d": (REALDATA / "hdm05-jog-c3d" / "HDM_dg_06-03_03_120.c3d", None, True),
    "pyomeca_boxlift": (REALDATA / "pyomeca-boxlift" / "markers_analogs.c3d", 3.0, False),
}
T_EE_SINGLE = make_pose(np.eye(3), [0.0, 0.0, 0.25])
BOX = WorkspaceBox(lower=(0.5, -0.8, -0.4), upper=(1.6, 0.8, 1.0))


def load(path: Path, seconds: float | None, overground: bool):
    traj = read_trajectory(path, side="right")
    if overground:
        traj, _ = remove_progression(traj)
    traj = resample(traj, 200.0)
    if seconds is not None:
        keep = traj.times - traj.times[0] <= seconds + 1e-9
        traj = traj.replace(times=traj.times[keep], T_lab_humerus=traj.T_lab_humerus[keep],
                            T_lab_thorax=None if traj.T_lab_thorax is None
                            else traj.T_lab_thorax[keep], events={})
    return traj


def main() -> None:
    trials = {name: load(*spec) for name, spec in TRIALS.items()}
    first = next(iter(trials.values()))
    t0 = time.perf_counter()
    map_trajectory(first.times[:20], first.T_lab_humerus[:20], T_EE_SINGLE)
    emit("kernel_load", 20, time.perf_counter() - t0)
    box = (np.array(BOX.lower), np.array(BOX.upper))
    for name, traj in trials.items():
        n = len(traj)
        vt = virtual_toolframes(Fixture(humerus_length=traj.humerus_length_or_default))
        sweep = map_toolframes(traj.times, traj.T_lab_humerus, vt.T_EE_H, vt.labels)
        best = sweep.chosen
        total = sum(r.seconds for r in sweep.results)
        emit(f"ours_36_toolframes/{name}", n, total, seconds_per_toolframe=total / 36,
             feasible_toolframes=int(sweep.feasible.sum()),
             best_max_vel_utilisation=round(best.max_utilisation, 4),
             max_pos_err_mm=best.max_pos_err_mm, max_rot_err_deg=best.max_rot_err_deg)

        t_ours, ours = best_time(lambda traj=traj: map_trajectory(
            traj.times, traj.T_lab_humerus, T_EE_SINGLE,
            settings=MappingSettings(workspace=BOX)), repeat=5)
        emit(f"ours_single/{name}", n, t_ours, feasible=ours.feasible,
             max_vel_utilisation=round(ours.max_utilisation, 4),
             max_pos_err_mm=ours.max_pos_err_mm, max_rot_err_deg=ours.max_rot_err_deg,
             evaluations=ours.evaluations)
        dt = float(np.median(np.diff(traj.times)))
        refs = [solve_reference_df(traj.T_lab_humerus, dt, T_EE_SINGLE, workspace=box)
                for _ in range(2)]
        ref = min(refs, key=lambda r: r.seconds)
        emit(f"reference_df/{name}", n, ref.seconds, feasible=bool(ref.feasible),
             max_vel_utilisation=round(float(ref.max_vel_utilisation.max()), 4),
             max_pos_err_mm=round(ref.max_pos_err_mm, 5),
             max_rot_err_deg=round(ref.max_rot_err_deg, 6), evaluations=ref.n_evals,
             speedup=round(ref.seconds / t_ours, 1))
        # the same with the reference's own cost structure: computeDerived three times per
        # fitness evaluation (objective, equalities, inequalities; seed_pipeline.md §4.5)
        ref3 = min((solve_reference_df(traj.T_lab_humerus, dt, T_EE_SINGLE, workspace=box,
                                       derivations_per_evaluation=3) for _ in range(2)),
                   key=lambda r: r.seconds)
        emit(f"reference_df_as_written/{name}", n, ref3.seconds, evaluations=ref3.n_evals,
             derivations=ref3.n_derivations, speedup=round(ref3.seconds / t_ours, 1))

    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "trials"
        for name, traj in trials.items():
            write_trajectory(traj, src / f"{name}.parquet")
        report = map_library(src, Path(tmp) / "out", n_toolframes=36, jobs=os.cpu_count() or 1)
        s = report["summary"]
        emit("library_all_cores", s["trials"] * s["toolframes"], s["seconds"], jobs=s["jobs"],
             feasible_trials=s["feasible_trials"],
             recommended_toolframes=s["recommended_toolframes"],
             trials=[{"name": t["name"], "feasible_toolframes": len(t["feasible_toolframes"]),
                      "best_max_vel_utilisation": t["best_utilisation"],
                      "min_slowdown": t["min_slowdown"]} for t in report["trials"]])


if __name__ == "__main__":
    main()
