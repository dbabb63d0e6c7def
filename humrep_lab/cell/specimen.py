"""The specimen on the flange: clamp, humerus and prosthesis — one description for the
collision geometry and for the kinetics.

Parts and where their numbers come from:

- **clamp** (on tool0): the cylindrical fixture of :class:`humrep_lab.mapping.toolframes.Fixture`
  (axis across the flange, centre 0.10 m out; an assumption, the study gives no drawing), as a
  capsule along its axis (``clamp_length`` 0.08 m, Ø ``clamp_diameter`` 0.07 m) on a post from
  the flange face to the clamp centre (Ø 0.05 m). Sizes are our assumption: measure the real
  fixture and pass them.
- **humerus head and residual bone** (in the humerus frame H: origin at the GH centre, z
  proximal along the shaft): a sphere of the fixture's ``head_radius`` (0.023 m) at the GH
  centre and the residual bone to the interface (0.25 L, Ø ``bone_diameter`` 0.03 m, our
  assumption for an adult humeral shaft plus cement).
- **prosthesis** (in H): every cylinder of :class:`humrep_lab.cell.prosthesis.ProsthesisModel`
  (pylon, forearm, hand and, for the jug lift, the jug) at the activity's elbow flexion, with
  its Table-1 length and diameter — the very segments whose masses and inertias the kinetics
  use. A capsule encloses its cylinder (half a diameter longer at each end: conservative).

The humerus length L comes from the trial (``Trajectory.humerus_length``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from humrep_lab.cell.prosthesis import ProsthesisModel
from humrep_lab.errors import InputFormatError
from humrep_lab.motion.activities import Activity

Array = NDArray[np.float64]


def _default_T_EE_clamp() -> tuple[tuple[float, ...], ...]:
    from humrep_lab.mapping.toolframes import Fixture

    return tuple(tuple(float(v) for v in row) for row in Fixture().T_EE_clamp)


@dataclass(frozen=True)
class SpecimenCapsules:
    """Capsules in the tool0 (flange) frame: names (K,), p0/p1 (K, 3) m, radius (K,) m."""

    names: tuple[str, ...]
    p0: Array
    p1: Array
    radius: Array


@dataclass(frozen=True)
class Specimen:
    """What the robot carries (module docstring). ``prosthesis`` is the kinetics model."""

    prosthesis: ProsthesisModel
    T_EE_clamp: tuple[tuple[float, ...], ...] = field(default_factory=_default_T_EE_clamp)
    clamp_length: float = 0.08
    clamp_diameter: float = 0.07
    post_diameter: float = 0.05
    bone_diameter: float = 0.03
    head_radius: float = 0.023

    def __post_init__(self) -> None:
        for name in ("clamp_length", "clamp_diameter", "post_diameter", "bone_diameter",
                     "head_radius"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputFormatError(f"{v!r}", field=f"specimen.{name}",
                                       expected="a finite value > 0 m")

    @classmethod
    def for_activity(cls, activity: Activity | str, humerus_length: float,
                     **overrides: Any) -> Specimen:
        """The specimen of a trial: the prosthesis at the activity's elbow flexion (and the jug
        for the jug lift) on a humerus of ``humerus_length`` m."""
        return cls(prosthesis=ProsthesisModel.for_activity(activity, humerus_length),
                   **overrides)

    @property
    def humerus_length(self) -> float:
        return self.prosthesis.humerus_length

    # -- kinetics (the same description) ---------------------------------------------------
    @property
    def mass(self) -> float:
        """Mass distal to the bone-implant interface, kg (what the kinetics load)."""
        return self.prosthesis.mass

    @property
    def inertia(self) -> Array:
        """Inertia about its CoM in humerus axes, kg·m²."""
        return self.prosthesis.inertia

    # -- geometry ----------------------------------------------------------------------------
    def capsules_H(self) -> tuple[tuple[str, Array, Array, float], ...]:
        """Bone and prosthesis capsules in the humerus frame: (name, p0, p1, radius)."""
        pm = self.prosthesis
        h = pm.interface_offset
        out = [("humeral_head", np.zeros(3), np.zeros(3), self.head_radius),
               ("residual_bone", np.zeros(3), h.copy(), self.bone_diameter / 2)]
        for seg in pm.segments():
            axis = seg.R[:, 2] * (seg.length / 2)
            c = h + seg.com
            out.append((f"prosthetic_{seg.name}", c - axis, c + axis, seg.diameter / 2))
        return tuple(out)

    def capsules(self, T_EE_H: Array) -> SpecimenCapsules:
        """Every capsule of the specimen in tool0, for the tool frame ``T_EE_H`` (4, 4)."""
        T_EE_H = np.asarray(T_EE_H, dtype=float)
        Tc = np.asarray(self.T_EE_clamp, dtype=float)
        half = Tc[:3, 2] * (self.clamp_length / 2)
        names = ["clamp_post", "clamp"]
        p0 = [np.zeros(3), Tc[:3, 3] - half]
        p1 = [Tc[:3, 3].copy(), Tc[:3, 3] + half]
        r = [self.post_diameter / 2, self.clamp_diameter / 2]
        R, t = T_EE_H[:3, :3], T_EE_H[:3, 3]
        for name, a, b, rad in self.capsules_H():
            names.append(name)
            p0.append(R @ a + t)
            p1.append(R @ b + t)
            r.append(rad)
        return SpecimenCapsules(names=tuple(names), p0=np.array(p0), p1=np.array(p1),
                                radius=np.array(r))

    def as_dict(self) -> dict[str, Any]:
        """JSON-able description (for reports)."""
        pm = self.prosthesis
        return {"humerus_length_m": pm.humerus_length,
                "elbow_flexion_deg": math.degrees(pm.elbow_flexion), "jug": pm.jug,
                "mass_kg": pm.mass, "clamp_length_m": self.clamp_length,
                "clamp_diameter_m": self.clamp_diameter, "post_diameter_m": self.post_diameter,
                "bone_diameter_m": self.bone_diameter, "head_radius_m": self.head_radius,
                "T_EE_clamp": [list(r) for r in self.T_EE_clamp]}


def specimen_for_trajectory(traj: Any) -> Specimen:
    """The specimen of a :class:`~humrep_lab.motion.trajectory.Trajectory`: its activity and
    humerus length (the default length when the trial records none)."""
    from humrep_lab.motion.activities import activity_of

    return Specimen.for_activity(activity_of(traj), traj.humerus_length_or_default)
