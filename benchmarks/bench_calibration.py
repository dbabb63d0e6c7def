"""Frame calibration benchmark: ours against OpenCV's calibrateRobotWorldHandEye (Shah, Li).

Run: ``.venv/bin/python benchmarks/bench_calibration.py [--repeats R]`` (single thread).
Every case builds constructed captures (``humrep_lab.calibration.simcapture``: the default plan's
stations or a plan with N stations, the simulated tracker's 7-LED hemisphere and optics,
marker noise given as 3D RMS, markers facing away lost, 20 tracker frames per station), then
identifies T_R_OT and T_EE_HS with

- ours: ``identify_frames`` on the raw markers (closed form + robust least squares);
- OpenCV SHAH and LI on the same captures' per-frame hemisphere poses (the tracker's 6D output).

Errors against the constructed truth (computed here, outside every estimator): translation mm
and rotation deg of each frame, mean and max over the repeats. One JSON line per case and
method; ``goal_met`` (0.1 mm noise: within 0.2 mm and 0.1 deg on every run) on ours. The last
case gives the robot joint zeros off by 0.04-0.06 deg (unknown to every method) and adds ours
with the J2..J5 offsets identified; ``accepted_fraction`` says how often ours accepted.
OpenCV is a benchmark-only dependency (never imported by the package or the tests).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(__file__))

import numpy as np
from _common import emit

from humrep_lab.calibration.frames import FrameSettings, frame_errors, identify_frames
from humrep_lab.calibration.plan import PlanSettings, make_plan
from humrep_lab.calibration.simcapture import default_truth, simulate_capture
from humrep_lab.geometry import inv, make_pose
from humrep_lab.robot import fk, m20ia

FRAMES = 20


def opencv(method: str, T_R_EE: np.ndarray, T_OT_HS: np.ndarray) -> tuple[np.ndarray, ...]:
    """T_R_OT, T_EE_HS from cv2.calibrateRobotWorldHandEye ("world" = tracker, "cam" = body)."""
    import cv2

    ok = np.isfinite(T_OT_HS).all(axis=(1, 2))
    cTw = inv(T_OT_HS[ok])                  # world2cam: tracker -> body
    gTb = inv(T_R_EE[ok])                   # base2gripper: robot base -> flange
    flag = {"SHAH": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH, "LI": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI}
    R_b2w, t_b2w, R_g2c, t_g2c = cv2.calibrateRobotWorldHandEye(
        list(cTw[:, :3, :3]), [t.reshape(3, 1) for t in cTw[:, :3, 3]],
        list(gTb[:, :3, :3]), [t.reshape(3, 1) for t in gTb[:, :3, 3]], method=flag[method])
    wTb = make_pose(np.asarray(R_b2w), np.asarray(t_b2w).ravel())
    cTg = make_pose(np.asarray(R_g2c), np.asarray(t_g2c).ravel())
    return inv(wTb), inv(cTg)


def run_case(name: str, plan, noise: float, repeats: int, seed: int,
             joint_offsets_deg: tuple[float, ...] | None = None) -> None:
    truth = default_truth()
    if joint_offsets_deg is not None:
        truth = replace(truth, joint_offsets=np.radians(joint_offsets_deg))
    model = m20ia()
    rng = np.random.default_rng(seed)
    errs: dict[str, list] = {"ours": [], "ours_closed_form": [], "SHAH": [], "LI": []}
    if joint_offsets_deg is not None:
        errs["ours_joint_offsets"] = []
    secs: dict[str, list] = {k: [] for k in errs}
    accepted: dict[str, list] = {"ours": [], "ours_joint_offsets": []}
    for _ in range(repeats):
        cap = simulate_capture(plan.q, truth, rng, frames_per_station=FRAMES, noise_m=noise)
        A = fk(model, cap.q)
        t0 = time.perf_counter()
        r = identify_frames(A, markers_OT=cap.markers_OT, markers_HS=cap.markers_HS)
        secs["ours"].append(time.perf_counter() - t0)
        est = {"ours": (r.T_R_OT, r.T_EE_HS), "ours_closed_form": (r.closed_form.Z,
                                                                    r.closed_form.X)}
        accepted["ours"].append(r.accepted)
        secs["ours_closed_form"].append(float("nan"))
        if joint_offsets_deg is not None:
            t0 = time.perf_counter()
            ro = identify_frames(A, markers_OT=cap.markers_OT, markers_HS=cap.markers_HS,
                                 q=cap.q, settings=FrameSettings(joint_offsets=(2, 3, 4, 5)))
            secs["ours_joint_offsets"].append(time.perf_counter() - t0)
            est["ours_joint_offsets"] = (ro.T_R_OT, ro.T_EE_HS)
            accepted["ours_joint_offsets"].append(ro.accepted)
        for m in ("SHAH", "LI"):
            t0 = time.perf_counter()
            est[m] = opencv(m, A, cap.T_OT_HS)
            secs[m].append(time.perf_counter() - t0)
        for k, (Z, X) in est.items():
            ez, ex = frame_errors(Z, truth.T_R_OT), frame_errors(X, truth.T_EE_HS)
            errs[k].append([ez[0] * 1e3, np.degrees(ez[1]), ex[0] * 1e3, np.degrees(ex[1])])
    for k, e in errs.items():
        e = np.asarray(e)
        extra = {}
        if accepted.get(k):
            extra["accepted_fraction"] = float(np.mean(accepted[k]))
        if k == "ours" and abs(noise - 1e-4) < 1e-12 and joint_offsets_deg is None:
            extra["goal_met"] = bool(np.all(e[:, [0, 2]] <= 0.2) and np.all(e[:, [1, 3]] <= 0.1))
        emit(f"{name}_{k}", len(plan.q), float(np.nanmedian(secs[k])) if k != "ours_closed_form"
             else float("nan"), method=k, noise_mm=noise * 1e3, stations=len(plan.q),
             frames_per_station=FRAMES, repeats=repeats,
             T_R_OT_mm_mean=e[:, 0].mean(), T_R_OT_mm_max=e[:, 0].max(),
             T_R_OT_deg_mean=e[:, 1].mean(), T_R_OT_deg_max=e[:, 1].max(),
             T_EE_HS_mm_mean=e[:, 2].mean(), T_EE_HS_mm_max=e[:, 2].max(),
             T_EE_HS_deg_mean=e[:, 3].mean(), T_EE_HS_deg_max=e[:, 3].max(), **extra)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=10)
    args = ap.parse_args()
    base = make_plan()
    emit("plan_default", len(base.q), 0.0, motion_s=base.duration_s, condition=base.condition,
         **{k: v for k, v in base.to_dict()["predicted_sigma_mm_deg"].items()})
    for noise in (0.05e-3, 0.1e-3, 0.2e-3, 0.5e-3):
        run_case(f"noise_{noise * 1e3:g}mm", base, noise, args.repeats, seed=1)
    for n in (8, 12, 24):
        plan = make_plan(PlanSettings(n_stations=n))
        run_case(f"stations_{n}", plan, 1e-4, args.repeats, seed=2)
    run_case("joint_offsets_0.05deg", base, 1e-4, args.repeats, seed=3,
             joint_offsets_deg=(0.0, 0.05, -0.04, 0.06, 0.05, 0.0))


if __name__ == "__main__":
    main()
