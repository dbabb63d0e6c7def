"""The calibrations on the simulated lab (``--sim``): the real drivers against the simulators.

:func:`open_sim_lab` starts :class:`instruments.simlab.SimLab` on free loopback ports with the
simulated Optotrak (:func:`instruments.optotrak.sim.lab_tracker_factory`, watching the simulated
controller's true joints through its scene's ``T_R_OT`` and ``T_EE_HS``), connects the real
FANUC driver (:class:`instruments.fanuc.client.FanucController`) and hands out the tracker's
collection settings (the scene's rigid bodies, what the lab's ``.rig`` files would say).
:func:`calibrate_frames_sim` and :func:`digitize_humerus_sim` then run the very functions the
session engine runs on the real lab (:func:`results.calibrate_frames_live`, the probe's pivot
:func:`probe.pivot_probe_live`, :func:`results.digitize_humerus_live` with the pivot's tip
estimate) and only afterwards, outside the estimators, compare the
results with the simulator's truth (``truth_error_mm``/``truth_error_deg``) and write that
truth beside them (``sim_truth.json``).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from humrep_lab.fileio import write_json

TRUTH_NOTE = "simulator truth; never read by the estimators"


@dataclass(frozen=True)
class SimSession:
    """An open simulated lab: the lab, the controller driver, the tracker, its settings."""

    lab: Any
    controller: Any
    tracker: Any
    tracker_settings: Any


@contextlib.contextmanager
def open_sim_lab(*, noise_m: float = 1e-4, seed: int = 0, scene=None,
                 clearance=None) -> Iterator[SimSession]:
    """The simulated lab with the real controller driver; everything closed on exit.

    ``noise_m``: the tracker's 3D RMS marker noise; ``scene``: the tracker's
    :class:`~instruments.optotrak.sim.SimScene` (default: the digitizing scene with the
    simulated operator's probe, :func:`instruments.optotrak.sim.operator_scene`);
    ``clearance``: the controller's cell-clearance alarm hook."""
    from dataclasses import replace

    from instruments.fanuc.client import FanucController
    from instruments.optotrak.interface import TrackerSettings
    from instruments.optotrak.sim import SimTrackerKnobs, lab_tracker_factory, operator_scene
    from instruments.simlab import SimLab, SimLabSettings

    knobs = replace(SimTrackerKnobs(), noise_rms_m=noise_m)
    scene = scene or operator_scene()

    def factory(clock, robot):
        return lab_tracker_factory(clock, robot, scene=scene, knobs=knobs, seed=seed)

    with SimLab(SimLabSettings.on_free_ports(), tracker_factory=factory,
                clearance=clearance) as lab, FanucController(lab.driver_settings()) as ctl:
        sc = lab.tracker.scene
        ts = TrackerSettings(n_markers=sc.n_markers, rigid_bodies=sc.definitions())
        yield SimSession(lab, ctl, lab.tracker, ts)


def calibrate_frames_sim(out_dir: str | Path, *, plan_settings=None, frame_settings=None,
                         noise_m: float = 1e-4, seed: int = 0, clearance=None
                         ) -> tuple[Any, dict]:
    """Plan → run through the FANUC driver on the simulated controller while the simulated
    tracker captures → identify (:func:`results.calibrate_frames_live`); then the errors against
    the scene's truth are added to ``frames.json`` and the truth is written beside it.
    ``clearance`` (q (N, 6) → (N,) m; default: the default cell's, :func:`plan.cell_clearance`)
    goes into the plan; the simulated controller alarms on a collision in the default cell.
    Returns (result, report); the report
    also has ``motion_seconds`` (wall time of the run on the real-time simulator)."""
    from humrep_lab.calibration.plan import cell_clearance, make_plan
    from humrep_lab.calibration.results import calibrate_frames_live, truth_errors
    from humrep_lab.cell.clearance import build_scene, collision_hook

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plan = make_plan(plan_settings, clearance=clearance or cell_clearance(),
                     frame_settings=frame_settings)
    with open_sim_lab(noise_m=noise_m, seed=seed,
                      clearance=collision_hook(build_scene())) as s:
        t0 = time.perf_counter()
        res, report = calibrate_frames_live(s.controller, s.tracker, out, confirm=True,
                                            tracker_settings=s.tracker_settings, plan=plan,
                                            frame_settings=frame_settings)
        wall = time.perf_counter() - t0
        scene = s.tracker.truth.scene
    report["motion_seconds"] = wall - report["seconds"]
    report["simulator"] = {"noise_rms_m": noise_m, "seed": seed}
    report.update(truth_errors(res, scene.T_R_OT, scene.T_EE_HS))
    write_json(out / "frames.json", report)
    write_json(out / "sim_truth.json", {"T_R_OT": scene.T_R_OT, "T_EE_HS": scene.T_EE_HS,
                                        "note": TRUTH_NOTE})
    return res, report


def digitize_humerus_sim(out_dir: str | Path, *, T_EE_HS=None, cov_T_EE_HS=None,
                         noise_m: float = 1e-4, seed: int = 0, settings=None,
                         on_status=None, frames: str | None = None, scene=None,
                         pivot_settings=None) -> tuple[Any, dict]:
    """The probe's pivot calibration, then live digitizing with its tip estimate, against the
    simulated tracker, as in the lab: the simulated operator swivels the probe in the divot
    (:func:`probe.pivot_probe_live` → ``probe.json``; refused above its threshold), then
    strokes the head and touches the epicondyles of the scene's true humerus on the flange
    (robot at rest), prompted landmark by landmark (:func:`results.digitize_humerus_live`).
    ``T_EE_HS`` (and its covariance): the frames calibration's, for the tool frame ``T_EE_H``
    (none without). ``scene``: the simulated tracker's (default :func:`operator_scene`; e.g. a
    bent probe). Errors against the truth are added afterwards (``truth_error_mm``/``deg`` of
    ``T_HS_H``, ``truth_error_T_EE_H_mm_deg`` when there is a tool frame, and
    ``probe_truth_error_mm`` of the tip)."""
    from humrep_lab.calibration.frames import frame_errors
    from humrep_lab.calibration.humerus import CalibrationError, CollectSettings
    from humrep_lab.calibration.plan import PlanSettings
    from humrep_lab.calibration.probe import pivot_probe_live, probe_summary
    from humrep_lab.calibration.results import digitize_humerus_live
    from humrep_lab.calibration.run import move_to

    out = Path(out_dir)
    with open_sim_lab(noise_m=noise_m, seed=seed, scene=scene) as s:
        operator = s.tracker.scene.operator          # the simulated human, prompted
        piv, probe_doc = pivot_probe_live(s.tracker, out, settings=pivot_settings,
                                          tracker_settings=s.tracker_settings,
                                          on_prompt=operator.go,
                                          source={"lab": "simulated", "seed": seed})
        if not piv.passed:
            raise CalibrationError(f"{out / 'probe.json'}: probe pivot refused: {piv.reason}")
        move_to(s.controller, np.radians(PlanSettings().home_deg), out, name="HUMREP_DIG",
                confirm=True)            # the hemisphere and the bone facing the camera
        res, report = digitize_humerus_live(
            s.tracker, out, T_EE_HS=T_EE_HS, cov_T_EE_HS=cov_T_EE_HS,
            tip_offset_m=piv.tip_probe_m, settings=settings, on_status=on_status,
            on_prompt=operator.go, tracker_settings=s.tracker_settings, frames=frames,
            collect_settings=CollectSettings(timeout_s=60.0),
            probe=probe_summary(out / "probe.json", probe_doc))
        scene = s.tracker.truth.scene                # the truth, only now
    report["probe_truth_error_mm"] = float(np.linalg.norm(piv.tip_probe_m
                                                          - scene.tip_probe_m)) * 1e3
    bone = scene.humerus
    e = frame_errors(res.T_HS_H, bone.T_HS_H)
    report["truth_error_mm"] = e[0] * 1e3
    report["truth_error_deg"] = float(np.degrees(e[1]))
    if res.T_EE_H is not None:
        e2 = frame_errors(res.T_EE_H, scene.T_EE_HS @ bone.T_HS_H)
        report["truth_error_T_EE_H_mm_deg"] = [e2[0] * 1e3, float(np.degrees(e2[1]))]
    report["simulator"] = {"noise_rms_m": noise_m, "seed": seed}
    write_json(out / "humerus.json", report)
    write_json(out / "sim_truth.json", {"T_HS_H": bone.T_HS_H, "T_EE_HS": scene.T_EE_HS,
                                        "tip_probe_m": scene.tip_probe_m,
                                        "head_radius_m": bone.head_radius_m,
                                        "EM_H_m": bone.EM_H, "EL_H_m": bone.EL_H,
                                        "note": TRUTH_NOTE})
    return res, report
