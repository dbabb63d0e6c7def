"""Refinement from runs: convergence on a plant whose constants the refiner is not told, a slow
replay that fails, and ``humrep program refine``."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from humrep_lab.cli import main
from humrep_lab.motion.io import write_trajectory
from humrep_lab.motion.trajectory import Trajectory
from humrep_lab.program.motion_program import build_program, to_tp
from humrep_lab.program.refine import Desired, goals_met, measure, refine, run_metrics
from humrep_lab.program.refine_defaults import VIRTUAL_ITERATIONS
from humrep_lab.robot import fk, m20ia
from instruments.fanuc.controller_model import ControllerSettings, simulate
from instruments.fanuc.plant import PlantConstants, save_plant
from tests.program.test_motion_program import T_EE_H, mapped

MODEL = m20ia()
L = 0.3
# a plant unlike the planner (24 ms lines, 96 ms filter, full CNT overlap): slower line
# processing, a shorter filter, 15 % of the filter length lost at every CNT point
PLANT = PlantConstants(min_segment_s=0.030, accel_time_s=0.080, lookahead=3,
                       cnt_overlap_scale=0.85, fine_settle_s=0.02, round_time_to_itp=True)


@pytest.fixture(scope="module")
def setup():
    t, q = mapped(500)
    trial = Trajectory(times=t, T_lab_humerus=fk(MODEL, q, T_EE_H), activity="JJ",
                       source="synthetic", humerus_length=L)
    desired = Desired(times=t, q=q, T_EE_H=T_EE_H, humerus_length=L)
    mp = build_program(t, q, T_EE_H, L, "REFINE_TEST")
    return trial, desired, mp


def _on(settings: ControllerSettings):
    def execute(p):
        run = simulate(to_tp(p)[0], settings=settings)
        return run.times, run.q
    return execute


def test_pass_times_on_the_planner_match_its_command_times(setup):
    _trial, desired, mp = setup
    run = simulate(to_tp(mp)[0])
    m = measure(desired, mp, run.times, run.q)
    # the model's own schedule: waypoint k is reached when its command ends, and the filtered
    # motion lags the command by half the filter length (CNT100 superposition)
    ends = (run.segment_start_times + run.segment_command_s)[1:]
    lag = run.settings.accel_time_s / 2
    k = np.flatnonzero(m.reliable)
    assert len(k) > 0.6 * len(m.reliable)
    assert np.median(np.abs(m.p[k] - (np.concatenate([[0.0], ends])[k] + lag))) < 0.004


def test_refinement_converges_on_a_plant_it_is_not_told(setup):
    trial, desired, mp = setup
    its = refine(trial, np.eye(4), desired, mp, _on(PLANT.controller_settings()))
    first, last = its[0].metrics, its[-1].metrics
    assert first["duration_error_percent"] > 5.0            # the plant falls behind at first
    assert not goals_met(first)
    assert len(its) <= 4                                    # initial + at most 3 refinements
    assert abs(last["duration_error_percent"]) <= 1.0
    assert last["nmae_percent"]["position"] < 5.0
    assert last["nmae_percent"]["linear_velocity"] < 10.0
    assert last["score"] < first["score"]


def test_an_eight_percent_slow_replay_fails(setup):
    trial, desired, mp = setup
    run = simulate(to_tp(mp)[0])
    m = measure(desired, mp, run.times * 1.08, run.q)
    metrics = run_metrics(trial, np.eye(4), desired, mp, run.times * 1.08, run.q, m)
    assert metrics["duration_error_percent"] == pytest.approx(
        (1.08 * (1 + measure(desired, mp, run.times, run.q).tempo - 1) - 1) * 100, abs=0.5)
    assert metrics["tempo_error_percent"] > 6.0
    assert not metrics["verification_passed"] and not goals_met(metrics)


def test_cli_refine_on_a_plant_and_from_a_run(setup, tmp_path, capsys):
    trial, desired, _mp = setup
    t, q = desired.times, desired.q
    write_trajectory(trial, tmp_path / "trial_JJ.parquet")
    pd.DataFrame({"t": t, **{f"q{k + 1}": q[:, k] for k in range(6)}}).to_parquet(
        tmp_path / "trial.joints.parquet", index=False)
    (tmp_path / "trial.mapping.json").write_text(json.dumps({
        "T_EE_H": T_EE_H.tolist(), "humerus_length_m": L, "feasible": True,
        "placement": {"T_R_MC": np.eye(4).tolist()}}))
    from humrep_lab.manifest import write_manifest  # the map run's unit, as humrep map writes

    write_manifest(tmp_path, "trial", "map", ["trial.joints.parquet", "trial.mapping.json"],
                   feasible=True, settings={})
    assert main(["program", str(tmp_path), "--out", str(tmp_path / "prog"),
                 "--name", "REFINE_TEST"]) == 0
    capsys.readouterr()
    save_plant(PLANT, tmp_path / "plant.toml")
    common = ["program", "refine", "--desired", str(tmp_path / "trial_JJ.parquet"),
              "--mapping", str(tmp_path / "trial.mapping.json"),
              "--program", str(tmp_path / "prog" / "REFINE_TEST.LS")]
    code = main([*common, "--plant", str(tmp_path / "plant.toml"), "--iterations", "1",
                 "--out", str(tmp_path / "ref"), "--json"])
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code in (0, 1) and 1 <= len(line["iterations"]) <= 3
    it0 = line["iterations"][0]
    assert set(it0["nmae_percent"]) == {"position", "orientation", "linear_velocity",
                                        "angular_velocity", "linear_acceleration",
                                        "angular_acceleration"}
    assert set(it0["loads"]) == {"axial_force", "bending_moment", "torsional_moment"}
    # the operator's filter length fitted to the runs so far (ms), on every iteration
    assert all(20.0 < it["operator_filter_ms"] < 300.0 for it in line["iterations"])
    for k in range(len(line["iterations"])):
        d = tmp_path / "ref" / f"iter_{k:02d}"
        assert (d / "REFINE_TEST.LS").is_file() and (d / "run.parquet").is_file()
        assert (d / "metrics.json").is_file()
    assert (tmp_path / "ref" / "refine.json").is_file()
    cap = line["capability"]            # program/capability.py: over every run
    assert cap["runs"] == len(line["iterations"]) and len(cap["joints"]) == 6
    assert json.loads((tmp_path / "ref" / "refine.json").read_text())["capability"] == cap
    # one step from a recorded run: its metrics, and the next program (not yet run)
    run0 = tmp_path / "ref" / "iter_00" / "run.parquet"
    main([*common, "--achieved", str(run0), "--out", str(tmp_path / "one"), "--json"])
    one = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert 20.0 < one["iterations"][0]["operator_filter_ms"] < 300.0
    assert one["iterations"][0]["duration_error_percent"] == pytest.approx(
        it0["duration_error_percent"], abs=1e-6)
    nxt = tmp_path / "one" / "iter_01" / "REFINE_TEST.LS"
    # the next program is the one refine() made from the same run: the same scoring and the
    # same choice (virtual iterations on the model identified from run 0, by default)
    assert len(line["iterations"]) > 1
    def body(path):        # the program without its /ATTR header (creation time stamps)
        return path.read_text().split("/MN", 1)[1]

    assert body(nxt) == body(tmp_path / "ref" / "iter_01" / "REFINE_TEST.LS")
    doc = json.loads((tmp_path / "one" / "refine.json").read_text())
    assert doc["next_program"]["virtual"]["iterations"] >= 1
    assert "identified" in doc["next_program"]["virtual"]
    assert doc["settings"]["virtual_iterations"] == VIRTUAL_ITERATIONS > 0
    # without virtual iterations: one learning step from the run, no identification
    main([*common, "--achieved", str(run0), "--out", str(tmp_path / "step"),
          "--virtual-iterations", "0", "--json"])
    capsys.readouterr()
    doc = json.loads((tmp_path / "step" / "refine.json").read_text())
    assert doc["next_program"]["virtual"] is None
    assert doc["next_program"]["path_update"] in ("planner_inverse", "norm_optimal",
                                                  "pointwise_pass", "pointwise_time")
    assert (tmp_path / "step" / "iter_01" / "REFINE_TEST.LS").is_file()
    assert main([*common, "--out", str(tmp_path / "x")]) == 2       # neither run nor plant


def test_refine_settings_reject_an_unknown_path_error():
    from humrep_lab.errors import HumrepError
    from humrep_lab.program.refine import RefineSettings

    with pytest.raises(HumrepError, match="path_error"):
        RefineSettings(path_error="cross")
    assert RefineSettings().path_error == "time"


def test_refinement_sees_the_plant_only_through_its_runs(setup):
    """Replay: a second refinement whose ``execute`` hands back the first one's recorded runs
    (no plant object exists in it) makes the same programs and metrics — the refinement learns
    from the runs alone."""
    trial, desired, mp = setup
    recorded: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    on_plant = _on(PLANT.controller_settings())

    def execute(p):
        t, q = on_plant(p)
        recorded.append((p.q.copy(), t, q))
        return t, q

    first = refine(trial, np.eye(4), desired, mp, execute)
    calls = iter(recorded)

    def replay(p):
        q_prog, t, q = next(calls)
        np.testing.assert_array_equal(p.q, q_prog)          # the same program as before
        return t, q

    second = refine(trial, np.eye(4), desired, mp, replay)
    assert [it.metrics for it in second] == [it.metrics for it in first]


def test_refine_settings_reject_unknown_updates():
    from humrep_lab.errors import HumrepError
    from humrep_lab.program.refine import RefineSettings

    with pytest.raises(HumrepError, match="path_update"):
        RefineSettings(path_update="dense")
    with pytest.raises(HumrepError, match="untimed_path"):
        RefineSettings(untimed_path="guess")
    with pytest.raises(HumrepError, match="ilc_gain"):
        RefineSettings(ilc_gain=0.0)


@pytest.mark.timeout(300)
def real_boxlift(realdata):
    """(trial, mapping result, Desired) of the pyomeca box lift: 3 s at 200 Hz, low-passed at
    6 Hz as the study's desired data, Gaussian smoothed, one tool frame (skips when absent)."""
    from humrep_lab.geometry import make_pose
    from humrep_lab.mapping.optimize import map_trajectory
    from humrep_lab.motion.io import read_trajectory
    from humrep_lab.motion.kinematics import resample
    from humrep_lab.motion.smoothing import smooth_butterworth, smooth_gaussian

    path = realdata / "pyomeca-boxlift" / "markers_analogs.c3d"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    traj = resample(read_trajectory(path, side="right"), 200.0)
    keep = traj.times - traj.times[0] <= 3.0 + 1e-9
    traj = traj.replace(times=traj.times[keep], T_lab_humerus=traj.T_lab_humerus[keep],
                        T_lab_thorax=None if traj.T_lab_thorax is None
                        else traj.T_lab_thorax[keep], events={}, activity="JL")
    traj = smooth_gaussian(smooth_butterworth(traj, 6.0, 4))
    length = traj.humerus_length_or_default
    r = map_trajectory(traj.times, traj.T_lab_humerus, make_pose(np.eye(3), [0, 0, 0.25]))
    return traj, r, Desired(times=r.times, q=r.q, T_EE_H=r.T_EE_H, humerus_length=length)


