"""Frame-calibration result files, and the whole calibration on live (or simulated) instruments.

``frames.json``: the identification (:meth:`FrameIdentification.to_dict`), both frames also as
FANUC XYZWPR, the inputs (capture path, sha256, rows, stations, source), the plan when one was
run, the settings, the version, the compute time, and — only against a simulator — the error
against its truth (``truth_error_mm``/``truth_error_deg``, computed here from the truth the
simulator hands over, never inside the estimator). ``hemisphere_toolframe.csv``: T_EE_HS as a
tool-frame row. :func:`calibrate_frames_live` is the seam for the session engine and the CLI:
plan → run on a ``RobotController`` while a ``Tracker`` captures → capture file → identify →
result files. :func:`digitize_humerus_live` is the same seam for the humerus: prompted probe
collection on a ``Tracker`` → ``points.csv`` → ``humerus.json`` and ``toolframe.csv``.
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
        report.update(truth_errors(res, truth.T_R_OT, truth.T_EE_HS))
    write_json(out / "frames.json", report)
    write_tool_frames(out / "hemisphere_toolframe.csv", res.T_EE_HS[None])
    return report


def truth_errors(res: FrameIdentification, T_R_OT, T_EE_HS) -> dict:
    """``truth_error_mm``/``truth_error_deg`` of both frames against a simulator's truth (for
    the ``--sim`` report, tests and benchmarks; never called by an estimator)."""
    ez, ex = frame_errors(res.T_R_OT, T_R_OT), frame_errors(res.T_EE_HS, T_EE_HS)
    return {"truth_error_mm": {"T_R_OT": ez[0] * 1e3, "T_EE_HS": ex[0] * 1e3},
            "truth_error_deg": {"T_R_OT": float(np.degrees(ez[1])),
                                "T_EE_HS": float(np.degrees(ex[1]))}}


def calibrate_frames_live(controller, tracker, out_dir: str | Path, *, confirm: bool,
                          tracker_settings, plan: CalibrationPlan | None = None,
                          frame_settings: FrameSettings | None = None, run_settings=None,
                          clearance=None) -> tuple[FrameIdentification, dict]:
    """Plan (unless given; clear of the cell: ``clearance``, default
    :func:`plan.cell_clearance` of the default cell), run it on ``controller`` while
    ``tracker`` captures, write ``capture.parquet``, identify, write the result files; returns
    (result, report)."""
    from humrep_lab.calibration.plan import cell_clearance, make_plan
    from humrep_lab.calibration.run import run_plan

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if plan is None:
        plan = make_plan(clearance=clearance or cell_clearance(), frame_settings=frame_settings)
    cap = run_plan(controller, tracker, plan, out, confirm=confirm,
                   tracker_settings=tracker_settings, settings=run_settings)
    cap_path = write_capture(cap, out / "capture.parquet",
                             settings={"plan": plan.to_dict()["settings"]})
    res, seconds = identify_capture(cap, frame_settings)
    report = write_frames_result(out, res, cap, cap_path, seconds=seconds, plan=plan)
    return res, report


# --- humerus -------------------------------------------------------------------------------------

def humerus_report(res, points_path: str | Path, counts: dict[str, int], *,
                   frames: str | None = None) -> dict:
    """The ``humerus.json`` report: version, inputs (points file, sha256, frames file, counts)
    and the calibration (:meth:`HumerusCalibration.to_dict`)."""
    return {"kind": "humerus calibration", "humrep_lab_version": __version__,
            "inputs": {"points": str(points_path), "sha256": sha256(points_path),
                       "frames": frames, "counts": counts},
            **res.to_dict()}


def write_humerus_result(out_dir: str | Path, res, report: dict) -> None:
    """Write ``humerus.json`` and, with a tool frame, ``toolframe.csv`` into ``out_dir``."""
    from humrep_lab.motion.formats.seed import write_tool_frames

    out = Path(out_dir)
    write_json(out / "humerus.json", report)
    if res.T_EE_H is not None:
        write_tool_frames(out / "toolframe.csv", res.T_EE_H[None])


def digitize_humerus_live(tracker, out_dir: str | Path, *, T_EE_HS, cov_T_EE_HS=None,
                          tip_offset_m, settings=None, collect_settings=None,
                          tracker_settings=None, on_status=None, on_prompt=None,
                          frames: str | None = None, probe: dict | None = None):
    """Guided live digitizing → ``points.csv``, ``humerus.json``, ``toolframe.csv``; returns
    (:class:`~humrep_lab.calibration.humerus.HumerusCalibration`, report).

    The seam for the session engine and ``humrep calibrate humerus --live``. For each landmark
    in turn (head: ``settings.head_target`` points stroked; medial, lateral epicondyle:
    ``settings.epicondyle_target`` touches each) ``on_prompt(landmark)`` asks the operator
    (the TUI shows it; the simulated operator moves), frames already buffered are dropped, and
    :func:`humerus.collect_points` collects tips in HS from the probe and hemisphere bodies
    (``collect_settings`` names them), calling ``on_status(list of LandmarkStatus)`` after each
    point; ``on_prompt("done")`` ends. ``tracker`` must be started unless ``tracker_settings``
    is given (then it is configured, started and stopped here). ``T_EE_HS`` (4, 4) and
    ``cov_T_EE_HS`` (6, 6) come from the frames calibration (``frames``: its file, recorded);
    ``tip_offset_m`` (3,) m from the probe's pivot calibration (``probe``: what of it to record,
    :func:`humrep_lab.calibration.probe.probe_summary`).
    Raises :class:`CalibrationError` when a landmark has too few points; a result outside the
    anatomical ranges comes back with ``accepted=False``.
    """
    from humrep_lab.calibration.humerus import (
        DigitizingSession,
        HumerusSettings,
        calibrate_humerus,
        collect_points,
        write_points,
    )

    s = settings or HumerusSettings()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    session = DigitizingSession(s)
    plan = (("head", s.head_target), ("medial", s.epicondyle_target),
            ("lateral", s.epicondyle_target))
    if tracker_settings is not None:
        tracker.configure(tracker_settings)
        tracker.start()
    try:
        for landmark, count in plan:
            if on_prompt is not None:
                on_prompt(landmark)
            tracker.get_frames(0.0)            # what arrived before the prompt is not this
            collect_points(tracker, session, landmark, count, tip_offset_m=tip_offset_m,
                           settings=collect_settings, on_status=on_status)
    finally:
        if on_prompt is not None:
            on_prompt("done")
        if tracker_settings is not None:
            tracker.stop()
    pts = {k: session.points(k) for k, _ in plan}
    labels = [k for k, p in pts.items() for _ in range(len(p))]
    pts_path = write_points(out / "points.csv", labels, np.concatenate(list(pts.values())))
    res = calibrate_humerus(pts["head"], pts["medial"], pts["lateral"], T_EE_HS=T_EE_HS,
                            cov_T_EE_HS=cov_T_EE_HS, settings=s)
    report = humerus_report(res, pts_path, {k: len(v) for k, v in pts.items()}, frames=frames)
    report["inputs"]["live"] = True
    report["inputs"]["tip_offset_m"] = np.asarray(tip_offset_m, dtype=float)
    if probe is not None:
        report["inputs"]["probe"] = probe
    write_humerus_result(out, res, report)
    return res, report
