"""Battery for humrep_lab.geometry.so3 (STYLE.md §5.4).

References: scipy ``Rotation``, pinocchio ``exp3``/``log3`` and closed forms. The branch of
``log_so3`` near pi is probed from pi - 0.1 down to exactly pi.
"""

from __future__ import annotations

import doctest

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

import humrep_lab.geometry
from humrep_lab.geometry import (
    average_rotations,
    check_rotations,
    exp_so3,
    log_so3,
    rot_x,
    rot_y,
    rot_z,
    skew,
    vee,
)
from tests.tolerances import CHAIN, CLOSED_FORM

EPS = np.finfo(float).eps
NEAR_ZERO = [0.0, 1e-15, 1e-12, 1e-10, 1e-8 * (1 - 1e-9), 1e-8 * (1 + 1e-9), 1e-6, 1e-4, 1e-3]
FROM_PI = [0.0, 1e-15, 1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-3 * (1 - 1e-6), 1e-3 * (1 + 1e-6),
           1e-2, 0.1, np.pi / 2 - 1e-9, np.pi / 2 + 1e-9]


def unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.normal(size=(n, 3))
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def rotvecs(rng: np.random.Generator, n: int, max_angle: float = np.pi) -> np.ndarray:
    return unit_vectors(rng, n) * rng.uniform(0.0, max_angle, size=(n, 1))


def assert_rotation(R: np.ndarray, atol: float = CHAIN) -> None:
    RtR = np.swapaxes(R, -1, -2) @ R
    assert_allclose(RtR, np.broadcast_to(np.eye(3), RtR.shape), rtol=0, atol=atol)
    assert_allclose(np.linalg.det(R), 1.0, rtol=0, atol=atol)


# --- hypothesis strategies -------------------------------------------------------------------

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
axes = st.tuples(finite, finite, finite).map(np.array).filter(lambda a: np.linalg.norm(a) > 0.1)
axes = axes.map(lambda a: a / np.linalg.norm(a))
angles_open = st.floats(0.0, np.pi - 1e-6, allow_nan=False)
rotvec_open = st.builds(lambda a, t: a * t, axes, angles_open)   # |w| < pi: log is unique
rotvec_any = st.builds(lambda a, t: a * t, axes, st.floats(0.0, np.pi))
prop = settings(deadline=None, max_examples=60)


# --- skew / vee ------------------------------------------------------------------------------


def test_skew_is_the_cross_product(rng):
    w, v = rng.normal(size=(2, 50, 3))
    S = skew(w)
    assert_allclose(S @ v[..., None], np.cross(w, v)[..., None], rtol=0, atol=CHAIN)
    assert_allclose(S, -np.swapaxes(S, -1, -2), rtol=0, atol=0)
    assert_allclose(vee(S), w, rtol=0, atol=CLOSED_FORM)


def test_skew_known_answer():
    assert_allclose(skew([1.0, 2.0, 3.0]), [[0, -3, 2], [3, 0, -1], [-2, 1, 0]], atol=0)
    assert_allclose(vee([[0, -3, 2], [3, 0, -1], [-2, 1, 0]]), [1.0, 2.0, 3.0], atol=0)


def test_vee_takes_the_skew_part(rng):
    A = rng.normal(size=(3, 3))
    w = rng.normal(size=3)
    assert_allclose(vee(skew(w) + A + A.T), w, rtol=0, atol=CLOSED_FORM)


@pytest.mark.parametrize("lead", [(0,), (1,), (2, 4)])
def test_skew_vee_stacks(rng, lead):
    w = rng.normal(size=(*lead, 3))
    assert skew(w).shape == (*lead, 3, 3)
    assert vee(skew(w)).shape == (*lead, 3)
    assert_allclose(vee(skew(w)), w, rtol=0, atol=CLOSED_FORM)