def test_norm_optimal_update_beats_the_pointwise_one_on_a_real_trial(realdata):
    """The pyomeca box lift (3 s, low-passed at 6 Hz as the study's desired data, Gaussian
    smoothed), one tool frame, on three drawn plants: with the norm-optimal update through the
    planner's model every goal is met on every plant where the pointwise update (0.7 x the
    waypoint's own error) meets it, never later, and over the plants the best iterations'
    acceleration nMAE and worst load error at peak are lower."""
    from humrep_lab.program.refine import RefineSettings, best_iteration
    from instruments.fanuc.plant import random_plant

    traj, r, desired = real_boxlift(realdata)
    mp = build_program(r.times, r.q, r.T_EE_H, desired.humerus_length, "BOXLIFT")

    def worst(m):
        n = m["nmae_percent"]
        return (max(n["linear_acceleration"], n["angular_acceleration"]),
                max(abs(v["error_at_peak_percent"]) for v in m["loads"].values()))

    def met_at(its):
        return next((it.index for it in its if goals_met(it.metrics)), np.inf)

    acc_old, acc_new, loads_old, loads_new, met_old, met_new = [], [], [], [], 0, 0
    for seed in (1, 2, 3):
        execute = _on(random_plant(seed).controller_settings())
        # both with the planner's filter length and one learning step per run: the comparison
        # is of the path updates (the fitted filter and the virtual iterations, the defaults,
        # are bench_refine's comparison over many plants)
        old_its = refine(traj, r.T_R_MC, desired, mp, execute, RefineSettings(
            path_update="pointwise", untimed_path="pass", operator_filter="planner",
            virtual_iterations=0))
        new_its = refine(traj, r.T_R_MC, desired, mp, execute, RefineSettings(
            operator_filter="planner", virtual_iterations=0))
        old, new = best_iteration(old_its).metrics, best_iteration(new_its).metrics
        assert met_at(new_its) <= met_at(old_its), (seed, worst(old), worst(new))
        assert abs(new["duration_error_percent"]) <= 1.0
        (a_old, l_old), (a_new, l_new) = worst(old), worst(new)
        acc_old.append(a_old)
        acc_new.append(a_new)
        loads_old.append(l_old)
        loads_new.append(l_new)
        met_old += goals_met(old)
        met_new += goals_met(new)
    # single cells move (measured: acceleration 10.0/14.6/9.9 vs 12.1/13.8/12.0 %, the loads'
    # error at peak 3.6/9.4/7.4 vs 14.7/9.3/10.0 %, goals met at 2/1/1 vs -/2/1)
    assert sum(acc_new) < sum(acc_old), (acc_old, acc_new)
    assert sum(loads_new) < sum(loads_old), (loads_old, loads_new)
    assert met_new >= met_old and met_new >= 1

