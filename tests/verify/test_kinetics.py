"""Interface loads: model numbers, pinocchio RNEA, closed-form sanity cases, real data, errors."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from humrep_lab.errors import InputFormatError, KinematicsError
from humrep_lab.geometry import exp_so3, make_pose, rot_y, rot_z, vee
from humrep_lab.motion.activities import Activity, window
from humrep_lab.motion.io import read_trajectory
from humrep_lab.motion.kinematics import kinematics, resample
from humrep_lab.motion.smoothing import smooth_gaussian
from humrep_lab.motion.trajectory import Trajectory
from humrep_lab.verify.kinetics import (
    QUANTITIES,
    Loads,
    ProsthesisModel,
    interface_loads,
    kinetic_errors,
    trajectory_loads,
)
from tests.tolerances import CHAIN, CLOSED_FORM

L = 0.3          # humerus length for the model-number tests, m
G = 9.81

# Table 1 of Aliaj et al. 2020, restated independently of the module
PYLON_MASS = 0.75 * L * 0.50823 + 0.3
LP, LF, LH, WJ = 0.75 * L, 0.254, 0.1524, 0.15
MF, MH, MJ = 1.013, 0.416, 3.8


def _static(R: np.ndarray, n: int = 7, rate: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) / rate
    T = make_pose(np.broadcast_to(R, (n, 3, 3)), np.broadcast_to([0.1, 0.2, 1.3], (n, 3)))
    return t, T


# -- model numbers ---------------------------------------------------------------------------
def test_model_mass_and_jug() -> None:
    m = ProsthesisModel.for_activity(Activity.JJ, L)
    assert m.mass == pytest.approx(PYLON_MASS + MF + MH, rel=1e-14)
    assert m.mass == pytest.approx(1.84335175, rel=1e-12)          # paper: "~1.8 kg"
    jl = ProsthesisModel.for_activity("JL", L)
    assert jl.jug and jl.elbow_flexion == 0.0
    assert jl.mass - m.mass == pytest.approx(MJ, rel=1e-14)         # paper: "~5.6 kg" with jug
    assert jl.g == 9.81 and ProsthesisModel.for_activity("JL", L, g=9.8).g == 9.8


@pytest.mark.parametrize(("activity", "deg"), [("JJ", 45), ("JL", 0), ("JO", 90), ("IR", 90),
                                               ("GENERIC", 90)])
def test_elbow_flexion_per_activity(activity: str, deg: float) -> None:
    m = ProsthesisModel.for_activity(activity, L)
    assert math.degrees(m.elbow_flexion) == pytest.approx(deg)
    # paper's interior angle = 180 - flexion: 135 (JJ), 180 (JL), 90 (JO, IR)
    f = m.forearm_direction
    assert f[0] == 0 and f[1] >= 0 and math.degrees(math.acos(-f[2])) == pytest.approx(deg)


def test_com_straight_arm_and_jug() -> None:
    m = ProsthesisModel(L, elbow_flexion=0.0)
    z = (PYLON_MASS * LP / 2 + MF * (LP + LF / 2) + MH * (LP + LF + LH / 2)) / m.mass
    assert np.allclose(m.com, [0, 0, -z], atol=CLOSED_FORM)
    assert np.allclose(m.com_from_gh, [0, 0, -z - 0.25 * L], atol=CLOSED_FORM)
    jl = ProsthesisModel.for_activity("JL", L)
    zj = (z * m.mass + MJ * (LP + LF + LH / 2 + WJ / 2)) / jl.mass
    assert np.allclose(jl.com, [0, 0, -zj], atol=CLOSED_FORM)


def test_com_flexed_lies_anterior() -> None:
    m = ProsthesisModel.for_activity("JO", L)
    cy = (MF * LF / 2 + MH * (LF + LH / 2)) / m.mass
    assert np.allclose(m.com, [0, cy, -(PYLON_MASS * LP / 2 + (MF + MH) * LP) / m.mass])


@pytest.mark.parametrize("activity", ["JJ", "JL", "JO", "IR"])
def test_inertia_matches_pinocchio_composition(activity: str) -> None:
    m = ProsthesisModel.for_activity(activity, L)
    total = pin.Inertia.Zero()
    for s in m.segments():
        cyl = pin.Inertia.FromCylinder(s.mass, s.diameter / 2, s.length)
        total = total + pin.SE3(s.R, s.com).act(cyl)
    inertia = m.inertia
    assert total.mass == pytest.approx(m.mass, rel=1e-14)
    assert np.allclose(total.lever, m.com, atol=CHAIN)
    assert np.allclose(total.inertia, inertia, rtol=1e-12, atol=CLOSED_FORM)
    assert np.allclose(inertia, inertia.T) and np.all(np.linalg.eigvalsh(inertia) > 0)
    assert np.all(np.linalg.eigvalsh(m.inertia_interface) > 0)


def test_straight_arm_axial_inertia_is_sum_of_cylinders() -> None:
    m = ProsthesisModel(L, elbow_flexion=0.0)
    izz = PYLON_MASS * 0.030**2 / 2 + MF * 0.0381**2 / 2 + MH * 0.027**2 / 2
    assert m.inertia[2, 2] == pytest.approx(izz, rel=1e-12)
    assert m.inertia_interface[2, 2] == pytest.approx(izz, rel=1e-12)


def test_model_validation() -> None:
    with pytest.raises(InputFormatError):
        ProsthesisModel(-0.3)
    with pytest.raises(InputFormatError):
        ProsthesisModel(0.3, elbow_flexion=4.0)
    with pytest.raises(InputFormatError):
        ProsthesisModel.for_activity("dance", 0.3)


# -- pinocchio: free-flyer RNEA on the same kinematics ---------------------------------------
def _pin_model(m: ProsthesisModel) -> tuple[pin.Model, pin.Data]:
    """One free-flyer joint at the interface, each cylinder appended at its own placement."""
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "interface")
    for s in m.segments():
        model.appendBodyToJoint(jid, pin.Inertia.FromCylinder(s.mass, s.diameter / 2, s.length),
                                pin.SE3(s.R, s.com))
    model.gravity = pin.Motion(np.array([0.0, 0.0, -m.g, 0.0, 0.0, 0.0]))
    return model, model.createData()


def _random_motion(rng: np.random.Generator, n: int = 150, nonuniform: bool = False
                   ) -> tuple[np.ndarray, np.ndarray]:
    if nonuniform:
        t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.003, 0.007, n - 1))])
    else:
        t = np.arange(n) / 200.0
    k = rng.uniform(0.5, 3.0, size=(3, 3))        # frequencies, Hz
    ph = rng.uniform(0, 2 * np.pi, size=(3, 3))
    amp = np.array([1.2, 0.8, 1.5])
    rv = (amp * np.sin(2 * np.pi * k[0] * t[:, None] + ph[0])
          + 0.3 * np.sin(2 * np.pi * k[1] * t[:, None] + ph[1]))
    p = np.array([0.0, 0.0, 1.4]) + 0.2 * np.sin(2 * np.pi * k[2] * t[:, None] + ph[2])
    return t, make_pose(exp_so3(rv), p)


@pytest.mark.parametrize(("activity", "nonuniform"), [("JJ", False), ("JL", False),
                                                      ("JO", True), ("IR", False)])
def test_matches_pinocchio_rnea(rng: np.random.Generator, activity: str,
                                nonuniform: bool) -> None:
    m = ProsthesisModel.for_activity(activity, 0.31)
    t, T = _random_motion(rng, nonuniform=nonuniform)
    loads = interface_loads(t, T, m)
    kin = kinematics(Trajectory(times=t, T_lab_humerus=T))
    model, data = _pin_model(m)
    h = m.interface_offset
    tau = np.empty((len(t), 6))
    for i in range(len(t)):
        R, p = T[i, :3, :3], T[i, :3, 3]
        w, al = kin.w_lab[i], kin.alpha_lab[i]
        rh = R @ h
        p_o = p + rh                                               # interface point, lab
        v_o = kin.v_lab[i] + np.cross(w, rh)
        a_o = kin.a_lab[i] + np.cross(al, rh) + np.cross(w, np.cross(w, rh))
        vb = np.concatenate([R.T @ v_o, R.T @ w])
        ab = np.concatenate([R.T @ a_o - np.cross(R.T @ w, R.T @ v_o), R.T @ al])  # spatial
        q = pin.SE3ToXYZQUAT(pin.SE3(R, p_o))
        tau[i] = pin.rnea(model, data, q, vb, ab)
    scale_f = np.abs(tau[:, :3]).max()
    scale_m = np.abs(tau[:, 3:]).max()
    err_f = np.abs(loads.force_body - tau[:, :3]).max() / scale_f
    err_m = np.abs(loads.moment_body - tau[:, 3:]).max() / scale_m
    print(f"{activity}: max relative error vs pinocchio F {err_f:.2e}, M {err_m:.2e}")
    assert err_f < 1e-9 and err_m < 1e-9
    assert np.allclose(loads.axial_force, tau[:, 2], rtol=0, atol=1e-9 * scale_f)
    assert np.allclose(loads.bending_moment, np.hypot(tau[:, 3], tau[:, 4]),
                       rtol=0, atol=1e-9 * scale_m)
    assert np.allclose(loads.torsional_moment, tau[:, 5], rtol=0, atol=1e-9 * scale_m)
    # lab quantities are the body ones rotated
    R = T[:, :3, :3]
    assert np.allclose(loads.force_lab, np.einsum("nij,nj->ni", R, tau[:, :3]),
                       atol=1e-9 * scale_f)
    assert np.allclose(loads.moment_lab, np.einsum("nij,nj->ni", R, tau[:, 3:]),
                       atol=1e-9 * scale_m)


# -- closed-form sanity cases (kinematics.md §6.5) --------------------------------------------
def test_static_hanging_arm() -> None:
    m = ProsthesisModel(L, elbow_flexion=0.0)
    loads = interface_loads(*_static(np.eye(3)), m)
    assert np.allclose(loads.force_body, [0, 0, m.mass * G], atol=1e-12)
    assert np.allclose(loads.axial_force, m.mass * G, atol=1e-12)      # bone holds it up: +
    assert np.allclose(loads.bending_moment, 0, atol=1e-12)
    assert np.allclose(loads.torsional_moment, 0, atol=1e-12)
    # rotating about the lab vertical changes nothing
    loads2 = interface_loads(*_static(rot_z(1.1)), m)
    assert np.allclose(loads2.force_body, loads.force_body, atol=1e-12)
    assert np.allclose(loads2.force_lab, [0, 0, m.mass * G], atol=1e-12)


def test_static_hanging_flexed_arm_bends_but_does_not_twist() -> None:
    m = ProsthesisModel.for_activity("JJ", L)
    loads = interface_loads(*_static(np.eye(3)), m)
    assert np.allclose(loads.axial_force, m.mass * G)
    assert np.allclose(loads.bending_moment, m.mass * G * abs(m.com[1]))
    assert np.allclose(loads.torsional_moment, 0, atol=1e-12)


def test_static_horizontal_arm() -> None:
    m = ProsthesisModel(L, elbow_flexion=0.0)
    R = rot_y(np.pi / 2)                        # shaft along lab +x, anterior axis horizontal
    loads = interface_loads(*_static(R), m)
    assert np.allclose(loads.axial_force, 0, atol=1e-12)
    assert np.allclose(loads.bending_moment, m.mass * G * np.linalg.norm(m.com), rtol=1e-12)
    assert np.allclose(loads.torsional_moment, 0, atol=1e-12)
    assert np.allclose(loads.force_lab, [0, 0, m.mass * G], atol=1e-12)


def test_flexed_forearm_adds_torsion_in_horizontal_pose() -> None:
    m = ProsthesisModel.for_activity("JO", L)   # 90°: forearm points anterior
    R = rot_y(np.pi / 2)
    loads = interface_loads(*_static(R), m)
    cy = (MF * LF / 2 + MH * (LF + LH / 2)) / m.mass
    assert np.allclose(np.abs(loads.torsional_moment), m.mass * G * cy, rtol=1e-12)
    assert np.allclose(loads.axial_force, 0, atol=1e-12)
    # forearm pointing up instead (humerus y along lab +z): no torsion, more bending lever
    R_up = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0.0]])    # columns x, y, z of the humerus
    loads_up = interface_loads(*_static(R_up), m)
    assert np.allclose(loads_up.torsional_moment, 0, atol=1e-12)


@pytest.mark.parametrize("activity", ["JL", "JO", "JJ"])
def test_pure_axial_rotation_from_rest(activity: str) -> None:
    m = ProsthesisModel.for_activity(activity, L)
    alpha0 = 25.0                                 # rad/s²
    t = np.arange(21) / 200.0
    theta = 0.5 * alpha0 * t**2                   # from rest, about the (vertical) shaft axis
    T = make_pose(rot_z(theta), np.broadcast_to([0.0, 0.0, 1.2], (len(t), 3)))
    loads = interface_loads(t, T, m)
    assert np.allclose(loads.torsional_moment, m.inertia_interface[2, 2] * alpha0, rtol=1e-9)
    if activity == "JL":      # on-axis CoM: I_zz about the CoM is the one about the bone axis
        assert np.allclose(loads.torsional_moment, m.inertia[2, 2] * alpha0, rtol=1e-9)
        assert np.allclose(loads.force_body, [0, 0, m.mass * G], atol=1e-9)


def test_gravity_override_scales_static_load() -> None:
    m = ProsthesisModel(L, elbow_flexion=0.0, g=9.8)
    loads = interface_loads(*_static(np.eye(3)), m)
    assert np.allclose(loads.axial_force, m.mass * 9.8)


def test_input_errors() -> None:
    m = ProsthesisModel(L)
    t, T = _static(np.eye(3), n=2)
    with pytest.raises(KinematicsError):
        interface_loads(t, T, m)
    t, T = _static(np.eye(3))
    with pytest.raises(InputFormatError):
        trajectory_loads(Trajectory(times=t, T_lab_humerus=T))
    traj = Trajectory(times=t, T_lab_humerus=T, humerus_length=L, activity="JL")
    assert np.allclose(trajectory_loads(traj).axial_force,
                       ProsthesisModel.for_activity("JL", L).mass * G)


# -- real data -------------------------------------------------------------------------------
def _independent_loads(traj: Trajectory, m: ProsthesisModel) -> tuple[np.ndarray, np.ndarray]:
    """(force, moment) in humerus axes at frames 2..N-3 by a second, independent route: ω_body
    from central differences of the rotation matrices (skew part of Rᵀ dR/dt), α_body and the
    GH acceleration by central/second differences, then Newton–Euler written out here."""
    h = float(np.mean(np.diff(traj.times)))
    R, p = traj.T_lab_humerus[:, :3, :3], traj.T_lab_humerus[:, :3, 3]
    Wb = np.swapaxes(R[1:-1], 1, 2) @ ((R[2:] - R[:-2]) / (2 * h))
    w = vee(0.5 * (Wb - np.swapaxes(Wb, 1, 2)))
    alpha = (w[2:] - w[:-2]) / (2 * h)
    a_lab = (p[2:] - 2 * p[1:-1] + p[:-2]) / h**2
    Rc, w = R[2:-2], w[1:-1]
    a_body = np.einsum("nji,nj->ni", Rc, a_lab[1:-1])
    r = m.interface_offset + m.com
    a_com = a_body + np.cross(alpha, r) + np.cross(w, np.cross(w, r))
    force = m.mass * (a_com + m.g * Rc[:, 2, :])
    moment = alpha @ m.inertia + np.cross(w, w @ m.inertia) + np.cross(m.com, force)
    return force, moment


def test_cmu_jumping_jacks_peak_loads() -> None:
    """The bundled CMU 14_14 jumping jacks (0-3.8 s, 200 Hz, smoothed): peak loads against the
    independent route above. Both differentiate with second-order schemes whose truncation
    error is ≈ (2π f h)²/6 of a component at f; the smoothed trial holds nothing above ≈ 6 Hz,
    so at h = 5 ms the two peaks agree to (2π·6·0.005)²/6 ≈ 0.6 %: asserted at 1 %.
    (Measured 0.06 % for the bending peak of 20.9 N·m.)"""
    from humrep_lab.demo import bundled_trial

    traj = smooth_gaussian(resample(window(read_trajectory(bundled_trial(), side="right"),
                                           0.0, 3.8), 200.0))
    assert traj.humerus_length is not None
    m = ProsthesisModel.for_activity(Activity.JJ, traj.humerus_length)
    loads = interface_loads(traj.times, traj.T_lab_humerus, m)
    pk = loads.peaks()
    force, moment = _independent_loads(traj, m)
    assert pk["bending_moment_max"] == pytest.approx(
        np.hypot(moment[:, 0], moment[:, 1]).max(), rel=0.01)
    assert pk["torsional_moment_peak"] == pytest.approx(np.abs(moment[:, 2]).max(), rel=0.01)
    assert pk["axial_force_peak"] == pytest.approx(np.abs(force[:, 2]).max(), rel=0.01)
    # and physically plausible: above the static weight, below Drew et al.'s peaks across
    # activities (175 N, 58, 57 N·m)
    assert m.mass * G < pk["axial_force_peak"] < 175.0
    assert pk["bending_moment_max"] < 58.0 and pk["torsional_moment_peak"] < 57.0
    assert np.all(np.isfinite(loads.force_body)) and np.all(np.isfinite(loads.moment_body))


# -- kinetic_errors --------------------------------------------------------------------------
def _synthetic_loads(t: np.ndarray, scale: float = 1.0, offset_f: float = 0.0,
                     offset_m: float = 0.0) -> Loads:
    w = 2 * np.pi * 1.3
    f = np.stack([3 * np.sin(w * t), 2 * np.cos(w * t), 20 + 40 * np.sin(w * t + 0.4)], 1)
    mo = np.stack([5 * np.sin(w * t), 4 + 6 * np.cos(2 * w * t), 8 * np.sin(w * t - 1.0)], 1)
    f = scale * f + [0, 0, offset_f]
    mo = scale * mo + [0, 0, offset_m]
    return Loads(times=t, force_body=f, moment_body=mo, force_lab=f, moment_lab=mo)


def test_errors_identical_are_zero() -> None:
    t = np.arange(800) / 200.0
    d = _synthetic_loads(t)
    e = kinetic_errors(d, d)
    assert set(e) == set(QUANTITIES)
    for s in e.values():
        assert s["mae"] == 0 and s["error_at_peak"] == 0 and s["mae_pct"] == 0
        assert s["error_at_peak_pct"] == 0 and s["top_errors"] == [0.0] * len(s["top_errors"])
        assert s["span"] > 0 and len(s["top_times"]) == 5


def test_errors_known_scale_and_offset() -> None:
    t = np.arange(800) / 200.0
    d = _synthetic_loads(t)
    s = 0.9
    e = kinetic_errors(d, _synthetic_loads(t, scale=s))
    for name in QUANTITIES:
        x = d.scalar(name)
        span = x.max() if name == "bending_moment" else x.max() - x.min()
        assert e[name]["mae"] == pytest.approx((1 - s) * np.abs(x).mean(), rel=1e-12)
        assert e[name]["error_at_peak"] == pytest.approx((1 - s) * np.abs(x).max(), rel=1e-12)
        assert e[name]["error_at_peak_pct"] == pytest.approx(
            100 * (1 - s) * np.abs(x).max() / span, rel=1e-12)
        assert e[name]["peak_time"] == pytest.approx(t[np.argmax(np.abs(x))])
    c = 2.5
    e = kinetic_errors(d, _synthetic_loads(t, offset_f=c, offset_m=-c))
    for name in ("axial_force", "torsional_moment"):
        x = d.scalar(name)
        assert e[name]["mae"] == pytest.approx(c, rel=1e-12)
        assert e[name]["mean"] == pytest.approx(-c if name == "axial_force" else c, rel=1e-12)
        assert e[name]["error_at_peak"] == pytest.approx(c, rel=1e-12)
        assert e[name]["error_at_max"] == pytest.approx(c, rel=1e-12)
        assert e[name]["error_at_min"] == pytest.approx(c, rel=1e-12)
        assert e[name]["mae_pct"] == pytest.approx(100 * c / (x.max() - x.min()), rel=1e-12)
        assert e[name]["top_errors"] == pytest.approx([c] * 5, rel=1e-12)
    assert e["bending_moment"]["mae"] == pytest.approx(0, abs=1e-12)


def test_errors_window_and_interpolation() -> None:
    t = np.arange(800) / 200.0
    d = _synthetic_loads(t)
    e = kinetic_errors(d, _synthetic_loads(t, offset_f=1.0), window=(100, 300))
    assert e["axial_force"]["n_frames"] == 200
    assert e["axial_force"]["t_start"] == pytest.approx(0.5)
    ax = d.axial_force[100:300]
    assert e["axial_force"]["span"] == pytest.approx(ax.max() - ax.min())
    # a load linear in time is interpolated exactly; frames outside the achieved span drop out
    lin = Loads(times=t, force_body=np.stack([t, 2 * t, 3 * t + 1], 1),
                moment_body=np.stack([t, -t, t], 1), force_lab=np.zeros((800, 3)),
                moment_lab=np.zeros((800, 3)))
    t2 = np.arange(0.1, 3.0, 1 / 120.0)
    lin2 = Loads(times=t2, force_body=np.stack([t2, 2 * t2, 3 * t2 + 1], 1),
                 moment_body=np.stack([t2, -t2, t2], 1), force_lab=np.zeros((len(t2), 3)),
                 moment_lab=np.zeros((len(t2), 3)))
    e = kinetic_errors(lin, lin2)
    n_in = int(np.sum((t >= t2[0]) & (t <= t2[-1])))
    for s in e.values():
        assert s["n_frames"] == n_in
        assert s["max_abs"] == pytest.approx(0, abs=1e-12)
    with pytest.raises(InputFormatError):
        kinetic_errors(d, d, window=(300, 100))


def test_errors_on_noisy_achieved_motion(rng: np.random.Generator) -> None:
    """A realistic use: achieved = desired motion + small pose noise, re-smoothed."""
    t, T = _random_motion(rng, n=400)
    m = ProsthesisModel.for_activity("JJ", 0.3)
    desired = interface_loads(t, T, m)
    T2 = T.copy()
    T2[:, :3, 3] += 2e-4 * rng.normal(size=(len(t), 3))
    achieved = interface_loads(t, T2, m)
    e = kinetic_errors(desired, achieved, window=(10, 390), activity="JJ")
    for s in e.values():
        assert 0 < s["mae_pct"] < 100 and np.isfinite(s["error_at_peak_pct"])
