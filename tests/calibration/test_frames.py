"""Frame identification (T_R_OT and T_EE_HS together) on constructed captures with a known
answer: Jacobian against finite differences, exact noiseless recovery from markers and from
poses, accuracy and honest uncertainty under noise, robustness to outliers, refusal of
degenerate motion with the reason, accept/reject against the thresholds."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.calibration.frames import (
    CalibrationError,
    DegenerateMotionError,
    FrameSettings,
    _jacobian,
    _predict,
    frame_errors,
    identify_frames,
    right_jacobian,
)
from humrep_lab.calibration.simcapture import simulate_capture
from humrep_lab.geometry import exp_so3, inv
from humrep_lab.robot import fk, m20ia

MODEL = m20ia()


def capture(plan, truth, rng, noise, frames=10):
    return simulate_capture(plan.q, truth, rng, frames_per_station=frames, noise_m=noise)


def test_right_jacobian_first_order(rng):
    for _ in range(5):
        w = rng.normal(size=3)
        d = 1e-7 * rng.normal(size=3)
        lhs = exp_so3(w + d)
        rhs = exp_so3(w) @ exp_so3(right_jacobian(w) @ d)
        assert np.abs(lhs - rhs).max() < 1e-12        # second order: |d|^2 ~ 1e-14


def test_jacobian_matches_finite_differences(rng, plan, truth):
    A = fk(MODEL, plan.q[:5])
    P = truth.scene.hemisphere.markers_m
    RZ0, RX0 = truth.T_R_OT[:3, :3], truth.T_EE_HS[:3, :3]
    p = np.concatenate([0.1 * rng.normal(size=3), truth.T_R_OT[:3, 3],
                        0.1 * rng.normal(size=3), truth.T_EE_HS[:3, 3]])
    _, RZ, RX, d, _, RA = _predict(p, RZ0, RX0, A, P)
    J = _jacobian(p, RZ0, RX0, A, P, RZ, RX, d, RA).reshape(-1, 12)
    h = 1e-6
    num = np.empty_like(J)
    for k in range(12):
        e = np.zeros(12)
        e[k] = h
        num[:, k] = ((_predict(p + e, RZ0, RX0, A, P)[0] - _predict(p - e, RZ0, RX0, A, P)[0])
                     .ravel() / (2 * h))
    # central differences: truncation ~h^2 * |y'''| (lever arms ~3 m) and rounding ~eps/h
    assert np.abs(J - num).max() < 1e-8


@pytest.mark.parametrize("use", ["markers", "poses"])
def test_noiseless_exact(rng, plan, truth, use):
    cap = capture(plan, truth, rng, 0.0, frames=1)
    A = fk(MODEL, cap.q)
    kw = ({"markers_OT": cap.markers_OT, "markers_HS": cap.markers_HS} if use == "markers"
          else {"T_OT_HS": cap.T_OT_HS})
    r = identify_frames(A, **kw)
    for est, true in ((r.T_R_OT, truth.T_R_OT), (r.T_EE_HS, truth.T_EE_HS)):
        dt, dr = frame_errors(est, true)
        assert dt < 1e-9 and dr < 1e-9          # 3 m lever arms, condition ~1e2: ~1e-12
    assert r.rms_m < 1e-9 and r.accepted
    for key, val in r.checks.items():
        assert val < 1e-12, key


def test_noise_meets_goal_and_uncertainty_is_honest(rng, plan, truth):
    """0.1 mm marker noise: within 0.2 mm and 0.1 deg of truth (the issue's goal), the error
    within 4 reported sigmas, and the residual RMS ≈ the noise. The noise is 0.1 mm per
    coordinate (a 3D RMS of sqrt(3)·0.1 mm, the simulated tracker's measure): stricter than
    0.1 mm 3D RMS."""
    noise = np.sqrt(3) * 1e-4
    for _ in range(3):
        cap = capture(plan, truth, rng, noise)
        r = identify_frames(fk(MODEL, cap.q), markers_OT=cap.markers_OT,
                            markers_HS=cap.markers_HS)
        assert r.accepted, r.reasons
        assert r.rms_m == pytest.approx(noise, rel=0.1)
        for (est, true), k in (((r.T_R_OT, truth.T_R_OT), 0), ((r.T_EE_HS, truth.T_EE_HS), 6)):
            dt, dr = frame_errors(est, true)
            assert dt < 2e-4 and np.degrees(dr) < 0.1
            assert dt < 4 * np.linalg.norm(r.sigma[k + 3:k + 6]) + 1e-12
            assert dr < 4 * np.linalg.norm(r.sigma[k:k + 3]) + 1e-12


def test_refinement_beats_closed_form(rng, plan, truth):
    errs = []
    for _ in range(4):
        cap = capture(plan, truth, rng, 3e-4)
        r = identify_frames(fk(MODEL, cap.q), T_OT_HS=cap.T_OT_HS, markers_OT=cap.markers_OT,
                            markers_HS=cap.markers_HS)
        errs.append([frame_errors(r.T_R_OT, truth.T_R_OT)[0],
                     frame_errors(r.closed_form.Z, truth.T_R_OT)[0]])
        assert r.rms_m <= r.closed_form_rms_m + 1e-12
    e = np.array(errs)
    assert e[:, 0].mean() < e[:, 1].mean()


def test_outliers_are_down_weighted(rng, plan, truth):
    cap = capture(plan, truth, rng, 1e-4)
    Y = cap.markers_OT.copy()
    seen = np.argwhere(np.isfinite(Y[..., 0]))
    bad = seen[rng.choice(len(seen), 20, replace=False)]
    Y[bad[:, 0], bad[:, 1]] += rng.normal(size=(20, 3)) * 0.005     # 5 mm reflections
    A = fk(MODEL, cap.q)
    robust = identify_frames(A, markers_OT=Y, markers_HS=cap.markers_HS)
    plain = identify_frames(A, markers_OT=Y, markers_HS=cap.markers_HS,
                            settings=FrameSettings(loss="linear"))
    e_r = frame_errors(robust.T_R_OT, truth.T_R_OT)[0]
    e_p = frame_errors(plain.T_R_OT, truth.T_R_OT)[0]
    assert e_r < 2e-4 and e_r < e_p


def test_degenerate_one_axis_is_refused(truth, rng):
    q = np.zeros((12, 6))
    q[:, 1], q[:, 2], q[:, 4] = 0.17, -0.35, 0.52
    q[:, 0] = np.linspace(-0.5, 0.5, 12)          # J1 sweep only (the study's J1 move)
    cap = simulate_capture(q, truth, rng, frames_per_station=2, noise_m=1e-4)
    with pytest.raises(DegenerateMotionError, match="one axis"):
        identify_frames(fk(MODEL, cap.q), markers_OT=cap.markers_OT, markers_HS=cap.markers_HS)


def test_small_rotation_and_too_few_poses_are_refused(truth, rng, plan):
    q = plan.q[:1] + np.radians(2.0) * rng.normal(size=(8, 6))
    cap = simulate_capture(q, truth, rng, frames_per_station=2, noise_m=1e-4)
    with pytest.raises(DegenerateMotionError, match="at most"):
        identify_frames(fk(MODEL, cap.q), T_OT_HS=cap.T_OT_HS)
    cap = simulate_capture(plan.q[:4], truth, rng, frames_per_station=5, noise_m=1e-4)
    with pytest.raises(DegenerateMotionError, match="distinct robot poses"):
        identify_frames(fk(MODEL, cap.q), T_OT_HS=cap.T_OT_HS)


def test_thresholds_reject_with_reasons(rng, plan, truth):
    cap = capture(plan, truth, rng, 5e-4)
    r = identify_frames(fk(MODEL, cap.q), markers_OT=cap.markers_OT, markers_HS=cap.markers_HS,
                        settings=FrameSettings(max_rms_m=1e-4, max_sigma_rotation_deg=1e-4))
    assert not r.accepted
    assert any("residual RMS" in x for x in r.reasons)
    assert any("rotation uncertainty" in x for x in r.reasons)
    d = r.to_dict()
    assert d["accepted"] is False and len(d["sigma"]) == 12 and d["settings"]["max_rms_m"] == 1e-4


def test_pose_input_matches_inverse_chain(rng, plan, truth):
    """The identified frames close the chain: T_R_OT T_OT_HS ≈ T_R_EE T_EE_HS per station."""
    cap = capture(plan, truth, rng, 1e-4, frames=5)
    A = fk(MODEL, cap.q)
    r = identify_frames(A, T_OT_HS=cap.T_OT_HS)
    E = inv(A @ r.T_EE_HS) @ r.T_R_OT @ cap.T_OT_HS
    assert np.nanmax(np.abs(E[:, :3, 3])) < 1e-3


def test_unmodelled_joint_offsets_are_flagged_then_identified(rng, plan, truth):
    """The robot's joint zeros off by 0.04-0.06 deg: the frames-only fit leaves residuals above
    the tracker's own scatter at rest and is rejected with that reason; identifying the J2..J5
    offsets recovers them (within 4 sigma) and brings the frames back within the goal."""
    from dataclasses import replace

    off = np.radians([0.0, 0.05, -0.04, 0.06, 0.05, 0.0])
    t = replace(truth, joint_offsets=off)
    cap = simulate_capture(plan.q, t, rng, frames_per_station=10, noise_m=1e-4)
    A = fk(MODEL, cap.q)
    plain = identify_frames(A, markers_OT=cap.markers_OT, markers_HS=cap.markers_HS)
    assert not plain.accepted and plain.model_ratio > 1.05
    assert any("scatter at rest" in x for x in plain.reasons)
    assert frame_errors(plain.T_R_OT, t.T_R_OT)[0] > 5e-4
    r = identify_frames(A, markers_OT=cap.markers_OT, markers_HS=cap.markers_HS, q=cap.q,
                        settings=FrameSettings(joint_offsets=(2, 3, 4, 5)))
    assert r.accepted, r.reasons
    assert r.model_ratio < 1.01 and not r.joint_offsets_not_identifiable
    for j in (2, 3, 4, 5):
        assert abs(r.joint_offsets[f"J{j}"] - off[j - 1]) < 4 * r.joint_offset_sigma[f"J{j}"]
    for est, true in ((r.T_R_OT, t.T_R_OT), (r.T_EE_HS, t.T_EE_HS)):
        dt, dr = frame_errors(est, true)
        assert dt < 2e-4 and np.degrees(dr) < 0.1


def test_joint_offsets_not_identifiable_are_reported_not_fitted(rng, truth):
    """Wrist-only motion (J1-J3 fixed): J2's and J3's zeros are a fixed rotation of everything
    after them, indistinguishable from T_R_OT, so they are reported and left at zero."""
    base = np.radians([0.0, 10.0, -20.0, 0.0, 30.0, 0.0])
    q = np.tile(base, (12, 1))
    q[:, 3] += np.radians(np.tile([-30.0, 0.0, 30.0], 4))
    q[:, 4] += np.radians(np.repeat([-25.0, -5.0, 15.0, 35.0], 3))
    q[:, 5] += np.radians(np.linspace(-120, 120, 12))
    cap = simulate_capture(q, truth, rng, frames_per_station=3, noise_m=1e-4)
    r = identify_frames(fk(MODEL, cap.q), markers_OT=cap.markers_OT, markers_HS=cap.markers_HS,
                        q=cap.q, settings=FrameSettings(joint_offsets=(2, 3)))
    assert set(r.joint_offsets_not_identifiable) == {"J2", "J3"} and not r.joint_offsets
    assert np.isinf(list(r.joint_offsets_not_identifiable.values())).all()
    assert frame_errors(r.T_R_OT, truth.T_R_OT)[0] < 5e-4     # a weak 12-station plan


def test_joint_offset_settings_refuse_j1_j6():
    for j in (1, 6):
        with pytest.raises(CalibrationError, match=f"J{j} cannot be identified"):
            FrameSettings(joint_offsets=(j,))
