"""ISB frames, joint centres and the Kabsch fit on synthetic markers with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.geometry import exp_so3, make_pose
from humrep_lab.geometry.fits import kabsch
from humrep_lab.motion import isb


def _random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    return make_pose(exp_so3(rng.normal(size=(n, 3))), rng.normal(size=(n, 3)))


def _apply(T: np.ndarray, p_local) -> np.ndarray:
    return isb.point_in_frame(T, np.asarray(p_local, dtype=float))


def test_thorax_frame_known_answer(rng):
    # local ISB thorax coordinates (X forward, Y up, Z right), metres
    T = _random_poses(rng, 7)
    IJ, C7 = _apply(T, [0.06, 0, 0]), _apply(T, [-0.10, 0, 0])
    PX, T8 = _apply(T, [0.08, -0.2, 0]), _apply(T, [-0.12, -0.2, 0])
    got = isb.thorax_frame(IJ, PX, C7, T8)
    want = T @ make_pose(np.eye(3), [0.06, 0, 0])
    np.testing.assert_allclose(got, want, atol=1e-12)


@pytest.mark.parametrize("side", ["right", "left"])
def test_humerus_frame_epicondyles_known_answer(rng, side):
    # our humerus frame: x to the subject's right, y anterior, z proximal; GH at the origin
    T = _random_poses(rng, 5)
    s = 1.0 if side == "right" else -1.0
    GH = _apply(T, [0, 0, 0])
    EL, EM = _apply(T, [0.03 * s, 0, -0.3]), _apply(T, [-0.03 * s, 0, -0.3])
    np.testing.assert_allclose(isb.humerus_frame_epicondyles(GH, EL, EM, side), T, atol=1e-12)


def test_humerus_frame_forearm_and_flexion(rng):
    T = _random_poses(rng, 4)
    GH, EC, WC = _apply(T, [0, 0, 0]), _apply(T, [0, 0, -0.3]), _apply(T, [0, 0.25, -0.3])
    np.testing.assert_allclose(isb.humerus_frame_forearm(GH, EC, WC), T, atol=1e-12)
    np.testing.assert_allclose(isb.elbow_flexion(GH, EC, WC), np.pi / 2, atol=1e-12)


def test_frames_nan_and_shapes():
    nan = np.full((2, 3), np.nan)
    assert np.isnan(isb.humerus_frame_forearm(nan, nan, nan)[:, :3, :3]).all()
    assert isb.thorax_frame(*(np.zeros((0, 3)),) * 4).shape == (0, 4, 4)
    with pytest.raises(ValueError, match=r"GH: expected \(N, 3\)"):
        isb.humerus_frame_epicondyles(np.zeros(3), np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="side"):
        isb.humerus_frame_epicondyles(np.ones((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), "up")


def test_score_centre_recovers_joint(rng):
    n = 40
    T_a = _random_poses(rng, n)
    c_a, c_b = np.array([0.02, -0.05, 0.01]), np.array([0.0, 0.0, 0.12])
    R_rel = exp_so3(rng.normal(scale=0.6, size=(n, 3)))
    # b rotates about the point c_a of a, which is c_b in b
    T_ab = make_pose(R_rel, c_a - np.einsum("nij,j->ni", R_rel, c_b))
    res = isb.score_centre(T_a, T_a @ T_ab)
    np.testing.assert_allclose(res.c_a, c_a, atol=1e-9)
    np.testing.assert_allclose(res.c_b, c_b, atol=1e-9)
    assert res.rms < 1e-9 and res.n_frames == n
    with pytest.raises(ValueError, match="fewer than 3"):
        isb.score_centre(T_a[:2], T_a[:2])


def test_kabsch_noiseless_nan_and_empty(rng):
    P = rng.normal(size=(6, 3))
    T = _random_poses(rng, 3)
    Q = np.einsum("nij,mj->nmi", T[:, :3, :3], P) + T[:, None, :3, 3]
    Q[1, 2] = np.nan  # a dropout is ignored
    fit = kabsch(P, Q)
    np.testing.assert_allclose(fit.T, T, atol=1e-10)
    np.testing.assert_allclose(fit.rms, 0.0, atol=1e-10)
    assert fit.n_points.tolist() == [6, 5, 6]
    assert np.all(fit.condition > 1)
    assert kabsch(np.zeros((0, 4, 3)), np.zeros((0, 4, 3))).R.shape == (0, 3, 3)
    one = kabsch(P[:2], Q[0, :2])  # too few points: NaN, not an exception
    assert np.isnan(one.R).all()
    # a mirrored cloud still gives a proper rotation
    assert np.isclose(np.linalg.det(kabsch(P, P * [-1, 1, 1]).R), 1.0)
    with pytest.raises(ValueError, match="P: expected"):
        kabsch(np.zeros(3), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="weights"):
        kabsch(P, P, weights=-np.ones(6))
