"""Compiled clearance distances: closed forms, dense sampling, the vectorized FK, and the
independent pinocchio + coal implementation (agreement to 1e-6 m)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from humrep_lab.cell.cell import Box, Cell, Pedestal
from humrep_lab.cell.clearance import (
    BOX,
    CAPSULE,
    PLANE,
    body_frames,
    build_scene,
    check_values,
    collision_hook,
    min_clearance,
    segment_box,
    segment_segment,
    trajectory_clearance,
)
from humrep_lab.cell.coal_check import CoalScene
from humrep_lab.cell.links import M20IA_CAPSULES
from humrep_lab.cell.specimen import Specimen
from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes
from humrep_lab.robot.kinematics import fk, joint_frames
from humrep_lab.robot.model import m20ia

MODEL = m20ia()
EPS = np.finfo(float).eps


def _dense_segment_box(a, b, half, n=400_001):
    t = np.linspace(0.0, 1.0, n)[:, None]
    q = np.abs(a + t * (b - a)) - half
    sd = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    return sd.min(), 1.0 / (n - 1) * np.linalg.norm(b - a)


def test_segment_distances_closed_forms():
    z = np.zeros(3)
    x = np.array([1.0, 0.0, 0.0])
    # parallel, crossing, skew, point-point, point-segment
    up = np.array([0.0, 0.3, 0.0])
    assert segment_segment(z, x, z + up, x + up) == pytest.approx(0.3, abs=4 * EPS)
    assert segment_segment(z, x, np.array([0.5, -1, 0]), np.array([0.5, 1, 0])) == 0.0
    assert segment_segment(z, x, np.array([0.5, -1, 2]),
                           np.array([0.5, 1, 2])) == pytest.approx(2.0)
    assert segment_segment(z, z, x, x) == pytest.approx(1.0)
    assert segment_segment(np.array([2.0, 1, 0]), np.array([2.0, 1, 0]), z, x) == pytest.approx(
        math.sqrt(2.0))
    half = np.array([0.5, 0.5, 0.5])
    # above a face, past an edge, through the box (depth = 0.5 at the centre)
    assert segment_box(np.array([-2.0, 0, 1]), np.array([2.0, 0, 1]), half) == pytest.approx(0.5)
    assert segment_box(np.array([1.5, 1.5, -3]), np.array([1.5, 1.5, 3]), half) == pytest.approx(
        math.sqrt(2.0))
    assert segment_box(np.array([-2.0, 0, 0]), np.array([2.0, 0, 0]), half) == pytest.approx(
        -0.5, abs=1e-9)


def test_segment_box_matches_dense_sampling(rng):
    for _ in range(40):
        a, b = rng.normal(size=3), rng.normal(size=3)
        half = rng.uniform(0.05, 0.8, size=3)
        dense, step = _dense_segment_box(a, b, half)
        # the dense minimum is within one sampling step (distance is 1-Lipschitz) of the exact
        assert dense - step - 1e-12 <= segment_box(a, b, half) <= dense + 1e-12


def test_body_frames_match_the_vectorized_fk(rng):
    scene = build_scene()
    q = rng.uniform(-3, 3, size=(20, 6))
    R, p = joint_frames(MODEL, q)
    T_root_base = np.linalg.inv(MODEL.chain.T_base_root)
    out = np.empty((8, 4, 4))
    for i in range(len(q)):
        body_frames(q[i], scene.chain, out)
        np.testing.assert_allclose(out[1:7, :3, 3], p[i, :6] @ T_root_base[:3, :3].T
                                   + T_root_base[:3, 3], atol=1e-14)
        np.testing.assert_allclose(out[1:7, :3, :3], T_root_base[:3, :3] @ R[i, :6],
                                   atol=1e-14)
        np.testing.assert_allclose(out[7], T_root_base @ fk(MODEL, q[i]), atol=1e-14)


def _scene(activity="JL"):
    cell = Cell(floor_z=-0.5, pedestal=Pedestal((0.8, 0.8)),
                keep_out=(Box("table", (1.2, 0.3, -0.1), (0.6, 0.8, 0.8), 0.3),
                          Box("stand", (-0.4, -1.2, 0.5), (0.3, 0.3, 2.0), -1.0)))
    T = virtual_toolframes(Fixture(humerus_length=0.3)).T_EE_H[5]
    return build_scene(cell, Specimen.for_activity(activity, 0.3), T)


def test_scene_checks_cover_floor_boxes_self_and_specimen():
    scene = _scene()
    names = [scene.check_name(k) for k in range(len(scene.checks))]
    assert "forearm (link_4) vs floor" in names
    assert "prosthetic_hand (specimen) vs pedestal" in names
    assert "wrist (link_5) vs base (base_link)" in names
    assert "prosthetic_jug (specimen) vs j3_casting (link_3)" in names
    kinds = set(scene.checks[:, 0].tolist())
    assert kinds == {PLANE, BOX, CAPSULE}
    # adjacent links and the turret/base are never checked against each other or the floor
    pairs = {(int(scene.cap_body[a]), int(scene.cap_body[b])) for k, a, b in scene.checks
             if k == CAPSULE}
    assert not any(abs(a - b) == 1 and a < 7 and b < 7 for a, b in pairs)
    assert not any(int(scene.cap_body[a]) in (0, 1) for k, a, _ in scene.checks if k != CAPSULE)
    assert len(scene.cap_r) == len(M20IA_CAPSULES) + 8   # post, clamp, head, bone, 4 segments


@pytest.mark.parametrize("activity", ["JL", "JJ"])
def test_compiled_distances_agree_with_coal(rng, activity):
    """Every check at random joints: equal to coal's to 1e-6 m where the shapes are apart,
    and for overlapping capsule/floor pairs; for a capsule inside a box our depth (the deepest
    point of the axis) never exceeds coal's (the translation that separates them), same sign."""
    scene = _scene(activity)
    q = rng.uniform(-2.5, 2.5, size=(150, 6))
    ours = check_values(scene, q)
    theirs = CoalScene(scene).distances(q)
    apart = ours > 1e-6
    assert apart.mean() > 0.5 and (~apart).sum() > 20
    np.testing.assert_allclose(ours[apart], theirs[apart], rtol=0, atol=1e-6)
    boxes = np.broadcast_to(scene.checks[:, 0] == BOX, ours.shape)
    np.testing.assert_allclose(ours[~apart & ~boxes], theirs[~apart & ~boxes], atol=1e-6)
    inside = ~apart & boxes & (ours < -1e-6)
    assert inside.any()
    assert np.all(theirs[inside] <= ours[inside] + 1e-6) and np.all(theirs[inside] < 0)


