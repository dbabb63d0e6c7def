"""What the planner's controller model predicts for a program, as warnings for ``program
check``: the motion lines where the robot is predicted to fall behind the program."""

from __future__ import annotations

import numpy as np

from humrep_lab.errors import HumrepError
from humrep_lab.robot.conventions import fanuc_to_urdf
from instruments.fanuc.controller_model import ControllerModelError, simulate
from instruments.fanuc.tp import JointPosition, TPProgram


def falling_behind(program: TPProgram, init: TPProgram | None = None
                   ) -> tuple[list[str], dict | None]:
    """Warnings (``line N: ...``) for the motion lines where the planner's controller
    model predicts the robot falls behind the program (line processing, speed or acceleration
    limits stretch the segment), and the predicted durations; nothing for programs the model
    does not cover."""
    start = None
    if init is not None and init.positions:
        first = init.positions[min(init.positions)]
        if isinstance(first, JointPosition):
            start = fanuc_to_urdf(np.radians(first.joints_deg))
    try:
        run = simulate(program, start_joints_urdf=start)
    except (ControllerModelError, HumrepError) as exc:
        return [f"controller model: not predicted ({exc})"], None
    tags = {"min_segment": "line processing time", "acceleration": "acceleration limit",
            "joint_velocity": "joint speed limit",
            "joint_velocity_samples": "joint speed limit"}
    late = [k for k, lim in enumerate(run.segment_limited_by) if set(lim) & set(tags)]
    out = []
    for k in late[:40]:
        why = sorted({tags[t] for t in run.segment_limited_by[k] if t in tags})
        out.append(f"line {run.lines[k]}: the controller model predicts "
                   f"{run.segment_achieved_s[k] * 1e3:.1f} ms for "
                   f"{run.segment_programmed_s[k] * 1e3:.1f} ms programmed ({', '.join(why)})")
    if len(late) > 40:
        out.append(f"... and {len(late) - 40} more lines predicted to fall behind")
    if len(late):
        out.append(f"predicted replay {run.achieved_duration_s:.3f} s for "
                   f"{run.programmed_duration_s:.3f} s programmed (x{run.slowdown:.3f}; "
                   "planner model, assumed constants)")
    return out, {"programmed_s": round(run.programmed_duration_s, 4),
                 "achieved_s": round(run.achieved_duration_s, 4),
                 "lines_behind": [int(run.lines[k]) for k in late]}
