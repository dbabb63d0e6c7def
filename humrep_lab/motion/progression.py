"""Remove the body's forward progression from an overground trial (a Galilean change of frame).

A subject running across the lab carries the humerus metres away, far beyond any robot's reach,
although the loads on the arm depend only on the accelerations and on gravity. Subtracting a
*constant* horizontal velocity — the least-squares line through the body's horizontal path
over the trial — changes no acceleration, no orientation and not the direction of gravity, so
the inertial loads stay exactly the same while the motion stays in place, as on a treadmill.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from humrep_lab.errors import InputFormatError
from humrep_lab.motion.trajectory import Trajectory

Array = NDArray[np.float64]


def progression_velocity(traj: Trajectory) -> Array:
    """Horizontal velocity (3,) m/s of the body: a line fit to the thorax origin if the trial
    has one with finite positions, else to the humerus origin (lab z is vertical)."""
    if len(traj) < 2:
        raise InputFormatError(f"{len(traj)} frame(s)", field="trajectory",
                               expected="at least 2 frames to fit a progression velocity")
    ref = traj.T_lab_humerus[:, :3, 3]
    if traj.T_lab_thorax is not None and np.isfinite(traj.T_lab_thorax[:, :3, 3]).all():
        ref = traj.T_lab_thorax[:, :3, 3]
    t = traj.times - traj.times.mean()
    v = np.zeros(3)
    v[:2] = (t @ (ref[:, :2] - ref[:, :2].mean(axis=0))) / (t @ t)
    return v


def remove_progression(traj: Trajectory) -> tuple[Trajectory, Array]:
    """The trial seen from a frame moving with the body's mean horizontal velocity, and that
    velocity (3,) m/s. Positions change by ``−v · (t − t0)``; nothing else does."""
    v = progression_velocity(traj)
    shift = -(traj.times - traj.times[0])[:, None] * v
    hum = traj.T_lab_humerus.copy()
    hum[:, :3, 3] += shift
    tho = None
    if traj.T_lab_thorax is not None:
        tho = traj.T_lab_thorax.copy()
        tho[:, :3, 3] += shift
    return traj.replace(T_lab_humerus=hum, T_lab_thorax=tho), v