def test_trajectory_clearance_is_the_minimum_of_every_check(rng):
    scene = _scene()
    q = rng.uniform(-2.5, 2.5, size=(200, 6))
    q[7] = np.nan
    c = trajectory_clearance(scene, q)
    every = check_values(scene, q)
    known = np.isfinite(q).all(axis=1)
    np.testing.assert_array_equal(c.per_frame[known], every[known].min(axis=1))
    assert np.isnan(c.per_frame[7]) and c.check[7] == -1
    assert c.minimum == np.nanmin(c.per_frame) and c.frame == int(np.nanargmin(c.per_frame))
    assert c.pair == scene.check_name(int(c.check[c.frame]))
    assert c.depth == max(0.0, -c.minimum)


def test_min_clearance_api_default_cell():
    """The elbow below base_link (the CMU 14_14 placement of the issue): not clear, and named."""
    q = np.radians([[0.0, 140.0, 100.0, 0.0, 30.0, 0.0]])
    c = min_clearance(q)
    assert not c.clear and c.minimum < 0
    assert "vs floor" in c.pair
    home = min_clearance(np.zeros((1, 6)),
                         virtual_toolframes(Fixture()).T_EE_H[0], Specimen.for_activity("JJ", 0.3))
    assert home.clear


def test_collision_hook_for_the_simulated_controller():
    scene = build_scene()
    hook = collision_hook(scene)
    q = np.radians([[0.0, 0, 0, 0, 0, 0], [0.0, 140.0, 100.0, 0.0, 30.0, 0.0],
                    [np.nan, 0, 0, 0, 0, 0]])
    np.testing.assert_array_equal(hook(q), [False, True, True])
    c = trajectory_clearance(scene, q[:1]).minimum
    assert not collision_hook(scene, threshold=c)(q[:1])[0]
    assert collision_hook(scene, threshold=c + 1e-9)(q[:1])[0]
