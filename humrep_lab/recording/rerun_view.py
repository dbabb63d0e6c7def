"""Log a synchronized capture to rerun (an .rrd file): the robot driven by the joint stream,
the hemisphere and the humerus (achieved vs desired), the markers and the time series.

Scene (entity paths, robot base frame ``R``, m, z-up): ``world/robot/joint_<i>`` — the URDF's
joint frames from :func:`humrep_lab.robot.kinematics.joint_frames` (a transform per joint
sample; each link drawn as a static segment to the next joint, constant in its own frame);
``world/tracker`` — the tracker frame ``T_R_OT`` (static), with ``markers`` (Points3D per frame)
and ``hemisphere`` (its pose per frame) under it; ``world/humerus/achieved`` and
``world/humerus/desired`` — the humerus as verified (the desired placed by the mapping and
shifted by the verification's time offset). Time series: ``joints`` (q1..q6, rad).
Timeline ``capture_time``: seconds on the synchronized clock. Everything is sent column-wise
(``send_columns``), no loop per frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from humrep_lab.recording.reader import Capture
from humrep_lab.recording.schemas import quat_from_matrix
from humrep_lab.recording.sync import SyncResult

TIMELINE = "capture_time"


def _quats(R: np.ndarray) -> np.ndarray:
    return np.array([quat_from_matrix(r) for r in R]).reshape(-1, 4)


def _send_poses(rec, rr, path: str, t: np.ndarray, T: np.ndarray) -> None:
    ok = np.isfinite(T).all(axis=(1, 2))
    if not ok.any():
        return
    rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t[ok])],
                     columns=rr.Transform3D.columns(translation=T[ok, :3, 3],
                                                    quaternion=_quats(T[ok, :3, :3])))


def log_capture(capture: Capture, sync: SyncResult, result, rrd: str | Path, *,
                recording_id: str = "capture") -> Path:
    """Write the scene of ``capture`` (synchronized by ``sync``, verified as ``result``) to
    ``rrd``; returns its path."""
    import rerun as rr

    from humrep_lab.fileio import atomic_path
    from humrep_lab.recording.replay import calibration_of
    from humrep_lab.robot import m20ia
    from humrep_lab.robot.kinematics import joint_frames

    rrd = Path(rrd)
    model = m20ia()
    Rj, pj = joint_frames(model, sync.q)                      # (N, 7, 3, 3), (N, 7, 3)
    R0, p0 = joint_frames(model, np.zeros((1, 6)))
    mapping = capture.attachment_json("mapping.json")
    T_R_MC = np.array(mapping["placement"]["T_R_MC"], dtype=float)
    calib = calibration_of(capture) or {}
    T_R_OT = np.array(calib["T_R_OT"], dtype=float) if "T_R_OT" in calib else None
    with atomic_path(rrd) as tmp, rr.RecordingStream("humrep_replay",
                                                     recording_id=recording_id) as rec:
        rec.save(tmp)
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        tj = sync.t_joints_s
        for i in range(7):
            path = f"world/robot/joint_{i + 1}" if i < 6 else "world/robot/tool0"
            T = np.zeros((len(tj), 4, 4))
            T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = Rj[:, i], pj[:, i], 1.0
            _send_poses(rec, rr, path, tj, T)
            rec.log(path, rr.TransformAxes3D(0.1), static=True)
            if i < 6:                     # the link to the next joint, fixed in this frame
                seg = R0[0, i].T @ (p0[0, i + 1] - p0[0, i])
                rec.log(f"{path}/link", rr.LineStrips3D([[[0, 0, 0], seg.tolist()]],
                                                        radii=0.02), static=True)
        rec.send_columns("joints", indexes=[rr.TimeColumn(TIMELINE, duration=tj)],
                         columns=rr.Scalars.columns(scalars=sync.q))
        rec.log("joints", rr.SeriesLines(names=[f"q{i}" for i in range(1, 7)]), static=True)
        tt = sync.t_tracker_s
        if T_R_OT is not None:
            rec.log("world/tracker", rr.Transform3D(translation=T_R_OT[:3, 3],
                                                    quaternion=quat_from_matrix(T_R_OT[:3, :3])),
                    static=True)
            m = sync.markers_m
            if m.size:
                rec.send_columns("world/tracker/markers",
                                 indexes=[rr.TimeColumn(TIMELINE, duration=tt)],
                                 columns=rr.Points3D.columns(positions=m.reshape(-1, 3))
                                 .partition([m.shape[1]] * len(tt)))
            for name, T in sync.T_OT_body.items():
                _send_poses(rec, rr, f"world/tracker/{name}", tt, T)
                rec.log(f"world/tracker/{name}", rr.TransformAxes3D(0.05), static=True)
        if result is not None:
            al = result.alignment
            ta = np.asarray(result.achieved_times)
            _send_poses(rec, rr, "world/humerus/achieved", ta,
                        T_R_MC @ result.T_lab_humerus_achieved)
            _send_poses(rec, rr, "world/humerus/desired", al.offset_s + al.rate * result.times,
                        T_R_MC @ result.T_lab_humerus_desired)
            for who in ("achieved", "desired"):
                rec.log(f"world/humerus/{who}", rr.TransformAxes3D(0.08), static=True)
                rec.log(f"world/humerus/{who}/shaft",
                        rr.LineStrips3D([[[0, 0, 0], [0, 0, -0.3]]], radii=0.01), static=True)
        rec.flush()
    return rrd
