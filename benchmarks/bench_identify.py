"""Identification of the controller model's constants from runs: the four real trials x plants.

Run: ``.venv/bin/python benchmarks/bench_identify.py [SEEDS] [--lag-ms=L]`` (default seeds
1..12). Each real trial is prepared as ``bench_refine.py`` prepares it (6 Hz prefilter,
Gaussian 15/10/7, best of 36 tool frames, the default program), executed on
``random_plant(seed)`` and identified (``humrep_lab.program.identify``) from the joint stream
alone, its clock shifted by an unknown offset (1.234 s): from run 0 (the default program) and
from runs 0-1 (run 1: the program the default refinement makes from run 0). One JSON line per
trial x plant x run set: the estimate, the truth (ground truth, for this comparison only),
estimate / truth per constant, which constants the runs determine (the profile's consistent
interval), the residual (pass-time RMS ms, warped shape RMS ms at full speed) at the fit and at
the planner's defaults, evaluations and seconds. ``--lag-ms=L`` executes every run with a
first-order servo lag of L ms on the plant's joints (a structure the model does not have):
the truth is then not in the model family. Predictions on simulated plants.
"""

from __future__ import annotations

import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(__file__))

import bench_mapping
import bench_refine
from _common import emit

from humrep_lab.program.identify import identify
from humrep_lab.program.motion_program import build_program
from humrep_lab.program.refine import Desired, RefineSettings, refine
from instruments.fanuc.plant import random_plant

CLOCK_OFFSET_S = 1.234
"""The joint stream's clock offset to the model's (unknown to the identification)."""


def main() -> None:
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    lag = float(bench_refine._option("--lag-ms", "0")) / 1e3
    seeds = [int(s) for s in (args[0] if args else ",".join(map(str, range(1, 13)))).split(",")]
    for name in bench_mapping.TRIALS:
        traj, r = bench_refine.prepare(name)
        length = traj.humerus_length_or_default
        desired = Desired(times=r.times, q=r.q, T_EE_H=r.T_EE_H, humerus_length=length)
        for seed in seeds:
            plant = random_plant(seed)
            execute = bench_refine.plant_execute(plant.controller_settings(), lag)
            mp = build_program(r.times, r.q, r.T_EE_H, length, "BENCH")
            its = refine(traj, r.T_R_MC, desired, mp, execute, RefineSettings(iterations=1))
            runs = [(it.program, it.run_t + CLOCK_OFFSET_S, it.run_q) for it in its]
            truth = {"accel_time_ms": plant.accel_time_s * 1e3,
                     "gap_ms": (1 - plant.cnt_overlap_scale) * plant.accel_time_s * 1e3,
                     "cnt_overlap_scale": plant.cnt_overlap_scale,
                     "min_segment_ms": plant.min_segment_s * 1e3,
                     "lookahead": plant.lookahead, "round_time_to_itp": plant.round_time_to_itp}
            for label, subset in (("run0", runs[:1]), ("runs01", runs[:2])):
                if len(subset) < (1 if label == "run0" else 2):
                    continue
                t0 = time.perf_counter()
                res = identify(desired, subset)
                est = res.as_dict()
                emit(f"identify/{name}/plant{seed}/{label}", len(subset),
                     time.perf_counter() - t0, servo_lag_ms=lag * 1e3,
                     estimate=est, truth=truth,
                     over_truth={k: round(est[k] / truth[k], 4) for k in
                                 ("accel_time_ms", "min_segment_ms", "cnt_overlap_scale")},
                     gap_error_ms=round(est["gap_ms"] - truth["gap_ms"], 3),
                     lookahead_ok=est["lookahead"] == truth["lookahead"],
                     rounding_ok=est["round_time_to_itp"] == truth["round_time_to_itp"],
                     clock_offset_error_ms=[round((o - CLOCK_OFFSET_S) * 1e3, 2)
                                            for o in est["clock_offsets_s"]])


if __name__ == "__main__":
    main()
