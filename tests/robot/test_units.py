"""instruments.fanuc.units: FANUC XYZWPR (mm, deg, R = Rz(r) Ry(p) Rx(w)) <-> poses (m, rad)."""

from __future__ import annotations

import doctest

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

import instruments.fanuc.units
from humrep_lab.geometry import is_rigid, make_pose, rot_x, rot_y, rot_z
from instruments.fanuc.units import from_xyzwpr, to_xyzwpr
from tests.tolerances import CHAIN, CLOSED_FORM

C, S = np.cos(np.radians(30.0)), np.sin(np.radians(30.0))


def random_xyzwpr(rng: np.random.Generator, n: int, max_p: float = 89.0) -> np.ndarray:
    return np.column_stack([
        rng.uniform(-2000.0, 2000.0, size=(n, 3)),
        rng.uniform(-179.9, 179.9, size=n),
        rng.uniform(-max_p, max_p, size=n),
        rng.uniform(-179.9, 179.9, size=n),
    ])


def assert_same_pose(A: np.ndarray, B: np.ndarray, atol: float = CHAIN) -> None:
    assert_allclose(A[..., :3, :3], B[..., :3, :3], rtol=0, atol=atol)
    assert_allclose(A[..., :3, 3], B[..., :3, 3], rtol=0, atol=1e-12)   # metres
    assert_allclose(A[..., 3, :], B[..., 3, :], rtol=0, atol=0)


# --- known answers, checked column by column by hand ------------------------------------------


def test_w_90_only():
    """W = 90: about fixed x. x stays, y -> z, z -> -y."""
    T = from_xyzwpr([0.0, 0.0, 0.0, 90.0, 0.0, 0.0])
    assert_allclose(T[:3, 0], [1, 0, 0], rtol=0, atol=CLOSED_FORM)
    assert_allclose(T[:3, 1], [0, 0, 1], rtol=0, atol=CLOSED_FORM)
    assert_allclose(T[:3, 2], [0, -1, 0], rtol=0, atol=CLOSED_FORM)


def test_p_90_only():
    """P = 90: about fixed y. x -> -z, y stays, z -> x."""
    T = from_xyzwpr([0.0, 0.0, 0.0, 0.0, 90.0, 0.0])
    assert_allclose(T[:3, 0], [0, 0, -1], rtol=0, atol=CLOSED_FORM)
    assert_allclose(T[:3, 1], [0, 1, 0], rtol=0, atol=CLOSED_FORM)
    assert_allclose(T[:3, 2], [1, 0, 0], rtol=0, atol=CLOSED_FORM)


def test_r_90_only():
    """R = 90: about fixed z. x -> y, y -> -x, z stays."""
    T = from_xyzwpr([0.0, 0.0, 0.0, 0.0, 0.0, 90.0])
    assert_allclose(T[:3, 0], [0, 1, 0], rtol=0, atol=CLOSED_FORM)
    assert_allclose(T[:3, 1], [-1, 0, 0], rtol=0, atol=CLOSED_FORM)
    assert_allclose(T[:3, 2], [0, 0, 1], rtol=0, atol=CLOSED_FORM)


def test_fixed_axes_order():
    """W = 90 then R = 90, both about fixed axes: Rz(90) Rx(90).

    Tool x: Rx leaves it, Rz turns it to y. Tool y: Rx turns it to z, Rz leaves it.
    Tool z: Rx turns it to -y, Rz turns -y to x.
    """
    T = from_xyzwpr([0.0, 0.0, 0.0, 90.0, 0.0, 90.0])
    assert_allclose(T[:3, :3], np.column_stack([[0, 1, 0], [0, 0, 1], [1, 0, 0]]),
                    rtol=0, atol=CLOSED_FORM)


def test_translation_is_mm_to_m_and_30_deg_values():
    T = from_xyzwpr([1200.0, -350.5, 0.25, 0.0, 0.0, 30.0])
    assert_allclose(T[:3, 3], [1.2, -0.3505, 0.00025], rtol=0, atol=CLOSED_FORM)
    assert_allclose(T[:3, :3], [[C, -S, 0], [S, C, 0], [0, 0, 1]], rtol=0, atol=CLOSED_FORM)
    assert_allclose(T[3], [0, 0, 0, 1], atol=0)
    assert_allclose(to_xyzwpr(T), [1200.0, -350.5, 0.25, 0.0, 0.0, 30.0], rtol=0, atol=1e-12)


