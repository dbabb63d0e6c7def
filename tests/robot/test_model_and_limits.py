"""Robot model loading, joint conventions at the controller boundary, and limit checks."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.errors import InputFormatError
from humrep_lab.robot import (
    JointLimits,
    acceleration_utilisation,
    fanuc_to_urdf,
    m20ia,
    position_margin,
    urdf_to_fanuc,
    velocity_utilisation,
    within_position_limits,
)
from humrep_lab.robot.model import parse_urdf_chain
from humrep_lab.robot.reference import pinocchio_model
from tests.tolerances import CLOSED_FORM

MODEL = m20ia()


def test_bundled_urdf_loads_in_pinocchio_with_the_published_numbers():
    pm = pinocchio_model()
    assert pm.nq == 6
    assert pm.existFrame("tool0") and pm.existFrame("base")
    np.testing.assert_allclose(pm.velocityLimit, np.radians([195, 175, 180, 360, 360, 550]),
                               atol=1e-6)
    np.testing.assert_allclose(MODEL.chain.velocity, pm.velocityLimit, atol=0)
    np.testing.assert_allclose(MODEL.chain.T_base_root[:3, 3], [0.0, 0.0, -0.525], atol=0)


def test_controller_limits_are_the_manual_ranges():
    lim = MODEL.limits
    np.testing.assert_allclose(np.degrees(lim.lower), [-170, -100, -185, -200, -140, -270],
                               atol=1e-12)
    np.testing.assert_allclose(np.degrees(lim.upper), [170, 160, 273.12, 200, 140, 270],
                               atol=1e-12)
    assert lim.acceleration is None
    assert acceleration_utilisation(np.ones(6), lim) is None


def test_j2_j3_coupling_round_trip(rng):
    q = rng.normal(size=(100, 6))
    j = urdf_to_fanuc(q)
    np.testing.assert_allclose(j[:, 2], q[:, 2] - q[:, 1], atol=CLOSED_FORM)
    np.testing.assert_array_equal(j[:, [0, 1, 3, 4, 5]], q[:, [0, 1, 3, 4, 5]])
    np.testing.assert_allclose(fanuc_to_urdf(j), q, atol=CLOSED_FORM)
    q_before = q.copy()
    urdf_to_fanuc(q)
    np.testing.assert_array_equal(q, q_before)   # inputs are never modified
    with pytest.raises(ValueError, match=r"q_urdf: expected \(\.\.\., 6\)"):
        urdf_to_fanuc(np.zeros(3))


def test_position_limits_are_checked_in_the_fanuc_convention():
    lim = MODEL.limits
    # θ2 = 150°, θ3 = 150°: URDF θ3 is fine, but FANUC J3 = 0 is fine too; push J3 instead:
    q = np.radians([0.0, 150.0, -40.0, 0.0, 0.0, 0.0])       # FANUC J3 = -190° < -185°
    assert not within_position_limits(q, lim)
    assert position_margin(q, lim)[2] == pytest.approx(np.radians(-5.0), abs=1e-12)
    q_ok = np.radians([0.0, 150.0, -30.0, 0.0, 0.0, 0.0])    # FANUC J3 = -180°
    assert within_position_limits(q_ok, lim)
    assert not within_position_limits(np.full(6, np.nan), lim)


def test_velocity_utilisation_and_conservative_j3():
    lim = MODEL.limits
    v = np.radians([195.0, 175.0 / 2, 0.0, 0.0, 360.0, -550.0])
    u = velocity_utilisation(v, lim)
    # FANUC dJ3 = dθ3 - dθ2 = -87.5°/s -> 0.486; URDF dθ3 = 0 -> 0: the larger counts
    np.testing.assert_allclose(u, [1.0, 0.5, 87.5 / 180, 0.0, 1.0, 1.0], atol=1e-12)
    v2 = np.radians([0.0, 90.0, 180.0, 0.0, 0.0, 0.0])        # FANUC dJ3 = 90, URDF dθ3 = 180
    assert velocity_utilisation(v2, lim)[2] == pytest.approx(1.0, abs=1e-12)
    relaxed = JointLimits(j3_velocity_on_urdf_too=False)
    assert velocity_utilisation(v2, relaxed)[2] == pytest.approx(0.5, abs=1e-12)


def test_acceleration_limits_when_set():
    lim = JointLimits(acceleration=np.full(6, 10.0))
    u = acceleration_utilisation(np.array([5.0, 1.0, 3.0, 0.0, 0.0, 20.0]), lim)
    np.testing.assert_allclose(u, [0.5, 0.1, 0.2, 0.0, 0.0, 2.0], atol=1e-12)
    with pytest.raises(ValueError, match="acceleration"):
        JointLimits(acceleration=np.zeros(6))
    with pytest.raises(ValueError, match="lower < upper"):
        JointLimits(lower=np.zeros(6), upper=np.zeros(6))


def test_bad_urdf_is_a_clear_error():
    with pytest.raises(InputFormatError, match="not valid XML"):
        parse_urdf_chain("<robot>")
    bad_axis = MODEL.urdf.replace('<axis xyz="0 -1 0"/>', '<axis xyz="0 -1"/>', 1)
    with pytest.raises(InputFormatError, match="joint_3/axis"):
        parse_urdf_chain(bad_axis)
    with pytest.raises(InputFormatError, match="no joint leads to link 'tool0'"):
        parse_urdf_chain(MODEL.urdf.replace('child link="tool0"', 'child link="tool9"'))


def test_clip_to_position_limits_in_the_controllers_convention():
    from humrep_lab.robot.conventions import fanuc_to_urdf, urdf_to_fanuc
    from humrep_lab.robot.limits import clip_to_position_limits, position_margin

    lim = m20ia().limits
    inside = fanuc_to_urdf(0.5 * (lim.lower + lim.upper))
    np.testing.assert_array_equal(clip_to_position_limits(inside, lim, 0.01), inside)
    # FANUC J2 and J3 both past their upper limits by 0.1 rad
    j = 0.5 * (lim.lower + lim.upper)
    j[[1, 2]] = lim.upper[[1, 2]] + 0.1
    got = clip_to_position_limits(fanuc_to_urdf(j), lim, 0.01)
    # one conversion there and back: a few ulps of the angles
    np.testing.assert_allclose(urdf_to_fanuc(got)[[1, 2]], lim.upper[[1, 2]] - 0.01,
                               rtol=0, atol=8 * np.finfo(float).eps * 4)
    assert position_margin(got, lim).min() >= 0.01 - 1e-12
