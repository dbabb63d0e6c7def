"""FANUC units at the instrument boundary: XYZWPR (mm, deg) <-> 4x4 poses (m, rad).

The conversion itself lives in :mod:`humrep_lab.robot.conventions` (the robot's conventions are
the ground floor that ``robot/`` and ``motion/`` use too); this module re-exports it for the
FANUC instrument code, so that ``instruments.fanuc.units.from_xyzwpr`` keeps working.

>>> T = from_xyzwpr([100.0, 0.0, 50.0, 0.0, 0.0, 90.0])
>>> [round(float(v), 6) for v in to_xyzwpr(T)]
[100.0, 0.0, 50.0, 0.0, 0.0, 90.0]
"""

from __future__ import annotations

from humrep_lab.robot.conventions import MM_PER_M, from_xyzwpr, to_xyzwpr

__all__ = ["MM_PER_M", "from_xyzwpr", "to_xyzwpr"]