def test_to_xyzwpr_known_answers():
    assert_allclose(to_xyzwpr(np.eye(4)), np.zeros(6), rtol=0, atol=0)
    assert_allclose(to_xyzwpr(make_pose(rot_x(np.pi / 2), [0.001, 0.002, 0.003])),
                    [1.0, 2.0, 3.0, 90.0, 0.0, 0.0], rtol=0, atol=1e-12)
    assert_allclose(to_xyzwpr(make_pose(rot_y(-np.pi / 6), np.zeros(3))),
                    [0, 0, 0, 0, -30.0, 0], rtol=0, atol=1e-12)
    assert_allclose(to_xyzwpr(make_pose(rot_z(np.pi / 6) @ rot_y(np.pi / 6) @ rot_x(np.pi / 6),
                                        np.zeros(3))),
                    [0, 0, 0, 30.0, 30.0, 30.0], rtol=0, atol=1e-12)


def test_from_xyzwpr_matches_independent_forms(rng):
    v = random_xyzwpr(rng, 300, max_p=180.0)
    T = from_xyzwpr(v)
    w, p, r = np.radians(v[:, 3:]).T
    assert_allclose(T[:, :3, :3], rot_z(r) @ rot_y(p) @ rot_x(w), rtol=0, atol=CLOSED_FORM)
    ref = Rotation.from_euler("ZYX", np.radians(v[:, [5, 4, 3]])).as_matrix()  # intrinsic z-y'-x''
    assert_allclose(T[:, :3, :3], ref, rtol=0, atol=CLOSED_FORM)
    assert_allclose(T[:, :3, 3], v[:, :3] / 1000.0, rtol=0, atol=0)
    assert is_rigid(T, tol=CHAIN).all()


# --- round trips -----------------------------------------------------------------------------


def test_round_trip_away_from_gimbal_lock(rng):
    v = random_xyzwpr(rng, 5000, max_p=89.0)
    back = to_xyzwpr(from_xyzwpr(v))
    assert_allclose(back[:, :3], v[:, :3], rtol=0, atol=1e-12)         # mm
    assert_allclose(back[:, 3:], v[:, 3:], rtol=0, atol=1e-9)          # deg


def test_round_trip_from_poses(rng):
    T = make_pose(Rotation.random(2000, rng=rng).as_matrix(), rng.normal(size=(2000, 3)))
    assert_same_pose(from_xyzwpr(to_xyzwpr(T)), T, atol=CLOSED_FORM)


@pytest.mark.parametrize("p", [90.0, -90.0])
def test_gimbal_lock_is_pose_equivalent(rng, p):
    v = random_xyzwpr(rng, 500)
    v[:, 4] = p
    T = from_xyzwpr(v)
    back = to_xyzwpr(T)
    assert_allclose(back[:, 4], p, rtol=0, atol=1e-12)
    assert_allclose(back[:, 5], 0.0, rtol=0, atol=0)          # documented: R returned as 0
    assert_same_pose(from_xyzwpr(back), T, atol=CLOSED_FORM)
    # only W - R (P = +90) or W + R (P = -90) is defined
    combo = v[:, 3] - v[:, 5] if p > 0 else v[:, 3] + v[:, 5]
    assert_allclose(np.cos(np.radians(back[:, 3] - combo)), 1.0, rtol=0, atol=1e-12)


NEAR_LOCK = [1e-14, 1e-13, 1e-12, 1e-10, 1e-8, 1e-7, 1e-6, 5e-6, 1e-5, 1e-3, 1.0]  # deg from ±90


@pytest.mark.parametrize("d", NEAR_LOCK)
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_near_gimbal_lock_is_pose_equivalent(rng, d, sign):
    """Regression: within ~6e-6 deg of P = ±90 (scipy's lock threshold) the answer set R = 0
    while the lock was not exact and missed the pose by up to ~2e-7 rad."""
    v = random_xyzwpr(rng, 500)
    v[:, 4] = sign * (90.0 - d)
    T = from_xyzwpr(v)
    back = to_xyzwpr(T)
    assert_allclose(back[:, 4], v[:, 4], rtol=0, atol=1e-9)
    assert_same_pose(from_xyzwpr(back), T, atol=1e-13)


def test_angle_ranges(rng):
    T = make_pose(Rotation.random(3000, rng=rng).as_matrix(), np.zeros(3))
    wpr = to_xyzwpr(T)[:, 3:]
    assert np.all((wpr[:, [0, 2]] > -180.0) & (wpr[:, [0, 2]] <= 180.0))
    assert np.all(np.abs(wpr[:, 1]) <= 90.0)
    for v in ([0, 0, 0, 180.0, 0, 180.0], [0, 0, 0, -180.0, 0, -180.0]):
        back = to_xyzwpr(from_xyzwpr(v))
        assert_allclose(np.abs(back[3:]), [180.0, 0.0, 180.0], rtol=0, atol=1e-12)
        assert_same_pose(from_xyzwpr(back), from_xyzwpr(v), atol=CLOSED_FORM)
    # a wrapped input angle means the same pose
    assert_same_pose(from_xyzwpr([1, 2, 3, 370.0, 10.0, -350.0]),
                     from_xyzwpr([1, 2, 3, 10.0, 10.0, 10.0]), atol=CLOSED_FORM)