def test_skew_vee_bad_shapes():
    with pytest.raises(ValueError, match=r"w: expected \(\.\.\., 3\), got \(4,\)"):
        skew(np.zeros(4))
    with pytest.raises(ValueError, match=r"w: expected \(\.\.\., 3\), got \(\)"):
        skew(1.0)
    with pytest.raises(ValueError, match=r"S: expected \(\.\.\., 3, 3\), got \(4, 4\)"):
        vee(np.eye(4))
    with pytest.raises(ValueError, match=r"Q: expected \(\.\.\., 3, 3\), got \(3,\)"):
        check_rotations(np.zeros(3), "Q")


# --- rot_x / rot_y / rot_z -------------------------------------------------------------------


def test_axis_rotations_known_answers():
    x, y, z = np.eye(3)
    assert_allclose(rot_z(np.pi / 2) @ x, y, atol=CLOSED_FORM)
    assert_allclose(rot_x(np.pi / 2) @ y, z, atol=CLOSED_FORM)
    assert_allclose(rot_y(np.pi / 2) @ z, x, atol=CLOSED_FORM)
    assert_allclose(rot_x(0.3) @ x, x, atol=0)
    assert_allclose(rot_z(0.3)[:2, :2], [[np.cos(0.3), -np.sin(0.3)], [np.sin(0.3), np.cos(0.3)]],
                    atol=0)


@pytest.mark.parametrize(("fn", "axis"), [(rot_x, "x"), (rot_y, "y"), (rot_z, "z")])
def test_axis_rotations_match_scipy(rng, fn, axis):
    t = rng.uniform(-4.0, 4.0, size=(3, 7))
    R = fn(t)
    assert R.shape == (3, 7, 3, 3)
    ref = Rotation.from_euler(axis, t.reshape(-1, 1)).as_matrix().reshape(3, 7, 3, 3)
    assert_allclose(R, ref, rtol=0, atol=CLOSED_FORM)
    assert fn(np.zeros(0)).shape == (0, 3, 3)
    assert fn(0.5).shape == (3, 3)
    assert_rotation(R)


# --- exp_so3 ---------------------------------------------------------------------------------


def test_exp_matches_scipy_and_pinocchio(rng):
    w = rotvecs(rng, 500, max_angle=2 * np.pi)          # exp is defined beyond pi as well
    R = exp_so3(w)
    assert_allclose(R, Rotation.from_rotvec(w).as_matrix(), rtol=0, atol=CLOSED_FORM)
    assert_allclose(R, np.array([pin.exp3(x) for x in w]), rtol=0, atol=CLOSED_FORM)
    assert_rotation(R)


@pytest.mark.parametrize("theta", NEAR_ZERO)
def test_exp_near_zero(rng, theta):
    w = unit_vectors(rng, 200) * theta
    R = exp_so3(w)
    assert_allclose(R, Rotation.from_rotvec(w).as_matrix(), rtol=0, atol=2 * EPS)
    assert_allclose(R, np.array([pin.exp3(x) for x in w]), rtol=0, atol=2 * EPS)
    # first order: R - I = skew(w) up to theta^2 / 2
    assert_allclose(R - np.eye(3), skew(w), rtol=0, atol=theta**2 + 2 * EPS)


def test_exp_closed_form_rotation_about_axis(rng):
    """R a = a, and for u ⟂ a: R u = cos(t) u + sin(t) a × u."""
    a = unit_vectors(rng, 100)
    t = rng.uniform(-np.pi, np.pi, size=100)
    u = np.cross(a, unit_vectors(rng, 100))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    R = exp_so3(a * t[:, None])
    assert_allclose(np.einsum("nij,nj->ni", R, a), a, rtol=0, atol=CLOSED_FORM)
    expect = np.cos(t)[:, None] * u + np.sin(t)[:, None] * np.cross(a, u)
    assert_allclose(np.einsum("nij,nj->ni", R, u), expect, rtol=0, atol=CLOSED_FORM)


def test_exp_stacks_and_bad_shape(rng):
    assert exp_so3(np.zeros((0, 3))).shape == (0, 3, 3)
    assert_allclose(exp_so3(np.zeros(3)), np.eye(3), atol=0)
    w = rotvecs(rng, 24).reshape(2, 3, 4, 3)
    assert_allclose(exp_so3(w), exp_so3(w.reshape(-1, 3)).reshape(2, 3, 4, 3, 3), atol=0)
    assert exp_so3(w[:1, 0, 0]).shape == (1, 3, 3)
    with pytest.raises(ValueError, match=r"w: expected \(\.\.\., 3\), got \(5, 4\)"):
        exp_so3(np.zeros((5, 4)))


