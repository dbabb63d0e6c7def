"""``humrep map`` (one trial) and ``humrep library map`` (a folder of trials, in parallel)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from humrep_lab.cliargs import number
from humrep_lab.errors import HumrepError, InputFormatError

if TYPE_CHECKING:
    import numpy as np

_tolerance = number(float, minimum=0, what="a tolerance >= 0")
_factor = number(float, minimum=1, what="a slow-down factor >= 1 or 'auto'")


def _slow_down(text: str) -> float | str:
    return "auto" if text.strip().lower() == "auto" else _factor(text)


_count = number(int, minimum=0, what="a whole number >= 0")


def _toolframes(args: argparse.Namespace, humerus_length: float
                ) -> tuple[np.ndarray, tuple[str, ...]]:
    import numpy as np

    from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes
    from humrep_lab.motion.formats.seed import read_tool_frames

    frames, labels = [], []
    if getattr(args, "toolframe", None):
        T = read_tool_frames(args.toolframe)
        frames.append(T)
        labels += [f"{Path(args.toolframe).name} row {k + 1}" for k in range(len(T))]
    n = int(args.toolframes or 0)
    if n:
        if n % 3:
            raise InputFormatError(f"{n}", field="--toolframes",
                                   expected="a multiple of 3 (3 clamp positions × rotations)")
        vt = virtual_toolframes(Fixture(humerus_length=humerus_length,
                                        n_rotations=n // 3))
        frames.append(vt.T_EE_H)
        labels += [f"virtual: {lab}" for lab in vt.labels]
    if not frames:
        raise InputFormatError("no tool frame given", field="--toolframe",
                               expected="--toolframe TF.csv and/or --toolframes N")
    return np.concatenate(frames), tuple(labels)


def _progress(label: str):
    if not sys.stderr.isatty():
        return None

    def show(done: int, total: int) -> None:
        end = "\n" if done == total else ""
        print(f"\r{label}: {done}/{total} tool frames", end=end, file=sys.stderr, flush=True)

    return show


def _cell_settings(args: argparse.Namespace, traj):
    """Mapping settings with the cell of ``--cell`` (default cell without) and the
    hemisphere's visibility (``--hemisphere`` with ``--tracker-pose`` or the cell's tracker
    pose), and the trial's specimen (activity's elbow angle, trial's humerus length)."""
    from humrep_lab.cell.cell import default_cell, load_cell
    from humrep_lab.cell.specimen import specimen_for_trajectory
    from humrep_lab.mapping.optimize import MappingSettings

    cell = load_cell(args.cell) if getattr(args, "cell", None) else default_cell()
    visibility = None
    tracker = getattr(args, "tracker_pose", None)
    hemisphere = getattr(args, "hemisphere", None)
    if tracker or hemisphere:
        from humrep_lab.cell.visibility import load_hemisphere, read_pose

        if not hemisphere:
            raise InputFormatError("a tracker pose without the hemisphere", field="--hemisphere",
                                   expected="--hemisphere HS.toml (markers, LED normals, T_EE_HS)")
        T_R_OT = read_pose(tracker) if tracker else cell.T_R_OT
        if T_R_OT is None:
            raise InputFormatError("no tracker pose", field="--tracker-pose",
                                   expected="--tracker-pose FILE or [cell.tracker] T_R_OT in "
                                            "the --cell file")
        visibility = load_hemisphere(hemisphere, T_R_OT)
    return (MappingSettings(cell=cell, visibility=visibility),
            specimen_for_trajectory(traj))


