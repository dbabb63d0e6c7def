"""Refinement from runs on plants the refiner is not told: the four real trials x several plants.

Run: ``.venv/bin/python benchmarks/bench_refine.py [SEEDS]`` (default seeds 1,2,3). For each real
trial (as in ``bench_mapping.py``, then Gaussian-smoothed as the study prepared it) the best of
the 36 virtual tool frames is programmed with the defaults, executed on a plant
(``instruments.fanuc.plant.random_plant(seed)``: controller-model constants drawn from their
plausible range) and refined at most 3 times (``humrep_lab.program.refine``). One JSON line
per trial x plant: per iteration the nMAE (%, magnitude of the difference) of every variable,
the duration error (%), the loads' error at peak (%), and whether every goal was met (pose 5 %,
velocity 10 %, acceleration 15 %, duration 1 %, loads at peak 10 %) and in which iteration.
Predictions on simulated plants, not measurements.

Each cell is refined in the same run with the defaults (``refine/...``: before every refined
run, ``--virtual=V`` (default ``RefineSettings.virtual_iterations``, 6) refinements on the
controller model identified from the runs so far, ``program/identify.py``; each of them and
each refinement from a run the norm-optimal update through the planner's controller model with
the filter length fitted to the runs, ``RefineSettings.operator_filter="identified"``, model
inversion while the tempo is off), without the virtual iterations (``refine_no_virtual/...``:
one learning step per run, the previous default) and with the earlier pointwise update
(``refine_pointwise/...``: 0.7 x each waypoint's own error, pass-time errors while the tempo
is off, no virtual iterations); ``--variants=refine,...`` picks some; not run by default:
``refine_planner_filter`` (no virtual iterations, the planner's assumed filter length in the
operator: the default before the fitted one), ``refine_virtual_d`` (the defaults, each
virtual run plus the model's residual on the best run as a disturbance) and
``refine_virtual_joints`` (the defaults without the loads' rows in the virtual iterations'
update, ``virtual_load_weight=0``: the default before them). ``--lag-ms=L`` passes the plant's
joints through a first-order servo lag of L ms (a structure the planner's model does not
have). Every line also says how far the desired joint accelerations exceed the plant's joint
acceleration limit (v_max / the plant's filter length; ground truth, for the benchmark's
explanation only): ``desired_peak_acceleration_over_limit`` per joint over the whole trial and
``at_load_peaks`` (the largest within ±50 ms of each desired load peak), and next to it
``capability_estimate``: what the refiner estimated from the runs alone
(``program/capability.py``: per joint desired peak / estimated capability, which joints it
found acceleration-limited, the slow-down it recommends, and the estimate over the truth). For
a ``refine`` cell with a recommendation, a ``refine_slowed/...`` line: the trial slowed by
that F, refined at most 3 times (does it then meet every goal?).

``--raw`` keeps the trials as they are (Gaussian smoothing only); by default they are first
low-passed as the study's desired data were at capture (AADL: 4th-order Butterworth, 6 Hz, §2.1)
— verification low-passes the *achieved* at 8 Hz and not the desired, so desired content above
8 Hz is an error no replay can avoid. Each trial also gets one ``floor/...`` line: the
verification of a perfect replay (the mapped joints themselves, dense, on time), the lowest
nMAE any robot could score on that desired.

The last lines, ``summary/VARIANT``: cells meeting every goal, of all and of those whose desired
stays within the plant's joint acceleration limits (``within_acceleration_limits``; beyond
them no program can be on time, and ``beyond_limits_flagged`` counts those the refiner flagged
with a slow-down recommendation). Outcomes of single cells move with small changes (a loads'
error at peak near its 10 % goal); judge on many plants: e.g. seeds 1-24 and 25-48
(``$(seq -s, 1 24)``), about 2 min each.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(__file__))

import bench_mapping
import numpy as np
from _common import emit

from humrep_lab.mapping.sweep import map_toolframes
from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes
from humrep_lab.motion.activities import parse_activity
from humrep_lab.motion.prepare import LOWPASS_ORDER
from humrep_lab.motion.settings import STUDY_LOWPASS_HZ
from humrep_lab.motion.smoothing import smooth_butterworth, smooth_gaussian
from humrep_lab.program.motion_program import ProgramSettings, build_program, to_tp
from humrep_lab.program.refine import Desired, RefineSettings, best_iteration, goals_met, refine
from humrep_lab.robot.conventions import urdf_to_fanuc
from humrep_lab.robot.model import m20ia
from humrep_lab.verify.verification import AchievedJoints, verify
from humrep_lab.verify.verify_kinetics import verification_loads
from instruments.fanuc.controller_model import simulate
from instruments.fanuc.plant import random_plant

ACTIVITY = {"cmu_14_14_jumpingjacks": "JJ", "cmu_09_06_run": "JO", "hdm05_jog_c3d": "JO",
            "pyomeca_boxlift": "JL"}


def _path(p: Path) -> Path:
    """The shared real data, also when run from a worktree beside ``shared/``."""
    if p.exists():
        return p
    return Path("/work/shared/realdata") / p.relative_to(bench_mapping.REALDATA)


def plant_execute(plant, lag_s: float = 0.0):
    """``execute`` for ``refine``: the program run on the plant's controller model; with
    ``lag_s`` > 0 the joints then pass a first-order servo lag of that time constant (the
    run extended by 6 time constants at rest so that the lagged motion settles) — a structure
    the planner's model does not have (benchmark only)."""
    from scipy.signal import lfilter

    def execute(p):
        run = simulate(to_tp(p)[0], settings=plant)
        if lag_s <= 0:
            return run.times, run.q
        dt = plant.itp_s
        n = int(np.ceil(6 * lag_s / dt))
        t = np.concatenate([run.times, run.times[-1] + dt * np.arange(1, n + 1)])
        q = np.concatenate([run.q, np.repeat(run.q[-1:], n, axis=0)])
        a = 1.0 - np.exp(-dt / lag_s)
        y, _ = lfilter([a], [1.0, a - 1.0], q - q[0], axis=0, zi=np.zeros((1, 6)))
        return t, y + q[0]

    return execute


