"""On every real trial (and the bundled CMU 14_14) the chosen mapping clears the floor, the
pedestal and the robot itself by the cell's margin at every full-rate frame, by the compiled
distances and by the independent pinocchio + coal re-check."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from humrep_lab.cell.cell import Cell, Pedestal
from humrep_lab.cell.clearance import build_scene, trajectory_clearance
from humrep_lab.cell.coal_check import coal_clearance
from humrep_lab.cell.specimen import specimen_for_trajectory
from humrep_lab.mapping.optimize import MappingSettings
from humrep_lab.mapping.sweep import map_toolframes
from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes
from humrep_lab.motion.io import read_trajectory
from humrep_lab.motion.kinematics import resample
from humrep_lab.motion.progression import remove_progression

BUNDLED = Path(__file__).resolve().parents[2] / "humrep_lab" / "data" / "cmu_14_14" / "14_14.amc"
# (path below realdata, overground: progression removed); 3 s of each at 200 Hz
TRIALS = {
    "cmu_13_30": ("cmu-jumpingjacks/13_30.amc", False),
    "cmu_14_14": ("cmu-jumpingjacks/14_14.amc", False),
    "cmu_09_06_run": ("cmu-run/09_06-run.amc", True),
    "hdm05_jog_amc": ("hdm05-jog-c3d/HDM_dg_06-03_03_120.amc", True),
    "hdm05_jog_c3d": ("hdm05-jog-c3d/HDM_dg_06-03_03_120.c3d", True),
    "pyomeca_boxlift": ("pyomeca-boxlift/markers_analogs.c3d", False),
}
# A pedestal-mounted robot: the floor 0.4 m below base_link, a 0.9 m square pedestal.
CELL = Cell(name="test: pedestal cell", floor_z=-0.4, pedestal=Pedestal(size=(0.9, 0.9)))


def _load(path: Path, overground: bool):
    traj = read_trajectory(path, side="right")
    if overground:
        traj, _ = remove_progression(traj)
    traj = resample(traj, 200.0)
    keep = traj.times - traj.times[0] <= 3.0 + 1e-9
    return traj.replace(times=traj.times[keep], T_lab_humerus=traj.T_lab_humerus[keep],
                        T_lab_thorax=None, events={})


def _check(traj) -> bool:
    vt = virtual_toolframes(Fixture(humerus_length=traj.humerus_length_or_default,
                                    n_rotations=1))      # 3 tool frames: one per clamp position
    specimen = specimen_for_trajectory(traj)
    sweep = map_toolframes(traj.times, traj.T_lab_humerus, vt.T_EE_H, vt.labels,
                           settings=MappingSettings(cell=CELL), specimen=specimen)
    r = sweep.chosen
    if not r.feasible:
        return False
    scene = build_scene(CELL, specimen, r.T_EE_H)
    ours = trajectory_clearance(scene, r.q)
    assert ours.clear and np.all(ours.per_frame >= CELL.margin), ours.pair
    theirs = coal_clearance(scene, r.q)
    assert np.all(theirs >= CELL.margin)
    np.testing.assert_allclose(ours.per_frame, theirs, rtol=0, atol=1e-6)
    assert abs(r.min_clearance_m - ours.minimum) <= 1e-12
    return True


def test_bundled_cmu_14_14_clears_the_cell():
    assert _check(_load(BUNDLED, False))


def test_every_real_trial_clears_the_cell(realdata):
    feasible = {name: _check(_load(realdata / rel, over)) for name, (rel, over)
                in TRIALS.items() if (realdata / rel).exists()}
    assert feasible, "no real trial found"
    # every trial has a clear, fast-enough mapping, and each was re-checked above
    assert all(feasible.values()), feasible
