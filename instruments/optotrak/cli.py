"""``humrep tracker status|capture|pivot``: the Optotrak from the command line.

Without ``--sim`` the commands drive the lab's Certus through NDI's OAPI, configured by the
``[optotrak]`` table of ``--settings LAB.toml`` (library path, camera file, ...). With ``--sim``
they run the simulated tracker watching a gently swaying simulated robot (and, for ``pivot``,
a probe swivelling in a divot), so every command can be tried without hardware.
Heavy modules are imported inside the command functions (fast start-up).
"""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tracker", help="NDI Optotrak: status, capture, probe pivot")
    tsub = p.add_subparsers(dest="tracker_command", metavar="SUBCOMMAND",
                            parser_class=type(p))
    tsub.required = True

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--sim", action="store_true", help="use the simulated tracker")
        q.add_argument("--settings", help="lab settings TOML with an [optotrak] table")
        q.add_argument("--rate", type=float, default=100.0, help="frame rate, Hz (default: 100)")
        q.add_argument("--rig", action="append", default=[], metavar="FILE.rig",
                       help="rigid body file, in strober order (repeat; name = file stem; "
                            "default: none, with --sim the simulator's bodies)")
        q.add_argument("--markers", type=int, help="markers fired (default: the rigid bodies')")
        q.add_argument("--seed", type=int, default=0,
                       help="--sim: simulator random seed (default: 0)")

    s = tsub.add_parser("status", help="what the tracker sees now (JSON)")
    common(s)
    s.set_defaults(func=_status)
    c = tsub.add_parser("capture", help="capture frames to a Parquet file")
    common(c)
    c.add_argument("--seconds", type=float, required=True, help="capture time, s (required)")
    c.add_argument("--out", required=True, help="FILE.parquet (required)")
    c.set_defaults(func=_capture)
    v = tsub.add_parser("pivot", help="pivot-calibrate the probe, write probe.json")
    common(v)
    v.add_argument("--out", required=True, help="probe.json (required)")
    v.add_argument("--seconds", type=float, default=10.0,
                   help="swivelling time, s (default: 10)")
    v.add_argument("--probe", default="probe",
                   help="the probe's rigid body name (default: probe)")
    v.add_argument("--threshold-mm", type=float, default=0.5,
                   help="pass if the RMS residual ≤ this, mm (default: 0.5)")
    v.set_defaults(func=_pivot)


def _open(args: argparse.Namespace):
    """(tracker, settings, source description) for the arguments."""
    from humrep_lab.errors import InputFormatError
    from instruments.optotrak.interface import TrackerSettings
    from instruments.optotrak.rig import read_rig

    bodies, first = [], 0
    for path in args.rig:
        from pathlib import Path
        rig = read_rig(path)
        bodies.append(rig.definition(Path(path).stem, first))
        first += len(rig.markers_mm)
    if args.sim:
        import numpy as np

        from instruments.optotrak.sim import SimulatedTracker, SwayingRobot, digitizing_scene
        from instruments.simclock import SimClock

        scene = digitizing_scene()
        tracker = SimulatedTracker(SwayingRobot(), SimClock(), scene=scene,
                                   rng=np.random.default_rng(args.seed))
        bodies = bodies or list(scene.definitions())
        n = args.markers or max(scene.n_markers, first)
        source = {"source": "simulator", "seed": args.seed}
    else:
        from instruments.optotrak.driver import OptotrakDriverSettings, OptotrakTracker

        if not args.settings:
            raise InputFormatError("no tracker settings: pass --settings LAB.toml with an "
                                   "[optotrak] library = \"/path/to/liboapi.so\", or --sim")
        drv = OptotrakDriverSettings.from_toml(args.settings)
        tracker = OptotrakTracker.open(drv)
        n = args.markers or first
        if n < 1:
            raise InputFormatError("no markers to fire", field="--markers",
                                   expected="--markers N or --rig files")
        source = {"source": "oapi", "camera_file": drv.camera_file}
    return tracker, TrackerSettings(n_markers=n, frame_rate_hz=args.rate,
                                    rigid_bodies=tuple(bodies)), source


def _collect(tracker, seconds: float) -> list:
    import time

    frames: list = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        frames += tracker.get_frames(min(1.0, max(0.0, end - time.monotonic())))
    return frames


def _status(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from humrep_lab.fileio import json_safe
    from instruments.optotrak.limits import max_frame_rate_hz

    tracker, settings, source = _open(args)
    try:
        tracker.configure(settings)
        device = tracker.status() if hasattr(tracker, "status") else {}
        tracker.start()
        frames = _collect(tracker, 0.5)
        tracker.stop()
    finally:
        tracker.close()
    seen = np.array([np.isfinite(f.markers_m).all(1) for f in frames]).reshape(-1,
                                                                               settings.n_markers)
    out = {**source, "markers": settings.n_markers, "frame_rate_hz": settings.frame_rate_hz,
           "max_frame_rate_hz": max_frame_rate_hz(settings.n_markers), "frames": len(frames),
           "visible_fraction_per_marker": seen.mean(0) if len(seen) else [],
           "bodies_determined_fraction": {
               b.name: float(np.mean([np.isfinite(f.bodies[b.name].T_OT_body).all()
                                      for f in frames])) if frames else 0.0
               for b in settings.rigid_bodies},
           "device": device}
    print(json.dumps(json_safe(out)))
    return 0


def _capture(args: argparse.Namespace) -> int:
    import json

    from humrep_lab.errors import InputFormatError
    from instruments.optotrak.capture_file import write_frames

    if args.seconds <= 0:
        raise InputFormatError(f"{args.seconds:g}", field="--seconds", expected="> 0")
    if not str(args.out).endswith(".parquet"):
        raise InputFormatError(args.out, field="--out",
                               expected="FILE.parquet (MCAP comes with the recorder)")
    tracker, settings, source = _open(args)
    try:
        tracker.configure(settings)
        tracker.start()
        frames = _collect(tracker, args.seconds)
        tracker.stop()
        stats = vars(tracker.stats).copy() if hasattr(tracker, "stats") else {}
    finally:
        tracker.close()
    stats.pop("notes", None)
    write_frames(args.out, frames, settings, {**source, "stats": stats,
                                               "seconds": args.seconds})
    print(json.dumps({"file": str(args.out), "frames": len(frames), **stats}))
    return 0


def _pivot(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from humrep_lab.calibration.probe import PivotSettings, probe_report, solve_pivot
    from humrep_lab.errors import InputFormatError
    from humrep_lab.fileio import write_json

    tracker, settings, source = _open(args)
    if args.probe not in {b.name for b in settings.rigid_bodies}:
        raise InputFormatError(args.probe, field="--probe",
                               expected="the name of a rigid body (--rig FILE.rig)")
    try:
        tracker.configure(settings)
        tracker.start()
        frames = _collect(tracker, args.seconds)
        tracker.stop()
    finally:
        tracker.close()
    ps = PivotSettings(probe=args.probe, seconds=args.seconds,
                       threshold_m=args.threshold_mm * 1e-3)
    T = np.array([f.bodies[args.probe].T_OT_body for f in frames]).reshape(-1, 4, 4)
    r = solve_pivot(T, ps)
    write_json(args.out, probe_report(r, ps, T, source=source, frame_rate_hz=args.rate))
    print(json.dumps({"file": args.out, "passed": r.passed, "rms_mm": round(r.rms_m * 1e3, 4),
                      "n_poses": r.n_poses}))
    return 0 if r.passed else 1