# --- log_so3 ---------------------------------------------------------------------------------


def test_log_matches_scipy_and_pinocchio(rng):
    w = rotvecs(rng, 2000)
    R = Rotation.from_rotvec(w).as_matrix()
    L = log_so3(R)
    assert_allclose(L, w, rtol=0, atol=CLOSED_FORM)
    assert_allclose(L, Rotation.from_matrix(R).as_rotvec(), rtol=0, atol=CLOSED_FORM)
    # pinocchio's own log3 loses digits between pi - 0.1 and pi - 1e-3 (up to ~1e-11)
    assert_allclose(L, np.array([pin.log3(x) for x in R]), rtol=0, atol=5e-11)
    assert np.all(np.linalg.norm(L, axis=1) <= np.pi + CLOSED_FORM)


@pytest.mark.parametrize("theta", NEAR_ZERO)
def test_log_near_zero(rng, theta):
    w = unit_vectors(rng, 200) * theta
    R = Rotation.from_rotvec(w).as_matrix()
    L = log_so3(R)
    assert_allclose(L, w, rtol=0, atol=2 * EPS)
    assert_allclose(L, np.array([pin.log3(x) for x in R]), rtol=0, atol=2 * EPS)
    assert_allclose(exp_so3(L), R, rtol=0, atol=2 * EPS)


@pytest.mark.parametrize("delta", FROM_PI)
def test_log_near_pi(rng, delta):
    """The new branch: pi - 0.1 ... exactly pi, both sides of its pi/2 threshold."""
    a = unit_vectors(rng, 2000)
    theta = np.pi - delta
    R = Rotation.from_rotvec(a * theta).as_matrix()
    L = log_so3(R)
    assert_allclose(exp_so3(L), R, rtol=0, atol=CLOSED_FORM)
    assert_allclose(np.linalg.norm(L, axis=1), theta, rtol=0, atol=CLOSED_FORM)
    if delta >= 1e-12:  # the axis sign is still defined by the skew part
        assert_allclose(L, a * theta, rtol=0, atol=CLOSED_FORM)
        assert_allclose(L, np.array([pin.log3(x) for x in R]), rtol=0, atol=5e-11)  # pin's error
    else:               # ±a * pi are the same rotation
        sign = np.sign(np.einsum("ni,ni->n", L, a))[:, None]
        assert_allclose(sign * L, a * theta, rtol=0, atol=CLOSED_FORM)


def test_log_exactly_pi_known_answers():
    for R, axis in [(rot_x(np.pi), [1, 0, 0]), (rot_y(np.pi), [0, 1, 0]),
                    (rot_z(np.pi), [0, 0, 1]), (np.diag([-1.0, -1.0, 1.0]), [0, 0, 1])]:
        L = log_so3(R)
        assert L.shape == (3,)
        assert_allclose(np.abs(L), np.pi * np.asarray(axis, float), rtol=0, atol=CLOSED_FORM)
        assert_allclose(exp_so3(L), R, rtol=0, atol=CLOSED_FORM)
    # a half turn about (1, 1, 0)/sqrt(2): R = 2 a a^T - I, exactly representable
    a = np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)
    R = 2.0 * np.outer(a, a) - np.eye(3)
    L = log_so3(R)
    assert_allclose(np.abs(L @ a), np.pi, rtol=0, atol=CLOSED_FORM)
    assert_allclose(exp_so3(L), R, rtol=0, atol=CLOSED_FORM)


def test_log_continuous_across_branch_threshold(rng):
    a = unit_vectors(rng, 50)
    t = np.pi / 2 + np.array([-1e-12, 0.0, 1e-12])
    L = log_so3(exp_so3(a[:, None, :] * t[None, :, None]))
    assert_allclose(L, a[:, None, :] * t[None, :, None], rtol=0, atol=CLOSED_FORM)


