"""Step handlers of the offline chain: prepare → map → program → predict → verify → report.

Each handler reads its inputs from earlier steps' outputs (:meth:`StepContext.output`), writes
into its own attempt folder and returns the files it made (keys later steps ask for) and a
summary. The instrument steps (upload, run + capture, calibration, refinement) live in
:mod:`humrep_lab.session.lab_steps`. Settings come from the protocol's ``[settings.<kind>]``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from humrep_lab.errors import HumrepError, InputFormatError, check_known_keys
from humrep_lab.session.engine import StepContext, StepOutcome
from humrep_lab.session.errors import SessionError


class StepFailed(HumrepError):
    """A step ran but its result is negative (an infeasible mapping, an invalid program)."""


def _trial_file(path: str) -> Path:
    if path.startswith("bundled:"):
        from humrep_lab.demo import bundled_trial

        if path != "bundled:cmu_14_14":
            raise InputFormatError(f"unknown bundled trial {path!r}", field="trials.path",
                                   expected="bundled:cmu_14_14")
        return bundled_trial()
    return Path(path)


def _setting(ctx: StepContext, key: str, default: Any, kind: type | tuple[type, ...]) -> Any:
    v = ctx.settings.get(key, default)
    wrong_bool = isinstance(v, bool) and kind is not bool
    if v is not None and (wrong_bool or not isinstance(v, kind)):
        raise InputFormatError(f"{v!r}", field=f"settings.{ctx.spec.kind}.{key}",
                               expected=getattr(kind, "__name__", str(kind)))
    return v


PREPARE_KEYS = ("rate_hz", "smooth", "remove_progression", "lowpass_hz")
"""The ``[settings.prepare]`` keys (:class:`~humrep_lab.motion.settings.ConvertSettings`
fields the session sets)."""


def prepare_step(ctx: StepContext) -> StepOutcome:
    """Read the trial, window, low-pass, resample, smooth (``[settings.prepare]``: rate_hz
    200, smooth true, remove_progression false, lowpass_hz none); writes ``trial.parquet``."""
    from humrep_lab.motion.io import read_trajectory, write_trajectory
    from humrep_lab.motion.prepare import prepare
    from humrep_lab.motion.settings import ConvertSettings

    trial = ctx.spec.trial
    assert trial is not None
    check_known_keys(ctx.settings, PREPARE_KEYS, "settings.prepare", ", ".join(PREPARE_KEYS))
    lowpass = _setting(ctx, "lowpass_hz", None, (int, float))
    raw = read_trajectory(_trial_file(trial.path), side=trial.side)
    settings = ConvertSettings(
        start_s=trial.start_s, end_s=trial.end_s, activity=trial.activity,
        rate_hz=float(_setting(ctx, "rate_hz", 200.0, (int, float))),
        smooth=bool(_setting(ctx, "smooth", True, bool)),
        remove_progression=bool(_setting(ctx, "remove_progression", False, bool)),
        lowpass_hz=None if lowpass is None else float(lowpass))
    traj, provenance = prepare(raw, settings)
    out = ctx.dir / f"{trial.name}.parquet"
    write_trajectory(traj, out, metadata={"humrep_provenance": json.dumps(provenance)})
    return StepOutcome({"trajectory": out.name},
                       {"frames": len(traj), "rate_hz": round(traj.rate, 3),
                        "duration_s": round(float(traj.times[-1] - traj.times[0]), 3)})


def map_step(ctx: StepContext) -> StepOutcome:
    """Map the prepared trial against the virtual tool frames (``toolframes``, default 36) or
    the digitized tool frame when a ``digitize_humerus`` step ran; infeasible fails the step."""
    import numpy as np

    from humrep_lab.mapping.report import trial_name, write_outputs
    from humrep_lab.mapping.sweep import map_toolframes
    from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes
    from humrep_lab.motion.io import read_trajectory

    path = ctx.output("prepare", "trajectory")
    traj = read_trajectory(path)
    if ctx.has_step("digitize_humerus"):
        from humrep_lab.motion.formats.seed import read_tool_frames

        T = read_tool_frames(ctx.output("digitize_humerus", "toolframe", trial_level=False))
        T_EE_H, labels = np.asarray(T)[:1], ("digitized",)
    else:
        n = int(_setting(ctx, "toolframes", 36, int))
        if n <= 0 or n % 3:
            raise InputFormatError(f"{n}", field="settings.map.toolframes",
                                   expected="a positive multiple of 3")
        vt = virtual_toolframes(Fixture(humerus_length=traj.humerus_length_or_default,
                                        n_rotations=n // 3))
        T_EE_H, labels = vt.T_EE_H, vt.labels
    mode = _setting(ctx, "visibility", "required", str)
    if mode not in ("required", "preferred", "off"):
        raise InputFormatError(f"{mode!r}", field="settings.map.visibility",
                               expected="required, preferred or off")
    visibility = None if mode == "off" else _visibility(ctx)
    sweep = map_toolframes(traj.times, traj.T_lab_humerus, T_EE_H, labels,
                           visibility=visibility,
                           progress=lambda k, total: ctx.progress(k, total, "tool frames"))
    if visibility is not None and mode == "preferred" and not sweep.chosen.feasible:
        ctx.message("no feasible mapping keeps the hemisphere visible at every frame: mapped "
                    "without the visibility constraint (the tracker may lose the body; "
                    "verification then uses the joint stream and says so)")
        sweep = map_toolframes(traj.times, traj.T_lab_humerus, T_EE_H, labels,
                               progress=lambda k, total: ctx.progress(k, total, "tool frames"))
    report = write_outputs(sweep, path, ctx.dir, humerus_length=traj.humerus_length)
    name = trial_name(path)
    summary = {k: report[k] for k in ("feasible", "max_vel_utilisation", "toolframe_index",
                                      "toolframe_label", "reasons")}
    if not report["feasible"]:
        raise StepFailed(f"no feasible mapping: {'; '.join(report['reasons'])}")
    return StepOutcome({"mapping": f"{name}.mapping.json", "joints": f"{name}.joints.parquet"},
                       summary)


def _visibility(ctx: StepContext):
    """The hemisphere must stay visible to the tracker at every frame when the frames were
    calibrated and a tracker is connected: the calibrated T_R_OT and T_EE_HS, the tracker's
    hemisphere definition (``[settings.map]`` ``min_visible``, ``visibility_margin_deg``)."""
    if not ctx.has_step("calibrate_frames") or ctx.instruments.tracker is None:
        return None
    import numpy as np

    from humrep_lab.cell.visibility import Visibility
    from humrep_lab.session.lab_steps import _tracker_settings

    doc = json.loads(ctx.output("calibrate_frames", "frames", trial_level=False).read_text())
    hs = next((d for d in _tracker_settings(ctx.instruments).rigid_bodies
               if d.name == "hemisphere" and d.normals_body is not None), None)
    if hs is None:
        return None
    kw: dict[str, Any] = {}
    if "min_visible" in ctx.settings:
        kw["min_visible"] = int(_setting(ctx, "min_visible", 4, int))
    if "visibility_margin_deg" in ctx.settings:
        kw["margin_deg"] = float(_setting(ctx, "visibility_margin_deg", 5.0, (int, float)))
    return Visibility(np.asarray(doc["T_R_OT"], dtype=float),
                      np.asarray(doc["T_EE_HS"], dtype=float),
                      np.asarray(hs.markers_body_m), np.asarray(hs.normals_body), **kw)


def program_step(ctx: StepContext) -> StepOutcome:
    """Write the replay and INIT programs from the mapping (``[settings.program]``: uniform)."""
    import numpy as np

    from humrep_lab.motion.formats.seed import read_joint_table
    from humrep_lab.motion.settings import DEFAULT_HUMERUS_LENGTH_M
    from humrep_lab.program.motion_program import ProgramSettings, build_program, to_tp
    from instruments.fanuc.ls import program_name, save_ls

    mapping_path = ctx.output("map", "mapping")
    mapping = json.loads(mapping_path.read_text(encoding="utf-8"))
    t, q = read_joint_table(ctx.output("map", "joints"))
    T_EE_H = np.asarray(mapping["T_EE_H"], dtype=float)
    name = program_name(ctx.spec.trial.name, max_length=30)   # room for the _INIT suffix
    settings = ProgramSettings(uniform=bool(_setting(ctx, "uniform", False, bool)))
    length = mapping.get("humerus_length_m")
    assumed = None if length else DEFAULT_HUMERUS_LENGTH_M    # the program's distal point
    mp = build_program(t, q, T_EE_H, float(length or assumed), name, settings)
    main, init = to_tp(mp)
    init_path = save_ls(init, ctx.dir)
    main_path = save_ls(main, ctx.dir, init=init)
    return StepOutcome({"program": main_path.name, "init": init_path.name},
                       {"name": main.name, "points": len(mp.q),
                        "programmed_s": round(float(mp.durations_s.sum()), 3),
                        "humerus_length_assumed_m": assumed})


def predict_step(ctx: StepContext) -> StepOutcome:
    """Predict the replay with the planner's controller model (no instrument): ``run.parquet``."""
    from humrep_lab.motion.formats.seed import write_joint_table
    from instruments.fanuc.controller_model import simulate
    from instruments.fanuc.ls import load_ls

    prog = load_ls(ctx.output("program", "program"))
    run = simulate(prog)
    out = ctx.dir / "run.parquet"
    write_joint_table(out, run.times, run.q)
    return StepOutcome({"joints": out.name},
                       {"programmed_s": round(run.programmed_duration_s, 3),
                        "predicted_s": round(run.achieved_duration_s, 3),
                        "source": "controller model (planner's assumed constants)"})


