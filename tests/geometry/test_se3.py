"""Battery for humrep_lab.geometry.se3 (STYLE.md §5.4).

References: pinocchio ``exp6``/``log6`` (``.vector`` is [linear, angular], like ours), the
closed-form screw motion, and Rodrigues / left-Jacobian formulas in extended precision.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from humrep_lab.geometry import (
    check_poses,
    compose,
    exp_se3,
    exp_so3,
    extrinsic_difference,
    interpolate_poses,
    inv,
    is_rigid,
    log_se3,
    log_so3,
    make_pose,
    pose_difference,
    relative_to_first,
    rot_x,
    rot_z,
    rotation,
    translation,
)
from tests.tolerances import CHAIN, CLOSED_FORM

ANGLES = [0.0, 1e-12, 1e-9, 1e-6, 1e-4 * (1 - 1e-6), 1e-4 * (1 + 1e-6), 3e-4, 1e-3, 0.1, 1.0,
          2.5, np.pi - 1e-3, np.pi - 1e-6, np.pi - 1e-9, np.pi - 1e-12]


def unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.normal(size=(n, 3))
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def random_poses(rng: np.random.Generator, n: int, scale: float = 1.0) -> np.ndarray:
    R = Rotation.random(n, rng=rng).as_matrix()
    return make_pose(R, scale * rng.normal(size=(n, 3)))


def twists(rng: np.random.Generator, n: int, theta: float) -> np.ndarray:
    return np.concatenate([rng.normal(size=(n, 3)), unit_vectors(rng, n) * theta], axis=1)


def exp_se3_reference(xi: np.ndarray) -> np.ndarray:
    """Closed-form exp in long double (80-bit on x86), rounded to float64."""
    L = np.longdouble
    out = []
    for x in xi:
        v, w = x[:3].astype(L), x[3:].astype(L)
        t = np.sqrt(np.sum(w * w))
        K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]], dtype=L)
        t2 = t * t
        if t < 1e-2:  # series; truncation < 1e-23, no cancellation even in long double
            a = 1 - t2 / 6 + t2**2 / 120 - t2**3 / 5040
            b = L(0.5) - t2 / 24 + t2**2 / 720 - t2**3 / 40320
            c = L(1) / 6 - t2 / 120 + t2**2 / 5040 - t2**3 / 362880
        else:
            a, b, c = np.sin(t) / t, (1 - np.cos(t)) / t2, (t - np.sin(t)) / (t2 * t)
        T = np.eye(4, dtype=L)
        T[:3, :3] = np.eye(3, dtype=L) + a * K + b * (K @ K)
        T[:3, 3] = (np.eye(3, dtype=L) + b * K + c * (K @ K)) @ v
        out.append(T.astype(float))
    return np.array(out).reshape(-1, 4, 4)


# --- hypothesis strategies -------------------------------------------------------------------

unit = st.floats(-1.0, 1.0, allow_nan=False)
axis3 = st.tuples(unit, unit, unit).map(np.array).filter(lambda a: np.linalg.norm(a) > 0.1)
axis3 = axis3.map(lambda a: a / np.linalg.norm(a))
vec3 = st.tuples(*[st.floats(-5.0, 5.0, allow_nan=False)] * 3).map(np.array)
twist_open = st.builds(lambda v, a, t: np.concatenate([v, a * t]), vec3, axis3,
                       st.floats(0.0, np.pi - 1e-6))
twist_any = st.builds(lambda v, a, t: np.concatenate([v, a * t]), vec3, axis3,
                      st.floats(0.0, np.pi))
pose = twist_any.map(exp_se3)
prop = settings(deadline=None, max_examples=60)


# --- check_poses / make_pose / rotation / translation ----------------------------------------


def test_check_poses_shapes_and_names():
    assert check_poses(np.eye(4)).shape == (4, 4)
    assert check_poses(np.zeros((0, 4, 4)), stack=True).shape == (0, 4, 4)
    assert check_poses(np.eye(4, dtype=int)).dtype == np.float64
    with pytest.raises(ValueError, match=r"T_R_H: expected \(N, 4, 4\), got \(4, 4\)"):
        check_poses(np.eye(4), "T_R_H", stack=True)
    with pytest.raises(ValueError, match=r"T_R_H: expected \(N, 4, 4\), got \(2, 3, 4, 4\)"):
        check_poses(np.zeros((2, 3, 4, 4)), "T_R_H", stack=True)
    with pytest.raises(ValueError, match=r"T: expected \(\.\.\., 4, 4\), got \(3, 3\)"):
        check_poses(np.eye(3))
    with pytest.raises(ValueError, match=r"T: expected \(\.\.\., 4, 4\), got \(16,\)"):
        check_poses(np.zeros(16))


def test_make_pose_known_answer_and_broadcast(rng):
    T = make_pose(rot_z(np.pi / 2), [1.0, 2.0, 3.0])
    assert_allclose(T, [[0, -1, 0, 1], [1, 0, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]], atol=CLOSED_FORM)
    R = Rotation.random(5, rng=rng).as_matrix()
    assert make_pose(R, [0.0, 0.0, 1.0]).shape == (5, 4, 4)
    assert make_pose(np.eye(3), rng.normal(size=(2, 5, 3))).shape == (2, 5, 4, 4)
    assert make_pose(np.zeros((0, 3, 3)), np.zeros(3)).shape == (0, 4, 4)
    assert_allclose(make_pose(R, np.zeros(3))[:, 3], np.tile([0, 0, 0, 1.0], (5, 1)), atol=0)


def test_make_pose_rejects_bad_shapes():
    """Regression: these used to broadcast silently into garbage poses."""
    with pytest.raises(ValueError, match=r"R: expected \(\.\.\., 3, 3\), got \(3,\)"):
        make_pose([1.0, 0.0, 0.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"R: expected \(\.\.\., 3, 3\), got \(1, 3\)"):
        make_pose(np.ones((1, 3)), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"p: expected \(\.\.\., 3\), got \(\)"):
        make_pose(np.eye(3), 0.5)
    with pytest.raises(ValueError, match=r"p: expected \(\.\.\., 3\), got \(3, 1\)"):
        make_pose(np.eye(3), np.zeros((3, 1)))
    with pytest.raises(ValueError, match=r"p: expected \(\.\.\., 3\), got \(4,\)"):
        make_pose(np.eye(3), np.zeros(4))


def test_rotation_translation_are_copies(rng):
    T = random_poses(rng, 3)
    T0 = T.copy()
    R, p = rotation(T), translation(T)
    assert_allclose(R, T0[:, :3, :3], atol=0)
    assert_allclose(p, T0[:, :3, 3], atol=0)
    R[:] = 0.0
    p[:] = 0.0
    assert_allclose(T, T0, atol=0)
    assert not np.shares_memory(rotation(T), T)
    assert rotation(np.zeros((0, 4, 4))).shape == (0, 3, 3)
    assert translation(np.eye(4)).shape == (3,)
    with pytest.raises(ValueError, match=r"T: expected"):
        translation(np.eye(3))


# --- inv / compose ---------------------------------------------------------------------------


def test_inv_matches_matrix_inverse(rng):
    T = random_poses(rng, 200, scale=10.0)
    assert_allclose(inv(T), np.linalg.inv(T), rtol=0, atol=1e-13)
    assert_allclose(inv(inv(T)), T, rtol=0, atol=1e-13)    # |p| ~ 30: 30 eps per op
    assert_allclose(T @ inv(T), np.broadcast_to(np.eye(4), T.shape), rtol=0, atol=1e-13)
    assert inv(np.zeros((0, 4, 4))).shape == (0, 4, 4)
    assert inv(T[0]).shape == (4, 4)
    assert inv(T[:1]).shape == (1, 4, 4)
    assert inv(T.reshape(10, 20, 4, 4)).shape == (10, 20, 4, 4)


def test_inv_known_answer_and_names():
    T_a_b = make_pose(rot_z(np.pi / 2), [1.0, 0.0, 0.0])
    T_b_a = inv(T_a_b)
    assert_allclose(T_b_a, make_pose(rot_z(-np.pi / 2), [0.0, 1.0, 0.0]), atol=CLOSED_FORM)
    with pytest.raises(ValueError, match=r"T: expected \(\.\.\., 4, 4\), got \(3, 3\)"):
        inv(np.eye(3))


def test_inv_propagates_nan_and_leaves_input_alone(rng):
    T = random_poses(rng, 4)
    T[2, 0, 3] = np.nan
    T0 = T.copy()
    Ti = inv(T)
    assert np.isnan(Ti[2, :3, 3]).all()
    assert np.isfinite(np.delete(Ti, 2, axis=0)).all()
    assert_allclose(T, T0, atol=0)
    T[1, 1, 1] = np.nan
    assert np.isnan(inv(T)[1, :3]).any()


def test_compose(rng):
    A, B, C = (random_poses(rng, 6) for _ in range(3))
    assert_allclose(compose(A, B, C), A @ B @ C, rtol=0, atol=0)
    assert_allclose(compose(A), A, atol=0)
    assert compose(A, B[0]).shape == (6, 4, 4)              # broadcasting
    assert compose(np.zeros((0, 4, 4)), B[0]).shape == (0, 4, 4)
    T_R_EE, T_EE_H = A[0], B[0]
    assert_allclose(inv(T_R_EE) @ compose(T_R_EE, T_EE_H), T_EE_H, rtol=0, atol=CHAIN)
    with pytest.raises(ValueError, match="compose: expected at least one pose"):
        compose()
    with pytest.raises(ValueError, match=r"Ts\[2\]: expected \(\.\.\., 4, 4\), got \(3, 3\)"):
        compose(A, B, np.eye(3))


@prop
@given(pose)
def test_prop_inv_is_an_involution(T):
    assert_allclose(inv(inv(T)), T, rtol=0, atol=CHAIN)
    assert_allclose(T @ inv(T), np.eye(4), rtol=0, atol=CHAIN)
    assert_allclose(inv(T) @ T, np.eye(4), rtol=0, atol=CHAIN)


@prop
@given(pose, pose, pose)
def test_prop_compose_is_associative(A, B, C):
    assert_allclose(compose(compose(A, B), C), compose(A, compose(B, C)), rtol=0, atol=1e-13)
    assert_allclose(inv(compose(A, B)), compose(inv(B), inv(A)), rtol=0, atol=1e-13)


# --- is_rigid --------------------------------------------------------------------------------


@pytest.mark.filterwarnings("ignore:invalid value encountered in det:RuntimeWarning")
def test_is_rigid_accepts_rigid_and_rejects_the_rest(rng):
    T = random_poses(rng, 8, scale=100.0)
    assert is_rigid(T).shape == (8,)
    assert is_rigid(T).all()
    assert is_rigid(np.eye(4)).shape == ()
    assert bool(is_rigid(np.eye(4)))
    assert is_rigid(np.zeros((0, 4, 4))).shape == (0,)
    bad = np.stack([T[0]] * 7)
    bad[0, :3, :3] *= 1.01                                  # scaled
    bad[1, :3, :3] = bad[1, :3, :3] @ np.diag([1.0, 1.0, -1.0])  # reflected (orthogonal)
    bad[2, 0, 0] = np.nan                                   # NaN
    bad[3, 1, 3] = np.inf                                   # infinite translation
    bad[4, 3, :] = [0.0, 0.0, 0.1, 1.0]                     # projective last row
    bad[5, 3, 3] = 2.0                                      # homogeneous scale
    bad[6, :3, :3] = rot_x(0.3) @ np.array([[1, 1e-3, 0], [0, 1, 0], [0, 0, 1]])  # shear
    assert not is_rigid(bad).any()
    assert not is_rigid(-np.eye(4))


def test_is_rigid_tolerance(rng):
    T = random_poses(rng, 1)[0]
    T[:3, :3] *= 1.0 + 1e-9
    assert is_rigid(T)
    assert not is_rigid(T, tol=1e-12)
    T[:3, :3] *= 1.0 + 1e-5
    assert not is_rigid(T)
    assert is_rigid(T, tol=1e-4)
    with pytest.raises(ValueError, match=r"T: expected"):
        is_rigid(np.eye(3))


@pytest.mark.filterwarnings("ignore:invalid value encountered in det:RuntimeWarning")
@prop
@given(pose, st.floats(0.5, 2.0).filter(lambda s: abs(s - 1.0) > 1e-4))
def test_prop_is_rigid_rejects_scaled_and_reflected(T, s):
    assert is_rigid(T)
    S = T.copy()
    S[:3, :3] *= s
    assert not is_rigid(S)
    M = T.copy()
    M[:3, :3] = -M[:3, :3]
    assert not is_rigid(M)
    N = T.copy()
    N[1, 2] = np.nan
    assert not is_rigid(N)


# --- exp_se3 / log_se3 -----------------------------------------------------------------------


@pytest.mark.parametrize("theta", ANGLES)
def test_exp_se3_matches_extended_precision(rng, theta):
    """Regression: just above the series threshold (1e-4 rad) the translation lost ~1e-12."""
    xi = twists(rng, 200, theta)
    assert_allclose(exp_se3(xi), exp_se3_reference(xi), rtol=0, atol=CLOSED_FORM)


@pytest.mark.parametrize("theta", ANGLES)
def test_exp_se3_matches_pinocchio(rng, theta):
    xi = twists(rng, 100, theta)
    ref = np.array([pin.exp6(pin.Motion(x)).homogeneous for x in xi])
    # pinocchio's exp6 itself loses ~5e-13 around 3e-4 rad (1 - cos cancellation)
    assert_allclose(exp_se3(xi), ref, rtol=0, atol=2e-12)


@pytest.mark.parametrize("theta", ANGLES)
def test_log_se3_inverts_exp_and_matches_pinocchio(rng, theta):
    xi = twists(rng, 200, theta)
    T = exp_se3(xi)
    L = log_se3(T)
    assert_allclose(L, xi, rtol=0, atol=CHAIN)
    assert_allclose(exp_se3(L), T, rtol=0, atol=CLOSED_FORM)
    ref = np.array([pin.log6(pin.SE3(t)).vector for t in T])
    assert_allclose(L, ref, rtol=0, atol=5e-11)   # pin's log3 loses ~1e-11 near pi - 1e-2


def test_log_se3_exactly_pi(rng):
    for R in [rot_x(np.pi), rot_z(np.pi), exp_so3(unit_vectors(rng, 1)[0] * np.pi)]:
        T = make_pose(R, rng.normal(size=3))
        L = log_se3(T)
        assert_allclose(np.linalg.norm(L[3:]), np.pi, rtol=0, atol=CLOSED_FORM)
        assert_allclose(exp_se3(L), T, rtol=0, atol=CLOSED_FORM)


def test_exp_se3_known_answers():
    assert_allclose(exp_se3(np.zeros(6)), np.eye(4), atol=0)
    assert_allclose(exp_se3([1.0, -2.0, 3.0, 0, 0, 0]), make_pose(np.eye(3), [1.0, -2.0, 3.0]),
                    atol=0)
    # quarter turn about z with v = [1, 0, 0]: p = V v = [sin t, 1 - cos t, 0] / t
    t = np.pi / 2
    assert_allclose(exp_se3([1.0, 0, 0, 0, 0, t]),
                    make_pose(rot_z(t), [np.sin(t) / t, (1 - np.cos(t)) / t, 0.0]),
                    atol=CLOSED_FORM)


def test_screw_motion_closed_form(rng):
    """Rotation t about unit axis a through point q, advancing h*t along a.

    Twist: w = t a, v = -w × q + h t a. Pose: R = exp(t a), p = (I - R) q + h t a.
    """
    n = 300
    a = unit_vectors(rng, n)
    t = rng.uniform(1e-6, np.pi - 1e-6, size=n)
    q = rng.normal(size=(n, 3))
    h = rng.normal(size=n) * 0.2
    w = a * t[:, None]
    v = -np.cross(w, q) + (h * t)[:, None] * a
    R = Rotation.from_rotvec(w).as_matrix()
    p = np.einsum("nij,nj->ni", np.eye(3) - R, q) + (h * t)[:, None] * a
    T = make_pose(R, p)
    assert_allclose(exp_se3(np.concatenate([v, w], axis=1)), T, rtol=0, atol=CLOSED_FORM)
    assert_allclose(log_se3(T), np.concatenate([v, w], axis=1), rtol=0, atol=5e-14)


def test_exp_log_se3_stacks_nan_and_bad_shapes(rng):
    assert exp_se3(np.zeros((0, 6))).shape == (0, 4, 4)
    assert log_se3(np.zeros((0, 4, 4))).shape == (0, 6)
    xi = twists(rng, 12, 1.0).reshape(3, 4, 6)
    assert_allclose(exp_se3(xi), exp_se3(xi.reshape(-1, 6)).reshape(3, 4, 4, 4), atol=0)
    assert_allclose(log_se3(exp_se3(xi)), xi, rtol=0, atol=CHAIN)
    assert log_se3(np.eye(4)).shape == (6,)
    assert exp_se3(xi[0, :1]).shape == (1, 4, 4)
    T = exp_se3(xi.reshape(-1, 6))
    T[5, 2, 3] = np.nan
    L = log_se3(T)
    assert np.isnan(L[5, :3]).all()
    assert np.isfinite(np.delete(L, 5, axis=0)).all()
    assert np.isnan(exp_se3([0, 0, 0, np.nan, 0, 0])[:3, :3]).all()
    with pytest.raises(ValueError, match=r"xi: expected \(\.\.\., 6\), got \(3,\)"):
        exp_se3(np.zeros(3))
    with pytest.raises(ValueError, match=r"T: expected \(\.\.\., 4, 4\), got \(6,\)"):
        log_se3(np.zeros(6))


def test_exp_log_se3_leave_inputs_alone(rng):
    xi = twists(rng, 4, 2.0)
    xi0 = xi.copy()
    T = exp_se3(xi)
    T0 = T.copy()
    log_se3(T)
    assert_allclose(xi, xi0, atol=0)
    assert_allclose(T, T0, atol=0)


@prop
@given(twist_open)
def test_prop_log_se3_inverts_exp(xi):
    assert_allclose(log_se3(exp_se3(xi)), xi, rtol=0, atol=1e-13)


# --- pose differences ------------------------------------------------------------------------


def test_pose_difference_known_answer():
    A = make_pose(rot_z(np.pi / 2), [1.0, 0.0, 0.0])
    B = make_pose(rot_z(np.pi / 2), [1.0, 2.0, 0.0])  # 2 m along base y == along A's x
    assert_allclose(pose_difference(A, B), [2.0, 0, 0, 0, 0, 0], rtol=0, atol=CLOSED_FORM)
    C = A @ make_pose(rot_x(0.25), np.zeros(3))
    assert_allclose(pose_difference(A, C), [0, 0, 0, 0.25, 0, 0], atol=CLOSED_FORM)


def test_pose_difference_stacks_and_names(rng):
    A, B = random_poses(rng, 5), random_poses(rng, 5)
    assert_allclose(pose_difference(A, A), np.zeros((5, 6)), atol=CLOSED_FORM)
    assert_allclose(pose_difference(A, B), log_se3(inv(A) @ B), atol=0)
    assert pose_difference(A, B[0]).shape == (5, 6)
    assert pose_difference(np.zeros((0, 4, 4)), np.eye(4)).shape == (0, 6)
    with pytest.raises(ValueError, match=r"T_a: expected \(\.\.\., 4, 4\), got \(3, 3\)"):
        pose_difference(np.eye(3), np.eye(4))
    with pytest.raises(ValueError, match=r"T_b: expected \(\.\.\., 4, 4\), got \(3, 3\)"):
        pose_difference(np.eye(4), np.eye(3))


def test_extrinsic_difference(rng):
    A, B = random_poses(rng, 20), random_poses(rng, 20)
    d = extrinsic_difference(A, B)
    assert_allclose(d[:, :3], B[:, :3, 3] - A[:, :3, 3], atol=0)
    ref = (Rotation.from_matrix(B[:, :3, :3]) * Rotation.from_matrix(A[:, :3, :3]).inv())
    assert_allclose(d[:, 3:], ref.as_rotvec(), rtol=0, atol=CLOSED_FORM)
    assert_allclose(extrinsic_difference(A, A), np.zeros((20, 6)), atol=CLOSED_FORM)
    # applying the difference in the outer frame recovers B
    assert_allclose(exp_so3(d[:, 3:]) @ A[:, :3, :3], B[:, :3, :3], rtol=0, atol=CLOSED_FORM)
    assert extrinsic_difference(np.zeros((0, 4, 4)), np.zeros((0, 4, 4))).shape == (0, 6)
    with pytest.raises(ValueError, match=r"T_stop: expected"):
        extrinsic_difference(np.eye(4), np.eye(3))
    with pytest.raises(ValueError, match=r"T_start: expected"):
        extrinsic_difference(np.eye(3), np.eye(4))


@prop
@given(pose)
def test_prop_pose_difference_of_equal_poses_is_zero(T):
    assert_allclose(pose_difference(T, T), np.zeros(6), rtol=0, atol=CHAIN)
    assert_allclose(extrinsic_difference(T, T), np.zeros(6), rtol=0, atol=CHAIN)


@prop
@given(pose, twist_open)
def test_prop_pose_difference_recovers_the_twist(A, xi):
    assert_allclose(pose_difference(A, A @ exp_se3(xi)), xi, rtol=0, atol=1e-12)


# --- relative_to_first -----------------------------------------------------------------------


def test_relative_to_first(rng):
    T = random_poses(rng, 6)
    body = relative_to_first(T)
    ext = relative_to_first(T, body=False)
    assert_allclose(body[0], np.eye(4), rtol=0, atol=CLOSED_FORM)
    assert_allclose(ext[0], np.eye(4), rtol=0, atol=CLOSED_FORM)
    assert_allclose(T[0] @ body, T, rtol=0, atol=CHAIN)
    assert_allclose(ext @ T[0], T, rtol=0, atol=CHAIN)
    assert relative_to_first(np.zeros((0, 4, 4))).shape == (0, 4, 4)
    assert_allclose(relative_to_first(T[:1]), np.eye(4)[None], rtol=0, atol=CLOSED_FORM)
    T0 = T.copy()
    out = relative_to_first(T)
    out[:] = 0.0
    assert_allclose(T, T0, atol=0)
    e = np.zeros((0, 4, 4))
    assert not np.shares_memory(relative_to_first(e), e)
    with pytest.raises(ValueError, match=r"T: expected \(N, 4, 4\), got \(4, 4\)"):
        relative_to_first(np.eye(4))


# --- interpolate_poses -----------------------------------------------------------------------


def test_interpolate_hits_samples_and_clamps(rng):
    t = np.cumsum(rng.uniform(0.1, 1.0, size=8))
    T = random_poses(rng, 8)
    assert_allclose(interpolate_poses(t, T, t), T, rtol=0, atol=CLOSED_FORM)
    out = interpolate_poses(t, T, [t[0] - 5.0, t[-1] + 5.0])
    assert_allclose(out, T[[0, -1]], rtol=0, atol=CLOSED_FORM)


def test_interpolate_is_geodesic(rng):
    t = np.array([0.0, 2.0])
    A = make_pose(Rotation.random(rng=rng).as_matrix(), [0.0, 0.0, 0.0])
    w = unit_vectors(rng, 1)[0] * 2.5
    B = make_pose(A[:3, :3] @ exp_so3(w), [2.0, -4.0, 6.0])
    u = np.linspace(0.0, 1.0, 11)
    out = interpolate_poses(t, np.stack([A, B]), 2.0 * u)
    assert_allclose(out[:, :3, :3], A[:3, :3] @ exp_so3(u[:, None] * w), rtol=0, atol=CLOSED_FORM)
    assert_allclose(out[:, :3, 3], u[:, None] * [2.0, -4.0, 6.0], rtol=0, atol=CLOSED_FORM)
    assert is_rigid(out, tol=CHAIN).all()


def test_interpolate_midpoint_of_pure_rotation_is_half_angle(rng):
    a = unit_vectors(rng, 20)
    for axis, angle in zip(a, rng.uniform(0.01, np.pi - 1e-3, size=20), strict=True):
        A = np.eye(4)
        B = make_pose(exp_so3(axis * angle), np.zeros(3))
        mid = interpolate_poses([0.0, 1.0], np.stack([A, B]), 0.5)
        assert_allclose(mid, make_pose(exp_so3(axis * angle / 2), np.zeros(3)), rtol=0,
                        atol=CLOSED_FORM)
    B = make_pose(rot_z(np.pi), np.zeros(3))             # half turn: either way round is right
    mid = interpolate_poses([0.0, 1.0], np.stack([np.eye(4), B]), 0.5)
    assert_allclose(np.abs(log_so3(mid[:3, :3])), [0, 0, np.pi / 2], rtol=0, atol=CLOSED_FORM)


def test_interpolate_shapes(rng):
    t = np.array([0.0, 1.0, 3.0])
    T = random_poses(rng, 3)
    assert interpolate_poses(t, T, 0.5).shape == (4, 4)
    assert interpolate_poses(t, T, []).shape == (0, 4, 4)
    assert interpolate_poses(t, T, [[0.5, 2.0]]).shape == (1, 2, 4, 4)
    one = interpolate_poses([0.0], T[:1], [-1.0, 0.0, 7.0])
    assert_allclose(one, np.stack([T[0]] * 3), atol=0)
    one[0] = 0.0
    assert_allclose(interpolate_poses([0.0], T[:1], 3.0), T[0], atol=0)


def test_interpolate_bad_input(rng):
    T = random_poses(rng, 3)
    with pytest.raises(ValueError, match="times: expected strictly increasing"):
        interpolate_poses([0.0, 1.0, 1.0], T, [0.5])
    with pytest.raises(ValueError, match="times: expected strictly increasing"):
        interpolate_poses([0.0, 2.0, 1.0], T, [0.5])
    with pytest.raises(ValueError, match=r"times: expected \(3,\), got \(2,\)"):
        interpolate_poses([0.0, 1.0], T, [0.5])
    with pytest.raises(ValueError, match="T: cannot interpolate an empty trajectory"):
        interpolate_poses([], np.zeros((0, 4, 4)), [0.5])
    with pytest.raises(ValueError, match=r"T: expected \(N, 4, 4\), got \(4, 4\)"):
        interpolate_poses([0.0], T[0], [0.5])


def test_interpolate_leaves_inputs_alone(rng):
    t = np.array([0.0, 1.0, 3.0])
    T = random_poses(rng, 3)
    t0, T0 = t.copy(), T.copy()
    interpolate_poses(t, T, [0.2, 2.0])
    assert_allclose(t, t0, atol=0)
    assert_allclose(T, T0, atol=0)


@prop
@given(st.lists(pose, min_size=2, max_size=5),
       st.lists(st.floats(0.05, 3.0), min_size=5, max_size=5))
def test_prop_interpolate_hits_samples(Ts, dts):
    T = np.stack(Ts)
    t = np.cumsum(dts[: len(T)])
    assert_allclose(interpolate_poses(t, T, t), T, rtol=0, atol=CLOSED_FORM)
