"""The idealised osseointegrated transhumeral prosthesis: geometry, masses, inertias.

Moved here from ``verify/kinetics.py`` so that one description serves both the interface
kinetics (:mod:`humrep_lab.verify.kinetics`) and the collision geometry of the specimen on the
flange (:mod:`humrep_lab.cell.specimen`).

**Model** (:class:`ProsthesisModel`). One rigid body rigidly attached to the humerus frame
(origin at the glenohumeral (GH) centre, z along the shaft pointing proximally, y anterior,
x = y × z; :mod:`humrep_lab.motion.trajectory`). It is made of solid cylinders: the pylon, which
replaces the resected 75 % of the humerus, the forearm, the hand and, for the jug lift, a jug.
The **interface** (the resection, where the bone meets the implant) is ``h = -0.25 L z`` from
the GH centre, and the pylon ends where the elbow used to be (``-L z``).

**Elbow angle.** The paper (§2.8) gives *interior* elbow angles, i.e. the angle between the arm
and the forearm: 135° for jumping jacks, 180° ("extension") for the jug lift, and 90° for
jogging and internal rotation. The reference code (``calcAllKinetics.m``) uses *flexion*
angles, i.e. how far the forearm turns away from the straight arm: ``forearmRotation`` −π/4,
0 and −π/2. These agree, because flexion = 180° − interior angle:

    ============  ==========================  ================  ================
    activity      paper, interior angle       code, flexion     here, flexion
    ============  ==========================  ================  ================
    JJ            135°                        45° (−π/4)        45°
    JL            180° (+ 3.8 kg jug)         0°                0° + jug
    JO            90°                         90° (−π/2)        90°
    IR            90°                         90° (−π/2)        90°
    GENERIC       —                           —                 90° (our choice)
    ============  ==========================  ================  ================

In this module ``elbow_flexion`` is the flexion angle φ in radians (0 = straight arm). The
forearm points along ``f = (0, sin φ, −cos φ)`` in humerus axes, i.e. distally and, as φ grows,
anteriorly. This is the reference's ``−Rz(90°)·Ry(θ)·ẑ`` with θ = −φ. GENERIC is not an activity
of the study; we give it 90°, the posture of two of the four activities and the one with the
largest off-axis lever arm (the most torsion).

**Gravity.** The reference code uses g = 9.8 m/s². kinematics.md §6.1 and pinocchio use 9.81 m/s².
We default to **9.81 m/s²**, which is closer to standard gravity (9.80665) than 9.8 is. The
difference changes static loads by 0.1 %, which is far below the noise of the comparison. Pass
``g=9.8`` to reproduce the reference exactly.

Units: SI throughout (m, kg, rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.errors import InputFormatError
from humrep_lab.motion.activities import Activity, parse_activity

Array = NDArray[np.float64]

# Elbow flexion per activity, in degrees (0 = straight arm). Sources are in the module docstring.
ELBOW_FLEXION_DEG: dict[Activity, float] = {
    Activity.JJ: 45.0,
    Activity.JL: 0.0,
    Activity.JO: 90.0,
    Activity.IR: 90.0,
    Activity.GENERIC: 90.0,
}
JUG_ACTIVITIES: frozenset[Activity] = frozenset({Activity.JL})


# -- the model -------------------------------------------------------------------------------
def cylinder_inertia(mass: float, length: float, diameter: float) -> Array:
    """Inertia (3, 3) in kg·m² of a solid cylinder about its CoM, axis along z (``cylinderMoI.m``):
    ``Ixx = Iyy = m (3 r² + h²) / 12``, ``Izz = m r² / 2``."""
    r = diameter / 2.0
    ixx = mass * (3.0 * r * r + length * length) / 12.0
    return np.diag([ixx, ixx, mass * r * r / 2.0])


def parallel_axis(inertia: ArrayLike, mass: float, offset: ArrayLike) -> Array:
    """Inertia about a point displaced by ``offset`` (m) from the CoM (``MoI_displace.m``):
    ``I + m (|q|² E − q qᵀ)``."""
    q = np.asarray(offset, dtype=float)
    return np.asarray(inertia, dtype=float) + mass * (q @ q * np.eye(3) - np.outer(q, q))


@dataclass(frozen=True)
class Segment:
    """One cylinder of the model. ``com`` (m) is measured from the interface, in humerus axes.
    ``R`` turns the cylinder's own axes (axis along z) into humerus axes."""

    name: str
    mass: float
    length: float
    diameter: float
    com: Array
    R: Array

    @property
    def inertia(self) -> Array:
        """Inertia (3, 3) about the segment CoM in humerus axes, kg·m²."""
        return self.R @ cylinder_inertia(self.mass, self.length, self.diameter) @ self.R.T


