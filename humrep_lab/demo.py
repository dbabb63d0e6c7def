"""``humrep demo``: the offline chain that exists so far, on the bundled CMU 14_14 jumping jacks.

read (ASF/AMC) → window 0–3.8 s → resample 200 Hz → Gaussian smoothing → map against the
paper's 36 virtual tool frames → subsample and write the FANUC programs → predict their
execution with the controller model. Later stages (verification, kinetics) join this chain as
they land.
"""

from __future__ import annotations

import argparse
import json
import time
from importlib import resources
from pathlib import Path


def bundled_trial() -> Path:
    """Path of the bundled CMU 14_14 AMC file (its ASF sits beside it)."""
    return Path(str(resources.files("humrep_lab").joinpath("data/cmu_14_14/14_14.amc")))


def run_demo(out_dir: Path, n_toolframes: int = 36) -> dict:
    """Run the chain and write its outputs into ``out_dir``; returns the summary."""
    from humrep_lab.mapping.report import write_outputs
    from humrep_lab.mapping.sweep import map_toolframes
    from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes
    from humrep_lab.motion.cli import ConvertSettings, prepare
    from humrep_lab.motion.io import read_trajectory, write_trajectory
    from humrep_lab.program.motion_program import build_program, to_tp
    from instruments.fanuc.controller_model import simulate
    from instruments.fanuc.ls import save_ls

    t0 = time.perf_counter()
    raw = read_trajectory(bundled_trial(), side="right")
    traj, provenance = prepare(raw, ConvertSettings(start_s=0.0, end_s=3.8, rate_hz=200.0,
                                                    smooth=True, activity="JJ"))
    out_dir.mkdir(parents=True, exist_ok=True)
    trial_path = out_dir / "cmu_14_14_JJ.parquet"
    write_trajectory(traj, trial_path, metadata={"humrep_provenance": json.dumps(provenance)})
    t_motion = time.perf_counter() - t0

    vt = virtual_toolframes(Fixture(humerus_length=traj.humerus_length or 0.30,
                                    n_rotations=n_toolframes // 3))
    sweep = map_toolframes(traj.times, traj.T_lab_humerus, vt.T_EE_H, vt.labels)
    report = write_outputs(sweep, trial_path, out_dir, humerus_length=traj.humerus_length)
    t_map = time.perf_counter() - t0 - t_motion

    r = sweep.chosen
    mp = build_program(r.times, r.q, r.T_EE_H, traj.humerus_length or 0.30, "CMU14_14_JJ")
    main, init = to_tp(mp)
    files = [save_ls(init, out_dir), save_ls(main, out_dir, init=init)]
    run = simulate(main)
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
        "program": {"name": main.name, "points": len(mp.q),
                    "segment_ms_mean": round(float(mp.durations_s.mean()) * 1e3, 2),
                    "path_error_max_mm": round(mp.subsample.errors.summary()
                                               ["path_distal_max_mm"], 3),
                    "programmed_s": round(run.programmed_duration_s, 3),
                    "predicted_s": round(run.achieved_duration_s, 3)},
        "outputs": [str(out_dir / name) for name in report["outputs"]] + [str(f) for f in files],
    }


def _demo(args: argparse.Namespace) -> int:
    summary = run_demo(Path(args.out), args.toolframes)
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
    print(f"  program {pr['name']}: {pr['points']} waypoints, {pr['segment_ms_mean']} ms mean "
          f"segment, interpolated-path error up to {pr['path_error_max_mm']} mm (distal)")
    print(f"  controller model: programmed {pr['programmed_s']} s, predicted {pr['predicted_s']} s")
    print("  outputs: " + ", ".join(summary["outputs"]))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``demo`` to the top-level parser."""
    p = sub.add_parser("demo", help="run the offline chain on the bundled jumping-jack trial")
    p.add_argument("--out", default="out/demo", metavar="DIR", help="output folder")
    p.add_argument("--toolframes", type=int, default=36, metavar="N")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_demo)