def _map(args: argparse.Namespace) -> int:
    import numpy as np

    from humrep_lab.fileio import output_folder
    from humrep_lab.kernels import notify_if_compiling
    from humrep_lab.manifest import invalidate
    from humrep_lab.mapping.optimize import apply_tolerance
    from humrep_lab.mapping.report import read_warm_start, trial_name, unit_files, write_outputs
    from humrep_lab.mapping.sweep import SweepResult, check_trial, map_toolframes
    from humrep_lab.motion.io import read_trajectory

    path = Path(args.trial)
    traj = read_trajectory(path, side=args.side)
    check_trial(traj, path)
    T_EE_H, labels = _toolframes(args, traj.humerus_length_or_default)
    warm = read_warm_start(args.warm_start) if args.warm_start else None
    settings, specimen = _cell_settings(args, traj)     # the cell and visibility inputs too
    if traj.humerus_length is None:
        print(f"warning: {path}: no humerus length in the trial; assuming "
              f"{traj.humerus_length_or_default:g} m (virtual tool frames, the program's distal "
              "point), recorded as humerus_length_assumed_m", file=sys.stderr)
    # every input is read: retire the unit this run replaces, so that a failure from here on
    # leaves nothing a later stage could take for this run's result
    output_folder(args.out)
    invalidate(args.out, trial_name(path), unit_files(trial_name(path)))
    notify_if_compiling()
    kwargs = {"warm_start": warm, "progress": _progress("mapping"), "settings": settings,
              "specimen": specimen}
    slow = None
    if args.slow_down is None:
        sweep = map_toolframes(traj.times, traj.T_lab_humerus, T_EE_H, labels, **kwargs)
    else:
        from humrep_lab.mapping.sweep import map_slowed

        factor, sweep = map_slowed(traj.times, traj.T_lab_humerus, T_EE_H, labels,
                                   args.slow_down, **kwargs)
        slow = {"requested": args.slow_down, "factor": factor,
                "note": "time stretched by the factor: joint speeds scale by 1/F, humerus "
                        "accelerations and inertial (interface) loads by 1/F^2"}
        traj = traj.replace(times=sweep.chosen.times)
    if args.pos_tol_mm or args.rot_tol_deg:
        shaved = apply_tolerance(sweep.chosen, traj.T_lab_humerus, pos_tol_mm=args.pos_tol_mm,
                                 rot_tol_deg=args.rot_tol_deg)
        results = list(sweep.results)
        results[sweep.best] = shaved
        sweep = SweepResult(results=tuple(results), labels=sweep.labels, best=sweep.best)
    from humrep_lab.motion.glitches import detect_glitches

    glitches = detect_glitches(traj)
    report = write_outputs(sweep, path, args.out, humerus_length=traj.humerus_length,
                           specimen=specimen,
                           extra={"glitches": glitches.as_dict(), "slow_down": slow})
    r = sweep.chosen
    if args.plot and r.scene is not None and np.isfinite(r.q).all():
        from humrep_lab.cell.plot import plot_frame

        k = max(r.clearance_frame, 0)
        plot_frame(r.scene, r.q[k], args.plot,
                   title=f"{path.name}: frame {k} (t = {r.times[k]:.3f} s), {labels[sweep.best]}")
    line = {k: report[k] for k in ("file", "frames")}
    line.update({
        "seconds": round(sum(x.seconds for x in sweep.results), 4),
        "feasible": report["feasible"], "cost": report["cost"],
        "max_vel_utilisation": report["max_vel_utilisation"],
        "max_pos_err_mm": report["max_pos_err_mm"],
        "max_rot_err_deg": report["max_rot_err_deg"],
        "toolframe_index": report["toolframe_index"],
    })
    if not args.json:
        state = "feasible" if r.feasible else "NOT feasible: " + "; ".join(r.reasons)
        print(f"{path.name}: {state}")
        print(f"  tool frame {sweep.best} ({labels[sweep.best]}), "
              f"{int(sweep.feasible.sum())}/{len(labels)} tool frames feasible")
        if np.isfinite(r.peak_utilisation).all():
            print("  peak speed / limit: " + ", ".join(
                f"J{j + 1} {u:.0%}" for j, u in enumerate(r.peak_utilisation)))
        else:                                   # unreachable frames: no joint path to rate
            print("  peak speed / limit: not computed (the path is not reachable)")
        if slow is not None:
            F = slow["factor"]
            print(f"  slowed down {F:.3f}x: accelerations and inertial loads x {1 / F ** 2:.3f}"
                  if F == F else "  no slow-down makes this trial feasible (not speed-limited)")
        for msg in glitches.describe():
            print(f"  data: {msg} (humrep motion convert --despike repairs glitches)")
        c = report["clearance"]
        if c is not None and c["frame"] is not None:
            print(f"  minimum clearance {c['min_m'] * 1000:.0f} mm (margin "
                  f"{c['margin_m'] * 1000:.0f} mm): {c['pair']} at t = {c['time_s']:.3f} s")
        v = report["visibility"]
        if v is not None and v["frame"] is not None:
            print(f"  hemisphere: worst frame t = {v['time_s']:.3f} s, {v['visible_markers']} "
                  f"of {v['markers']} markers visible ({v['min_visible']} needed), margin "
                  f"{v['min_margin_deg']:.1f} deg (required {v['margin_deg']:g} deg)")
        if not r.feasible and np.isfinite(r.min_slowdown):     # NaN: unreachable frames
            print(f"  smallest uniform slow-down that fits the speed limits: {r.min_slowdown:.2f}×")
        print(f"  wrote {', '.join(report['outputs'])} in {args.out}")
    else:
        print(json.dumps(line))
    return 0 if r.feasible else 1