def test_a_uniform_program_on_a_slower_line_with_a_cnt_gap_learns_the_gap_not_a_floor(setup):
    """The demo's case: waypoints every 25 ms (ITP-rounded to 24/32 ms) on a plant whose line
    time (25.1 ms) is above the planner's and whose CNT points each lose 6 % of its 97 ms
    filter (a 5.8 ms gap). Every segment runs at its programmed time + the gap (above the
    line time), so there is no floor to learn; a floor at the achieved spacing fits the single
    spacings as well (the filter blends neighbouring segments' pass times) and once halved
    the waypoints."""
    from humrep_lab.program.motion_program import time_program
    from humrep_lab.program.refine import RefineState, refine_step

    _trial, desired, base = setup
    t, q = desired.times, desired.q
    idx = np.r_[np.arange(0, len(t) - 1, 5), len(t) - 1]
    mp = time_program(t, q, fk(MODEL, q, T_EE_H), idx, T_EE_H, L, "UNIFORM", base.subsample,
                      base.settings, MODEL)
    assert set(np.round(mp.durations_s * 1e3)) == {24.0, 32.0}
    plant = PlantConstants(min_segment_s=0.0251, accel_time_s=0.0969, lookahead=6,
                           cnt_overlap_scale=0.94, fine_settle_s=0.02, round_time_to_itp=True)
    run = simulate(to_tp(mp)[0], settings=plant.controller_settings())
    m = measure(desired, mp, run.times, run.q)
    gap = (1.0 - plant.cnt_overlap_scale) * plant.accel_time_s         # ground truth
    # pass times interpolate crossings between 8 ms ITP samples; the gap is a median of ~90
    # spacings: a quarter period bounds its error
    assert m.typical_excess_s == pytest.approx(gap, abs=0.002)
    # no segment was held by the line time (24 + 5.8 > 25.1 ms): no floor above it
    assert not np.isfinite(m.floor_s) or m.floor_s <= plant.min_segment_s + 0.002
    nxt = refine_step(desired, mp, m, RefineState(min_segment_s=mp.settings.min_segment))
    assert len(nxt.q) > 0.6 * len(mp.q)                                 # not halved


