"""Robot kinematics benchmark: vectorized FK / Jacobian / analytic IK over 10,000 samples.

Run: ``.venv/bin/python benchmarks/bench_robot.py`` (single thread). Prints one JSON line per
case; FK is compared with a per-configuration pinocchio loop measured in the same run.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(__file__))

import numpy as np
from _common import best_time, emit

from humrep_lab.robot import fanuc_to_urdf, fk, ik, jacobian, m20ia
from humrep_lab.robot.reference import pinocchio_fk

N = 10_000


def main() -> None:
    model = m20ia()
    rng = np.random.default_rng(0)
    q = fanuc_to_urdf(rng.uniform(model.limits.lower, model.limits.upper, (N, 6)))

    t_fk, T = best_time(lambda: fk(model, q))
    t_pin, T_pin = best_time(lambda: pinocchio_fk(q), repeat=3)
    emit("fk_numpy", N, t_fk, max_err_vs_pinocchio_m=float(np.abs(T - T_pin).max()),
         target_s=0.010)
    emit("fk_pinocchio_loop", N, t_pin, speedup_numpy=round(t_pin / t_fk, 1))

    t_jac, _ = best_time(lambda: jacobian(model, q))
    emit("jacobian_numpy", N, t_jac)

    t_ik, sol = best_time(lambda: ik(model, T))
    valid = sol.valid
    Tq = fk(model, sol.q[valid])
    Tt = np.broadcast_to(T[:, None], (*valid.shape, 4, 4))[valid]
    emit("ik_all_branches", N, t_ik, slots=int(sol.q.shape[1]),
         valid_per_pose=round(float(valid.sum(axis=1).mean()), 2),
         max_fk_ik_err_m=float(np.abs(Tq[:, :3, 3] - Tt[:, :3, 3]).max()), target_s=0.020)


if __name__ == "__main__":
    main()
