"""Closed-form checks of the FANUC controller model (instruments.fanuc.controller_model)."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.errors import HumrepError
from humrep_lab.geometry import log_so3, make_pose, rot_x
from humrep_lab.robot import fk, m20ia, urdf_to_fanuc
from humrep_lab.robot.limits import velocity_utilisation
from instruments.fanuc.controller_model import (
    ControllerModelError,
    ControllerSettings,
    simulate,
)
from instruments.fanuc.tp import CartesianPosition, Instruction, JointPosition, Motion, TPProgram
from instruments.fanuc.units import to_xyzwpr

MODEL = m20ia()
S = ControllerSettings()
TAU = S.accel_time_s
ITP = S.itp_s
Q0 = np.radians([0.0, 10.0, 10.0, 0.0, -30.0, 0.0])     # URDF, a regular pose
J0 = np.degrees(urdf_to_fanuc(Q0))                     # same, controller convention deg


def at(*delta_deg: float) -> np.ndarray:
    """Joints J0 + delta (controller convention, deg)."""
    return J0 + np.asarray(delta_deg, dtype=float)


def joint_program(targets_deg, unit="sec", speed=0.5, cnt=None, acc=None, kind="J"):
    """A program moving through joint positions (controller convention, deg)."""
    targets_deg = np.atleast_2d(targets_deg)
    n = len(targets_deg)
    speeds = np.broadcast_to(np.asarray(speed, dtype=float), (n,))
    cnts = cnt if isinstance(cnt, list) else [cnt] * n
    pos = {i + 1: JointPosition(i + 1, tuple(float(v) for v in targets_deg[i])) for i in range(n)}
    body = tuple(Motion(kind, i + 1, float(speeds[i]), unit, cnts[i], acc, line=i + 1)
                 for i in range(n))
    return TPProgram("TEST", body, pos)


def acc_utilisation(run, a_lim):
    qdd = np.diff(run.qd, axis=0) / ITP
    u = np.abs(urdf_to_fanuc(qdd)) / a_lim
    u[:, 2] = np.maximum(u[:, 2], np.abs(qdd[:, 2]) / a_lim[2])
    return u


def test_single_fine_sec_move_duration_is_rounded_time_plus_filter_and_settle():
    target = at(20.0, 5.0, -5.0, 10.0, 10.0, 30.0)
    run = simulate(joint_program(target, "msec", 497.0), start_joints_urdf=Q0)
    rounded = np.ceil(0.497 / ITP) * ITP                     # 0.504 s
    assert run.programmed_duration_s == pytest.approx(0.497)
    assert run.segment_command_s[0] == pytest.approx(rounded)
    assert run.achieved_duration_s == pytest.approx(rounded + TAU + S.fine_settle_s)
    np.testing.assert_allclose(run.q[-1], run.targets_urdf[0], atol=1e-12)
    np.testing.assert_allclose(np.degrees(urdf_to_fanuc(run.q[-1])), target, atol=1e-9)
    assert any("rounded up to whole ITP" in w for w in run.warnings)
    off = simulate(joint_program(target, "msec", 497.0), start_joints_urdf=Q0,
                   settings=ControllerSettings(round_time_to_itp=False))
    assert off.achieved_duration_s == pytest.approx(0.497 + TAU + S.fine_settle_s)


def test_trapezoid_respects_velocity_and_acceleration_limits_at_every_tick():
    # J1 out and back at 100 % with CNT100: the reversal needs twice the start acceleration,
    # so the model must stretch the segments around it.
    prog = joint_program([at(40, 0, 0, 0, 0, 0), J0, at(40, 0, 0, 0, 0, 0)], "%", 100.0,
                         cnt=100)
    run = simulate(prog, start_joints_urdf=Q0)
    a_lim = S.acceleration_limits(MODEL)
    assert np.max(velocity_utilisation(run.qd, MODEL.limits)) <= 1 + 1e-6
    assert np.max(acc_utilisation(run, a_lim)) <= 1 + 1e-6
    assert any("acceleration limit" in w for w in run.warnings)
    # the trapezoid of the first start: peak speed reached, acceleration exactly v/τ
    single = simulate(joint_program(at(40, 0, 0, 0, 0, 0), "%", 100.0), start_joints_urdf=Q0)
    u = velocity_utilisation(single.qd, MODEL.limits)[:, 0]
    assert u.max() == pytest.approx(1.0, abs=1e-9)
    assert np.max(acc_utilisation(single, a_lim)) == pytest.approx(1.0, abs=1e-9)
    assert single.achieved_duration_s == pytest.approx(
        np.radians(40) / MODEL.limits.velocity[0] + TAU + S.fine_settle_s)


def test_percent_speed_moves_the_slowest_joint_at_its_limit():
    delta = np.array([10.0, 30.0, -20.0, 40.0, 20.0, 60.0])
    run = simulate(joint_program(J0 + delta, "%", 100.0), start_joints_urdf=Q0)
    dq = urdf_to_fanuc(run.targets_urdf[0] - Q0)
    t_joint = np.abs(dq) / MODEL.limits.velocity
    t_joint[2] = max(t_joint[2], abs(run.targets_urdf[0][2] - Q0[2]) / MODEL.limits.velocity[2])
    assert run.segment_command_s[0] == pytest.approx(t_joint.max())
    peak = run.peak_velocity_utilisation(MODEL)
    assert peak.max() == pytest.approx(1.0, abs=1e-9)
    assert int(np.argmax(peak)) == int(np.argmax(t_joint))
    half = simulate(joint_program(J0 + delta, "%", 50.0), start_joints_urdf=Q0)
    assert half.peak_velocity_utilisation(MODEL).max() == pytest.approx(0.5, abs=1e-9)


def _sine_chain(seg_s, n, amp_deg=(15, 8, -6, 20, 10, 25), period_s=2.0):
    t = np.arange(n + 1) * seg_s
    J = J0 + np.outer(np.sin(2 * np.pi * t / period_s), amp_deg)
    return t, J


def test_cnt100_chain_at_original_timing_tracks_the_path_and_is_on_time():
    seg = 0.032                                              # >= min_segment_s, whole ITP ticks
    t, J = _sine_chain(seg, 100)
    run = simulate(joint_program(J[1:], "sec", seg, cnt=100), start_joints_urdf=Q0)
    np.testing.assert_allclose(run.segment_achieved_s[:-1], seg, atol=1e-12)
    assert run.achieved_duration_s == pytest.approx(run.programmed_duration_s + TAU)
    assert not any("stretched" in w for w in run.warnings)
    # the moving average lags by τ/2 and smooths by ~ q''τ²/24: compare lag-compensated
    prog_q = np.stack([np.interp(run.times - TAU / 2, t, J[:, j]) for j in range(6)], axis=1)
    inside = (run.times > TAU) & (run.times < t[-1] - TAU)
    err = np.abs(np.degrees(urdf_to_fanuc(run.q[inside])) - prog_q[inside])
    assert err.max() < 0.2                                   # deg (25 deg at 0.5 Hz, τ 96 ms)


def test_dense_points_are_slowed_to_the_minimum_segment_time_and_reported():
    _, J = _sine_chain(0.005, 60)
    run = simulate(joint_program(J[1:], "msec", 5.0, cnt=100), start_joints_urdf=Q0)
    assert np.all(run.segment_achieved_s[:-1] >= S.min_segment_s - 1e-12)
    np.testing.assert_allclose(run.segment_achieved_s[:-1], S.min_segment_s, atol=1e-12)
    # the last line has no successor to wait for: its rounded 8 ms, then the final ramp
    assert run.achieved_duration_s == pytest.approx(59 * S.min_segment_s + ITP + TAU)
    assert run.slowdown > 4.0
    msgs = [w for w in run.warnings if "minimum segment" in w]
    assert msgs and "segment 1 (/MN line 1) stretched from 5.0 ms" in msgs[0]
    assert any("more segment(s) stretched" in w for w in run.warnings)    # summarised
    assert all("min_segment" in tags for tags in run.segment_limited_by[:-1])


def test_lookahead_lets_a_burst_of_short_segments_follow_a_long_one():
    long_then_short = [at(20, 0, 0, 0, 0, 0)] + [at(20 + k, 0, 0, 0, 0, 0)
                                                     for k in range(1, 9)]
    prog = joint_program(long_then_short, "sec", [1.0] + [0.008] * 8, cnt=100)
    run = simulate(prog, start_joints_urdf=Q0, settings=ControllerSettings(lookahead=4))
    # lines 2..5 were prepared during line 1; from then on one line per min_segment_s
    assert run.segment_achieved_s[1] == pytest.approx(0.008)
    assert run.segment_achieved_s[-2] == pytest.approx(S.min_segment_s)


def test_cnt100_cuts_the_corner_and_is_faster_than_cnt0_and_fine_reaches_points():
    corner = [at(30, 0, 0, 0, 0, 0), at(30, 20, 0, 0, 0, 0)]
    runs = {c: simulate(joint_program(corner, "sec", 0.4, cnt=[c, None]), start_joints_urdf=Q0)
            for c in (0, 100)}
    fine = simulate(joint_program(corner, "sec", 0.4, cnt=None), start_joints_urdf=Q0)
    via = runs[0].targets_urdf[0]
    dist = {c: np.min(np.max(np.abs(r.q - via), axis=1)) for c, r in runs.items()}
    # the corner is cut: a τ-long moving average of a right-angle corner at speed v passes
    # (v τ / 8, v τ / 8) from the corner (0.9 deg here)
    v = np.radians(30.0) / 0.4
    assert dist[100] == pytest.approx(v * TAU / 8, rel=0.2)
    assert dist[0] < np.radians(0.2)                         # stop-and-go passes (near) the point
    assert runs[0].achieved_duration_s - runs[100].achieved_duration_s == pytest.approx(TAU)
    assert fine.achieved_duration_s - runs[0].achieved_duration_s == pytest.approx(
        S.fine_settle_s)
    for target in fine.targets_urdf:                         # FINE: exactly at every point
        assert np.min(np.max(np.abs(fine.q - target), axis=1)) < 1e-12


def test_l_move_keeps_the_tcp_on_the_straight_line_with_a_tool_frame():
    tcp = make_pose(rot_x(0.3), [0.05, -0.02, 0.25])
    st = ControllerSettings(T_flange_tcp=tcp)
    T0 = fk(MODEL, Q0) @ tcp
    T1 = T0.copy()
    T1[:3, 3] += [-0.25, 0.30, -0.15]
    T1[:3, :3] = T1[:3, :3] @ rot_x(0.4)
    target = CartesianPosition(1, tuple(to_xyzwpr(T1)))
    prog = TPProgram("L", (Motion("L", 1, 500.0, "mm/sec", None, line=3),), {1: target})
    run = simulate(prog, start_joints_urdf=Q0, settings=st)
    length_mm = np.linalg.norm(T1[:3, 3] - T0[:3, 3]) * 1000
    assert run.programmed_duration_s == pytest.approx(length_mm / 500.0)
    T = fk(MODEL, run.q) @ tcp
    d = T1[:3, 3] - T0[:3, 3]
    rel = T[:, :3, 3] - T0[:3, 3]
    s_pos = rel @ d / (d @ d)
    off_line = np.linalg.norm(rel - s_pos[:, None] * d, axis=1)
    assert off_line.max() < 1e-9
    omega = log_so3(T1[:3, :3] @ T0[:3, :3].T)
    rv = log_so3(T[:, :3, :3] @ T0[:3, :3].T)
    np.testing.assert_allclose(rv, s_pos[:, None] * omega, atol=1e-9)   # slerp in step
    assert s_pos.min() > -1e-12 and s_pos.max() < 1 + 1e-12
    np.testing.assert_allclose(T[-1], T1, atol=1e-9)
    # TCP speed never exceeds the programmed 500 mm/s
    v = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1) / ITP * 1000
    assert v.max() <= 500.0 * (1 + 1e-6)


def test_l_move_deg_per_sec_and_joint_target_like_the_reference_programs():
    J1 = at(10, 5, -5, 20, 10, 30)
    run = simulate(joint_program(J1, "deg/sec", 90.0, cnt=100, kind="L"), start_joints_urdf=Q0)
    R0, R1 = fk(MODEL, Q0)[:3, :3], fk(MODEL, run.targets_urdf[0])[:3, :3]
    angle = np.degrees(np.linalg.norm(log_so3(R1 @ R0.T)))
    assert run.programmed_duration_s == pytest.approx(angle / 90.0)
    np.testing.assert_allclose(np.degrees(urdf_to_fanuc(run.q[-1])), J1, atol=1e-6)


def test_j_move_to_a_cartesian_target_and_acc_and_wait():
    T1 = fk(MODEL, Q0).copy()
    T1[:3, 3] += [0.1, 0.1, 0.0]
    cart = CartesianPosition(2, tuple(to_xyzwpr(T1)))
    body = (Motion("J", 2, 0.4, "sec", None, acc=50, line=1), Instruction("WAIT 0.50(sec)", 2),
            Motion("J", 2, 0.4, "sec", None, line=3))
    run = simulate(TPProgram("C", body, {2: cart}), start_joints_urdf=Q0)
    np.testing.assert_allclose(fk(MODEL, run.q[-1]), T1, atol=1e-9)
    # ACC50 doubles the filter; the WAIT adds a dwell after the FINE stop
    assert run.segment_achieved_s[0] == pytest.approx(0.4 + 2 * TAU + S.fine_settle_s + 0.5)


def test_deterministic():
    _, J = _sine_chain(0.025, 40)
    prog = joint_program(J[1:], "sec", 0.025, cnt=100)
    a, b = simulate(prog, start_joints_urdf=Q0), simulate(prog, start_joints_urdf=Q0)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.qd, b.qd)
    assert a.warnings == b.warnings and a.achieved_duration_s == b.achieved_duration_s


def test_start_at_first_target_when_no_start_is_given():
    run = simulate(joint_program([J0, at(10, 0, 0, 0, 0, 0)], "sec", 0.2, cnt=100))
    np.testing.assert_allclose(run.q[0], Q0, atol=1e-12)
    assert run.programmed_duration_s == pytest.approx(0.4)


@pytest.mark.parametrize(("prog", "match"), [
    (TPProgram("M", (Motion("J", 7, 0.1, "sec", line=4),), {}), r"line 4\).*P\[7\].*not defined"),
    (TPProgram("U", (Motion("J", 1, 0.1, "sec"),),
               {1: CartesianPosition(1, (5000.0, 0.0, 0.0, 180.0, 0.0, 0.0))}), "unreachable"),
    (TPProgram("U", (Motion("L", 1, 100.0, "mm/sec"),),
               {1: CartesianPosition(1, (5000.0, 0.0, 0.0, 180.0, 0.0, 0.0))}), "unreachable"),
    (joint_program(J0 + 1, "mm/sec", 100.0), "J move with speed unit"),
    (joint_program(J0 + 1, "%", 100.0, kind="L"), "L move with speed unit"),
    (joint_program(J0 + 1, "%", 150.0), "exceeds 100%"),
    (joint_program(at(0, 0, 0, 0, 0, 500), "sec", 1.0), "outside the joint position limits"),
    (TPProgram("C", (Motion("C", 1, 10.0, "mm/sec", via=1),),
               {1: JointPosition(1, tuple(J0))}), "circular"),
])
def test_bad_input_raises_a_clear_humrep_error(prog, match):
    with pytest.raises(ControllerModelError, match=match) as info:
        simulate(prog, start_joints_urdf=Q0)
    assert isinstance(info.value, HumrepError)


def test_bad_settings_and_start():
    with pytest.raises(HumrepError, match="lookahead"):
        ControllerSettings(lookahead=0)
    with pytest.raises(HumrepError, match="start_joints_urdf"):
        simulate(joint_program(J0, "sec", 0.1), start_joints_urdf=np.zeros(5))