def _achieved_joints(ctx: StepContext) -> Path:
    """The latest run's joints: the robot's stream when a ``run`` step exists, else the
    prediction."""
    for kind in ("run", "predict"):
        if ctx.has_step(kind):
            return ctx.output(kind, "joints")
    raise InputFormatError("verify needs a run or predict step before it",
                           field="protocol.trial_steps")


def verify_step(ctx: StepContext) -> StepOutcome:
    """Verify the achieved humerus against the desired (and the interface loads): from the
    capture on its synchronized clocks when the robot ran (``run`` step), else the prediction."""
    import dataclasses

    if ctx.has_step("run"):
        from humrep_lab.session.lab_steps import _verify_capture

        v = _verify_capture(ctx.output("run", "capture"), ctx.dir)
        doc = json.loads((ctx.dir / "verification" / "verification.json").read_text())
        return StepOutcome({"verification": "verification"},
                           {"all_pass": v["all_pass"], "pass": doc["pass"],
                            "nmae_percent": {k: m["magnitude_of_difference"]
                                             for k, m in doc["nmae_percent"].items()}})

    from humrep_lab.motion.io import read_trajectory
    from humrep_lab.verify.cli import load_achieved
    from humrep_lab.verify.verification import verify, write_verification
    from humrep_lab.verify.verify_kinetics import write_kinetics

    desired_path = ctx.output("prepare", "trajectory")
    desired = read_trajectory(desired_path)
    achieved_path = _achieved_joints(ctx)
    achieved = load_achieved(achieved_path, ctx.output("map", "mapping"), None)
    result = verify(desired, achieved)
    result = dataclasses.replace(result, desired=str(desired_path), achieved=str(achieved_path))
    vdir = ctx.dir / "verification"
    doc = write_verification(result, vdir)
    write_kinetics(result, desired.humerus_length, vdir)
    return StepOutcome({"verification": "verification"},
                       {"all_pass": bool(result.all_passed), "pass": doc["pass"],
                        "nmae_percent": {v: m["magnitude_of_difference"]
                                         for v, m in doc["nmae_percent"].items()}})


def report_step(ctx: StepContext) -> StepOutcome:
    """The trial's HTML report from its verification."""
    from humrep_lab.verify.report import trial_report

    source = "refine" if ctx.has_step("refine") else "verify"
    try:
        vdir = ctx.output(source, "verification")
    except SessionError:          # refinement skipped (goals already met): the verification
        vdir = ctx.output("verify", "verification")
    out = trial_report(vdir, ctx.dir / "report")
    return StepOutcome({"report": str(Path(out).relative_to(ctx.dir))}, {})


HANDLERS = {"prepare": prepare_step, "map": map_step, "program": program_step,
            "predict": predict_step, "verify": verify_step, "report": report_step}
