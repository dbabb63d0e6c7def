"""Clearance benchmark: the 36-tool-frame sweep with and without the collision constraints.

Run: ``.venv/bin/python benchmarks/bench_clearance.py`` (one thread). The four real trials of
``bench_mapping.py`` (3 s or the whole run, 200 Hz, overground runs without their progression),
the paper's 36 virtual tool frames, the default cell (floor in base_link's plane, 50 mm
margin) and each trial's specimen (prosthesis at the activity's elbow angle). Cases:

- ``sweep36_no_clearance`` / ``sweep36_clearance``: seconds (best of 2 wall, and the CPU time
  of that run), feasible tool frames, the chosen mapping's minimum clearance and pair (for the
  unconstrained sweep: measured afterwards, what the robot would have done);
- ``clearance_per_frame``: the compiled per-frame clearance of a 601-frame joint path
  (all pairs, bounded search), µs per frame;
- ``library_full_speed``: the fraction of the trials feasible at full speed with clearances,
  and the smallest slow-down over the whole sweep of the others.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(__file__))

import time
from pathlib import Path

from _common import emit
from bench_mapping import REALDATA, TRIALS, load

from humrep_lab.cell.clearance import build_scene, trajectory_clearance
from humrep_lab.cell.specimen import specimen_for_trajectory
from humrep_lab.mapping.optimize import MappingSettings
from humrep_lab.mapping.sweep import map_toolframes, smallest_slowdown
from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes


def _timed(fn, repeat: int = 2):
    best, cpu, out = float("inf"), float("inf"), None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall, c = time.perf_counter() - t0, time.process_time() - c0
        if wall < best:
            best, cpu = wall, c
    return best, cpu, out


def _located(path):
    """The trial under HUMREP_REALDATA when set (a git worktree is not beside ../shared)."""
    root = os.environ.get("HUMREP_REALDATA")
    return path if root is None else Path(root) / path.relative_to(REALDATA)


def main() -> None:
    specs = {name: (_located(p), *rest) for name, (p, *rest) in TRIALS.items()}
    trials = {name: load(*spec) for name, spec in specs.items() if spec[0].exists()}
    first = next(iter(trials.values()))
    vt0 = virtual_toolframes(Fixture(humerus_length=first.humerus_length_or_default))
    map_toolframes(first.times[:30], first.T_lab_humerus[:30], vt0.T_EE_H[:1], vt0.labels[:1],
                   specimen=specimen_for_trajectory(first))           # load the kernels
    slowdowns = {}
    for name, traj in trials.items():
        n = len(traj)
        vt = virtual_toolframes(Fixture(humerus_length=traj.humerus_length_or_default))
        sp = specimen_for_trajectory(traj)
        for clear in (False, True):
            s = MappingSettings(clearance=clear)
            wall, cpu, sweep = _timed(lambda s=s, clear=clear, traj=traj, vt=vt, sp=sp:
                                      map_toolframes(traj.times, traj.T_lab_humerus, vt.T_EE_H,
                                                     vt.labels, settings=s,
                                                     specimen=sp if clear else None))
            r = sweep.chosen
            c = trajectory_clearance(build_scene(specimen=sp, T_EE_H=r.T_EE_H), r.q)
            emit(f"sweep36_{'clearance' if clear else 'no_clearance'}/{name}", n, wall,
                 cpu_seconds=round(cpu, 4), duration_s=round(float(traj.duration), 3),
                 feasible_toolframes=int(sweep.feasible.sum()), chosen_feasible=r.feasible,
                 min_clearance_mm=round(c.minimum * 1000, 1), pair=c.pair,
                 max_vel_utilisation=round(r.max_utilisation, 4))
        slowdowns[name] = smallest_slowdown(sweep)
        if name == next(iter(trials)):
            scene = build_scene(specimen=sp, T_EE_H=r.T_EE_H)
            q = r.q
            trajectory_clearance(scene, q)
            t0 = time.perf_counter()
            for _ in range(50):
                trajectory_clearance(scene, q)
            per = (time.perf_counter() - t0) / 50 / len(q)
            emit("clearance_per_frame", len(q), per, microseconds_per_frame=round(per * 1e6, 3),
                 checks=len(scene.checks))
    full = [k for k, f in slowdowns.items() if f == 1.0]
    rest = {k: round(f, 3) for k, f in slowdowns.items() if f != 1.0}
    emit("library_full_speed", len(slowdowns), 0.0,
         fraction_feasible_full_speed=round(len(full) / max(len(slowdowns), 1), 3),
         feasible=full, smallest_slowdown_of_the_rest=rest)


if __name__ == "__main__":
    main()
