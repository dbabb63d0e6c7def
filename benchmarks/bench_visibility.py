"""Visibility benchmark: the 36-tool-frame sweep with and without the hemisphere constraint.

Run: ``.venv/bin/python benchmarks/bench_visibility.py`` (one thread). The four real trials of
``bench_mapping.py``, the paper's 36 virtual tool frames, the default cell with each trial's
specimen (clearance on in both cases), and the simulated lab's tracker pose, hemisphere on the
flange and marker layout (``instruments.optotrak.sim``: ``default_T_R_OT``,
``default_T_EE_HS``, ``hemisphere_body``; 60° LED cone, 4 of 7 markers, 5° margin). Case
``sweep36_no_visibility`` / ``sweep36_visibility``: seconds (best of 2 wall, and the CPU time
of that run), feasible tool frames, and for the chosen mapping the fewest visible markers over
the frames and the frames with fewer than 4 (for the unconstrained sweep: measured afterwards,
what the tracker would have seen).
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(__file__))

import numpy as np
from _common import emit
from bench_clearance import _located, _timed
from bench_mapping import TRIALS, load

from humrep_lab.cell.specimen import specimen_for_trajectory
from humrep_lab.cell.visibility import Visibility, trajectory_visibility
from humrep_lab.mapping.sweep import map_toolframes
from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes
from humrep_lab.robot import fk, m20ia
from instruments.optotrak.sim import default_T_EE_HS, default_T_R_OT, hemisphere_body


def main() -> None:
    hs = hemisphere_body()
    vis = Visibility(default_T_R_OT(), default_T_EE_HS(), hs.markers_m, hs.normals)
    model = m20ia()
    specs = {name: (_located(p), *rest) for name, (p, *rest) in TRIALS.items()}
    trials = {name: load(*spec) for name, spec in specs.items() if spec[0].exists()}
    first = next(iter(trials.values()))
    vt0 = virtual_toolframes(Fixture(humerus_length=first.humerus_length_or_default))
    map_toolframes(first.times[:30], first.T_lab_humerus[:30], vt0.T_EE_H[:1], vt0.labels[:1],
                   specimen=specimen_for_trajectory(first), visibility=vis)  # load kernels
    for name, traj in trials.items():
        vt = virtual_toolframes(Fixture(humerus_length=traj.humerus_length_or_default))
        sp = specimen_for_trajectory(traj)
        for v in (None, vis):
            wall, cpu, sweep = _timed(lambda v=v, traj=traj, vt=vt, sp=sp: map_toolframes(
                traj.times, traj.T_lab_humerus, vt.T_EE_H, vt.labels, specimen=sp,
                visibility=v))
            r = sweep.chosen
            with np.errstate(invalid="ignore"):
                check = trajectory_visibility(vis, fk(model, r.q))
            counts = check.visible_per_frame
            emit(f"sweep36_{'visibility' if v else 'no_visibility'}/{name}", len(traj), wall,
                 cpu_seconds=round(cpu, 4), duration_s=round(float(traj.duration), 3),
                 feasible_toolframes=int(sweep.feasible.sum()), chosen_feasible=r.feasible,
                 fewest_visible_markers=int(counts.min()),
                 frames_below_4=int(np.sum(counts < 4)),
                 min_visibility_margin_deg=round(float(np.degrees(check.min_margin)), 2),
                 max_vel_utilisation=round(r.max_utilisation, 4))


if __name__ == "__main__":
    main()
