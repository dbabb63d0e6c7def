"""ISB humerothoracic angles: Y-X-Y round trip and the anatomical meaning of the angles."""

from __future__ import annotations

import numpy as np

from humrep_lab.geometry import rot_x, rot_y
from humrep_lab.verify.angles import humerothoracic_angles, thorax_isb_from_axes, yxy_angles


def test_yxy_round_trip(rng):
    a = rng.uniform(-np.pi, np.pi, 200)
    b = rng.uniform(0.01, np.pi - 0.01, 200)
    c = rng.uniform(-np.pi, np.pi, 200)
    R = rot_y(a) @ rot_x(b) @ rot_y(c)
    got = yxy_angles(R)
    back = rot_y(got[:, 0]) @ rot_x(got[:, 1]) @ rot_y(got[:, 2])
    np.testing.assert_allclose(back, R, atol=1e-12)
    np.testing.assert_allclose(got[:, 1], b, atol=1e-9)
    lock = yxy_angles(rot_y(np.array([0.7])))             # arm along the trunk
    np.testing.assert_allclose(lock[0], [0.0, 0.0, 0.7], atol=1e-12)


def test_abduction_and_flexion_of_a_right_arm():
    # thorax axes = lab axes: ML = x (right), AP = y (anterior), IS = z (up)
    T = thorax_isb_from_axes(np.eye(3))
    # our humerus frame: z along the shaft towards the shoulder, y anterior, x = y x z
    def humerus(shaft_up, anterior):
        z = np.asarray(shaft_up, float)
        y = np.asarray(anterior, float)
        return np.stack([np.cross(y, z), y, z], axis=1)[None]
    hanging = humerothoracic_angles(T, humerus([0, 0, 1], [0, 1, 0]))
    assert np.degrees(hanging[0, 1]) < 1e-6
    # abducted 90 deg: the elbow out to the right, so the shaft (towards the shoulder) points
    # medially (-x); the plane of elevation is the frontal plane: 0
    abd = np.degrees(humerothoracic_angles(T, humerus([-1, 0, 0], [0, 1, 0]))[0])
    np.testing.assert_allclose(abd[:2], [0.0, 90.0], atol=1e-9)
    # flexed 90 deg: elbow forward, the shaft points posteriorly (-y): plane 90
    flex = np.degrees(humerothoracic_angles(T, humerus([0, -1, 0], [0, 0, -1]))[0])
    np.testing.assert_allclose(np.abs(flex[:2]), [90.0, 90.0], atol=1e-9)
