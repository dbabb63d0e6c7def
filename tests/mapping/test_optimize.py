"""map_trajectory on synthetic trials with a known feasible placement."""

from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pytest

from humrep_lab.geometry import exp_so3, make_pose
from humrep_lab.mapping.evaluate import FlangeMotion, evaluate
from humrep_lab.mapping.optimize import MappingSettings, _result, map_trajectory
from humrep_lab.mapping.sweep import choose, map_toolframes
from humrep_lab.robot import fk, within_position_limits

from .conftest import (
    MODEL,
    TRUE_YAW,
    equal_modulo_turns,
    hand_cost,
    hand_position_margin_deg,
    hand_utilisation,
    joint_path,
    synthetic,
)

JOINT_NAMES = ("J1", "J2", "J3", "J4", "J5", "J6")


def true_cost(s):
    """Cost of the true joint path (the true placement on the true branch)."""
    return hand_cost(hand_utilisation(s.q, s.times))


def check_solution(r, s):
    """Every frame is solved exactly, within limits, on a continuous path: checked by hand."""
    assert r.q.shape == (len(s.times), 6)
    assert np.isfinite(r.q).all()
    T_R_H = fk(MODEL, r.q) @ s.T_EE_H
    np.testing.assert_allclose(T_R_H, r.T_R_MC @ s.T_MC_H, atol=1e-9)
    assert r.max_pos_err_mm < 1e-6 and r.max_rot_err_deg < 1e-6
    R = r.T_R_MC[:3, :3]
    np.testing.assert_allclose(R[2], [0.0, 0.0, 1.0], atol=1e-12)     # gravity kept
    np.testing.assert_allclose(R[:, 2], [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert within_position_limits(r.q, MODEL.limits).all()
    assert np.all(hand_position_margin_deg(r.q) >= 0.0)
    u = hand_utilisation(r.q, r.times)
    np.testing.assert_allclose(r.peak_utilisation, u.max(axis=0), rtol=1e-9)
    np.testing.assert_array_equal(r.peak_frame, u.argmax(axis=0))
    np.testing.assert_allclose(np.degrees(r.position_margin), hand_position_margin_deg(r.q),
                               atol=1e-9)
    return u


def test_maps_a_feasible_trial_exactly(smooth, smooth_mapped):
    r = smooth_mapped
    assert r.feasible and r.reasons == ()
    u = check_solution(r, smooth)
    assert u.max() <= 1.0
    assert r.cost == pytest.approx(hand_cost(u), rel=1e-9)
    assert r.min_slowdown == 1.0
    assert r.max_utilisation == pytest.approx(u.max(), rel=1e-12)
    assert r.singular_frames == 0 and r.reach_margin_m > 0
    assert 0 <= r.branch < 8
    np.testing.assert_array_equal(r.times, smooth.times)
    np.testing.assert_array_equal(r.T_EE_H, smooth.T_EE_H)
    # start flange position inside the default workspace box
    box = r.settings.workspace
    start = fk(MODEL, r.q[0])[:3, 3]
    assert np.all(start >= box.lower) and np.all(start <= box.upper)
    assert r.evaluations > 0 and r.seconds > 0


def test_cost_is_no_worse_than_the_true_placement(smooth, smooth_mapped):
    assert smooth_mapped.cost <= true_cost(smooth) * (1 + 1e-3) + 1e-6


def test_wrist_flip_and_turn_crossings_stay_continuous():
    # θ5 crosses 0 (centre 0, amplitude 25°), J4 crosses +180° and J6 crosses −180°
    t, q = joint_path(centre_deg=(10, 20, -10, 175, 0, -178),
                      amp_deg=(10, 8, 10, 20, 25, 20))
    assert np.any(np.diff(np.sign(q[:, 4])) != 0)
    assert q[:, 3].min() < np.pi < q[:, 3].max()
    assert q[:, 5].min() < -np.pi < q[:, 5].max()
    s = synthetic(t, q)
    ev = evaluate(MODEL, FlangeMotion.from_humerus(s.times, s.T_MC_H, s.T_EE_H), s.x_true)
    hits = [b for b in range(8) if not np.isnan(ev.q[0, :, b]).any()
            and equal_modulo_turns(ev.q[0, :, b], q)]
    assert len(hits) == 1                       # the true path is one of the 8, unbroken
    r = map_trajectory(s.times, s.T_MC_H, s.T_EE_H)
    assert r.feasible, r.reasons
    check_solution(r, s)
    true_step = np.abs(np.diff(q, axis=0)).max()
    step = np.abs(np.diff(r.q, axis=0)).max()
    assert step < 1.5 * true_step              # no wrist flip or turn jump in the path
    assert r.cost <= true_cost(s) * (1 + 1e-3) + 1e-6


@pytest.fixture(scope="module")
def too_fast(vigorous):
    fast = vigorous.slowed(1.0 / 3.0)
    return fast, map_trajectory(fast.times, fast.T_MC_H, fast.T_EE_H)


def test_too_fast_is_diagnosed(too_fast):
    fast, r = too_fast
    assert not r.feasible
    assert np.isfinite(r.q).all()                  # reachable: it is a speed problem only
    u = hand_utilisation(r.q, r.times)
    np.testing.assert_allclose(r.peak_utilisation, u.max(axis=0), rtol=1e-9)
    over = [j for j in range(6) if u[:, j].max() > 1.0]
    assert over
    # exactly the joints over their limit are named, each with its peak and time
    speed_reasons = [x for x in r.reasons if " speed " in x]
    assert len(speed_reasons) == len(over)
    for j, text in zip(over, speed_reasons, strict=True):
        m = re.fullmatch(r"(J\d) speed (\d+)% of its limit at t = ([0-9.]+) s", text)
        assert m, text
        assert m.group(1) == JOINT_NAMES[j]
        assert int(m.group(2)) == round(100 * u[:, j].max())
        assert float(m.group(3)) == pytest.approx(fast.times[u[:, j].argmax()], abs=1e-3)
    assert r.min_slowdown == pytest.approx(u.max(), rel=1e-12)
    assert r.min_slowdown == pytest.approx(r.max_utilisation, rel=1e-12)
    assert r.min_slowdown > 1.2


def test_slowing_down_by_min_slowdown_makes_it_feasible(too_fast):
    fast, r = too_fast
    f = r.min_slowdown
    slow = fast.slowed(f)
    # the infeasible placement itself, played f times slower, peaks at exactly 100 %
    ev = evaluate(MODEL, FlangeMotion.from_humerus(slow.times, slow.T_MC_H, slow.T_EE_H),
                  r.x[None], branch=r.branch)
    assert np.nanmax(ev.peak) == pytest.approx(1.0, rel=1e-9)
    again = map_trajectory(slow.times, slow.T_MC_H, slow.T_EE_H)
    assert again.feasible, again.reasons
    check_solution(again, slow)


def test_out_of_reach_is_reported_not_raised():
    n = 100
    t = np.arange(n) / 100.0
    R = np.broadcast_to(np.diag([1.0, -1.0, -1.0]), (n, 3, 3))
    p = np.c_[np.linspace(0.0, 5.0, n), np.zeros(n), np.ones(n)]       # 5 m in 1 s
    r = map_trajectory(t, make_pose(R, p), make_pose(np.eye(3), [0.0, 0.0, 0.2]))
    assert not r.feasible
    assert any("out of reach" in x for x in r.reasons)
    assert not any("nan" in x.lower() for x in r.reasons)
    for x in r.reasons:                           # a speed named is one over its limit
        m = re.search(r"speed (\d+)% of its limit", x)
        assert m is None or int(m.group(1)) > 100, x
    assert np.isnan(r.min_slowdown)               # no slow-down brings it into reach


def test_partly_unreachable_names_only_real_speed_violations(smooth):
    # the true placement of the smooth trial, with its last 20 frames moved 4 m away: the
    # joint path exists (speeds well within limits) until then. The diagnosis (the private
    # _result, fed a hand-chosen placement) must name the reach, not invent speed problems.
    T = smooth.T_MC_H.copy()
    T[-20:, 0, 3] += 4.0
    motion = FlangeMotion.from_humerus(smooth.times, T, smooth.T_EE_H)
    R, t = smooth.T_R_MC[:3, :3], smooth.T_R_MC[:3, 3]
    x = np.concatenate([[TRUE_YAW], R @ motion.centroid + t])
    ev_all = evaluate(MODEL, motion, x)
    b = next(k for k in range(8) if np.abs(ev_all.q[0, :-20, k] - smooth.q[:-20]).max() < 1e-9)
    ev = evaluate(MODEL, motion, x[None], branch=b)
    assert np.isfinite(ev.utilisation[0, :-21]).all()
    r = _result(MODEL, motion, smooth.times, smooth.T_EE_H, x, b, ev, MappingSettings(), 1, 0.0)
    assert len(r.reasons) == 1 and r.reasons[0].startswith("20 frame(s) out of reach")
    assert not r.feasible and np.isnan(r.min_slowdown)
    np.testing.assert_allclose(r.q[:-20], smooth.q[:-20], atol=1e-9)
    assert r.max_pos_err_mm < 1e-6                 # over the frames that have joints


def test_three_frames_each_out_of_the_others_reach():
    # every pair of consecutive frames is further apart than the arm's span
    t = np.array([0.0, 0.01, 0.02])
    R = np.broadcast_to(np.diag([1.0, -1.0, -1.0]), (3, 3, 3))
    p = np.c_[[0.0, 5.0, 10.0], np.zeros(3), np.ones(3)]
    r = map_trajectory(t, make_pose(R, p), np.eye(4))
    assert not r.feasible and any("out of reach" in x for x in r.reasons)


def perturbed(T, mm=5.0, deg=2.0):
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    d = np.array([1.0, 2.0, -2.0]) / 3.0
    return T @ make_pose(exp_so3(np.radians(deg) * axis), mm / 1000.0 * d)


def test_warm_start_from_a_neighbouring_tool_frame(smooth, smooth_mapped):
    # the same recorded humerus motion, clamped with a tool frame 5 mm and 2° off
    T2 = perturbed(smooth.T_EE_H)
    s2 = SimpleNamespace(times=smooth.times, T_MC_H=smooth.T_MC_H, T_EE_H=T2)
    warm = map_trajectory(s2.times, s2.T_MC_H, T2, warm_start=smooth_mapped)
    cold = map_trajectory(s2.times, s2.T_MC_H, T2)
    assert warm.feasible and cold.feasible
    check_solution(warm, s2)
    assert warm.evaluations <= cold.evaluations / 2
    assert warm.branch == smooth_mapped.branch
    # the placement moved by about the tool-frame change, not to another part of the workspace
    assert np.abs(warm.x[1:] - smooth_mapped.x[1:]).max() < 0.1


def test_seeds_are_used_and_settings_are_kept(smooth, smooth_mapped):
    s = MappingSettings(max_evals=10, polish_evals=0)
    r = map_trajectory(smooth.times, smooth.T_MC_H, smooth.T_EE_H, settings=s,
                       seeds=((smooth_mapped.x, smooth_mapped.branch),))
    assert r.settings is s
    assert r.feasible
    assert r.cost <= smooth_mapped.cost * (1 + 1e-6) + 1e-9     # never worse than its seed


def test_choose_prefers_feasible_then_cost_then_peak():
    def res(feasible, cost, peak):
        return SimpleNamespace(feasible=feasible, cost=cost, max_utilisation=peak)

    assert choose([res(False, 1.0, 0.1), res(True, 5.0, 0.9), res(True, 3.0, 0.95)]) == 2
    assert choose([res(True, 3.0, 0.9), res(True, 3.0, 0.5)]) == 1
    assert choose([res(False, float("nan"), float("nan")), res(False, 50.0, 1.5)]) == 1
    assert choose([res(True, 2.0, 0.5)]) == 0


def test_map_toolframes_keeps_order_and_picks_the_best(smooth):
    frames = np.stack([smooth.T_EE_H, perturbed(smooth.T_EE_H)])
    done = []
    sweep = map_toolframes(smooth.times, smooth.T_MC_H, frames, ("a", "b"),
                           progress=lambda k, n: done.append((k, n)))
    assert done == [(1, 2), (2, 2)]
    assert sweep.labels == ("a", "b") and len(sweep.results) == 2
    np.testing.assert_array_equal(sweep.results[1].T_EE_H, frames[1])
    assert sweep.feasible.tolist() == [True, True]
    assert sweep.best == choose(sweep.results)
    assert sweep.chosen is sweep.results[sweep.best]


def test_exchange_recovers_the_speed_peaks_that_subsampling_hides(realdata):
    """CMU 09_06 run at 200 Hz: at the 25 Hz refine rate the J3 speed looks 3× lower than at
    the full rate. Without the exchange step (and without a full-rate polish) the search ends
    infeasible; with it, feasible at the full rate and without the polish's evaluations."""
    from humrep_lab.motion.io import read_trajectory
    from humrep_lab.motion.kinematics import resample
    from humrep_lab.motion.progression import remove_progression

    traj, _ = remove_progression(read_trajectory(realdata / "cmu-run" / "09_06-run.amc",
                                                 side="right"))
    traj = resample(traj, 200.0)
    tool = make_pose(np.eye(3), [0.0, 0.0, 0.25])
    base = MappingSettings(polish_evals=0)
    blind = map_trajectory(traj.times, traj.T_lab_humerus, tool,
                           settings=MappingSettings(polish_evals=0, exchange_rounds=0))
    assert not blind.feasible and blind.max_utilisation > 1.0
    seen = map_trajectory(traj.times, traj.T_lab_humerus, tool, settings=base)
    assert seen.feasible and seen.max_utilisation <= 1.0
    assert seen.max_pos_err_mm < 1e-6
    polished = map_trajectory(traj.times, traj.T_lab_humerus, tool,
                              settings=MappingSettings(exchange_rounds=0))
    assert seen.evaluations < polished.evaluations
