"""Frame-calibration result files, and the whole calibration on live (or simulated) instruments.

``frames.json``: the identification (:meth:`FrameIdentification.to_dict`), both frames also as
FANUC XYZWPR, the inputs (capture path, sha256, rows, stations, source), the plan when one was
run, the settings, the version, the compute time, and — only against a simulator — the error
against its truth (``truth_error_mm``/``truth_error_deg``, computed here from the truth the
simulator hands over, never inside the estimator). ``hemisphere_toolframe.csv``: T_EE_HS as a
tool-frame row. :func:`calibrate_frames_live` is the seam for the session engine and the CLI:
plan → run on a ``RobotController`` while a ``Tracker`` captures → capture file → identify →
result files.
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import numpy as np

from humrep_lab import __version__
from humrep_lab.calibration.capture import FrameCapture, write_capture
from humrep_lab.calibration.frames import (
    FrameIdentification,
    FrameSettings,
    frame_errors,
    identify_frames,
)
from humrep_lab.calibration.plan import CalibrationPlan
from humrep_lab.fileio import write_json


def sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def identify_capture(cap: FrameCapture, settings: FrameSettings | None = None
                     ) -> tuple[FrameIdentification, float]:
    """Identify the frames from a capture (FK of its joints); returns the result and seconds."""
    from humrep_lab.robot import fk, m20ia

    t0 = time.perf_counter()
    res = identify_frames(fk(m20ia(), cap.q), T_OT_HS=cap.T_OT_HS, markers_OT=cap.markers_OT,
                          markers_HS=cap.markers_HS, settings=settings, q=cap.q)
    return res, time.perf_counter() - t0


def write_frames_result(out_dir: str | Path, res: FrameIdentification, cap: FrameCapture,
                        cap_path: str | Path, *, seconds: float,
                        plan: CalibrationPlan | None = None, truth=None) -> dict:
    """Write ``frames.json`` and ``hemisphere_toolframe.csv`` into ``out_dir``; return the
    report. ``truth`` (a simulator's ``SimTruth``) adds the errors against it."""
    from humrep_lab.motion.formats.seed import write_tool_frames
    from humrep_lab.robot.conventions import to_xyzwpr

    out = Path(out_dir)
    report = {
        "kind": "frames calibration", "humrep_lab_version": __version__,
        "inputs": {"captures": str(cap_path), "sha256": sha256(cap_path), "rows": len(cap),
                   "stations": cap.n_stations, "source": cap.source},
        **res.to_dict(),
        "T_R_OT_xyzwpr_mm_deg": to_xyzwpr(res.T_R_OT),
        "T_EE_HS_xyzwpr_mm_deg": to_xyzwpr(res.T_EE_HS), "seconds": seconds,
    }
    if plan is not None:
        report["plan"] = plan.to_dict()
    if truth is not None:
        ez, ex = frame_errors(res.T_R_OT, truth.T_R_OT), frame_errors(res.T_EE_HS, truth.T_EE_HS)
        report["truth_error_mm"] = {"T_R_OT": ez[0] * 1e3, "T_EE_HS": ex[0] * 1e3}
        report["truth_error_deg"] = {"T_R_OT": float(np.degrees(ez[1])),
                                     "T_EE_HS": float(np.degrees(ex[1]))}
    write_json(out / "frames.json", report)
    write_tool_frames(out / "hemisphere_toolframe.csv", res.T_EE_HS[None])
    return report


def calibrate_frames_live(controller, tracker, out_dir: str | Path, *, confirm: bool,
                          tracker_settings, plan: CalibrationPlan | None = None,
                          frame_settings: FrameSettings | None = None, run_settings=None,
                          clearance=None) -> tuple[FrameIdentification, dict]:
    """Plan (unless given), run it on ``controller`` while ``tracker`` captures, write
    ``capture.parquet``, identify, write the result files; returns (result, report)."""
    from humrep_lab.calibration.plan import make_plan
    from humrep_lab.calibration.run import run_plan

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plan = plan or make_plan(clearance=clearance, frame_settings=frame_settings)
    cap = run_plan(controller, tracker, plan, out, confirm=confirm,
                   tracker_settings=tracker_settings, settings=run_settings)
    cap_path = write_capture(cap, out / "capture.parquet",
                             settings={"plan": plan.to_dict()["settings"]})
    res, seconds = identify_capture(cap, frame_settings)
    report = write_frames_result(out, res, cap, cap_path, seconds=seconds, plan=plan)
    return res, report