def test_a_pass_time_on_another_crossing_is_not_measured():
    """A waypoint matched to a crossing of its hyperplane 180 ms early (on the way to the
    first waypoints) would move every later programmed time by 180 ms and bias the tempo."""
    from humrep_lab.program.refine import RefineSettings, _reject_outliers

    t = np.arange(40) * 0.025
    rng = np.random.default_rng(3)
    p = t + 0.19 + rng.normal(0.0, 0.002, len(t))
    p[[0, 17]] -= 0.18
    reliable = np.ones(len(t), dtype=bool)
    reliable[5] = False
    _reject_outliers(p, t, reliable, RefineSettings().gate_s)
    assert not reliable[0] and not reliable[17] and not reliable[5]
    assert reliable.sum() == len(t) - 3


def test_a_correction_never_takes_a_waypoint_past_a_joint_limit(setup):
    """The demo once refined a waypoint to J5 = −140.12° (limit −140°) and the session stopped
    on the invalid program: a path correction towards a limit stops inside it."""
    import dataclasses

    from humrep_lab.program.refine import LIMIT_MARGIN_RAD, RefineSettings, RefineState, refine_step
    from humrep_lab.robot.conventions import fanuc_to_urdf, urdf_to_fanuc
    from humrep_lab.robot.limits import position_margin

    _trial, desired, _mp = setup
    lim = MODEL.limits
    # the desired moved so that J5 comes within 1° of its lower limit (FANUC convention)
    j = urdf_to_fanuc(desired.q)
    j[:, 4] += lim.lower[4] + np.radians(1.0) - j[:, 4].min()
    near = dataclasses.replace(desired, q=fanuc_to_urdf(j))
    prog = build_program(near.times, near.q, T_EE_H, L, "LIMIT_TEST")
    run = _on(ControllerSettings())(prog)
    m = measure(near, prog, *run)
    # an achieved J5 5° above the desired everywhere: the pointwise update steps J5 down by
    # its 3° cap, 2° past the limit where the desired is nearest to it
    shift = fanuc_to_urdf(np.tile(np.radians([0, 0, 0, 0, 5.0, 0]), (len(prog.q), 1)))
    m = dataclasses.replace(m, q_at_pass=m.q_at_pass + shift, q_at_time=m.q_at_time + shift)
    s = RefineSettings(path_update="pointwise")
    nxt = refine_step(near, prog, m, RefineState(min_segment_s=prog.settings.min_segment), s)
    margin = position_margin(nxt.q, lim)
    assert margin.min() >= LIMIT_MARGIN_RAD - 1e-12
    # it did move: the waypoints nearest the limit sit on the margin
    assert margin[:, 4].min() == pytest.approx(LIMIT_MARGIN_RAD, abs=1e-9)