def _option(flag: str, default: str) -> str:
    """The value of ``--flag=VALUE`` on the command line, else ``default``."""
    return next((a.split("=", 1)[1] for a in sys.argv[1:] if a.startswith(flag + "=")),
                default)


def prepare(name: str, raw: bool = False):
    """(trial, chosen mapping) of one of ``bench_mapping.TRIALS``: low-passed at 6 Hz as the
    study's desired data were at capture (unless ``raw``), Gaussian-smoothed 15/10/7 as the
    study prepared it, mapped with the best of the 36 virtual tool frames."""
    path, seconds, overground = bench_mapping.TRIALS[name]
    traj = bench_mapping.load(_path(path), seconds, overground)
    traj = traj.replace(activity=parse_activity(ACTIVITY[name]).value)
    if not raw:
        traj = smooth_butterworth(traj, STUDY_LOWPASS_HZ, LOWPASS_ORDER)
    traj = smooth_gaussian(traj)
    vt = virtual_toolframes(Fixture(humerus_length=traj.humerus_length_or_default))
    return traj, map_toolframes(traj.times, traj.T_lab_humerus, vt.T_EE_H, vt.labels).chosen


def _slowed(name, traj, r, length, F, execute, seed, raw) -> None:
    """The trial slowed by the recommended F (time x F, as ``motion convert --slow-down``
    does; the mapping is the same poses on the slower clock), refined at most 3 times."""
    F = float(np.ceil(F * 100 - 1e-9) / 100)    # as the recommendation prints it
    t0 = float(traj.times[0])
    slow = traj.replace(times=t0 + F * (traj.times - t0),
                        events={k: tuple(t0 + F * (np.asarray(v) - t0))
                                for k, v in traj.events.items()})
    times = t0 + F * (r.times - t0)
    desired = Desired(times=times, q=r.q, T_EE_H=r.T_EE_H, humerus_length=length)
    t1 = time.perf_counter()
    mp = build_program(times, r.q, r.T_EE_H, length, "BENCH")
    its = refine(slow, r.T_R_MC, desired, mp, execute, RefineSettings(iterations=3))
    met = [it.index for it in its if goals_met(it.metrics)]
    best = best_iteration(its).metrics
    emit(f"refine_slowed/{name}/plant{seed}", len(traj), time.perf_counter() - t1,
         prefilter_hz=None if raw else 6.0, slow_down=F,
         goals_met_at_iteration=met[0] if met else None,
         capability_after=its[-1].metrics["capability"]["slow_down"],
         best={"duration_error_percent": best["duration_error_percent"],
               "nmae_percent": best["nmae_percent"],
               "loads_error_at_peak_percent": {k: v["error_at_peak_percent"]
                                               for k, v in best["loads"].items()}})


