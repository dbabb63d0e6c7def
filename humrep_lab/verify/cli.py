"""``humrep verify``: compare an achieved motion with the desired trial (nMAE, pass/fail).

Exit codes (as the rest of ``humrep``): 0 when every variable meets its goal, 1 when the
verification ran but at least one goal failed (the files are written either way), 2 for bad
arguments or input (a :class:`~humrep_lab.errors.HumrepError`, one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from humrep_lab.cliargs import number
from humrep_lab.errors import InputFormatError

if TYPE_CHECKING:
    import numpy as np


def _read_mapping(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(T_R_MC, T_EE_H) from a ``<name>.mapping.json`` or a mapping folder holding one."""
    import numpy as np

    from humrep_lab.mapping.report import read_report

    data = read_report(path)
    return (np.array(data["placement"]["T_R_MC"], dtype=float),
            np.array(data["T_EE_H"], dtype=float))


def _joint_table(path: Path):
    """(times, q) when ``path`` is a Parquet joint trajectory (``t, q1..q6``), else None."""
    if path.suffix.lower() != ".parquet":
        return None
    import pyarrow.parquet as pq

    from humrep_lab.motion.formats.seed import JOINT_TABLE_COLUMNS, read_joint_table

    try:
        names = pq.read_schema(path).names
    except (OSError, ValueError) as exc:
        raise InputFormatError(f"cannot read Parquet ({exc})", path=path) from None
    if not set(JOINT_TABLE_COLUMNS) <= set(names):
        return None
    return read_joint_table(path)


def load_achieved(path: Path, mapping: Path | None, toolframe: Path | None):
    """The achieved input of :func:`verify`: :class:`AchievedJoints` for a joint Parquet (needs
    the mapping), else the trajectory ``read_trajectory`` reads (moved into the lab by
    ``inv(T_R_MC)`` when a mapping is given, i.e. poses recorded in the robot base)."""
    from humrep_lab.geometry import inv
    from humrep_lab.motion.formats.seed import read_tool_frames
    from humrep_lab.motion.io import read_trajectory
    from humrep_lab.verify.verification import AchievedJoints

    if not path.exists():
        raise InputFormatError("no such file", path=path)
    T_R_MC = T_EE_H = None
    if mapping is not None:
        T_R_MC, T_EE_H = _read_mapping(mapping)
    if toolframe is not None:
        T_EE_H = read_tool_frames(toolframe)[0]
    joints = _joint_table(path)
    if joints is not None:
        if T_R_MC is None or T_EE_H is None:
            raise InputFormatError("a joint trajectory needs the placement and tool frame",
                                   path=path, field="--mapping",
                                   expected="--mapping MAPPING.json (and optionally --toolframe)")
        t, q = joints
        return AchievedJoints(times=t, q=q, T_R_MC=T_R_MC, T_EE_H=T_EE_H, source=str(path))
    traj = read_trajectory(path)
    traj = traj.replace(source=str(path))
    if T_R_MC is not None:
        traj = traj.replace(T_lab_humerus=inv(T_R_MC) @ traj.T_lab_humerus, T_lab_thorax=None)
    return traj


def settings_from_args(args: argparse.Namespace):
    """:class:`VerifySettings` from the command-line options."""
    from humrep_lab.verify.verification import VerifySettings

    return VerifySettings(
        cutoff_hz=None if args.cutoff == 0 else args.cutoff, order=args.order,
        estimate_rate=args.fit_rate, max_clock_drift=0.0 if args.fixed_rate else 0.0005,
        frame_fit=args.frame_fit or ("none" if args.mapping else "yaw"),
        activity=args.activity, trim_frames=tuple(args.trim) if args.trim else None,
        pass_metric=args.pass_metric, known_offset_s=getattr(args, "known_offset", None))


