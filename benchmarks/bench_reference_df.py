"""Benchmark of the COBYLA baseline (reference_df.py) on a real trial.

Run: ``.venv/bin/python benchmarks/bench_reference_df.py`` (single thread). Prints one JSON line
per case: ``name, size (frames), seconds (one solve = one tool frame), max_vel_utilisation
(peak over frames and joints, controller convention), max_pos_err_mm / max_rot_err_deg (humerus,
relative trajectory), n_evals (NLopt evaluations), feasible (§4.7)`` plus diagnostics.

Data: CMU 14_14 jumping jacks, right humerus, 0-3 s, resampled from 120 Hz to 200 Hz (the
study's rate) with ``interpolate_poses``.

Tool frame ``T_EE_H``: the humerus clamped on the flange by its distal end, its long axis on
the flange axis and its head 0.25 m out from the flange. The humerus z axis points proximally
(towards the head), so it is +z of tool0, and x/y are taken equal to tool0's (an arbitrary
axial clocking). The bone is ~0.30 m long, so the clamp sits ~5 cm above the elbow.

Workspace box for the start flange position (the study's corners are not in the code; these are
assumed): x 0.5-1.6 m, y ±0.8 m, z −0.4-1.0 m in ``base`` (0.525 m above the floor mount).

Cases: the default seed set solved the way pagmo did (all seeds in one population, NLopt from
the best-ranked, pagmo's champion returned), the same with NLopt's end point returned
(``_nlopt_point``), each default seed on its own (seed sensitivity), and 150/300-frame windows
of the same trial with the default set (scaling with N).
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(__file__))

from pathlib import Path

import numpy as np
from _common import emit, machine
from reference_df import ReferenceResult, default_seeds, solve_reference_df

from humrep_lab.geometry import interpolate_poses, make_pose
from humrep_lab.motion.formats.asf_amc import read_amc_trajectory

REALDATA = Path(__file__).resolve().parents[2] / "shared" / "realdata"
TRIAL = REALDATA / "cmu-jumpingjacks" / "14_14.amc"
RATE_HZ = 200.0
DURATION_S = 3.0
T_EE_H = make_pose(np.eye(3), [0.0, 0.0, 0.25])
WORKSPACE = (np.array([0.5, -0.8, -0.4]), np.array([1.6, 0.8, 1.0]))


def _load(n: int) -> np.ndarray:
    """The first ``n`` frames (N, 4, 4) of the right humerus at 200 Hz, lab z-up, m."""
    traj = read_amc_trajectory(TRIAL, side="right")
    return interpolate_poses(traj.times, traj.T_lab_humerus, np.arange(n) / RATE_HZ)


def _emit(name: str, n: int, r: ReferenceResult) -> None:
    emit(name, n, r.seconds,
         max_vel_utilisation=round(float(r.max_vel_utilisation.max()), 4),
         max_pos_err_mm=round(r.max_pos_err_mm, 5), max_rot_err_deg=round(r.max_rot_err_deg, 6),
         n_evals=r.n_evals, feasible=r.feasible,
         vel_utilisation_per_joint=np.round(r.max_vel_utilisation, 3).tolist(),
         vel_utilisation_urdf_max=round(float(r.max_vel_utilisation_urdf.max()), 4),
         n_violations=r.n_violations, no_tilt_residual_deg=np.round(
             np.degrees(r.no_tilt_residual), 4).tolist(), tilt_deg=round(r.tilt_deg, 4),
         cost=round(r.cost, 2), seed_index=r.seed_index, nlopt_result=r.nlopt_result,
         champion_is_seed=r.champion_is_seed, within_tolerances=r.within_tolerances,
         n_derivations=r.n_derivations,
         ms_per_derivation=round(1e3 * r.seconds / max(r.n_derivations, 1), 3),
         start_joints_deg=np.round(np.degrees(r.joints[0]), 1).tolist())


def main() -> None:
    if not TRIAL.is_file():
        sys.exit(f"real data not found: {TRIAL}")
    print(f"# machine {machine()}", flush=True)
    n_full = round(DURATION_S * RATE_HZ)
    F = _load(n_full)
    seeds = default_seeds()
    solve_reference_df(F[:20], 1.0 / RATE_HZ, T_EE_H, seeds[:1], workspace=WORKSPACE)  # warm-up

    for n in (150, 300, n_full):
        r = solve_reference_df(F[:n], 1.0 / RATE_HZ, T_EE_H, seeds, workspace=WORKSPACE)
        _emit("reference_df_cmu1414_jj_default_seeds", n, r)
        r = solve_reference_df(F[:n], 1.0 / RATE_HZ, T_EE_H, seeds, workspace=WORKSPACE,
                               keep_pagmo_champion=False)
        _emit("reference_df_cmu1414_jj_default_seeds_nlopt_point", n, r)
    for k in range(len(seeds)):
        r = solve_reference_df(F, 1.0 / RATE_HZ, T_EE_H, seeds[k:k + 1], workspace=WORKSPACE)
        _emit(f"reference_df_cmu1414_jj_seed{k}", n_full, r)


if __name__ == "__main__":
    main()
