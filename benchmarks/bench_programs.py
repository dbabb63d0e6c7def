"""The controller model's predictions on the real trials: program → predicted run → verify.

Run: ``.venv/bin/python benchmarks/bench_programs.py``. For each real trial (as in
``bench_mapping.py``: right humerus at 200 Hz, overground runs with their progression removed)
the best of the 36 virtual tool frames is programmed with the default (non-uniform, 20 %,
``sec`` timing, CNT100) and the uniform subsampling, the controller model predicts the run, and
the predicted humerus motion is verified against the desired one (joints → lab exactly). One
JSON line per trial and method: programmed vs predicted duration, the path error of the
waypoints, nMAE (magnitude of the difference, %) and the kinetic error at the axial-force peak.
These are predictions from the model's assumed constants, not measurements.
"""

from __future__ import annotations

import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(__file__))

from _common import emit
from bench_mapping import TRIALS, load

from humrep_lab.mapping.sweep import map_toolframes
from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes
from humrep_lab.program.motion_program import ProgramSettings, build_program, to_tp
from humrep_lab.verify.verification import AchievedJoints, verify
from humrep_lab.verify.verify_kinetics import verification_loads
from instruments.fanuc.controller_model import simulate


def main() -> None:
    for name, spec in TRIALS.items():
        traj = load(*spec)
        length = traj.humerus_length_or_default
        vt = virtual_toolframes(Fixture(humerus_length=length))
        r = map_toolframes(traj.times, traj.T_lab_humerus, vt.T_EE_H, vt.labels).chosen
        for method, settings in (("nonuniform", ProgramSettings()),
                                 ("uniform", ProgramSettings(uniform=True))):
            t0 = time.perf_counter()
            mp = build_program(r.times, r.q, r.T_EE_H, length, "BENCH", settings)
            main_p, _ = to_tp(mp)
            run = simulate(main_p)
            seconds = time.perf_counter() - t0
            res = verify(traj, AchievedJoints(run.times, run.q, r.T_R_MC, r.T_EE_H))
            _, _, _, kin = verification_loads(res, length)
            err = mp.subsample.errors.summary()
            emit(f"program_prediction/{name}/{method}", len(traj), seconds,
                 waypoints=len(mp.q), programmed_s=round(run.programmed_duration_s, 3),
                 predicted_s=round(run.achieved_duration_s, 3),
                 path_distal_max_mm=round(err["path_distal_max_mm"], 2),
                 rate=round(res.alignment.rate, 4),
                 nmae_percent={v: round(m["magnitude_of_difference"], 2)
                               for v, m in res.nmae_percent.items()},
                 all_goals_met=res.all_passed,
                 axial_force_error_at_peak_percent=round(
                     kin["axial_force"]["error_at_peak_pct"], 2))


if __name__ == "__main__":
    main()
