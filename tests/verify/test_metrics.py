"""nMAE known answers, thorax axes, pass/fail, and verify() end to end (synthetic and real data)."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.geometry import exp_so3, interpolate_poses, inv, make_pose, rot_z
from humrep_lab.motion.trajectory import Trajectory
from humrep_lab.verify.metrics import GOALS_PERCENT, METRICS, nmae_percent, passes, variable_nmae
from humrep_lab.verify.signals import VARIABLES, VerificationError, thorax_axes
from humrep_lab.verify.verification import AchievedJoints, VerifySettings, verify

T = np.linspace(0.0, 2.0, 4001)[:-1]                   # two whole periods of 1 Hz


def sine3() -> np.ndarray:
    return np.sin(2 * np.pi * T)[:, None] * np.array([0.3, -0.2, 0.1])


def test_identical_gives_zero():
    d = sine3()
    m, spans = variable_nmae(d, d)
    assert all(m[k] == 0.0 for k in METRICS)
    assert spans["ML"] == pytest.approx(0.6, rel=1e-6)


def test_constant_offset_gives_offset_over_span():
    d = sine3()
    c = np.array([0.01, -0.02, 0.005])
    m, spans = variable_nmae(d, d + c)
    for k, ax in enumerate(("ML", "AP", "IS")):
        assert m[ax] == pytest.approx(abs(c[k]) / spans[ax] * 100, rel=1e-12)
    assert m["magnitude_of_difference"] == pytest.approx(
        np.linalg.norm(c) / spans["magnitude"] * 100, rel=1e-12)


def test_scale_error_on_a_sine_is_analytic():
    k = 0.9
    d = sine3()
    m, spans = variable_nmae(d, k * d)
    # mean|(1-k) A sin| / (2A) = (1-k)/pi per axis; magnitudes |sin| span 0..|A|: 2(1-k)/pi
    for ax in ("ML", "AP", "IS"):
        assert m[ax] == pytest.approx((1 - k) / np.pi * 100, rel=1e-6)
    assert m["magnitude_of_difference"] == pytest.approx(2 * (1 - k) / np.pi * 100, rel=1e-6)
    assert m["difference_of_magnitudes"] == pytest.approx(2 * (1 - k) / np.pi * 100, rel=1e-6)
    assert spans["magnitude"] == pytest.approx(np.linalg.norm([0.3, 0.2, 0.1]), rel=1e-6)


def test_magnitude_of_difference_sees_direction_errors():
    d = sine3()
    a = d @ rot_z(0.3).T                              # same magnitudes, turned
    m, _ = variable_nmae(d, a)
    assert m["difference_of_magnitudes"] == pytest.approx(0.0, abs=1e-12)
    assert m["magnitude_of_difference"] > 10


def test_max_span_option_and_zero_span():
    d = np.abs(sine3()) + 1.0                         # magnitudes do not start at 0
    m_range, s_range = variable_nmae(d, d + 0.01)
    m_max, s_max = variable_nmae(d, d + 0.01, magnitude_span="max")
    assert s_max["magnitude"] > s_range["magnitude"]
    assert m_max["magnitude_of_difference"] < m_range["magnitude_of_difference"]
    assert np.isnan(nmae_percent(np.ones(5), 0.0))


def _table(value: float) -> dict:
    return {v: dict.fromkeys(METRICS, value) for v in VARIABLES}


def test_passes_against_the_goals():
    assert all(passes(_table(4.9)).values())
    p = passes(_table(7.0))
    assert not p["position"] and not p["orientation"]
    assert p["linear_velocity"] and p["angular_acceleration"]
    t = _table(1.0)
    t["linear_acceleration"]["AP"] = 20.0
    assert passes(t)["linear_acceleration"]                     # default: magnitude only
    assert not passes(t, "all")["linear_acceleration"]
    t["position"]["magnitude_of_difference"] = float("nan")
    assert not passes(t)["position"]
    assert GOALS_PERCENT == {"pose": 5, "velocity": 10, "acceleration": 15}


def test_thorax_axes_on_a_hand_built_thorax():
    # thorax turned 90 deg about the lab z: X (anterior) = lab +y, Y (up) = lab +z... build it
    R = np.column_stack([[0, 1, 0], [0, 0, 1], [1, 0, 0]]).astype(float)   # X_T, Y_T, Z_T
    n = 4
    traj = Trajectory(times=np.arange(n) * 0.01, T_lab_humerus=np.tile(np.eye(4), (n, 1, 1)),
                      T_lab_thorax=np.tile(make_pose(R, [0, 0, 1.0]), (n, 1, 1)))
    A, kind = thorax_axes(traj)
    assert kind == "thorax"
    # lab +x is the subject's right (Z_T) -> ML; lab +y anterior -> AP; lab +z up -> IS
    np.testing.assert_allclose(A @ [1, 0, 0], [1, 0, 0])
    np.testing.assert_allclose(A @ [0, 1, 0], [0, 1, 0])
    np.testing.assert_allclose(A @ [0, 0, 1], [0, 0, 1])
    Ry = rot_z(0.5) @ R                               # yawed thorax: still Z_T -> ML etc.
    traj2 = traj.replace(T_lab_thorax=np.tile(make_pose(Ry, [0, 0, 1.0]), (n, 1, 1)))
    A2, _ = thorax_axes(traj2)
    np.testing.assert_allclose(A2 @ Ry[:, 2], [1, 0, 0], atol=1e-12)   # Z_T = ML
    np.testing.assert_allclose(A2 @ Ry[:, 0], [0, 1, 0], atol=1e-12)   # X_T = AP
    np.testing.assert_allclose(A2 @ Ry[:, 1], [0, 0, 1], atol=1e-12)   # Y_T = IS
    A3, kind3 = thorax_axes(traj.replace(T_lab_thorax=None))
    assert kind3 == "lab" and np.array_equal(A3, np.eye(3))


# -- verify() end to end --------------------------------------------------------------------
def _desired(n: int = 800, rate: float = 200.0) -> Trajectory:
    t = np.arange(n) / rate
    w = np.stack([0.9 * np.sin(2 * np.pi * 0.8 * t), 0.3 * np.sin(2 * np.pi * 1.3 * t + 0.4),
                  0.2 * np.cos(2 * np.pi * 0.5 * t)], axis=1)
    p = np.stack([0.15 * np.sin(2 * np.pi * 0.8 * t), 0.05 * np.cos(2 * np.pi * 1.1 * t),
                  1.3 + 0.1 * np.sin(2 * np.pi * 1.6 * t)], axis=1)
    tho = np.tile(make_pose(rot_z(0.4) @ np.column_stack([[1, 0, 0], [0, 0, 1], [0, -1, 0]]),
                            [0, 0, 1.2]), (n, 1, 1))
    return Trajectory(times=t, T_lab_humerus=make_pose(exp_so3(w), p), T_lab_thorax=tho,
                      activity="JJ", source="synthetic")


def test_verify_identical_is_zero():
    d = _desired()
    r = verify(d, d, settings=VerifySettings(cutoff_hz=None, frame_fit="none"))
    assert r.axes == "thorax" and r.activity == "JJ"
    assert r.window_frames == (10, len(d) - 10) and r.frames == len(d) - 20
    assert abs(r.alignment.offset_s) < 1e-6 and abs(r.alignment.rate - 1) < 1e-6
    for var in VARIABLES:
        for k in METRICS:
            assert r.nmae_percent[var][k] < 1e-3, (var, k)
    assert r.all_passed


def test_verify_joint_trajectory_exact_frame():
    from humrep_lab.robot import fk, m20ia

    t = np.arange(0, 3.0, 0.008)
    q = np.array([0.1, 0.3, -0.2, 0.4, -0.6, 0.5]) + 0.25 * np.sin(
        2 * np.pi * np.outer(t, [0.5, 0.7, 0.9, 1.1, 0.6, 0.8]))
    T_R_MC = make_pose(rot_z(0.8), [1.2, -0.3, -0.9])
    T_EE_H = make_pose(exp_so3([0.2, 0.1, -0.3]), [0.0, 0.05, 0.2])
    T_lab = inv(T_R_MC) @ fk(m20ia(), q, T_EE_H)
    td = np.arange(0, 2.8, 0.005)
    desired = Trajectory(times=td, T_lab_humerus=interpolate_poses(t, T_lab, td + 0.05))
    ach = AchievedJoints(times=t, q=q, T_R_MC=T_R_MC, T_EE_H=T_EE_H, source="sim")
    r = verify(desired, ach, settings=VerifySettings(cutoff_hz=None))
    assert r.axes == "lab" and any("no thorax" in n for n in r.notes)
    assert r.alignment.offset_s == pytest.approx(0.05, abs=2e-4)
    assert r.alignment.yaw_deg == 0.0
    assert r.nmae_percent["position"]["magnitude_of_difference"] < 0.1
    assert r.nmae_percent["orientation"]["magnitude_of_difference"] < 0.1


def test_verify_errors():
    d = _desired()
    with pytest.raises(VerificationError, match="NaN"):
        bad = d.T_lab_humerus.copy()
        bad[5] = np.nan
        verify(d, d.replace(T_lab_humerus=bad))
    with pytest.raises(VerificationError, match="window has"):
        verify(d, d, settings=VerifySettings(trim_frames=(400, 400), frame_fit="none"))
    with pytest.raises(VerificationError, match="cutoff_hz"):
        VerifySettings(cutoff_hz=-1.0)


def test_realdata_jumping_jacks_pose_nmae_under_one_percent(cmu_jj, rng):
    from humrep_lab.motion.activities import window
    from humrep_lab.motion.io import read_trajectory
    from humrep_lab.motion.kinematics import resample

    raw = read_trajectory(cmu_jj / "14_14.amc")
    d = resample(window(raw, 0.0, 3.0), 200.0)
    d = d.replace(times=d.times - d.times[0], activity="JJ")
    ta = np.arange(0.0, d.times[-1], 0.008)                      # 125 Hz
    Ta = interpolate_poses(d.times, d.T_lab_humerus, ta - 0.020)  # 20 ms late
    noise = make_pose(exp_so3(rng.normal(0, np.radians(0.05), (len(ta), 3))),
                      rng.normal(0, 1e-4, (len(ta), 3)))
    G = make_pose(rot_z(-1.1), [0.8, 0.2, -0.4])                  # recorded in another frame
    ach = Trajectory(times=ta, T_lab_humerus=inv(G) @ Ta @ noise)
    r = verify(d, ach)
    assert r.axes == "thorax"
    assert abs(r.alignment.offset_s - 0.020) < 1e-3
    assert abs(r.alignment.rate - 1.0) < 5e-4
    assert r.alignment.yaw_deg == pytest.approx(np.degrees(-1.1), abs=0.1)
    for var in ("position", "orientation"):
        for k in METRICS:
            assert r.nmae_percent[var][k] < 1.0, (var, k, r.nmae_percent[var][k])
    assert r.passed["position"] and r.passed["orientation"]