def initial_program(times, q, T_EE_H, length: float, waypoints: str):
    """The program refinement starts from, as ``humrep program --waypoints W`` makes it:
    ``auto`` the candidate whose predicted replay scores best (``program/choose.py``),
    ``nonuniform`` the reference's subsampling with the line time, ``uniform``."""
    if waypoints == "auto":
        from humrep_lab.program.choose import choose_waypoints

        return choose_waypoints(times, q, T_EE_H, length, "BENCH")[0]
    return build_program(times, q, T_EE_H, length, "BENCH",
                         ProgramSettings(uniform=waypoints == "uniform"))


def main() -> None:
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    raw = "--raw" in sys.argv[1:]
    seeds = [int(s) for s in (args[0] if args else "1,2,3").split(",")]
    wanted = _option("--variants", "refine,refine_no_virtual,refine_pointwise").split(",")
    lag_s = float(_option("--lag-ms", "0")) / 1e3   # servo lag on the plant (benchmark only)
    virtual = int(_option("--virtual", str(RefineSettings().virtual_iterations)))
    waypoints = _option("--waypoints", "nonuniform")
    if waypoints not in ("auto", "nonuniform", "uniform"):
        raise SystemExit(f"--waypoints: expected auto, nonuniform or uniform, got {waypoints!r}")
    tally: dict[str, list[dict]] = {}
    for name in bench_mapping.TRIALS:
        traj, r = prepare(name, raw)
        length = traj.humerus_length_or_default
        desired = Desired(times=r.times, q=r.q, T_EE_H=r.T_EE_H, humerus_length=length)
        perfect = verify(traj, AchievedJoints(r.times, r.q, r.T_R_MC, r.T_EE_H))
        errs = verification_loads(perfect, length)[3]
        emit(f"floor/{name}", len(traj), 0.0, prefilter_hz=None if raw else 6.0,
             perfect_replay_nmae_percent={v: round(x["magnitude_of_difference"], 3)
                                          for v, x in perfect.nmae_percent.items()},
             perfect_replay_loads_error_at_peak_percent={
                 k: round(errs[k]["error_at_peak_pct"], 3)
                 for k in ("axial_force", "bending_moment", "torsional_moment")})
        qdd = urdf_to_fanuc(np.gradient(np.gradient(r.q, r.times, axis=0), r.times, axis=0))
        peaks = [errs[k]["peak_time"] for k in ("axial_force", "bending_moment",
                                                 "torsional_moment")]
        near = np.zeros(len(r.times), dtype=bool)
        for tp in peaks:
            near |= np.abs(r.times - tp) <= 0.05
        variants = {"refine": RefineSettings(iterations=3, virtual_iterations=virtual),
                    "refine_no_virtual": RefineSettings(iterations=3, virtual_iterations=0),
                    "refine_planner_filter": RefineSettings(iterations=3, virtual_iterations=0,
                                                            operator_filter="planner"),
                    "refine_pointwise": RefineSettings(iterations=3, path_update="pointwise",
                                                       untimed_path="pass",
                                                       operator_filter="planner",
                                                       virtual_iterations=0),
                    "refine_virtual_d": RefineSettings(iterations=3, virtual_iterations=virtual,
                                                       virtual_disturbance=True),
                    "refine_virtual_joints": RefineSettings(iterations=3,
                                                            virtual_iterations=virtual,
                                                            virtual_load_weight=0.0)}
        variants = {k: v for k, v in variants.items() if k in wanted}
        start = initial_program(r.times, r.q, r.T_EE_H, length, waypoints)   # plant-free
        for seed, (label, settings) in ((s, v) for s in seeds for v in variants.items()):
            plant = random_plant(seed).controller_settings()
            limit = m20ia().limits.velocity / plant.accel_time_s   # the plant's (ground truth)
            execute = plant_execute(plant, lag_s)

            t0 = time.perf_counter()
            its = refine(traj, r.T_R_MC, desired, start, execute, settings)
            seconds_ = time.perf_counter() - t0
            met = [it.index for it in its if goals_met(it.metrics)]
            best = best_iteration(its)
            cap = its[-1].metrics["capability"]     # estimated from the runs (capability.py)
            # the desired's largest joint acceleration over the plant's limit (ground truth)
            over = float(np.max(np.abs(qdd).max(axis=0) / limit))
            tally.setdefault(label, []).append(
                {"met": bool(met), "within_limits": over <= 1.0,
                 "flagged": cap["slow_down"] is not None})
            fitted = its[-1].metrics.get("operator_filter_ms")
            emit(f"{label}/{name}/plant{seed}", len(traj), seconds_,
                 prefilter_hz=None if raw else 6.0, servo_lag_ms=lag_s * 1e3,
                 waypoints=waypoints, plant=random_plant(seed).as_dict(),
                 desired_peak_acceleration_over_limit={
                     "all": [round(float(x), 3) for x in np.abs(qdd).max(axis=0) / limit],
                     "at_load_peaks": [round(float(x), 3)
                                       for x in np.abs(qdd[near]).max(axis=0) / limit]},
                 capability_estimate={
                     "ratio": [j["ratio"] for j in cap["joints"]],
                     "limited": [j["limited"] for j in cap["joints"]],
                     "slow_down": cap["slow_down"],
                     "limit_over_truth": [round(j["limit_rad_s2"] / float(lim), 3)
                                          for j, lim in zip(cap["joints"], limit,
                                                            strict=True)]},
                 within_acceleration_limits=over <= 1.0,
                 operator_filter_over_truth=None if fitted is None
                 else round(fitted / 1e3 / plant.accel_time_s, 3),
                 goals_met_at_iteration=met[0] if met else None,
                 kinematic_goals_met_at_iteration=next(
                     (it.index for it in its if it.metrics["kinematic_goals_met"]
                      and abs(it.metrics["duration_error_percent"]) <= 1.0), None),
                 best_iteration=best.index,
                 iterations=[{"points": it.metrics["points"],
                              "path_update": it.metrics.get("path_update"),
                              "virtual": it.metrics.get("virtual"),
                              "duration_error_percent": it.metrics["duration_error_percent"],
                              "nmae_percent": it.metrics["nmae_percent"],
                              "loads_error_at_peak_percent": {
                                  k: v["error_at_peak_percent"]
                                  for k, v in it.metrics["loads"].items()}}
                             for it in its])
            if label == "refine" and cap["slow_down"] is not None:
                _slowed(name, traj, r, length, cap["slow_down"], execute, seed, raw)
    for label, cells in tally.items():     # one summary line per variant
        within = [c for c in cells if c["within_limits"]]
        beyond = [c for c in cells if not c["within_limits"]]
        emit(f"summary/{label}", len(cells), 0.0, seeds=seeds,
             cells_meeting_every_goal=sum(c["met"] for c in cells), cells=len(cells),
             within_limits_meeting_every_goal=sum(c["met"] for c in within),
             within_limits=len(within),
             beyond_limits_flagged=sum(c["flagged"] for c in beyond),
             beyond_limits=len(beyond))


if __name__ == "__main__":
    main()