def test_log_stacks_nan_and_bad_shape(rng):
    assert log_so3(np.zeros((0, 3, 3))).shape == (0, 3)
    assert log_so3(np.zeros((2, 0, 3, 3))).shape == (2, 0, 3)
    w = rotvecs(rng, 12)
    w[0] = [np.pi, 0, 0]
    R = exp_so3(w).reshape(3, 4, 3, 3)
    assert_allclose(log_so3(R), log_so3(R.reshape(-1, 3, 3)).reshape(3, 4, 3), atol=0)
    assert_allclose(log_so3(R[0, :1]), log_so3(R[0, 0])[None], atol=0)
    # NaN in, NaN out, the other rows untouched (including one on the near-pi branch)
    Rn = R.reshape(-1, 3, 3).copy()
    Rn[3, 1, 2] = np.nan
    Ln = log_so3(Rn)
    assert np.isnan(Ln[3]).all()
    assert_allclose(np.delete(Ln, 3, axis=0), np.delete(log_so3(R.reshape(-1, 3, 3)), 3, axis=0),
                    atol=0)
    assert np.isnan(log_so3(np.full((3, 3), np.nan))).all()
    assert np.isnan(exp_so3([np.nan, 0.0, 0.0])).all()
    with pytest.raises(ValueError, match=r"R: expected \(\.\.\., 3, 3\), got \(4, 4\)"):
        log_so3(np.eye(4))


def test_exp_log_leave_inputs_alone(rng):
    w = rotvecs(rng, 5)
    w0 = w.copy()
    R = exp_so3(w)
    R0 = R.copy()
    L = log_so3(R)
    assert_allclose(w, w0, atol=0)
    assert_allclose(R, R0, atol=0)
    assert not np.shares_memory(L, R)
    assert not np.shares_memory(R, w)
    L[:] = 0.0
    assert_allclose(R, R0, atol=0)


@prop
@given(rotvec_open)
def test_prop_log_inverts_exp(w):
    R = exp_so3(w)
    assert_rotation(R)
    assert_allclose(log_so3(R), w, rtol=0, atol=CLOSED_FORM)
    assert_allclose(exp_so3(-w), R.T, rtol=0, atol=CLOSED_FORM)


@prop
@given(rotvec_any)
def test_prop_exp_inverts_log(w):
    R = exp_so3(w)
    assert_allclose(exp_so3(log_so3(R)), R, rtol=0, atol=CLOSED_FORM)


# --- average_rotations -----------------------------------------------------------------------


def _chordal_mean_tolerance(R: np.ndarray, wts: np.ndarray | None = None) -> float:
    """Error bound of two implementations of the chordal mean: both take the top eigenvector of
    M = Σ wᵢ qᵢqᵢᵀ (4×4), whose rounding error is ~ n·eps·‖M‖ and is amplified by 1/gap, the gap
    between its two largest eigenvalues (Davis–Kahan). A factor 10 covers the different
    summation orders and eigen-solvers (LAPACK builds differ between machines)."""
    w = np.ones(len(R)) if wts is None else wts
    q = Rotation.from_matrix(R).as_quat()
    M = (w[:, None, None] * q[:, :, None] * q[:, None, :]).sum(axis=0)
    ev = np.linalg.eigvalsh(M)
    return 10 * len(R) * np.finfo(float).eps * ev[-1] / (ev[-1] - ev[-2])


def test_average_matches_scipy_mean(rng):
    R = Rotation.random(40, rng=rng).as_matrix()
    wts = rng.uniform(0.1, 2.0, size=40)
    assert_allclose(average_rotations(R), Rotation.from_matrix(R).mean().as_matrix(),
                    rtol=0, atol=_chordal_mean_tolerance(R))
    assert_allclose(average_rotations(R, wts),
                    Rotation.from_matrix(R).mean(weights=wts).as_matrix(), rtol=0,
                    atol=_chordal_mean_tolerance(R, wts))
    assert_rotation(average_rotations(R))


