"""Virtual tool frames (3 clamp positions × 12 axial rotations) and the tool-frame check."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.geometry import inv, is_rigid, log_so3, make_pose, rot_x, rot_z
from humrep_lab.mapping.toolframes import INCH, Fixture, check_toolframe, virtual_toolframes


def test_36_rigid_frames_in_documented_order():
    vt = virtual_toolframes()
    assert len(vt) == 36 and vt.T_EE_H.shape == (36, 4, 4)
    assert is_rigid(vt.T_EE_H, tol=1e-12).all()
    assert vt.labels[0] == "proximal clamp, 0 deg"
    assert vt.labels[13] == "midshaft clamp, 30 deg"
    assert vt.labels[35] == "distal clamp, 330 deg"
    assert len(set(vt.labels)) == 36


@pytest.mark.parametrize("outward", [True, False])
def test_consecutive_rotations_are_30_deg_about_the_humerus_axis(outward):
    vt = virtual_toolframes(Fixture(head_outward=outward))
    T = vt.T_EE_H.reshape(3, 12, 4, 4)
    for clamp in range(3):
        for k in range(12):
            rel = inv(T[clamp, k]) @ T[clamp, (k + 1) % 12]    # in the humerus frame
            np.testing.assert_allclose(rel, make_pose(rot_z(np.radians(30.0)), np.zeros(3)),
                                       atol=1e-12)
            w = log_so3(rel[:3, :3])
            assert np.degrees(np.linalg.norm(w)) == pytest.approx(30.0, abs=1e-9)


@pytest.mark.parametrize("outward", [True, False])
def test_clamp_distances_along_the_shaft(outward):
    fx = Fixture(humerus_length=0.32, head_radius=0.025, head_outward=outward)
    want = (0.025 + 0.0254, 0.16, 0.32 - 0.0254)
    assert fx.clamp_distances() == pytest.approx(want, abs=1e-15)
    vt = virtual_toolframes(fx).T_EE_H.reshape(3, 12, 4, 4)
    clamp_in_ee = fx.T_EE_clamp
    axis_in_ee = clamp_in_ee[:3, 2]
    for c, d in enumerate(want):
        for T in vt[c]:
            # the clamp centre lies d distal of the GH centre on the humerus shaft (−z_h)
            clamp_in_h = inv(T) @ clamp_in_ee[:, 3]
            np.testing.assert_allclose(clamp_in_h[:3], [0.0, 0.0, -d], atol=1e-12)
            # the humerus axis is the clamp's cylinder axis, head outward or towards the flange
            sign = 1.0 if outward else -1.0
            np.testing.assert_allclose(T[:3, 2], sign * axis_in_ee, atol=1e-12)


def test_default_fixture_puts_the_shaft_across_the_flange():
    vt = virtual_toolframes()
    # humerus z along tool0 x (not tool0 z, which would only offset J6)
    np.testing.assert_allclose(vt.T_EE_H[:, :3, 2], np.tile([1.0, 0.0, 0.0], (36, 1)),
                               atol=1e-12)
    np.testing.assert_allclose(vt.T_EE_H[:, 2, 3], 0.10, atol=1e-12)
    assert INCH == 0.0254


def test_other_rotation_counts_and_a_custom_clamp():
    clamp = make_pose(rot_x(0.3), [0.01, 0.02, 0.15])
    vt = virtual_toolframes(Fixture(T_EE_clamp=clamp, n_rotations=4))
    assert len(vt) == 12
    rel = inv(vt.T_EE_H[0]) @ vt.T_EE_H[1]
    np.testing.assert_allclose(rel, make_pose(rot_z(np.pi / 2), np.zeros(3)), atol=1e-12)
    assert len(virtual_toolframes(Fixture(n_rotations=1))) == 3


def test_too_short_humerus_is_refused():
    with pytest.raises(ValueError, match="humerus_length"):
        virtual_toolframes(Fixture(humerus_length=0.05))


def test_check_toolframe(rng):
    good = make_pose(rot_z(0.7) @ rot_x(-0.2), [0.1, 0.0, 0.2])
    np.testing.assert_array_equal(check_toolframe(good), good)
    scaled = good.copy()
    scaled[:3, :3] *= 1.01
    with pytest.raises(ValueError, match="my_tf: not a rigid"):
        check_toolframe(scaled, name="my_tf")
    mirrored = good.copy()
    mirrored[:3, 0] *= -1.0                                  # det −1
    with pytest.raises(ValueError, match="rigid"):
        check_toolframe(mirrored)
    bottom = good.copy()
    bottom[3, 0] = 0.5
    with pytest.raises(ValueError, match="rigid"):
        check_toolframe(bottom)
    nan = good.copy()
    nan[0, 3] = np.nan
    with pytest.raises(ValueError, match="rigid"):
        check_toolframe(nan)
    with pytest.raises(ValueError, match=r"\(4, 4\)"):
        check_toolframe(np.stack([good, good]))
    with pytest.raises(ValueError):
        check_toolframe(np.eye(3))
