"""``humrep motion ...`` subcommands (info, convert, plot).

``info FILE`` prints frames, rate, duration, activity and the ranges of humerus elevation,
linear speed (m/s) and angular speed (deg/s); ``--json`` prints one JSON object instead.
``convert FILE --out OUT`` writes ``.smoothFrames.txt``, ``.csv`` or ``.parquet`` (by the
extension of OUT) after, in this order: **window** (``--start/--end`` in s, else the activity's
event window) → **resample** (``--rate``) → **smooth** (``--smooth``, Gaussian 15/10/7 of the
activity settings) → **augment** (``--augment N`` frames of ramp per side; ``--augment`` alone
uses the activity's default, 30 for JO and 10 for IR). The operations, their settings and the
package version are recorded in the output's metadata where the format has any (Parquet, CSV).
``plot FILE --out PNG`` draws pose, velocity and acceleration over time.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from humrep_lab.cliargs import number
from humrep_lab.errors import InputFormatError
from humrep_lab.motion.settings import AUTO, PROVENANCE_KEY, ConvertSettings

if TYPE_CHECKING:
    import numpy as np

    from humrep_lab.motion.trajectory import Trajectory

__all__ = ["AUTO", "PROVENANCE_KEY", "ConvertSettings", "register", "summarize"]


# -- helpers -------------------------------------------------------------------------------
def _read(path: str, side: str | None) -> Trajectory:
    from humrep_lab.motion.io import read_trajectory

    p = Path(path)
    if not p.exists():
        raise InputFormatError("no such file", path=p)
    if p.is_dir():
        raise InputFormatError("is a directory, expected a motion file", path=p)
    return read_trajectory(p, side=side)


def _write(traj: Trajectory, out: Path, provenance: Mapping[str, Any]) -> str:
    """Write ``traj`` to ``out``; returns where the provenance went ("" if nowhere)."""
    from humrep_lab.motion.io import write_trajectory

    write_trajectory(traj, out, metadata={PROVENANCE_KEY: json.dumps(provenance)})
    name = out.name.lower()
    if name.endswith(".parquet"):
        return f"Parquet schema metadata {PROVENANCE_KEY!r}"
    if name.endswith(".csv"):
        return f"CSV comment '# {PROVENANCE_KEY}: ...'"
    return ""


def _range(x: np.ndarray, scale: float = 1.0) -> list[float] | None:
    import numpy as np

    x = np.asarray(x, dtype=float)
    if x.size == 0 or not np.isfinite(x).any():
        return None
    return [float(np.nanmin(x) * scale), float(np.nanmax(x) * scale)]


def summarize(traj: Trajectory) -> dict[str, Any]:
    """The ``info`` record of a trajectory (JSON-able; unknown values are ``None``)."""
    import numpy as np

    from humrep_lab.motion.activities import activity_of
    from humrep_lab.motion.kinematics import humerus_elevation, kinematics
    from humrep_lab.motion.plausibility import problems

    act = activity_of(traj)
    finite = np.isfinite(traj.T_lab_humerus).all(axis=(1, 2))
    speed = angular = None
    note = None
    if finite.all() and len(traj) >= 3:
        kin = kinematics(traj)
        speed = _range(kin.speed)
        angular = _range(kin.angular_speed, 180.0 / math.pi)
    elif not finite.all():
        note = "speeds not computed: NaN frames (gap-fill first)"
    else:
        note = "speeds not computed: fewer than 3 frames"
    rate = traj.rate
    glitches = None
    if finite.all() and len(traj) >= 3:
        from humrep_lab.motion.glitches import detect_glitches

        glitches = detect_glitches(traj).as_dict()
    return {
        "file": traj.source or None,
        "frames": len(traj),
        "nan_frames": int((~finite).sum()),
        "rate_hz": rate if math.isfinite(rate) else None,
        "duration_s": traj.duration,
        "start_s": float(traj.times[0]) if len(traj) else None,
        "side": traj.side,
        "activity": act.value,
        "activity_name": act.description,
        "activity_label": traj.activity or None,
        "thorax": traj.T_lab_thorax is not None,
        "elevation_reference": "thorax" if traj.T_lab_thorax is not None else "lab vertical",
        "elevation_deg": _range(humerus_elevation(traj), 180.0 / math.pi),
        "speed_m_s": speed,
        "angular_speed_deg_s": angular,
        "events": {k: list(v) for k, v in traj.events.items()},
        "glitches": glitches,
        "note": note,
        "implausible": problems(traj),
    }


def _fmt_range(r: list[float] | None, unit: str, digits: int) -> str:
    return "n/a" if r is None else f"{r[0]:.{digits}f} .. {r[1]:.{digits}f} {unit}"


# -- commands ------------------------------------------------------------------------------
def _info(args: argparse.Namespace) -> int:
    info = summarize(_read(args.file, args.side))
    if args.json:
        print(json.dumps(info))
        return 0
    rate = "n/a" if info["rate_hz"] is None else f"{info['rate_hz']:.4g} Hz"
    lines = [
        f"file          {info['file'] or args.file}",
        f"frames        {info['frames']}" + (f" ({info['nan_frames']} NaN)"
                                              if info["nan_frames"] else ""),
        f"rate          {rate}",
        f"duration      {info['duration_s']:.3f} s (from {info['start_s']:.3f} s)",
        f"side          {info['side'] or 'n/a'}",
        f"activity      {info['activity']} ({info['activity_name']})",
        f"elevation     {_fmt_range(info['elevation_deg'], 'deg', 1)} "
        f"(relative to {info['elevation_reference']})",
        f"speed         {_fmt_range(info['speed_m_s'], 'm/s', 3)}",
        f"angular speed {_fmt_range(info['angular_speed_deg_s'], 'deg/s', 1)}",
    ]
    if info["events"]:
        lines.append("events        " + ", ".join(
            f"{k} ({len(v)})" for k, v in sorted(info["events"].items())))
    if info["glitches"] is not None:
        msgs = info["glitches"]["messages"]
        lines.append("glitches      " + ("none" if not msgs else msgs[0]))
        lines += [f"              {m}" for m in msgs[1:]]
    if info["note"]:
        lines.append(f"note          {info['note']}")
    lines += [f"IMPLAUSIBLE   {p}" for p in info["implausible"]]
    print("\n".join(lines))
    return 0


_OUT_SUFFIXES = (".smoothframes.txt", ".csv", ".parquet")


def _convert(args: argparse.Namespace) -> int:
    from humrep_lab.fileio import output_file, refuse_overwriting_input
    from humrep_lab.motion.plausibility import check_plausible
    from humrep_lab.motion.prepare import prepare

    out = Path(args.out)
    if not out.name.lower().endswith(_OUT_SUFFIXES):
        raise InputFormatError(f"unknown output format {out.name!r}", field="--out",
                               expected="a .smoothFrames.txt, .csv or .parquet file name")
    settings = ConvertSettings(start_s=args.start, end_s=args.end, activity=args.activity,
                               rate_hz=args.rate, smooth=args.smooth,
                               augment=0 if args.augment is None else args.augment,
                               remove_progression=args.remove_progression,
                               despike=args.despike, slow_down=args.slow_down,
                               lowpass_hz=args.lowpass)
    refuse_overwriting_input([args.file], out)
    output_file(out)
    traj = _read(args.file, args.side)
    check_plausible(traj, args.file)
    mirrored = args.to_right and traj.side == "left"
    if mirrored:
        from humrep_lab.motion.mirror import MIRROR_OPERATION, mirror_to_right

        traj = mirror_to_right(traj)
    provenance: dict[str, Any]
    traj, provenance = prepare(traj, settings)
    if mirrored:
        provenance["operations"].insert(0, dict(MIRROR_OPERATION))
    provenance["input"] = str(args.file)
    where = _write(traj, out, provenance)
    steps = " -> ".join(op["op"] + (f" (skipped: {op['skipped']})" if "skipped" in op else "")
                        for op in provenance["operations"]) or "no processing"
    if args.json:
        print(json.dumps({"file": str(args.file), "out": str(out), "frames": len(traj),
                          "rate_hz": round(float(traj.rate), 6),
                          "operations": [op["op"] for op in provenance["operations"]
                                         if "skipped" not in op],
                          "skipped": {op["op"]: op["skipped"] for op in provenance["operations"]
                                      if "skipped" in op},
                          "provenance": str(where) if where else None}))
    else:
        print(f"wrote {out} ({len(traj)} frames, {traj.rate:.4g} Hz; {steps}"
              + (f"; provenance in {where}" if where else "") + ")")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from humrep_lab.fileio import output_file, refuse_overwriting_input
    from humrep_lab.motion.plot import plot_trajectory

    refuse_overwriting_input([args.file], args.out)
    output_file(args.out)
    traj = _read(args.file, args.side)
    path = plot_trajectory(traj, args.out)
    if args.json:
        print(json.dumps({"file": str(args.file), "out": str(path), "frames": len(traj)}))
    else:
        print(f"wrote {path}")
    return 0


# argparse turns ArgumentTypeError into a one-line UsageError (exit 2)
_seconds = number(float, what="a finite time in s")
_positive = number(float, minimum=0, inclusive=False, what="a rate > 0 Hz")
_frames = number(int, minimum=0, what="a number of frames >= 0")
_factor = number(float, minimum=1, what="a slow-down factor >= 1")


def _activity_arg(text: str) -> str:
    from humrep_lab.motion.activities import parse_activity

    try:
        parse_activity(text)
    except InputFormatError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``motion`` command group to the top-level parser."""
    p = sub.add_parser("motion", help="inspect, convert and plot recorded motion trials")
    cmds = p.add_subparsers(dest="motion_command", metavar="SUBCOMMAND", required=True)

    def common(c: argparse.ArgumentParser) -> None:
        c.add_argument("file", metavar="FILE", help="motion file (any format read_trajectory "
                       "knows: .smoothFrames.txt, Visual3D export, .amc, .c3d, .csv, .parquet)")
        c.add_argument("--side", choices=["right", "left"], default=None,
                       help="which humerus, for sources holding both")

    c = cmds.add_parser("info", help="frames, rate, duration, activity, elevation and speeds")
    common(c)
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(func=_info)

    c = cmds.add_parser("convert", help="window, resample, smooth, augment and write a trial")
    common(c)
    c.add_argument("--out", required=True, metavar="OUT",
                   help="output file: .smoothFrames.txt, .csv or .parquet")
    c.add_argument("--start", type=_seconds, metavar="S", help="window start (s)")
    c.add_argument("--end", type=_seconds, metavar="S", help="window end (s)")
    c.add_argument("--activity", type=_activity_arg, metavar="A",
                   help="activity (JJ, JL, JO, IR, GENERIC or a name like JO_free)")
    c.add_argument("--rate", type=_positive, metavar="HZ", help="resample to HZ")
    c.add_argument("--despike", action="store_true",
                   help="repair non-physiological single-frame glitches (SO(3) interpolation "
                        "across them; the frames are recorded in the provenance)")
    c.add_argument("--slow-down", type=_factor, default=1.0, metavar="F",
                   help="stretch time by F before smoothing (speeds x 1/F, accelerations and "
                        "inertial loads x 1/F^2; default: 1, recorded speed)")
    c.add_argument("--lowpass", type=_positive, default=None, metavar="HZ",
                   help="zero-phase 4th-order Butterworth low-pass at HZ on the recorded clock, "
                        "as the study's desired data were at capture (6 Hz; default: none)")
    c.add_argument("--smooth", action="store_true", help="Gaussian smoothing (15/10/7)")
    c.add_argument("--remove-progression", action="store_true",
                   help="subtract the body's mean horizontal velocity (overground running: "
                        "keeps accelerations and loads, keeps the motion in place)")
    c.add_argument("--augment", type=_frames, nargs="?", const=AUTO, metavar="N",
                   help="ramp-up/slow-down of N frames per side (alone: activity default)")
    c.add_argument("--to-right", action="store_true",
                   help="mirror a left arm into the right-arm convention (sagittal plane from "
                        "the thorax) so that axial rotation and torsion pool with right arms "
                        "(default: as recorded)")
    c.add_argument("--json", action="store_true", help="print one JSON line (what was written)")
    c.set_defaults(func=_convert)

    c = cmds.add_parser("plot", help="pose, velocity and acceleration over time")
    common(c)
    c.add_argument("--out", required=True, metavar="PNG", help="image file (.png/.pdf/.svg)")
    c.add_argument("--json", action="store_true", help="print one JSON line (what was written)")
    c.set_defaults(func=_plot)