@dataclass(frozen=True)
class ProsthesisModel:
    """Idealised transhumeral osseointegrated prosthesis (Aliaj et al. 2020, Table 1).

    Lengths are in m, masses in kg, angles in rad. Every number is stated once, here, with its
    source: Table 1 of the paper, which matches the constants hard-coded in
    ``calcKineticsMethod1.m`` / ``calcKineticsMethod1Jug.m`` (seed_pipeline.md §12,
    kinematics.md §6.3). ``humerus_length`` L comes from the subject, as the arm length of the
    motion-capture data. The pylon replaces the resected part of the humerus, so it is
    ``(1 − residual_fraction) L`` long (Table 1: 0.75 × arm length) and its distal end is at the
    original elbow. Use :meth:`for_activity` for the per-activity elbow angle and jug.
    """

    humerus_length: float
    elbow_flexion: float = math.radians(ELBOW_FLEXION_DEG[Activity.GENERIC])
    jug: bool = False
    g: float = 9.81                      # m/s²; the reference code used 9.8 (module docstring)
    residual_fraction: float = 0.25      # residual bone / humerus length ("25 % amputation level")
    pylon_density: float = 0.50823       # kg/m, Table 1 "Arm Connection"
    pylon_attachment_mass: float = 0.15  # kg each; Table 1's "+ 0.3" = 2 attachments × 0.15
    pylon_attachments: int = 2
    pylon_diameter: float = 0.060        # Table 1
    forearm_mass: float = 1.013          # Table 1
    forearm_length: float = 0.2540       # Table 1
    forearm_diameter: float = 0.0762     # Table 1 (elbow width)
    hand_mass: float = 0.416             # Table 1
    hand_length: float = 0.1524          # Table 1
    hand_diameter: float = 0.0540        # Table 1 (wrist width)
    jug_mass: float = 3.800              # Table 1 (a 1-gallon jug, JL only)
    jug_length: float = 0.2500           # Table 1
    jug_diameter: float = 0.1500         # Table 1

    def __post_init__(self) -> None:
        positive = ("humerus_length", "pylon_density", "pylon_diameter", "forearm_mass",
                    "forearm_length", "forearm_diameter", "hand_mass", "hand_length",
                    "hand_diameter", "jug_mass", "jug_length", "jug_diameter")
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise InputFormatError(f"{value!r}", field=name, expected="a finite value > 0")
        for name in ("g", "pylon_attachment_mass"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise InputFormatError(f"{value!r}", field=name, expected="a finite value >= 0")
        if not 0.0 <= self.residual_fraction < 1.0:
            raise InputFormatError(f"{self.residual_fraction!r}", field="residual_fraction",
                                   expected="0 <= fraction < 1")
        if not (math.isfinite(self.elbow_flexion) and abs(self.elbow_flexion) <= math.pi):
            raise InputFormatError(f"{self.elbow_flexion!r} rad", field="elbow_flexion",
                                   expected="a flexion angle in [-pi, pi] rad")
        if int(self.pylon_attachments) != self.pylon_attachments or self.pylon_attachments < 0:
            raise InputFormatError(f"{self.pylon_attachments!r}", field="pylon_attachments",
                                   expected="a non-negative integer")

    @classmethod
    def for_activity(cls, activity: Activity | str, humerus_length: float,
                     **overrides: Any) -> ProsthesisModel:
        """The model for an activity: the elbow flexion of :data:`ELBOW_FLEXION_DEG`, and the
        jug for the jug lift. ``overrides`` replace any other field (e.g. ``g=9.8``)."""
        act = activity if isinstance(activity, Activity) else parse_activity(activity)
        fields: dict[str, Any] = {"elbow_flexion": math.radians(ELBOW_FLEXION_DEG[act]),
                                  "jug": act in JUG_ACTIVITIES}
        fields.update(overrides)
        return cls(humerus_length=float(humerus_length), **fields)

    # -- geometry ----------------------------------------------------------------------------
    @property
    def residual_length(self) -> float:
        """Residual bone length (GH centre → interface), m."""
        return self.residual_fraction * self.humerus_length

    @property
    def pylon_length(self) -> float:
        """Pylon length (interface → elbow), m."""
        return (1.0 - self.residual_fraction) * self.humerus_length

    @property
    def pylon_mass(self) -> float:
        """Pylon mass: its length × linear density, plus the attachments, kg."""
        return (self.pylon_length * self.pylon_density
                + self.pylon_attachments * self.pylon_attachment_mass)

    @property
    def interface_offset(self) -> Array:
        """The interface point from the GH centre, in humerus axes, m: ``(0, 0, −0.25 L)``."""
        return np.array([0.0, 0.0, -self.residual_length])

    @property
    def forearm_direction(self) -> Array:
        """Unit vector from the elbow towards the hand, in humerus axes."""
        phi = self.elbow_flexion
        return np.array([0.0, math.sin(phi), -math.cos(phi)])

    @property
    def forearm_rotation(self) -> Array:
        """Forearm axes in humerus axes (the reference's ``Rz(90°)·Ry(−φ)``). Its z axis is
        ``−forearm_direction``."""
        phi = self.elbow_flexion
        c, s = math.cos(phi), math.sin(phi)
        rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        ry = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])     # Ry(−φ)
        return rz @ ry

    def segments(self) -> tuple[Segment, ...]:
        """The cylinders with their mass, CoM (from the interface, humerus axes) and axes."""
        z = np.array([0.0, 0.0, 1.0])
        f = self.forearm_direction
        Rf = self.forearm_rotation
        lp = self.pylon_length
        segs = [
            Segment("pylon", self.pylon_mass, lp, self.pylon_diameter, -z * lp / 2, np.eye(3)),
            Segment("forearm", self.forearm_mass, self.forearm_length, self.forearm_diameter,
                    -z * lp + f * (self.forearm_length / 2), Rf),
            Segment("hand", self.hand_mass, self.hand_length, self.hand_diameter,
                    -z * lp + f * (self.forearm_length + self.hand_length / 2), Rf),
        ]
        if self.jug:
            # Jug axis turned by Ry(90°) relative to the forearm; CoM beyond the hand CoM by half
            # the jug width (calcKineticsMethod1Jug.m, seed_pipeline.md §12).
            ry90 = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
            reach = self.forearm_length + self.hand_length / 2 + self.jug_diameter / 2
            segs.append(Segment("jug", self.jug_mass, self.jug_length, self.jug_diameter,
                                -z * lp + f * reach, Rf @ ry90))
        return tuple(segs)

    # -- lumped body -------------------------------------------------------------------------
    @property
    def mass(self) -> float:
        """Total mass distal to the interface, kg."""
        return float(sum(s.mass for s in self.segments()))

    @property
    def com(self) -> Array:
        """System CoM from the interface, in humerus axes, m."""
        segs = self.segments()
        return sum(s.mass * s.com for s in segs) / sum(s.mass for s in segs)

    @property
    def com_from_gh(self) -> Array:
        """System CoM from the GH centre (the humerus-frame origin), in humerus axes, m."""
        return self.interface_offset + self.com

    @property
    def inertia(self) -> Array:
        """System inertia (3, 3) about the system CoM, in humerus axes, kg·m² (parallel axis)."""
        c = self.com
        return sum((parallel_axis(s.inertia, s.mass, s.com - c) for s in self.segments()),
                   np.zeros((3, 3)))

    @property
    def inertia_interface(self) -> Array:
        """System inertia (3, 3) about the interface point, in humerus axes, kg·m²."""
        return parallel_axis(self.inertia, self.mass, self.com)


__all__ = [
    "ELBOW_FLEXION_DEG",
    "JUG_ACTIVITIES",
    "ProsthesisModel",
    "Segment",
    "cylinder_inertia",
    "parallel_axis",
]