def run(args: argparse.Namespace) -> int:
    """Handler of ``humrep verify``; returns the exit code (0 all goals met, 1 a goal failed)."""
    import dataclasses

    from humrep_lab.fileio import output_folder
    from humrep_lab.motion.activities import Activity, activity_of, parse_activity
    from humrep_lab.motion.io import read_trajectory
    from humrep_lab.verify.metrics import GOAL_OF
    from humrep_lab.verify.signals import VARIABLES
    from humrep_lab.verify.verification import settings_for_trial, verify, write_verification

    settings = settings_from_args(args)
    desired_path = Path(args.desired)
    desired = read_trajectory(desired_path)
    # trim exactly what the preparation added around the activity (from its provenance)
    settings = settings_for_trial(desired_path, desired, settings)
    if activity_of(desired) is Activity.GENERIC:        # e.g. UEK_015_JJ_free_01.parquet
        named = parse_activity(desired_path.name, strict=False)
        if named is not Activity.GENERIC:
            desired = desired.replace(activity=named.value)
    achieved_path = Path(args.achieved)
    achieved = load_achieved(achieved_path, Path(args.mapping) if args.mapping else None,
                             Path(args.toolframe) if args.toolframe else None)
    output_folder(args.out)
    result = verify(desired, achieved, settings=settings)
    result = dataclasses.replace(result, desired=str(desired_path), achieved=str(achieved_path))
    doc = write_verification(result, args.out)
    from humrep_lab.verify.context import find_program_json, write_context
    from humrep_lab.verify.verification import AchievedJoints

    write_context(args.out,
                  joints=(achieved.times, achieved.q) if isinstance(achieved, AchievedJoints)
                  else None,
                  mapping=Path(args.mapping) if args.mapping else None,
                  program=Path(args.program) if args.program else find_program_json(
                      achieved_path))
    kin = None
    if not args.no_kinetics:
        from humrep_lab.verify.verify_kinetics import write_kinetics

        kin = write_kinetics(result, desired.humerus_length, args.out)
    if desired.humerus_length is None and (kin is not None
                                           or result.humerus_length_assumed_m is not None):
        print(f"warning: {desired_path}: no humerus length in the trial; assuming "
              f"{desired.humerus_length_or_default:g} m ("
              + ", ".join(w for w, used in (("the frame fit's weight",
                                             result.humerus_length_assumed_m is not None),
                                            ("the kinetics model", kin is not None)) if used)
              + "), recorded as humerus_length_assumed_m", file=sys.stderr)
    ok = result.all_passed
    if args.json:
        print(json.dumps({"out": str(args.out), "frames": doc["frames"], "axes": doc["axes"],
                          "alignment": doc["alignment"], "nmae_percent": doc["nmae_percent"],
                          "goals_percent": doc["goals_percent"], "pass": doc["pass"],
                          "tempo": doc["tempo"], "calibration_error": doc["calibration_error"],
                          "all_pass": ok,
                          "kinetics_percent": None if kin is None else {
                              name: {"nmae": e["nmae_percent"],
                                     "error_at_peak": e["error_at_peak_percent"]}
                              for name, e in kin["errors"].items()
                              if name in ("axial_force", "bending_moment",
                                          "torsional_moment")}}, allow_nan=False))
    else:
        al = doc["alignment"]
        print(f"{desired_path.name} vs {achieved_path.name}: {doc['frames']} frames "
              f"{doc['window']['start_s']:.3f}..{doc['window']['end_s']:.3f} s, offset "
              f"{al['offset_s'] * 1e3:.2f} ms, rate {al['rate']:.5f}, yaw "
              f"{al['yaw_deg']:.3f} deg, correlation "
              f"{'n/a' if al['correlation'] is None else format(al['correlation'], '.5f')}; "
              f"axes {doc['axes']}")
        print(f"  nMAE %{'':22s}" + "".join(f"{k:>8s}" for k in ("ML", "AP", "IS"))
              + "   |d-a|  |d|-|a|  goal  pass")
        for var in VARIABLES:
            m = doc["nmae_percent"][var]
            goal = doc["goals_percent"][GOAL_OF[var]]
            vals = "".join(f"{m[k]:8.2f}" if m[k] is not None else "     n/a"
                           for k in ("ML", "AP", "IS", "magnitude_of_difference",
                                     "difference_of_magnitudes"))
            print(f"  {var:28s}{vals}  {goal:4d}  {'yes' if doc['pass'][var] else 'NO'}")
        if kin is not None:
            print("  kinetics at the interface (desired peak; nMAE %, error at peak %): " +
                  "; ".join(f"{name.replace('_', ' ')} {kin['peaks'][name]['desired']:.1f} "
                            f"({kin['errors'][name]['nmae_percent']:.1f}, "
                            f"{kin['errors'][name]['error_at_peak_percent']:.1f})"
                            for name in ("axial_force", "bending_moment", "torsional_moment")))
        tp = doc["tempo"]
        print(f"  tempo error {tp['error_percent']:+.3f} % (goal ±{tp['goal_percent']:g} %, "
              f"{'yes' if tp['pass'] else 'NO'}; clock: {tp['clock']})")
        for note in doc["notes"]:
            print(f"  note: {note}")
        names = ["verification.json", "signals.parquet", "context.json"]
        names += [] if kin is None else ["kinetics.json", "kinetics.parquet"]
        print("  wrote " + ", ".join(str(Path(args.out) / n) for n in names))
    return 0 if ok else 1


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``verify`` to the top-level parser."""
    p = sub.add_parser("verify", help="achieved vs desired humerus kinematics: nMAE per thorax "
                                      "axis and magnitude, pass/fail against the study's goals")
    p.add_argument("--desired", required=True, metavar="TRIAL",
                   help="the desired trial (any file humrep reads as a trajectory)")
    p.add_argument("--achieved", required=True, metavar="ACHIEVED",
                   help="a `humrep simulate` Parquet (t, q1..q6; needs --mapping) or measured "
                        "humerus poses (any trajectory file)")
    p.add_argument("--mapping", default=None, metavar="MAPPING.json",
                   help="the mapping report (placement T_R_MC, tool frame T_EE_H), or the "
                        "mapping folder holding it")
    p.add_argument("--toolframe", default=None, metavar="TF.csv",
                   help="tool frame overriding the mapping's T_EE_H (first row)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder (verification.json, signals.parquet, kinetics.*)")
    p.add_argument("--no-kinetics", action="store_true",
                   help="skip the interface loads (kinetics.parquet / kinetics.json)")
    p.add_argument("--json", action="store_true", help="print one JSON line")
    p.add_argument("--cutoff", type=number(float, minimum=0, what="a cut-off >= 0 Hz"),
                   default=8.0, help="Butterworth cut-off of the achieved in Hz, 0: no filter "
                                     "(default: 8)")
    p.add_argument("--order", type=number(int, minimum=1, what="an order >= 1"), default=4,
                   help="Butterworth filter order (default: 4)")
    p.add_argument("--fixed-rate", action="store_true",
                   help="offset only, no clock-drift fit either (rate 1, as the reference); "
                        "by default a drift within +-0.05 %% is fitted and any larger rate is "
                        "reported as tempo error, not absorbed")
    p.add_argument("--fit-rate", action="store_true",
                   help="fit the clock rate freely within +-10 %% (absorbs a slow replay: "
                        "flatters; for comparison only)")
    p.add_argument("--frame-fit", choices=("yaw", "none"), default=None,
                   help="for measured poses: fit yaw + translation, or trust the frame and "
                        "report the residual as calibration error (default: none with "
                        "--mapping, whose T_R_MC maps the robot frame into the lab; else yaw)")
    p.add_argument("--activity", default=None, help="JJ, JL, JO, IR or GENERIC (default: the "
                                                    "trial's)")
    p.add_argument("--trim", type=number(int, minimum=0, what="a frame count >= 0"), nargs=2,
                   default=None, metavar=("START", "END"),
                   help="desired frames left out at each end (default: what the trial's "
                        "preparation widened its activity window by, from its provenance; "
                        "else per activity)")
    p.add_argument("--program", default=None, metavar="NAME.program.json",
                   help="the program that was replayed, summarised in the report (default: "
                        "the single *.program.json beside ACHIEVED, if any)")
    p.add_argument("--known-offset", type=float, default=None, metavar="S",
                   help="the achieved clock is known (device clocks synchronized): achieved "
                        "time = S + desired time, no offset or rate fitted (the fitted rate is "
                        "still reported as tempo error)")
    p.add_argument("--pass-metric", default="magnitude_of_difference",
                   choices=("magnitude_of_difference", "difference_of_magnitudes", "all"),
                   help="which nMAE must meet the goals (default: magnitude_of_difference)")
    p.set_defaults(func=run)