def _library(args: argparse.Namespace) -> int:
    from humrep_lab.fileio import output_folder
    from humrep_lab.kernels import notify_if_compiling
    from humrep_lab.mapping.library import Preparation, map_library

    output_folder(args.out)
    notify_if_compiling()
    prep = Preparation(window=args.window, start_s=args.start, end_s=args.end,
                       despike=args.despike, remove_progression=args.remove_progression,
                       rate_hz=args.rate, to_right=args.to_right)
    report = map_library(Path(args.trials), Path(args.out), n_toolframes=args.toolframes,
                         jobs=args.jobs, side=args.side, prep=prep, cell_path=args.cell)
    s = report["summary"]
    print(json.dumps(s))
    # 0: every trial mapped and feasible with some tool frame; 1: otherwise (reports written)
    return 0 if s["errors"] == 0 and s["feasible_trials"] == s["trials"] else 1


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``map`` and ``library map`` to the top-level parser."""
    p = sub.add_parser("map", help="map a humerus trajectory to robot joints")
    p.add_argument("trial", metavar="TRIAL", help="any readable trajectory file")
    p.add_argument("--toolframe", metavar="TF.csv",
                   help="tool frame(s): 16 numbers per row, 4x4 row-major, metres")
    p.add_argument("--toolframes", type=_count, default=0, metavar="N",
                   help="also sweep N virtual tool frames, a multiple of 3 (36: the paper's "
                        "set; default: 0, none)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--side", choices=("right", "left"), default=None,
                   help="which humerus, for sources holding both (default: the file's, else "
                        "right)")
    p.add_argument("--warm-start", metavar="MAPPING.json",
                   help="re-optimize from a previous mapping of this trial (e.g. for the "
                        "physical tool frame measured after clamping): gradient-based, local")
    p.add_argument("--pos-tol-mm", type=_tolerance, default=0.0, metavar="MM",
                   help="humerus position tolerance in mm within which joint-speed peaks are "
                        "shaved (default: 0, exact)")
    p.add_argument("--rot-tol-deg", type=_tolerance, default=0.0, metavar="DEG",
                   help="humerus orientation tolerance in degrees for the same (default: 0)")
    p.add_argument("--json", action="store_true", help="last stdout line: one JSON summary")
    p.add_argument("--slow-down", type=_slow_down, default=None, metavar="F|auto",
                   help="stretch time by F, or 'auto': the smallest factor over the whole "
                        "tool-frame sweep (accelerations and loads scale by 1/F^2)")
    p.add_argument("--plot", metavar="PNG", default=None,
                   help="picture of robot, specimen and cell at the chosen mapping's frame of "
                        "minimum clearance (.png/.pdf/.svg)")
    p.add_argument("--cell", metavar="CELL.toml",
                   help="the robot cell (floor, pedestal, keep-out boxes, margin); default: "
                        "floor-mounted robot, floor in base_link's plane, 50 mm margin")
    p.add_argument("--tracker-pose", metavar="FILE",
                   help="the tracker in the robot base (T_R_OT): a CSV row of 16 numbers "
                        "(4x4 row-major, m) or x,y,z mm,w,p,r deg; default: the --cell file's "
                        "[cell.tracker]")
    p.add_argument("--hemisphere", metavar="HS.toml",
                   help="the hemisphere on the flange (T_EE_HS, markers, LED normals, cone): "
                        "with a tracker pose, it must stay visible at every frame")
    p.set_defaults(func=_map)

    lib = sub.add_parser("library", help="batch work over a folder of trials")
    lsub = lib.add_subparsers(dest="library_command", metavar="SUBCOMMAND", required=True)
    lm = lsub.add_parser("map", help="map every trial against every tool frame in parallel")
    lm.add_argument("trials", metavar="DIR_OF_TRIALS",
                    help="folder searched recursively for trial files")
    lm.add_argument("--out", required=True, metavar="DIR",
                    help="output folder (per-trial outputs, feasibility.csv, library.json)")
    lm.add_argument("--toolframes", type=_count, default=36, metavar="N",
                    help="virtual tool frames per trial, a multiple of 3 (default: 36)")
    lm.add_argument("--jobs", type=_count, default=0, metavar="N",
                    help="worker processes (default: 0, all cores)")
    lm.add_argument("--side", choices=("right", "left"), default=None,
                    help="which humerus, for sources holding both (default: the file's, else "
                         "right)")
    lm.add_argument("--window", action="store_true",
                    help="map each trial's activity window (as motion convert does)")
    lm.add_argument("--start", type=float, default=None, metavar="S", help="window start (s)")
    lm.add_argument("--end", type=float, default=None, metavar="S", help="window end (s)")
    lm.add_argument("--despike", action="store_true", help="repair glitches first")
    lm.add_argument("--remove-progression", action="store_true",
                    help="remove the forward progression (overground running)")
    lm.add_argument("--rate", type=float, default=None, metavar="HZ",
                    help="resample to HZ (default: the trial's own rate)")
    lm.add_argument("--to-right", action="store_true",
                    help="mirror left arms into the right-arm convention (sagittal plane "
                         "from the thorax) so that axial rotation and torsion keep their "
                         "meaning across the library (default: off; a library pooling "
                         "unmirrored left and right arms warns)")
    lm.add_argument("--cell", metavar="CELL.toml", default=None, help="the robot cell")
    lm.set_defaults(func=_library)


__all__ = ["HumrepError", "register"]