def test_the_operator_filter_is_fitted_to_the_runs_not_read_from_the_plant(setup):
    """``operator_filter="identified"``: every iteration records the filter length the next
    update uses, fitted to the runs so far; the plant (80 ms) is not the planner (96 ms), and
    the fit lands nearer the plant's than the planner's assumption is (measured 0.95-1.04 of
    the true constant on run 0 of the bench's plants); ``"planner"`` keeps the planner's and
    records nothing."""
    from humrep_lab.errors import HumrepError
    from humrep_lab.program.refine import RefineSettings, RefineState, operator_settings

    trial, desired, mp = setup
    its = refine(trial, np.eye(4), desired, mp, _on(PLANT.controller_settings()),
                 RefineSettings(iterations=2, virtual_iterations=0))
    fitted = [it.metrics["operator_filter_ms"] / 1e3 for it in its]
    planner_error = abs(0.096 - PLANT.accel_time_s)
    assert all(abs(f - PLANT.accel_time_s) < 0.5 * planner_error for f in fitted), fitted
    state = RefineState(0.024, filter_lengths_s=[0.070, 0.075, 0.090])
    assert operator_settings(state, RefineSettings()).accel_time_s == pytest.approx(0.075)
    planner = RefineSettings(operator_filter="planner")
    assert operator_settings(state, planner).accel_time_s == pytest.approx(0.096)
    its = refine(trial, np.eye(4), desired, mp, _on(PLANT.controller_settings()),
                 RefineSettings(iterations=1, operator_filter="planner",
                                virtual_iterations=0))
    assert all("operator_filter_ms" not in it.metrics for it in its)
    with pytest.raises(HumrepError, match="operator_filter"):
        RefineSettings(operator_filter="plant")