def test_average_of_one_and_of_identical(rng):
    R0 = Rotation.random(rng=rng).as_matrix()
    assert_allclose(average_rotations(R0[None]), R0, rtol=0, atol=CLOSED_FORM)
    assert_allclose(average_rotations(np.stack([R0] * 7)), R0, rtol=0, atol=CLOSED_FORM)


def test_average_of_symmetric_perturbations_is_the_centre(rng):
    R0 = Rotation.random(rng=rng).as_matrix()
    d = rotvecs(rng, 10, max_angle=1.0)
    R = R0 @ exp_so3(np.concatenate([d, -d]))
    assert_allclose(average_rotations(R), R0, rtol=0, atol=CLOSED_FORM)


def test_average_noiseless_recovery_under_rotation(rng):
    """mean(Q R_i) == Q mean(R_i) (left invariance), also for R_i spread over half-turns."""
    R = exp_so3(rotvecs(rng, 30, max_angle=np.pi))
    Q = Rotation.random(rng=rng).as_matrix()
    assert_allclose(average_rotations(Q @ R), Q @ average_rotations(R), rtol=0, atol=CHAIN)


def test_average_stacks_weights_and_nan(rng):
    R = Rotation.random(2 * 6, rng=rng).as_matrix().reshape(2, 6, 3, 3)
    M = average_rotations(R)
    assert M.shape == (2, 3, 3)
    assert_allclose(M[1], average_rotations(R[1]), atol=0)
    # zero weight == left out; NaN == left out
    wts = np.array([1.0, 0.0, 1.0, 1.0, 1.0, 1.0])
    keep = [0, 2, 3, 4, 5]
    assert_allclose(average_rotations(R[0], wts), average_rotations(R[0, keep]), atol=CLOSED_FORM)
    Rn = R[0].copy()
    Rn[1, 0, 0] = np.nan
    assert_allclose(average_rotations(Rn), average_rotations(R[0, keep]), atol=CLOSED_FORM)
    # nothing left to average: NaN, not a made-up identity
    assert np.isnan(average_rotations(np.full((3, 3, 3), np.nan))).all()
    assert np.isnan(average_rotations(R[0], np.zeros(6))).all()
    both = np.stack([R[0], np.full((6, 3, 3), np.nan)])
    out = average_rotations(both)
    assert np.isnan(out[1]).all()
    assert_allclose(out[0], average_rotations(R[0]), atol=0)


def test_average_bad_input():
    with pytest.raises(ValueError, match=r"R: expected \(\.\.\., N>=1, 3, 3\), got \(0, 3, 3\)"):
        average_rotations(np.zeros((0, 3, 3)))
    with pytest.raises(ValueError, match=r"R: expected \(\.\.\., N>=1, 3, 3\), got \(3, 3\)"):
        average_rotations(np.eye(3))
    with pytest.raises(ValueError, match=r"R: expected \(\.\.\., 3, 3\)"):
        average_rotations(np.zeros((4, 4, 4)))


def test_average_leaves_input_alone(rng):
    R = Rotation.random(5, rng=rng).as_matrix()
    R[2] = np.nan
    R0 = R.copy()
    average_rotations(R)
    assert_allclose(R, R0, atol=0)


@prop
@given(rotvec_any, st.integers(1, 6))
def test_prop_average_of_identical(w, n):
    R = exp_so3(w)
    assert_allclose(average_rotations(np.stack([R] * n)), R, rtol=0, atol=CLOSED_FORM)


@prop
@given(rotvec_any, st.lists(rotvec_open.map(lambda d: d / 3.0), min_size=1, max_size=4))
def test_prop_average_of_symmetric(w, ds):
    R0 = exp_so3(w)
    d = np.array(ds)                       # |d| < pi/3: the chordal mean is the centre
    R = R0 @ exp_so3(np.concatenate([d, -d]))
    assert_allclose(average_rotations(R), R0, rtol=0, atol=1e-13)


# --- package docstring -----------------------------------------------------------------------


def test_package_doctest_runs():
    result = doctest.testmod(humrep_lab.geometry, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 5
    assert result.failed == 0
