"""The M-20iA's links as capsules, and which pairs of them may touch.

A capsule is a segment ``p0``–``p1`` in its body's frame plus a radius: every point within the
radius of the segment. Bodies are numbered like the URDF chain: 0 ``base_link`` (fixed),
1–6 ``link_1``…``link_6`` (each link's frame is its joint's frame after the joint rotation,
:func:`humrep_lab.robot.kinematics.joint_frames`), 7 ``tool0`` (the flange; the specimen's
body).

**Sources of the numbers.** Every *length and position along the arm* is a joint offset of the
bundled URDF (``robot/data/m20ia.urdf``, ROS-Industrial ``fanuc_m20ia_support``, from the FANUC
M-20iA Mechanical Unit Operator's Manual B-82874EN): J2 0.525 m above ``base_link`` and
0.150 m in front of J1, upper arm 0.790 m (J2→J3), J4 axis 0.250 m above J3, forearm 0.835 m
(J3→J5 along the J4 axis), J5→flange 0.100 m. The *radii* and the extents across the arm are
**our estimates** of the casting envelopes, made conservatively large (each covers the casting
widths of FANUC's outline drawing as we read it, rounded up): FANUC does not publish a collision
model, and the URDF has no meshes. Measure the robot and adjust :data:`M20IA_CAPSULES` (or raise
the cell's margin) before relying on clearances of a few centimetres.
"""

from __future__ import annotations

from dataclasses import dataclass

BODY_NAMES = ("base_link", "link_1", "link_2", "link_3", "link_4", "link_5", "link_6", "tool0")
TOOL0 = 7


@dataclass(frozen=True)
class Capsule:
    """A capsule on body ``body`` (index into :data:`BODY_NAMES`): segment p0–p1 (m, in the
    body's frame) and radius (m)."""

    name: str
    body: int
    p0: tuple[float, float, float]
    p1: tuple[float, float, float]
    radius: float


# Numbers: lengths from the URDF joint offsets, radii our estimates (module docstring).
M20IA_CAPSULES: tuple[Capsule, ...] = (
    # J1 base casting: a column up to just below J2 (J2 is 0.525 m up), ~0.5 m wide
    Capsule("base", 0, (0.0, 0.0, 0.20), (0.0, 0.0, 0.30), 0.22),
    # J1 turret with the J2 gearbox, from the J1 axis to the J2 axis 0.150 m in front
    Capsule("turret", 1, (0.0, 0.0, -0.10), (0.150, 0.0, 0.0), 0.18),
    # upper arm J2 → J3, 0.790 m along link_2 z
    Capsule("upper_arm", 2, (0.0, 0.0, 0.0), (0.0, 0.0, 0.790), 0.12),
    # J3 casting with the J4–J6 motors behind it, on the J4 axis 0.250 m above J3
    Capsule("j3_casting", 3, (-0.22, 0.0, 0.250), (0.20, 0.0, 0.250), 0.13),
    # forearm on the J4 axis up to the wrist (J5 is 0.835 m along it)
    Capsule("forearm", 4, (0.20, 0.0, 0.0), (0.72, 0.0, 0.0), 0.09),
    # wrist housing across the J5 axis (link_5 y)
    Capsule("wrist", 5, (0.0, -0.06, 0.0), (0.0, 0.06, 0.0), 0.09),
    # J6 and the flange (0.100 m beyond J5; ISO 9409 flange, ~Ø 0.1 m)
    Capsule("flange", 6, (-0.05, 0.0, 0.0), (0.0, 0.0, 0.0), 0.06),
)

# Pairs of robot bodies checked for self-collision (non-adjacent, and able to meet within the
# joint limits): the forearm, wrist and flange against the base, turret and upper arm, and the
# J3 casting against the base.
SELF_PAIRS: tuple[tuple[int, int], ...] = (
    (3, 0), (4, 0), (4, 1), (4, 2), (5, 0), (5, 1), (5, 2), (6, 0), (6, 1), (6, 2),
)
# Bodies the specimen (on tool0) is checked against: base_link and links 1–3.
SPECIMEN_VS: tuple[int, ...] = (0, 1, 2, 3)
# Bodies checked against the floor and the boxes: links 2–6 and the specimen (base_link and
# the J1 turret sit on the mount and only turn about the vertical: a box that close to the J1
# axis is a cell design error, not a motion's).
ENVIRONMENT_BODIES: tuple[int, ...] = (2, 3, 4, 5, 6, TOOL0)
