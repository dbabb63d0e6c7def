"""Waypoint choice by predicted replay: build several candidate programs, predict each replay
with the planner's controller model, keep the one best on the study's metrics, say why.

Candidates (:data:`CANDIDATES`): the reference's non-uniform subsampling as it is, non-uniform
with the minimum segment (the line time; the default), and uniform spacing (every 5th frame at
20 %, which at 200 Hz already respects a 24 ms line time). Each is executed by
:func:`instruments.fanuc.controller_model.simulate` with the planner's constants and verified
(strictly: offset only, tempo error) against the mapped humerus. The score is the worst ratio
of an error to its goal — nMAE (magnitude of the difference) over 5/10/15 %, the tempo error
over 1 % — the lower the better. Magnitudes do not depend on the placement, so the humerus is
compared in the robot base. Predictions from assumed constants, not measurements: the
refinement (``refine.py``) corrects the chosen program from real runs.

The planner's line time (24 ms) is an unverified assumption, so each candidate is predicted at
every line time of :data:`LINE_TIMES_S` (the planner's up to 5 ITP periods) and scored by its
worst: a candidate denser than the controller can process runs late, and measured over 192
refinement cells (``bench_refine.py --waypoints=auto``) the dense candidates the planner's line
time alone preferred refined to every goal on 91 of 116 cells against 109 from the
subsampling with the line time — 13 of 30 against 28 on plants with 34-40 ms lines, as good
(64 and 63 of 65) where the line time is up to 30 ms.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from humrep_lab.program.motion_program import MotionProgram, ProgramSettings, build_program, to_tp
from humrep_lab.robot.kinematics import fk
from humrep_lab.robot.model import RobotModel, m20ia

Array = NDArray[np.float64]

CANDIDATES: dict[str, dict] = {
    "nonuniform+min_segment": {"uniform": False, "min_segment_s": None},
    "nonuniform": {"uniform": False, "min_segment_s": 0.0},
    "uniform": {"uniform": True, "min_segment_s": None},
}
"""Candidate name → the :class:`ProgramSettings` fields it changes (``None``: the planner's
line time)."""


LINE_TIMES_S: tuple[float, ...] = (0.024, 0.032, 0.040)
"""Line processing times (s) each candidate is predicted at: the planner's assumption
(``ControllerSettings.min_segment_s``, 24 ms) up to 5 ITP periods (40 ms)."""


def predicted_score(times: Array, q: Array, mp: MotionProgram, model: RobotModel,
                    activity: str = "GENERIC") -> dict:
    """Predict ``mp`` on the planner model at each line time of :data:`LINE_TIMES_S` and score
    it by the worst (module docstring); the nMAE and tempo shown are the planner's (24 ms), the
    worst line time's score is ``score`` and its line time ``worst_line_time_ms``."""
    from humrep_lab.motion.trajectory import Trajectory
    from instruments.fanuc.controller_model import ControllerSettings

    desired = Trajectory(times=times, T_lab_humerus=fk(model, q, mp.T_EE_H), activity=activity,
                         source="mapped humerus")
    table = [_score_at(desired, mp, model, ControllerSettings(min_segment_s=line))
             for line in LINE_TIMES_S]
    k = max(range(len(table)), key=lambda i: table[i][0])
    planner = table[0]
    return {"points": len(mp.q), "predicted_nmae_percent": planner[2],
            "predicted_tempo_error_percent": planner[3],
            "planner_score": round(planner[0], 4),
            "score": round(table[k][0], 4), "limited_by": table[k][1],
            "worst_line_time_ms": round(LINE_TIMES_S[k] * 1e3, 1),
            "path_distal_max_mm": round(mp.subsample.errors.summary()["path_distal_max_mm"], 3)}


def _score_at(desired, mp: MotionProgram, model: RobotModel, controller
              ) -> tuple[float, str, dict, float]:
    """(worst error/goal, which, nMAE %, tempo error %) of ``mp`` run on ``controller`` against
    the mapped humerus ``desired`` (a Trajectory in the robot base)."""
    from humrep_lab.verify.metrics import GOAL_OF, GOALS_PERCENT
    from humrep_lab.verify.verification import AchievedJoints, verify
    from instruments.fanuc.controller_model import simulate

    run = simulate(to_tp(mp)[0], settings=controller)
    res = verify(desired, AchievedJoints(run.times, run.q, np.eye(4), mp.T_EE_H), model=model)
    nmae = {v: round(m["magnitude_of_difference"], 3) for v, m in res.nmae_percent.items()}
    ratios = {v: x / GOALS_PERCENT[GOAL_OF[v]] for v, x in nmae.items()}
    tempo = res.tempo.error_percent if res.tempo is not None else 0.0
    ratios["tempo"] = abs(tempo) / 1.0
    worst = max(ratios, key=ratios.get)
    return float(ratios[worst]), worst, nmae, round(tempo, 3)


def choose_waypoints(times: Array, q: Array, T_EE_H: Array, humerus_length: float, name: str,
                     settings: ProgramSettings | None = None, model: RobotModel | None = None,
                     activity: str = "GENERIC") -> tuple[MotionProgram, dict]:
    """The candidate program whose predicted replay scores best, and the choice's record
    (``{"chosen", "reason", "candidates": {name: score dict}}``)."""
    base = settings or ProgramSettings()
    model = model or m20ia()
    table: dict[str, dict] = {}
    programs: dict[str, MotionProgram] = {}
    for cname, fields in CANDIDATES.items():
        mp = build_program(times, q, T_EE_H, humerus_length, name,
                           dataclasses.replace(base, **fields), model)
        if any(np.array_equal(mp.indices, p.indices) for p in programs.values()):
            continue                                   # the same waypoints as a candidate
        programs[cname] = mp
        table[cname] = predicted_score(times, q, mp, model, activity)
    chosen = min(table, key=lambda c: table[c]["score"])
    c = table[chosen]
    others = "; ".join(f"{k} {v['score']:.2f} ({v['limited_by']})" for k, v in table.items()
                       if k != chosen)
    reason = (f"{chosen}: predicted replay (planner model, line times "
              f"{'/'.join(f'{x * 1e3:g}' for x in LINE_TIMES_S)} ms) worst error/goal "
              f"{c['score']:.2f} ({c['limited_by']} at {c['worst_line_time_ms']:g} ms), at the "
              f"planner's {LINE_TIMES_S[0] * 1e3:g} ms pose nMAE "
              f"{c['predicted_nmae_percent']['position']:.1f} %, "
              f"tempo {c['predicted_tempo_error_percent']:+.2f} %; others: {others}")
    return programs[chosen], {"chosen": chosen, "reason": reason, "candidates": table}


__all__ = ["CANDIDATES", "LINE_TIMES_S", "choose_waypoints", "predicted_score"]