# --- shapes, bad input, NaN, copies ----------------------------------------------------------


def test_shapes(rng):
    v = random_xyzwpr(rng, 24)
    assert from_xyzwpr(v[0]).shape == (4, 4)
    assert to_xyzwpr(from_xyzwpr(v[0])).shape == (6,)
    assert from_xyzwpr(v[:1]).shape == (1, 4, 4)
    assert to_xyzwpr(from_xyzwpr(v[:1])).shape == (1, 6)
    assert from_xyzwpr(np.zeros((0, 6))).shape == (0, 4, 4)
    assert to_xyzwpr(np.zeros((0, 4, 4))).shape == (0, 6)
    v3 = v.reshape(2, 3, 4, 6)
    assert_allclose(from_xyzwpr(v3), from_xyzwpr(v).reshape(2, 3, 4, 4, 4), atol=0)
    assert_allclose(to_xyzwpr(from_xyzwpr(v3)), to_xyzwpr(from_xyzwpr(v)).reshape(2, 3, 4, 6),
                    atol=0)


def test_bad_shapes_name_the_argument():
    with pytest.raises(ValueError, match=r"xyzwpr: expected \(\.\.\., 6\).*got \(5,\)"):
        from_xyzwpr(np.zeros(5))
    with pytest.raises(ValueError, match=r"xyzwpr: expected \(\.\.\., 6\).*got \(6, 3\)"):
        from_xyzwpr(np.zeros((6, 3)))
    with pytest.raises(ValueError, match=r"xyzwpr: expected \(\.\.\., 6\).*got \(\)"):
        from_xyzwpr(1.0)
    with pytest.raises(ValueError, match=r"T: expected \(\.\.\., 4, 4\), got \(3, 3\)"):
        to_xyzwpr(np.eye(3))
    with pytest.raises(ValueError, match=r"T: expected \(\.\.\., 4, 4\), got \(6,\)"):
        to_xyzwpr(np.zeros(6))


def test_nan_rows_stay_nan(rng):
    """A dropped frame is NaN out, and does not take the rest of the stack down with it."""
    v = random_xyzwpr(rng, 5)
    v[1, 3] = np.nan
    T = from_xyzwpr(v)
    assert np.isnan(T[1, :3, :3]).any()
    assert np.isfinite(np.delete(T, 1, axis=0)).all()
    T[3, 0, 3] = np.nan
    out = to_xyzwpr(T)
    assert np.isnan(out[[1, 3]]).all()
    assert_allclose(out[[0, 2, 4]], v[[0, 2, 4]], rtol=0, atol=1e-9)
    assert np.isnan(to_xyzwpr(np.full((4, 4), np.nan))).all()


def test_inputs_are_not_modified(rng):
    v = random_xyzwpr(rng, 4)
    v0 = v.copy()
    T = from_xyzwpr(v)
    T0 = T.copy()
    out = to_xyzwpr(T)
    assert_allclose(v, v0, atol=0)
    assert_allclose(T, T0, atol=0)
    assert not np.shares_memory(out, T)


def test_module_doctest():
    result = doctest.testmod(instruments.fanuc.units)
    assert result.attempted >= 1
    assert result.failed == 0


# --- properties ------------------------------------------------------------------------------

mm = st.floats(-3000.0, 3000.0, allow_nan=False)
deg = st.floats(-179.0, 179.0, allow_nan=False)
pitch = st.floats(-89.5, 89.5, allow_nan=False)
any_pitch = st.floats(-90.0, 90.0, allow_nan=False)


@settings(deadline=None, max_examples=100)
@given(mm, mm, mm, deg, pitch, deg)
def test_prop_round_trip(x, y, z, w, p, r):
    v = np.array([x, y, z, w, p, r])
    assert_allclose(to_xyzwpr(from_xyzwpr(v)), v, rtol=0, atol=1e-8)


@settings(deadline=None, max_examples=100)
@given(mm, mm, mm, deg, any_pitch, deg)
def test_prop_pose_equivalent_everywhere(x, y, z, w, p, r):
    T = from_xyzwpr([x, y, z, w, p, r])
    assert_same_pose(from_xyzwpr(to_xyzwpr(T)), T, atol=1e-13)
