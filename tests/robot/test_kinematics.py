"""Vectorized FK and Jacobians against pinocchio (the independent reference) and finite
differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from humrep_lab.geometry import log_so3
from humrep_lab.robot import fanuc_to_urdf, fk, jacobian, m20ia
from humrep_lab.robot.kinematics import joint_frames
from humrep_lab.robot.reference import pinocchio_fk, pinocchio_model
from tests.tolerances import FK_CHAIN

MODEL = m20ia()


def random_joints(rng: np.random.Generator, n: int) -> np.ndarray:
    """Joint vectors (URDF) drawn uniformly inside the controller-convention limits."""
    return fanuc_to_urdf(rng.uniform(MODEL.limits.lower, MODEL.limits.upper, (n, 6)))


def test_fk_matches_pinocchio_on_10000_configurations(rng):
    q = random_joints(rng, 10_000)
    T = fk(MODEL, q)
    T_pin = pinocchio_fk(q)
    assert np.abs(T[:, :3, 3] - T_pin[:, :3, 3]).max() < 1e-12
    assert np.abs(log_so3(np.swapaxes(T_pin[:, :3, :3], 1, 2) @ T[:, :3, :3])).max() < 1e-12


def test_fk_known_poses():
    # zero pose: tool0 at X 1085, Z 1040 mm in base, z along +x (fanuc.md §3.3)
    T0 = fk(MODEL, np.zeros(6))
    np.testing.assert_allclose(T0[:3, 3], [1.085, 0.0, 1.040], atol=1e-12)
    np.testing.assert_allclose(T0[:3, 2], [1.0, 0.0, 0.0], atol=1e-12)
    # FANUC (0, 30, 0, 0, -90, 0): flange at X 1380, Z 834 mm with the tool down (fanuc.md §3.4)
    T1 = fk(MODEL, fanuc_to_urdf(np.radians([0, 30, 0, 0, -90, 0])))
    np.testing.assert_allclose(T1[:3, 3] * 1000, [1380.0, 0.0, 834.0], atol=0.6)
    np.testing.assert_allclose(T1[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)
    # FANUC (0, 30, -30, 0, 0, 0): forearm 30° below horizontal, X 1480, Z 433 mm
    T2 = fk(MODEL, fanuc_to_urdf(np.radians([0, 30, -30, 0, 0, 0])))
    np.testing.assert_allclose(T2[:3, 3] * 1000, [1480.0, 0.0, 433.0], atol=0.6)


def test_fk_shapes_and_tip_offset(rng):
    q = random_joints(rng, 5)
    assert fk(MODEL, q[0]).shape == (4, 4)
    assert fk(MODEL, q.reshape(5, 1, 6)).shape == (5, 1, 4, 4)
    assert fk(MODEL, np.zeros((0, 6))).shape == (0, 4, 4)
    tip = np.eye(4)
    tip[:3, 3] = [0.0, 0.05, 0.2]
    np.testing.assert_allclose(fk(MODEL, q, tip), fk(MODEL, q) @ tip, atol=FK_CHAIN)
    with pytest.raises(ValueError, match=r"q: expected \(\.\.\., 6\)"):
        fk(MODEL, np.zeros(5))


def test_fk_returns_fresh_arrays(rng):
    q = random_joints(rng, 3)
    a = fk(MODEL, q)
    b = fk(MODEL, q)
    a[...] = 0.0
    assert np.abs(b[:, 3, 3] - 1.0).max() == 0.0


def test_joint_frames_last_entry_is_fk(rng):
    q = random_joints(rng, 50)
    Rs, ps = joint_frames(MODEL, q)
    T = fk(MODEL, q)
    np.testing.assert_allclose(Rs[:, 6], T[:, :3, :3], atol=FK_CHAIN)
    np.testing.assert_allclose(ps[:, 6], T[:, :3, 3], atol=FK_CHAIN)


@pytest.mark.parametrize(
    ("frame", "pin_frame"),
    [("local", "LOCAL"), ("local_world_aligned", "LOCAL_WORLD_ALIGNED"), ("world", "WORLD")],
)
def test_jacobian_matches_pinocchio(rng, frame, pin_frame):
    q = random_joints(rng, 300)
    J = jacobian(MODEL, q, frame=frame)
    pm = pinocchio_model()
    data = pm.createData()
    fid, bid = pm.getFrameId("tool0"), pm.getFrameId("base")
    rf = getattr(pin.ReferenceFrame, pin_frame)
    worst = 0.0
    for k in range(len(q)):
        pin.computeJointJacobians(pm, data, q[k])
        pin.updateFramePlacements(pm, data)
        Jp = pin.getFrameJacobian(pm, data, fid, rf)
        if frame == "world":
            # pinocchio's WORLD is about the base_link origin; ours about the `base` origin
            Jp = pin.SE3(data.oMf[bid]).toActionMatrixInverse() @ Jp
        worst = max(worst, np.abs(J[k] - Jp).max())
    assert worst < 1e-12, f"max |J - J_pin| = {worst:.3e}"


def test_jacobian_of_tip_frame_matches_finite_differences(rng):
    tip = np.eye(4)
    tip[:3, 3] = [0.02, -0.03, 0.25]
    q = random_joints(rng, 20)
    J = jacobian(MODEL, q, frame="local_world_aligned", T_tool0_tip=tip)
    h = 1e-6
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        Tp, Tm = fk(MODEL, q + dq, tip), fk(MODEL, q - dq, tip)
        v = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
        w = log_so3(Tp[:, :3, :3] @ np.swapaxes(Tm[:, :3, :3], 1, 2)) / (2 * h)
        np.testing.assert_allclose(J[:, :3, i], v, atol=1e-8)
        np.testing.assert_allclose(J[:, 3:, i], w, atol=1e-8)


def test_jacobian_rejects_unknown_frame():
    with pytest.raises(ValueError, match="frame: expected"):
        jacobian(MODEL, np.zeros(6), frame="body")  # type: ignore[arg-type]
