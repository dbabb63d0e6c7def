"""Left arms mirrored into the right-arm convention: a left arm built anatomically as the mirror
image of a right arm comes back as that right arm, and its axial rotation keeps its sign."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import log_so3, make_pose, rot_z
from humrep_lab.motion.mirror import mirror_to_right
from humrep_lab.motion.trajectory import Trajectory

# z-up lab; the subject faces +x, so the subject's right is -y. ISB thorax: X fwd, Y up, Z right
THORAX_R = np.column_stack([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
# right humerus at rest: x lateral (subject's right), y anterior, z up the shaft
HUM_R0 = np.column_stack([[0, -1.0, 0], [1.0, 0, 0], [0, 0, 1.0]])
S = np.diag([1.0, -1.0, 1.0])          # reflection through the sagittal plane (normal y)


def axial_rate(T: np.ndarray, dt: float) -> np.ndarray:
    """Body-frame angular velocity about the shaft (z), rad/s, between frames."""
    R = T[:, :3, :3]
    return log_so3(np.swapaxes(R[:-1], 1, 2) @ R[1:])[:, 2] / dt


def trials(n: int = 50):
    t = np.arange(n) * 0.01
    theta = 1.5 * t                                              # internal rotation, right arm
    R_right = HUM_R0 @ rot_z(theta)
    p_right = np.c_[0.05 * t, np.full(n, -0.2), 1.4 + 0.1 * t]
    thorax = make_pose(np.broadcast_to(THORAX_R, (n, 3, 3)), np.c_[np.zeros(n), np.zeros(n),
                                                                     np.full(n, 1.3)])
    right = Trajectory(times=t, T_lab_humerus=make_pose(R_right, p_right),
                       T_lab_thorax=thorax, side="right")
    # the mirror-image subject's left arm, built from its anatomical axes (x = y × z: to the
    # subject's right, i.e. medial, as our frame is for every arm)
    z = R_right[:, :, 2] @ S
    y = R_right[:, :, 1] @ S
    R_left = np.stack([np.cross(y, z), y, z], axis=-1)
    left = Trajectory(times=t, T_lab_humerus=make_pose(R_left, p_right @ S),
                      T_lab_thorax=thorax, side="left")
    return right, left


def test_left_arm_axial_rotation_has_the_opposite_sign_until_mirrored():
    right, left = trials()
    assert np.all(axial_rate(right.T_lab_humerus, 0.01) > 0)
    assert np.all(axial_rate(left.T_lab_humerus, 0.01) < 0)          # the raw left arm
    mirrored = mirror_to_right(left)
    assert mirrored.side == "right"
    np.testing.assert_allclose(mirrored.T_lab_humerus, right.T_lab_humerus, atol=1e-12)
    np.testing.assert_allclose(axial_rate(mirrored.T_lab_humerus, 0.01),
                               axial_rate(right.T_lab_humerus, 0.01), atol=1e-9)
    R = mirrored.T_lab_humerus[:, :3, :3]
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)     # proper rotations
    np.testing.assert_allclose(mirrored.T_lab_thorax[:, :3, :3],
                               np.broadcast_to(THORAX_R, R.shape), atol=1e-12)


def test_right_arms_are_unchanged_and_mirroring_needs_a_plane():
    right, left = trials()
    assert mirror_to_right(right) is right
    bare = left.replace(T_lab_thorax=None)
    with pytest.raises(InputFormatError, match="sagittal plane"):
        mirror_to_right(bare)
    np.testing.assert_allclose(mirror_to_right(bare, normal=[0, 1.0, 0]).T_lab_humerus,
                               right.T_lab_humerus, atol=1e-12)


def test_jumping_jacks_left_arm_pools_with_the_right_after_mirroring(cmu_jj, tmp_path, capsys):
    """Jumping jacks are left-right symmetric: the mirrored left arm's axial rotation rate
    follows the right arm's (positive correlation); the raw left arm's runs against it."""
    import json

    from humrep_lab.cli import main
    from humrep_lab.motion.io import read_trajectory

    amc = cmu_jj / "14_14.amc"
    out = tmp_path / "left_as_right.csv"
    assert main(["motion", "convert", str(amc), "--side", "left", "--to-right", "--start", "0",
                 "--end", "3.8", "--out", str(out), "--json"]) == 0
    line = json.loads(capsys.readouterr().out)
    assert line["operations"][0] == "mirror_to_right"
    mirrored = read_trajectory(out)
    right = read_trajectory(amc, side="right")
    left = read_trajectory(amc, side="left")
    n = len(mirrored)
    assert mirrored.side == "right" and n == int(np.sum(right.times <= 3.8 + 1e-9))
    dt = 1.0 / 120.0
    w_right = axial_rate(right.T_lab_humerus[:n], dt)
    w_mirrored = axial_rate(mirrored.T_lab_humerus, dt)
    w_left = axial_rate(left.T_lab_humerus[:n], dt)
    assert np.corrcoef(w_right, w_mirrored)[0, 1] > 0.5
    assert np.corrcoef(w_right, w_left)[0, 1] < -0.5
