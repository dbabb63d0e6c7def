"""``humrep demo``: the offline chain that exists so far, on the bundled CMU 14_14 jumping jacks.

read (ASF/AMC) → window 0–3.8 s → resample 200 Hz → Gaussian smoothing → map against the
paper's 36 virtual tool frames → choose the waypoints by predicted replay (``program/choose.py``,
as ``humrep program --waypoints auto``) and write the FANUC programs → run them on a *plant*
(the controller model with constants drawn from their plausible range, not the planner's) and
refine segment times and waypoints from each run (``program/refine.py``, at most 3 times) →
observe the best run's humerus as a tracker would (100 Hz, its own clock 0.02 % fast, 0.1 mm /
0.05° noise, calibrated to the robot base) → strict verification (offset only, tempo error,
known frames: no yaw fit) → interface kinetics → report.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from humrep_lab.errors import InputFormatError

if TYPE_CHECKING:
    import numpy as np

    from humrep_lab.motion.trajectory import Trajectory


def bundled_trial() -> Path:
    """Path of the bundled CMU 14_14 AMC file (its ASF sits beside it)."""
    return Path(str(resources.files("humrep_lab").joinpath("data/cmu_14_14/14_14.amc")))


DEMO_PLANT_SEED = 2020
TRACKER_CLOCK_RATE = 1.0002


def tracker_view(times: np.ndarray, q: np.ndarray, T_EE_H: np.ndarray,
                 rng: np.random.Generator, rate_hz: float = 100.0,
                 clock_rate: float = TRACKER_CLOCK_RATE,
                 noise_m: float = 1e-4, noise_rad: float = math.radians(0.05)) -> Trajectory:
    """The humerus of a joint run (robot base frame) as a tracker would record it: sampled at
    ``rate_hz`` on a clock running ``clock_rate`` times too fast, with isotropic position and
    orientation noise. A stand-in until the simulated tracker exists."""
    import numpy as np

    from humrep_lab.geometry import exp_so3, interpolate_poses, make_pose
    from humrep_lab.motion.trajectory import Trajectory
    from humrep_lab.robot import fk, m20ia

    T = fk(m20ia(), q, T_EE_H)
    t_true = np.arange(times[0], times[-1], 1.0 / rate_hz)
    T_obs = interpolate_poses(times, T, t_true)
    noise = make_pose(exp_so3(rng.normal(0.0, noise_rad, (len(t_true), 3))),
                      rng.normal(0.0, noise_m, (len(t_true), 3)))
    return Trajectory(times=(t_true - t_true[0]) * clock_rate, T_lab_humerus=T_obs @ noise,
                      source="demo tracker")


def run_demo(out_dir: Path, n_toolframes: int = 36, seed: int = 2020) -> dict:
    """Run the chain and write its outputs into ``out_dir``; returns the summary."""
    import numpy as np

    from humrep_lab.fileio import write_json
    from humrep_lab.geometry import inv
    from humrep_lab.mapping.report import write_outputs
    from humrep_lab.mapping.sweep import map_toolframes
    from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes
    from humrep_lab.motion.io import read_trajectory, write_trajectory
    from humrep_lab.motion.prepare import ConvertSettings, prepare
    from humrep_lab.program.choose import choose_waypoints
    from humrep_lab.program.motion_program import to_tp
    from humrep_lab.program.refine import (
        LOAD_GOAL_PERCENT,
        Desired,
        RefineSettings,
        best_iteration,
        refine,
    )
    from humrep_lab.verify.context import write_context
    from humrep_lab.verify.report import trial_report
    from humrep_lab.verify.verification import VerifySettings, verify, write_verification
    from humrep_lab.verify.verify_kinetics import write_kinetics
    from instruments.fanuc.controller_model import simulate
    from instruments.fanuc.ls import save_ls
    from instruments.fanuc.plant import random_plant, save_plant

    t0 = time.perf_counter()
    raw = read_trajectory(bundled_trial(), side="right")
    traj, provenance = prepare(raw, ConvertSettings(start_s=0.0, end_s=3.8, rate_hz=200.0,
                                                    smooth=True, activity="JJ"))
    out_dir.mkdir(parents=True, exist_ok=True)
    trial_path = out_dir / "cmu_14_14_JJ.parquet"
    write_trajectory(traj, trial_path, metadata={"humrep_provenance": json.dumps(provenance)})
    t_motion = time.perf_counter() - t0

    vt = virtual_toolframes(Fixture(humerus_length=traj.humerus_length_or_default,
                                    n_rotations=n_toolframes // 3))
    sweep = map_toolframes(traj.times, traj.T_lab_humerus, vt.T_EE_H, vt.labels)
    report = write_outputs(sweep, trial_path, out_dir, humerus_length=traj.humerus_length)
    t_map = time.perf_counter() - t0 - t_motion

    r = sweep.chosen
    length = traj.humerus_length_or_default
    # the default `humrep program --waypoints auto`: candidates predicted on the planner model
    mp, choice = choose_waypoints(r.times, r.q, r.T_EE_H, length, "CMU14_14_JJ",
                                  activity=traj.activity)
    plant = random_plant(DEMO_PLANT_SEED)
    plant_settings = plant.controller_settings()
    save_plant(plant, out_dir / "plant.toml")

    def execute(p):
        run = simulate(to_tp(p)[0], settings=plant_settings)
        return run.times, run.q

    t1 = time.perf_counter()
    desired = Desired(times=r.times, q=r.q, T_EE_H=r.T_EE_H, humerus_length=length)
    iterations = refine(traj, r.T_R_MC, desired, mp, execute, RefineSettings(iterations=3))
    best = best_iteration(iterations)
    t_refine = time.perf_counter() - t1
    main, init = to_tp(best.program)
    files = [save_ls(init, out_dir), save_ls(main, out_dir, init=init)]
    run = simulate(main, settings=plant_settings)

    # the achieved humerus, seen by a tracker calibrated to the robot base, mapped into the lab
    # with the known placement (no yaw fit: any residual is reported as calibration error)
    rng = np.random.default_rng(seed)
    observed = tracker_view(run.times, run.q, r.T_EE_H, rng)
    observed = observed.replace(T_lab_humerus=inv(r.T_R_MC) @ observed.T_lab_humerus)
    write_trajectory(observed, out_dir / "achieved_tracker.parquet")
    vdir = out_dir / "verification"
    result = verify(traj, observed, settings=VerifySettings(frame_fit="none"))
    result = dataclasses.replace(result, desired=str(trial_path),
                                 achieved=str(out_dir / "achieved_tracker.parquet"))
    vdoc = write_verification(result, vdir)
    kdoc = write_kinetics(result, traj.humerus_length, vdir)
    program_json = out_dir / f"{main.name}.program.json"
    write_json(program_json, {"name": main.name, "points_kept": len(best.program.q),
                              "frames": len(r.times), "segment_ms": {
                                  k: round(float(f(best.program.durations_s)) * 1e3, 3)
                                  for k, f in (("min", np.min), ("max", np.max),
                                               ("mean", np.mean))},
                              "programmed_duration_s": round(float(
                                  best.program.durations_s.sum()), 6),
                              "waypoint_choice": choice, "refined_iteration": best.index})
    write_context(vdir, joints=(run.times, run.q), mapping=out_dir / next(
        n for n in report["outputs"] if n.endswith(".mapping.json")),
                  program=program_json)
    report_dir = trial_report(vdir, out_dir / "report")
    loads_ok = {name: abs(kdoc["errors"][name]["error_at_peak_percent"]) <= LOAD_GOAL_PERCENT
                for name in ("axial_force", "bending_moment", "torsional_moment")}
    failed = [v for v, ok in vdoc["pass"].items() if not ok]
    if not vdoc["tempo"]["pass"]:
        failed.append(f"tempo ({vdoc['tempo']['error_percent']:+.2f} %)")
    failed += [f"{n} at its peak" for n, ok in loads_ok.items() if not ok]
    return {
        "trial": "CMU 14_14 jumping jacks, right humerus, 0-3.8 s",
        "frames": len(traj), "rate_hz": round(traj.rate, 3),
        "motion_seconds": round(t_motion, 3),
        "mapping_seconds": round(t_map, 3),
        "toolframes": len(vt), "feasible_toolframes": len(report["feasible_toolframes"]),
        "chosen_toolframe": f"{report['toolframe_index']}: {report['toolframe_label']}",
        "max_vel_utilisation": report["max_vel_utilisation"],
        "peak_vel_utilisation": report["peak_vel_utilisation"],
        "max_pos_err_mm": report["max_pos_err_mm"],
        "max_rot_err_deg": report["max_rot_err_deg"],
        "program": {"name": main.name, "points": len(best.program.q),
                    "initial_points": len(mp.q), "waypoints": choice["chosen"],
                    "waypoint_choice": choice["reason"],
                    "segment_ms_mean": round(float(best.program.durations_s.mean()) * 1e3, 2),
                    "path_error_max_mm": round(best.program.subsample.errors.summary()
                                               ["path_distal_max_mm"], 3),
                    "programmed_s": round(run.programmed_duration_s, 3),
                    "predicted_s": round(run.achieved_duration_s, 3)},
        "plant": {"seed": DEMO_PLANT_SEED, **plant.as_dict()},
        "refinement": {"seconds": round(t_refine, 3), "best_iteration": best.index,
                       "iterations": [{"iteration": it.index, **{k: it.metrics[k] for k in (
                           "points", "duration_error_percent", "tempo_error_percent",
                           "nmae_percent", "loads", "score")}} for it in iterations]},
        "predicted_vs_measured": (
            "PREDICTED, not measured: the programs ran on a controller model with assumed "
            f"constants (plant seed {DEMO_PLANT_SEED}, not the planner's) and were observed by "
            "a synthetic tracker; at the robot the controller's joint stream and the Optotrak "
            "would be measured instead"),
        "verification": {"offset_ms": round(vdoc["alignment"]["offset_s"] * 1e3, 2),
                         "rate": round(vdoc["alignment"]["rate"], 5),
                         "tempo_error_percent": round(vdoc["tempo"]["error_percent"], 3),
                         "clock": vdoc["tempo"]["clock"],
                         "yaw_deg": round(vdoc["alignment"]["yaw_deg"], 3),
                         "calibration_error": vdoc["calibration_error"],
                         "nmae_percent": {v: m["magnitude_of_difference"]
                                          for v, m in vdoc["nmae_percent"].items()},
                         "pass": vdoc["pass"]},
        "goals_met": not failed,
        "goals_failed": failed,
        "kinetics": {name: {"desired_peak": round(kdoc["peaks"][name]["desired"], 2),
                            "nmae_percent": kdoc["errors"][name]["nmae_percent"],
                            "error_at_peak_percent": kdoc["errors"][name]
                            ["error_at_peak_percent"]}
                     for name in ("axial_force", "bending_moment", "torsional_moment")},
        "report": str(report_dir),
        "outputs": [str(out_dir / name) for name in report["outputs"]] + [str(f) for f in files],
    }


def _demo(args: argparse.Namespace) -> int:
    if not args.offline:
        from humrep_lab.kernels import notify_if_compiling
        from humrep_lab.session.demo import main_demo

        notify_if_compiling()
        return main_demo(args.sessions, args.json)
    if args.toolframes <= 0 or args.toolframes % 3:
        raise InputFormatError(f"{args.toolframes}", field="--toolframes",
                               expected="a positive multiple of 3 (3 clamp positions)")
    from humrep_lab.fileio import output_folder
    from humrep_lab.kernels import notify_if_compiling

    notify_if_compiling()
    summary = run_demo(output_folder(args.out), args.toolframes)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"humrep demo: {summary['trial']}")
    print(f"  motion: {summary['frames']} frames at {summary['rate_hz']:g} Hz "
          f"(read, window, resample, smooth in {summary['motion_seconds']} s)")
    print(f"  mapping: {summary['feasible_toolframes']}/{summary['toolframes']} tool frames "
          f"feasible in {summary['mapping_seconds']} s; chosen {summary['chosen_toolframe']}")
    print("  peak joint speed / limit: " + ", ".join(
        f"{j} {u:.0%}" for j, u in summary["peak_vel_utilisation"].items()))
    print(f"  tracking error: {summary['max_pos_err_mm']:.1e} mm, "
          f"{summary['max_rot_err_deg']:.1e} deg")
    pr = summary["program"]
    print(f"  waypoints (--waypoints auto): {pr['waypoint_choice']}")
    print(f"  program {pr['name']}: {pr['initial_points']} -> {pr['points']} waypoints "
          "(refined), "
          f"{pr['segment_ms_mean']} ms mean segment, joint-interpolated path error up to "
          f"{pr['path_error_max_mm']} mm (distal)")
    pl = summary["plant"]
    print(f"  plant (seed {pl['seed']}): line time {pl['min_segment_s'] * 1e3:.1f} ms, filter "
          f"{pl['accel_time_s'] * 1e3:.0f} ms, look-ahead {pl['lookahead']}, CNT overlap "
          f"{pl['cnt_overlap_scale']:.2f} (the planner assumes 24 ms, 96 ms, 4, 1.00)")
    print(f"  refinement from the runs ({summary['refinement']['seconds']} s):")
    for it in summary["refinement"]["iterations"]:
        nm = it["nmae_percent"]
        print(f"    iteration {it['iteration']}: {it['points']:3d} points, duration "
              f"{it['duration_error_percent']:+6.2f} %, nMAE pose {nm['position']:.1f}/"
              f"{nm['orientation']:.1f}, velocity {nm['linear_velocity']:.1f}/"
              f"{nm['angular_velocity']:.1f}, acceleration {nm['linear_acceleration']:.1f}/"
              f"{nm['angular_acceleration']:.1f} %, loads at peak " + "/".join(
                  f"{x['error_at_peak_percent']:.0f}" for x in it["loads"].values()) + " %")
    print(f"  best iteration {summary['refinement']['best_iteration']}: programmed "
          f"{pr['programmed_s']} s, ran {pr['predicted_s']} s on the plant (with the move onto "
          "P[1] and the final stop)")
    print(f"  {summary['predicted_vs_measured']}")
    v = summary["verification"]
    print(f"  verification vs a tracker-like view: offset {v['offset_ms']} ms, tempo error "
          f"{v['tempo_error_percent']:+.3f} % ({v['clock']}), known frames (calibration "
          f"residual {v['calibration_error']['yaw_deg']:.3f} deg, "
          f"{v['calibration_error']['translation_mm_norm']:.2f} mm)")
    print(f"    {'variable':22s} {'nMAE %':>8s}  pass")
    for var, val in v["nmae_percent"].items():
        print(f"    {var:22s} {val:8.2f}  {'yes' if v['pass'][var] else 'NO'}")
    print(f"    {'interface load':22s} {'peak':>8s} {'nMAE %':>8s} {'at peak %':>10s}")
    for name, k in summary["kinetics"].items():
        print(f"    {name.replace('_', ' '):22s} {k['desired_peak']:8.1f} "
              f"{k['nmae_percent']:8.2f} {k['error_at_peak_percent']:10.2f}")
    if summary["goals_met"]:
        print("  every goal met (pose 5 %, velocity 10 %, acceleration 15 %, tempo 1 %, "
              "loads at peak 10 %)")
    else:
        print("  goals NOT met: " + ", ".join(summary["goals_failed"]))
    print(f"  report: {summary['report']}")
    print("  outputs: " + ", ".join(summary["outputs"]))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``demo`` to the top-level parser."""
    p = sub.add_parser("demo", help="a complete simulated session on the bundled jumping-jack "
                                    "trial (or, with --offline, the offline chain alone)")
    p.add_argument("--offline", action="store_true",
                   help="the offline chain only: map, program, plant + refinement, verify, "
                        "report (no instruments)")
    p.add_argument("--sessions", default="out/sessions", metavar="DIR",
                   help="where the session folder goes (default: out/sessions)")
    p.add_argument("--out", default="out/demo", metavar="DIR",
                   help="output folder of --offline (default: out/demo)")
    p.add_argument("--toolframes", type=int, default=36, metavar="N",
                   help="virtual tool frames for --offline, a multiple of 3 (default: 36)")
    p.add_argument("--json", action="store_true", help="print one JSON line (the summary)")
    p.set_defaults(func=_demo)
