"""``humrep calibrate frames`` and ``humrep calibrate humerus``.

Both recompute from recorded data (``--captures``, ``--points``) or run against the simulated
lab (``--sim``: the FANUC driver on the simulated controller, the simulated Optotrak, see
``calibration/simlab.py``; the truth errors are computed there, outside the estimators);
each writes its result file with inputs, settings, residuals and the version, and with
``--json`` prints one JSON line. Exit 0 when the calibration is accepted, 1 when it is valid but
fails a threshold, 2 for bad input (including motion that cannot determine the frames).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _frames(args: argparse.Namespace) -> int:
    from humrep_lab.calibration.capture import read_capture
    from humrep_lab.calibration.frames import FrameSettings
    from humrep_lab.calibration.results import identify_capture, write_frames_result

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fs = FrameSettings(joint_offsets=_joints(args.joint_offsets))
    if args.sim:
        from humrep_lab.calibration.plan import PlanSettings
        from humrep_lab.calibration.simlab import calibrate_frames_sim

        ps = PlanSettings(n_stations=args.stations, dwell_s=args.dwell_s)
        res, report = calibrate_frames_sim(out, plan_settings=ps, frame_settings=fs,
                                           noise_m=args.noise_mm * 1e-3, seed=args.seed)
        n_stations = report["inputs"]["stations"]
    else:
        cap_path = Path(args.captures)
        cap = read_capture(cap_path)
        res, seconds = identify_capture(cap, fs)
        report = write_frames_result(out, res, cap, cap_path, seconds=seconds)
        n_stations = cap.n_stations
    line = {"file": str(out / "frames.json"), "accepted": res.accepted,
            "rms_mm": res.rms_m * 1e3, "model_ratio": res.model_ratio,
            **{f"sigma_{k}": v for k, v in res.sigma_summary().items()},
            "stations": n_stations, "seconds": round(report["seconds"], 4)}
    for key in ("truth_error_mm", "truth_error_deg", "motion_seconds"):
        if key in report:
            line[key] = report[key]
    if args.json:
        from humrep_lab.fileio import json_safe

        print(json.dumps(json_safe(line)))
    else:
        s = res.sigma_summary()
        print(f"frames: {'accepted' if res.accepted else 'REJECTED: ' + '; '.join(res.reasons)}")
        print(f"  marker residual {res.rms_m * 1e3:.3f} mm RMS over {res.n_points} points, "
              f"{n_stations} stations ({res.model_ratio:.3f}x the scatter at rest)")
        print(f"  T_R_OT  ± {s['T_R_OT_mm']:.3f} mm / {s['T_R_OT_deg']:.4f} deg (1 sigma)")
        print(f"  T_EE_HS ± {s['T_EE_HS_mm']:.3f} mm / {s['T_EE_HS_deg']:.4f} deg (1 sigma)")
        if "truth_error_mm" in report:
            print(f"  vs simulator truth: T_R_OT {report['truth_error_mm']['T_R_OT']:.3f} mm "
                  f"{report['truth_error_deg']['T_R_OT']:.4f} deg, T_EE_HS "
                  f"{report['truth_error_mm']['T_EE_HS']:.3f} mm "
                  f"{report['truth_error_deg']['T_EE_HS']:.4f} deg "
                  f"({report['motion_seconds']:.1f} s on the simulated robot)")
        print(f"  wrote {out / 'frames.json'}")
    return 0 if res.accepted else 1


def _joints(text: str | None) -> tuple[int, ...]:
    from humrep_lab.errors import InputFormatError

    if not text:
        return ()
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise InputFormatError(f"{text!r}", field="--joint-offsets",
                               expected="joint numbers, e.g. 2,3,4,5") from None


def _read_frames_json(path: Path):
    import numpy as np

    from humrep_lab.errors import InputFormatError

    try:
        data = json.loads(path.read_text())
        X = np.asarray(data["T_EE_HS"], dtype=float)
        cov = np.asarray(data["covariance"], dtype=float)[6:, 6:]
    except FileNotFoundError:
        raise InputFormatError("no such file", path=path) from None
    except (ValueError, KeyError, TypeError) as exc:
        raise InputFormatError(f"not a frames calibration ({exc})", path=path,
                               field="T_EE_HS/covariance") from None
    if X.shape != (4, 4) or cov.shape != (6, 6):
        raise InputFormatError("T_EE_HS or covariance has the wrong shape", path=path,
                               expected="4x4 and 12x12")
    return X, cov


def _humerus(args: argparse.Namespace) -> int:
    from humrep_lab.calibration.humerus import (
        HumerusSettings,
        calibrate_humerus,
        compare_tool_frames,
        read_mapped_tool_frame,
        read_points,
        remap_warm_start,
    )
    from humrep_lab.calibration.results import humerus_report, write_humerus_result
    from humrep_lab.errors import InputFormatError
    from humrep_lab.fileio import json_safe

    if args.live and not args.sim:
        raise InputFormatError("live digitizing on the lab's tracker runs in a session (the "
                               "session engine calls calibration.results.digitize_humerus_live)"
                               "; here only against the simulated lab", field="--live",
                               expected="--live --sim, or --points FILE")
    if args.sim and not args.live:
        raise InputFormatError("--sim digitizes live on the simulated lab", field="--sim",
                               expected="--live --sim")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    settings = HumerusSettings(side=args.side)
    X = cov_X = None
    if args.frames:
        X, cov_X = _read_frames_json(Path(args.frames))
    if args.sim:
        from humrep_lab.calibration.probe import PivotSettings
        from humrep_lab.calibration.simlab import digitize_humerus_sim

        res, report = digitize_humerus_sim(out, T_EE_HS=X, cov_T_EE_HS=cov_X, seed=args.seed,
                                           settings=settings, frames=args.frames,
                                           pivot_settings=PivotSettings(
                                               seconds=args.pivot_seconds))
    else:
        pts_path = Path(args.points)
        pts = read_points(pts_path)
        res = calibrate_humerus(pts["head"], pts["medial"], pts["lateral"], T_EE_HS=X,
                                cov_T_EE_HS=cov_X, settings=settings)
        report = humerus_report(res, pts_path, {k: len(v) for k, v in pts.items()},
                                frames=args.frames)
    if args.mapping:
        T_mapped, _ = read_mapped_tool_frame(args.mapping)
        if res.T_EE_H is None:
            raise InputFormatError("--mapping needs the tool frame: give --frames FRAMES.json",
                                   field="--frames")
        cmp = compare_tool_frames(res.T_EE_H, T_mapped, settings)
        if cmp["remap_suggested"]:
            cmp["suggestion"] = (f"humrep map TRIAL --toolframe {out / 'toolframe.csv'} "
                                 f"--warm-start {args.mapping} --out DIR")
            if args.remap:
                cmp["remap"] = remap_warm_start(args.mapping, res.T_EE_H, trial=args.trial)
        report["mapped_toolframe_check"] = cmp
    write_humerus_result(out, res, report)
    if args.json:
        line = {"file": str(out / "humerus.json"), "accepted": res.accepted,
                "head_radius_mm": res.head.radius * 1e3, "head_rms_mm": res.head.rms * 1e3,
                "T_EE_H_xyzwpr_mm_deg": res.xyzwpr, "sigma_xyzwpr_mm_deg": res.sigma_xyzwpr}
        if "probe" in report["inputs"]:
            line["probe_rms_mm"] = report["inputs"]["probe"]["rms_mm"]
        for key in ("truth_error_mm", "truth_error_deg", "probe_truth_error_mm"):
            if key in report:
                line[key] = report[key]
        if "mapped_toolframe_check" in report:
            c = report["mapped_toolframe_check"]
            line["remap_suggested"] = c["remap_suggested"]
            line["toolframe_change_mm_deg"] = [c["position_mm"], c["rotation_deg"]]
        print(json.dumps(json_safe(line)))
    else:
        print(f"humerus: {'accepted' if res.accepted else 'REJECTED: ' + '; '.join(res.reasons)}")
        if "probe" in report["inputs"]:
            pr = report["inputs"]["probe"]
            print(f"  probe pivot: tip residual {pr['rms_mm']:.3f} mm RMS over {pr['n_poses']} "
                  f"poses ({pr['file']})")
        print(f"  head radius {res.head.radius * 1e3:.2f} mm, residual {res.head.rms * 1e3:.2f} mm"
              f" RMS ({res.head.n_points} points, {int((~res.head.inliers).sum())} rejected)")
        if res.xyzwpr is not None:
            print("  tool frame x, y, z mm / W, P, R deg: "
                  + ", ".join(f"{v:.2f}±{s:.2f}" for v, s in zip(res.xyzwpr, res.sigma_xyzwpr,
                                                                  strict=True)))
        if "mapped_toolframe_check" in report:
            c = report["mapped_toolframe_check"]
            print(f"  vs the mapped tool frame: {c['position_mm']:.2f} mm, "
                  f"{c['rotation_deg']:.2f} deg"
                  + (f"; re-map: {c['suggestion']}" if c["remap_suggested"] else ""))
        print(f"  wrote {out / 'humerus.json'}")
    return 0 if res.accepted else 1


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``calibrate frames`` and ``calibrate humerus`` to the top-level parser."""
    p = sub.add_parser("calibrate", help="lab calibration: robot-tracker frames, humerus")
    csub = p.add_subparsers(dest="calibrate_command", metavar="WHAT",
                            parser_class=type(p))
    csub.required = True
    f = csub.add_parser("frames", help="identify T_R_OT and T_EE_HS from a capture (or --sim)")
    src = f.add_mutually_exclusive_group(required=True)
    src.add_argument("--captures", metavar="FILE", help="a recorded calibration capture")
    src.add_argument("--sim", action="store_true",
                     help="plan, capture in the constructed simulated lab, identify")
    f.add_argument("--out", required=True, metavar="DIR", help="output folder")
    f.add_argument("--json", action="store_true", help="print one JSON line")
    f.add_argument("--joint-offsets", metavar="J,J,...", default=None,
                   help="also identify these joints' zero offsets (2..5) where the data can")
    f.add_argument("--noise-mm", type=float, default=0.1,
                   help="--sim: the simulated tracker's marker noise, mm 3D RMS (default: 0.1)")
    f.add_argument("--seed", type=int, default=0, help="--sim: random seed (default: 0)")
    f.add_argument("--stations", type=int, default=16, help="--sim: plan stations (default: 16)")
    f.add_argument("--dwell-s", type=float, default=1.0,
                   help="--sim: rest at each station, s (default: 1.0; the tracker captures at "
                        "100 Hz)")
    f.set_defaults(func=_frames)
    h = csub.add_parser("humerus", help="digitized humerus → GH centre, humerus and tool frame")
    src = h.add_mutually_exclusive_group(required=True)
    src.add_argument("--points", metavar="FILE", help="digitized points (CSV)")
    src.add_argument("--live", action="store_true", help="guided live digitizing")
    h.add_argument("--sim", action="store_true",
                   help="with --live: on the simulated lab (the simulated operator pivots the "
                        "probe, then digitizes a true humerus on the flange; default: off)")
    h.add_argument("--out", required=True, metavar="DIR", help="output folder")
    h.add_argument("--frames", metavar="FRAMES.json",
                   help="the frames calibration (T_EE_HS and its covariance)")
    h.add_argument("--mapping", metavar="MAPPING.json",
                   help="check against the tool frame this mapping used")
    h.add_argument("--remap", action="store_true",
                   help="with --mapping: re-map warm-started and report what changed")
    h.add_argument("--trial", metavar="TRIAL", help="with --remap: the trial (default: the "
                                                    "mapping's)")
    h.add_argument("--side", choices=("right", "left"), default="right",
                   help="which humerus (default: right)")
    h.add_argument("--seed", type=int, default=0, help="--sim: random seed (default: 0)")
    h.add_argument("--pivot-seconds", type=float, default=10.0,
                   help="--sim: the probe's pivot calibration before digitizing, s of "
                        "swivelling (default: 10.0)")
    h.add_argument("--json", action="store_true", help="print one JSON line")
    h.set_defaults(func=_humerus)
