"""Re-derive a capture's results from the recording alone: synchronization, verification,
kinetics and the report.

Everything comes from the capture: the desired trial (attachment ``trial.*``), the mapping report
(``mapping.json``: placement ``T_R_MC``, tool frame ``T_EE_H``), the calibration
(``frames.json`` + ``humerus.json`` as ``humrep calibrate`` writes them, or ``calibration.json``:
``T_R_OT`` tracker in the robot base, ``T_HS_H`` humerus in the hemisphere), optional
verification settings (metadata ``verify_settings``), the tracker frames and the joint stream.
:func:`derive` is what the session runs on the live records (through
:func:`~humrep_lab.recording.reader.capture_from_items`) and what :func:`replay` runs on the
file, so both give the same bytes.

The achieved humerus is the tracked one when the calibration is attached
(``T_R_H = T_R_OT · T_OT_HS · T_HS_H``, brought into the lab by ``inv(T_R_MC)``), otherwise the
joint stream through the mapping's placement and tool frame; either way on the synchronized clock,
so verification fits no clock rate (``estimate_rate=False``): the clocks are known.
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from humrep_lab.fileio import write_json
from humrep_lab.recording.reader import Capture, read_capture
from humrep_lab.recording.schemas import RecordingError
from humrep_lab.recording.sync import SyncResult, SyncSettings, synchronize


def _trial(capture: Capture):
    from humrep_lab.motion.activities import Activity, activity_of, parse_activity
    from humrep_lab.motion.io import read_trajectory

    names = [n for n in capture.attachments if n.startswith("trial.") or n.startswith("trial_")]
    if not names:
        raise RecordingError(f"{capture.source}: no desired trial attached (an attachment named "
                             f"trial.<ext>; has {sorted(capture.attachments)})")
    name = sorted(names)[0]
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / name
        p.write_bytes(capture.attachments[name])
        traj = read_trajectory(p)
    if activity_of(traj) is Activity.GENERIC:
        named = parse_activity(name, strict=False)
        if named is not Activity.GENERIC:
            traj = traj.replace(activity=named.value)
    return name, traj


def _matrix(doc: dict, key: str, where: str) -> np.ndarray:
    try:
        T = np.array(doc[key], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise RecordingError(f"{where}: field {key}: missing or not a 4x4 matrix") from None
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise RecordingError(f"{where}: field {key}: expected a finite 4x4 matrix")
    return T


CALIBRATION_ATTACHMENTS = ("frames.json", "humerus.json", "calibration.json")


def calibration_of(capture: Capture) -> dict[str, Any] | None:
    """The calibration the capture carries: ``frames.json`` (``humrep calibrate frames``:
    ``T_R_OT``, ``T_EE_HS``) and ``humerus.json`` (``humrep calibrate humerus``: ``T_HS_H``)
    as written, and/or a ``calibration.json`` with those keys (later ones win); None if none."""
    docs = [capture.attachment_json(n) for n in CALIBRATION_ATTACHMENTS
            if n in capture.attachments]
    if not docs:
        return None
    merged: dict[str, Any] = {}
    for d in docs:
        merged.update(d)
    return merged


#: Below this fraction of tracker frames with the body determined, the tracked pose is not a
#: measurement of the replay: verification falls back to the controller's joint stream, and
#: says so in its source label (a capture that lost the body is flagged, never silently used).
MIN_TRACKED_FRACTION = 0.95


def achieved_of(capture: Capture, sync: SyncResult):
    """The achieved input of verification and a label naming its source in the capture."""
    from humrep_lab.geometry import inv
    from humrep_lab.motion.trajectory import Trajectory
    from humrep_lab.verify.verification import AchievedJoints

    mapping = capture.attachment_json("mapping.json")
    T_R_MC = _matrix(mapping.get("placement", {}), "T_R_MC", "mapping.json: placement")
    calib = calibration_of(capture)
    body = sync.settings.body
    lost = ""
    if calib is not None and "T_HS_H" in calib and body in sync.T_OT_body:
        T_R_OT = _matrix(calib, "T_R_OT", "calibration.json")
        T_HS_H = _matrix(calib, "T_HS_H", "calibration.json")
        T = sync.T_OT_body[body]
        ok = np.isfinite(T).all(axis=(1, 2))
        tracked = float(ok.mean()) if len(ok) else 0.0
        if tracked >= MIN_TRACKED_FRACTION:
            T_lab_H = inv(T_R_MC) @ T_R_OT @ T[ok] @ T_HS_H
            return (Trajectory(times=sync.t_tracker_s[ok], T_lab_humerus=T_lab_H,
                               source=f"/tracker/body/{body}"), f"/tracker/body/{body}")
        lost = (f" (the tracker determined {body} in {tracked:.0%} of its frames, below "
                f"{MIN_TRACKED_FRACTION:.0%}: verified from the controller's joint stream)")
    T_EE_H = _matrix(mapping, "T_EE_H", "mapping.json")
    return (AchievedJoints(times=sync.t_joints_s, q=sync.q, T_R_MC=T_R_MC, T_EE_H=T_EE_H,
                           source="/robot/joints"), "/robot/joints" + lost)


def verify_settings_of(capture: Capture):
    """Verification settings: the capture's ``verify_settings`` metadata over the defaults,
    with the clock rate never fitted, not even as clock drift (``estimate_rate=False``,
    ``max_clock_drift=0``): the synchronized clocks are known, only the trial's start offset
    is aligned and the tempo error is reported."""
    from humrep_lab.verify.verification import VerifySettings

    doc = dict(capture.metadata.get("verify_settings", {}))
    if doc.get("trim_frames") is not None:
        doc["trim_frames"] = tuple(doc["trim_frames"])
    try:
        return VerifySettings(**{**doc, "estimate_rate": False, "max_clock_drift": 0.0})
    except TypeError as exc:
        raise RecordingError(f"{capture.source}: metadata verify_settings: {exc}") from None


def derive(capture: Capture, out_dir: str | Path, *, name: str,
           sync_settings: SyncSettings | None = None, report: bool = True
           ) -> tuple[dict[str, Any], Any, SyncResult]:
    """Synchronize, verify, compute the kinetics and write the report into ``out_dir``
    (``sync.json``, ``verification/``, ``report/`` unless ``report`` is False,
    ``replay.json``); returns (the summary document, the verification result, the
    synchronization). ``name`` (the capture's file name) is how outputs cite their inputs."""
    from humrep_lab import __version__
    from humrep_lab.verify.report import trial_report
    from humrep_lab.verify.verification import verify, write_verification
    from humrep_lab.verify.verify_kinetics import write_kinetics

    out = Path(out_dir)
    sync = synchronize(capture, sync_settings)
    write_json(out / "sync.json", {**sync.as_dict(), "humrep_lab_version": __version__,
                                   "settings": dataclasses.asdict(sync.settings)})
    trial_name, desired = _trial(capture)
    achieved, source = achieved_of(capture, sync)
    result = verify(desired, achieved, settings=verify_settings_of(capture))
    result = dataclasses.replace(result, desired=f"{name}#{trial_name}",
                                 achieved=f"{name}#{source}")
    vdir = out / "verification"
    vdoc = write_verification(result, vdir)
    write_kinetics(result, desired.humerus_length, vdir)
    if report:
        trial_report(vdir, out / "report", name=Path(name).stem)
    doc = {"capture": name, "humrep_lab_version": __version__, "complete": capture.complete,
           "tracker_frames": len(capture.tracker), "joint_samples": len(capture.joints),
           "dropped": capture.dropped, "achieved_source": source,
           "sync": sync.as_dict(), "all_pass": result.all_passed,
           "nmae_percent": vdoc["nmae_percent"]}
    write_json(out / "replay.json", doc)
    return {**doc, "out": str(out)}, result, sync


def replay(path: str | Path, out_dir: str | Path, *, rrd: str | Path | None = None,
           report: bool = True) -> dict[str, Any]:
    """:func:`derive` on a capture file; with ``rrd``, also log the scene to that .rrd."""
    path = Path(path)
    capture = read_capture(path)
    name = path.name[:-len(".part")] if path.name.endswith(".part") else path.name
    doc, result, sync = derive(capture, out_dir, name=name, report=report)
    if rrd is not None:
        from humrep_lab.recording.rerun_view import log_capture

        doc["rrd"] = str(log_capture(capture, sync, result, rrd, recording_id=path.stem))
    return doc

