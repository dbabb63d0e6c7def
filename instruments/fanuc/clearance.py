"""Clearance check of a TP program: waypoints and the controller model's interpolated path.

``humrep program check`` calls :func:`check_clearance` beside the syntactic/limit validation
of :func:`instruments.fanuc.ls.validate`: every joint waypoint of the program (its ``P[n]`` in
joint representation) and every 8 ms sample of the path the controller model predicts
(:func:`instruments.fanuc.controller_model.simulate`, CNT corner-cutting included) must keep
the cell's margin to the floor, the pedestal, the keep-out boxes and the robot itself, with the
specimen on the flange when it is known (:mod:`humrep_lab.cell.clearance`).
"""

from __future__ import annotations

import numpy as np

from humrep_lab.cell.cell import Cell, default_cell
from humrep_lab.cell.clearance import build_scene, trajectory_clearance
from humrep_lab.cell.specimen import Specimen
from humrep_lab.robot.conventions import fanuc_to_urdf
from instruments.fanuc.ls import Problem
from instruments.fanuc.tp import JointPosition, Motion, TPProgram


def _waypoints(program: TPProgram) -> tuple[np.ndarray, list[int]]:
    """Joint waypoints (K, 6) URDF rad in program order and their /MN line numbers."""
    q, lines = [], []
    for n, item in enumerate(program.body, start=1):
        if isinstance(item, Motion):
            pos = program.positions.get(item.position)
            if isinstance(pos, JointPosition):
                q.append(fanuc_to_urdf(np.radians(np.asarray(pos.joints_deg, dtype=float))))
                lines.append(n)
    return np.asarray(q, dtype=float).reshape(-1, 6), lines


def check_clearance(program: TPProgram, *, init: TPProgram | None = None,
                    cell: Cell | None = None, specimen: Specimen | None = None,
                    T_EE_H: np.ndarray | None = None) -> tuple[tuple[Problem, ...], dict]:
    """Problems (errors below the margin) and a summary of the clearance of the program's
    waypoints and of its predicted path; the default cell when none is given; the robot alone
    when the specimen or its tool frame is unknown (a warning says so)."""
    from instruments.fanuc.controller_model import ControllerModelError, simulate

    cell = cell or default_cell()
    problems: list[Problem] = []
    if specimen is None or T_EE_H is None:
        problems.append(Problem(0, "clearance", "specimen unknown (no NAME.program.json "
                                "beside the program): robot links only", "warning"))
        scene = build_scene(cell)
    else:
        scene = build_scene(cell, specimen, T_EE_H)
    summary: dict = {"cell": cell.name, "margin_m": cell.margin}
    q_w, lines = _waypoints(program)
    if len(q_w):
        c = trajectory_clearance(scene, q_w)
        summary["waypoints"] = {"min_m": round(c.minimum, 6), "pair": c.pair,
                                "line": lines[c.frame]}
        bad = np.flatnonzero(~(c.per_frame >= cell.margin))
        for k in bad[:5]:
            problems.append(Problem(lines[k], "clearance",
                                    f"waypoint clearance {c.per_frame[k] * 1000:.0f} mm < "
                                    f"{cell.margin * 1000:.0f} mm: "
                                    f"{scene.check_name(int(c.check[k]))}"))
        if len(bad) > 5:
            problems.append(Problem(0, "clearance", f"and {len(bad) - 5} more waypoints"))
    start = None
    if init is not None:
        q_i, _ = _waypoints(init)
        start = q_i[-1] if len(q_i) else None
    try:
        run = simulate(program, start_joints_urdf=start)
    except ControllerModelError as exc:
        problems.append(Problem(0, "clearance", f"interpolated path not checked: {exc}",
                                "warning"))
        return tuple(problems), summary
    c = trajectory_clearance(scene, run.q)
    summary["path"] = {"min_m": round(c.minimum, 6), "pair": c.pair,
                       "time_s": round(float(run.times[c.frame]), 4), "samples": len(run.q)}
    if not c.clear:
        problems.append(Problem(0, "clearance", f"interpolated path clearance "
                                f"{c.minimum * 1000:.0f} mm < {cell.margin * 1000:.0f} mm: "
                                f"{c.pair} at t = {run.times[c.frame]:.3f} s"))
    return tuple(problems), summary
