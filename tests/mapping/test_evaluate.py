"""evaluate() at a known placement against the joint path the trial was made from."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from humrep_lab.geometry import inv, make_pose, rot_x
from humrep_lab.mapping.cost import ExponentialCost
from humrep_lab.mapping.evaluate import (
    FlangeMotion,
    evaluate,
    flange_in_base,
    placement_pose,
    reach_margin,
)
from humrep_lab.robot import fk
from humrep_lab.robot.limits import (
    acceleration_utilisation,
    position_margin,
    velocity_utilisation,
)
from tests.tolerances import CHAIN, CLOSED_FORM

from .conftest import (
    MODEL,
    equal_modulo_turns,
    hand_cost,
    hand_position_margin_deg,
    hand_utilisation,
    joint_path,
    synthetic,
)


def motion_of(s):
    return FlangeMotion.from_humerus(s.times, s.T_MC_H, s.T_EE_H)


def matching_branches(ev, q, modulo_turns=False):
    """Branch indices whose path equals q (exactly, or up to whole turns per joint)."""
    out = []
    for b in range(ev.q.shape[2]):
        path = ev.q[0, :, b]
        if np.isnan(path).any():
            continue
        ok = (equal_modulo_turns(path, q) if modulo_turns
              else np.abs(path - q).max() < 1e-9)
        if ok:
            out.append(b)
    return out


def test_placement_pose_is_a_yaw_and_lands_the_centroid(rng):
    c = rng.normal(size=3)
    for x in ([0.0, 1.0, 0.0, 0.5], [2.5, -0.3, 1.2, -0.1], [-np.pi, 0.0, 0.0, 0.0]):
        T = placement_pose(x, c)
        np.testing.assert_allclose(T[2, :3], [0.0, 0.0, 1.0], atol=CLOSED_FORM)
        np.testing.assert_allclose(T[:3, 2], [0.0, 0.0, 1.0], atol=CLOSED_FORM)
        assert np.arctan2(T[1, 0], T[0, 0]) == pytest.approx(np.arctan2(np.sin(x[0]),
                                                                        np.cos(x[0])))
        np.testing.assert_allclose(T[:3, :3] @ c + T[:3, 3], x[1:], atol=CHAIN)
    batch = placement_pose(rng.normal(size=(5, 4)), c)
    assert batch.shape == (5, 4, 4)


def test_flange_in_base_at_the_true_placement_is_the_fk(smooth):
    T = flange_in_base(motion_of(smooth), smooth.x_true)
    assert T.shape == (1, len(smooth.times), 4, 4)
    np.testing.assert_allclose(T[0], smooth.T_R_EE, atol=1e-12)
    np.testing.assert_allclose(placement_pose(smooth.x_true, motion_of(smooth).centroid),
                               smooth.T_R_MC, atol=1e-12)


def test_true_placement_reproduces_q_on_one_branch(smooth):
    ev = evaluate(MODEL, motion_of(smooth), smooth.x_true)
    assert ev.q.shape == (1, len(smooth.times), 8, 6)
    hits = matching_branches(ev, smooth.q)
    assert len(hits) == 1
    b = hits[0]
    assert ev.unreachable_frames[0, b] == 0 and ev.singular_frames[0, b] == 0
    # utilisation: forward differences / limits, FANUC J3 and URDF θ3, computed by hand
    u = hand_utilisation(smooth.q, smooth.times)
    np.testing.assert_allclose(ev.utilisation[0, :, b], u, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ev.peak[0, b], u.max(axis=0), rtol=1e-9)
    assert ev.cost[0, b] == pytest.approx(hand_cost(u), rel=1e-9)
    np.testing.assert_allclose(np.degrees(ev.position_margin[0, b]),
                               hand_position_margin_deg(smooth.q), atol=1e-9)
    assert ev.reach_margin[0, b] > 0.0
    np.testing.assert_allclose(ev.start_position[0], smooth.T_R_EE[0, :3, 3], atol=1e-12)
    assert ev.acc_peak is None                 # no acceleration limits in the default model


def test_every_reachable_branch_solves_every_frame(smooth):
    ev = evaluate(MODEL, motion_of(smooth), smooth.x_true)
    solved = 0
    for b in range(8):
        q = ev.q[0, :, b]
        if np.isnan(q).any():
            continue
        solved += 1
        np.testing.assert_allclose(fk(MODEL, q), smooth.T_R_EE, atol=1e-9)
        # continuous: no frame-to-frame jump of a turn or a wrist flip
        assert np.abs(np.diff(q, axis=0)).max() < 0.1
    assert solved >= 2


def test_paths_beyond_half_a_turn_are_recovered_modulo_turns():
    # J4 around 185° and J6 around 200°: the principal IK angles wrap, the path must not
    t, q = joint_path(centre_deg=(10, 20, -10, 185, -60, 200), n=120)
    s = synthetic(t, q)
    ev = evaluate(MODEL, motion_of(s), s.x_true)
    hits = matching_branches(ev, s.q, modulo_turns=True)
    assert len(hits) == 1
    path = ev.q[0, :, hits[0]]
    assert np.abs(np.diff(path, axis=0)).max() == pytest.approx(
        np.abs(np.diff(s.q, axis=0)).max(), rel=1e-9)
    assert np.all(hand_position_margin_deg(path) >= 0)
    np.testing.assert_allclose(ev.utilisation[0, :, hits[0]], hand_utilisation(s.q, s.times),
                               rtol=1e-9, atol=1e-12)


def test_single_branch_and_batched_placements_agree(smooth, rng):
    m = motion_of(smooth)
    X = smooth.x_true + np.array([[0, 0, 0, 0], [0.2, 0.05, -0.03, 0.02], [-0.3, 0, 0.1, 0]])
    full = evaluate(MODEL, m, X)
    assert full.cost.shape == (3, 8)
    for p in range(3):
        one = evaluate(MODEL, m, X[p])
        np.testing.assert_array_equal(one.q[0], full.q[p])
        for b in range(8):
            single = evaluate(MODEL, m, X[p][None], branch=b)
            assert single.q.shape == (1, len(smooth.times), 1, 6)
            np.testing.assert_allclose(single.q[0, :, 0], full.q[p, :, b], atol=1e-12)
            np.testing.assert_allclose(single.peak[0, 0], full.peak[p, b], rtol=1e-12)
            np.testing.assert_allclose(single.cost[0, 0], full.cost[p, b], rtol=1e-12)
            np.testing.assert_allclose(single.reach_margin[0, 0], full.reach_margin[p, b])
            assert single.singular_frames[0, 0] == full.singular_frames[p, b]


def test_cost_object_is_used(smooth):
    m = motion_of(smooth)
    base = evaluate(MODEL, m, smooth.x_true)
    doubled = evaluate(MODEL, m, smooth.x_true, cost=ExponentialCost(denominator=200.0))
    np.testing.assert_allclose(doubled.cost, 2.0 * base.cost, rtol=1e-9)


def test_reach_margin_sign():
    inside = make_pose(rot_x(np.pi), [1.2, 0.0, 0.3])[None]
    far = make_pose(rot_x(np.pi), [3.5, 0.0, 0.3])[None]
    assert reach_margin(MODEL, inside).shape == (1, 2)
    assert reach_margin(MODEL, inside)[0, 0] > 0.1          # front shoulder: well inside
    assert np.all(reach_margin(MODEL, far)[0] < 0.0)


def test_out_of_reach_placement_is_flagged(smooth):
    m = motion_of(smooth)
    x = smooth.x_true + np.array([0.0, 3.0, 0.0, 0.0])      # 3 m further out
    ev = evaluate(MODEL, m, x)
    assert np.all(ev.unreachable_frames[0] == len(smooth.times))
    assert np.all(ev.reach_margin[0] < 0.0)
    assert np.isnan(ev.cost[0]).all()


def test_from_humerus_uses_the_tool_frame(smooth):
    m = motion_of(smooth)
    np.testing.assert_allclose(m.centroid, smooth.T_MC_H[:, :3, 3].mean(axis=0))
    T_MC_EE = m.T_c_EE.copy()
    T_MC_EE[:, :3, 3] += m.centroid
    np.testing.assert_allclose(T_MC_EE, inv(smooth.T_R_MC) @ smooth.T_R_EE, atol=1e-12)
    np.testing.assert_allclose(m.dt, np.diff(smooth.times))


def _limits_figures(model, q, dt, cost):
    """The figures of one joint path computed with robot.limits and mapping.cost (numpy)."""
    qd = np.diff(q, axis=0) / dt[:, None]
    u = velocity_utilisation(qd, model.limits)
    qdd = np.diff(qd, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
    acc = acceleration_utilisation(qdd, model.limits)
    return (u, u.max(axis=0), float(np.sum(cost(u))),
            position_margin(q, model.limits).min(axis=0),
            None if acc is None else acc.max(axis=0))


@pytest.mark.parametrize("gap", [False, True])
def test_compiled_figures_equal_robot_limits_and_cost(smooth, gap):
    """The compiled evaluation's per-element figures are those of robot.limits and
    mapping.cost, with acceleration limits set and with unreachable frames (NaN spreads)."""
    model = dataclasses.replace(MODEL, limits=dataclasses.replace(
        MODEL.limits, acceleration=np.radians([300.0, 250, 300, 600, 600, 900])))
    m = motion_of(smooth)
    if gap:
        T = m.T_c_EE.copy()
        T[20:23, 0, 3] += 3.0                                  # three frames out of reach
        m = FlangeMotion(T_c_EE=T, dt=m.dt, centroid=m.centroid)
    cost = ExponentialCost()
    ev = evaluate(model, m, smooth.x_true, cost)
    solved = [b for b in range(8) if np.isfinite(ev.q[0, :20, b]).all()]
    assert len(solved) >= 2
    for b in solved:
        q = ev.q[0, :, b]
        assert np.isnan(q[20:23]).all() == gap
        u, peak, c, pm, acc = _limits_figures(model, q, m.dt, cost)
        np.testing.assert_allclose(ev.utilisation[0, :, b], u, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ev.peak[0, b], peak, rtol=1e-12)
        np.testing.assert_allclose(ev.cost[0, b], c, rtol=1e-12)
        np.testing.assert_allclose(ev.position_margin[0, b], pm, rtol=1e-12, atol=CLOSED_FORM)
        np.testing.assert_allclose(ev.acc_peak[0, b], acc, rtol=1e-9)
        if gap:
            assert ev.unreachable_frames[0, b] == 3 and np.isnan(ev.cost[0, b])
            reachable = ~np.isnan(q[:, 0])
            np.testing.assert_allclose(fk(MODEL, q[reachable]),
                                       flange_in_base(m, smooth.x_true)[0][reachable],
                                       atol=1e-9)
    reach = reach_margin(model, flange_in_base(m, smooth.x_true)[0]).min(axis=0)
    np.testing.assert_allclose(ev.reach_margin[0], reach[(np.arange(8) >> 1) & 1])
