"""Loads at the bone-implant interface of an idealised osseointegrated prosthesis.

The reference study (Aliaj et al. 2020 §2.8, Table 1; seed_pipeline.md §12; kinematics.md §6)
compares the loads that the desired (motion-capture) and the achieved (robot, optically tracked)
humerus kinematics would put on a transhumeral osseointegrated implant at the 25 % amputation
level. This module reproduces that computation.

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

**Inverse dynamics** (:func:`interface_loads`). Newton–Euler on the lumped body. The input is the
humerus kinematics from :func:`humrep_lab.motion.kinematics.kinematics`, so the kinematics and
the kinetics use the same differentiation scheme. That input is the linear acceleration ``a`` of
the GH centre and the angular velocity ω and acceleration α. With ``r = h + c`` (GH centre →
CoM) and ``c`` (interface → CoM), both constant in humerus axes, and ``g_vec = (0, 0, −g)`` in
the z-up lab:

    F = m (a + α × r + ω × (ω × r) − g_vec)
    M = I_c α + ω × (I_c ω) + c × F          (about the interface)

The computation is done in humerus (body) axes, where ``I_c`` is constant, and rotated to the lab.
**Sign convention:** F and M are the load that the **bone applies to the prosthesis** at the
interface. With the arm hanging at rest, the bone holds the prosthesis up, so F = +m g along +z
(proximal) and the axial force is positive. So a positive axial force is **tension** of the
interface: the weight and inertia of the prosthesis pull it distally, out of the bone, and the
bone holds it. A negative one is compression, where the prosthesis is pushed into the bone, as in
an overhead arm. Reported scalars: **axial force** = F_z (body), **bending moment**
= √(M_x² + M_y²) (body, ≥ 0), **torsional moment** = M_z (body), and the magnitudes |F| and |M|.

**Comparison** (:func:`kinetic_errors`). This follows ``computeKineticsStatistics.m``
(seed_pipeline.md §12), with d = desired − achieved. It reports the normalised MAE and the
normalised **error-at-peak**, |d| at the time of the largest desired |value|, plus the same at
the top-5 desired peaks. Values are percentages of the span. The span is max − min of the desired
signal in the window, except for the bending moment, where it is the desired **max**, as in the
reference.

Units: SI throughout (s, m, kg, N, N·m, rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import find_peaks

from humrep_lab.errors import InputFormatError, KinematicsError
from humrep_lab.motion.activities import Activity, parse_activity
from humrep_lab.motion.kinematics import Kinematics, kinematics
from humrep_lab.motion.trajectory import Trajectory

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


# -- loads -----------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Loads:
    """Interface loads over time: the load the **bone applies to the prosthesis**.

    ``force_*`` (N, 3) in N, and ``moment_*`` (N, 3) in N·m about the interface point. ``*_body``
    are in humerus axes (z proximal along the shaft) and ``*_lab`` in the lab frame (z up).
    """

    times: Array
    force_body: Array
    moment_body: Array
    force_lab: Array
    moment_lab: Array

    def __len__(self) -> int:
        return len(self.times)

    @property
    def axial_force(self) -> Array:
        """F_z in humerus axes (N,), N. Positive = tension of the interface (hanging arm)."""
        return self.force_body[:, 2]

    @property
    def bending_moment(self) -> Array:
        """√(M_x² + M_y²) in humerus axes (N,), N·m, ≥ 0."""
        return np.hypot(self.moment_body[:, 0], self.moment_body[:, 1])

    @property
    def torsional_moment(self) -> Array:
        """M_z in humerus axes (N,), N·m (right-handed about the proximal shaft axis)."""
        return self.moment_body[:, 2]

    @property
    def force_magnitude(self) -> Array:
        """|F| (N,), N."""
        return np.linalg.norm(self.force_body, axis=1)

    @property
    def moment_magnitude(self) -> Array:
        """|M| (N,), N·m."""
        return np.linalg.norm(self.moment_body, axis=1)

    def scalar(self, name: str) -> Array:
        """One of :data:`QUANTITIES` by name."""
        if name not in QUANTITIES:
            raise InputFormatError(f"{name!r}", field="quantity", expected=f"one of {QUANTITIES}")
        return getattr(self, name)

    def peaks(self) -> dict[str, float]:
        """Peak loads: the largest |axial force| and |torsion|, the max bending moment and the
        max magnitudes (N, N·m), and the signed axial extremes."""
        ax = self.axial_force
        return {"axial_force_max": float(ax.max()), "axial_force_min": float(ax.min()),
                "axial_force_peak": float(np.abs(ax).max()),
                "bending_moment_max": float(self.bending_moment.max()),
                "torsional_moment_peak": float(np.abs(self.torsional_moment).max()),
                "force_magnitude_max": float(self.force_magnitude.max()),
                "moment_magnitude_max": float(self.moment_magnitude.max())}

    def at(self, times: ArrayLike) -> Loads:
        """The loads linearly interpolated, component by component, at ``times`` (s). Those
        times must lie within ``[times[0], times[-1]]``. The scalars are then derived from the
        interpolated vectors."""
        t = np.asarray(times, dtype=float)
        if t.ndim != 1:
            raise InputFormatError(f"shape {t.shape}", field="times", expected="(N,)")
        lo, hi = self.times[0], self.times[-1]
        tol = 1e-9 * max(1.0, abs(hi - lo))
        if len(t) and (t.min() < lo - tol or t.max() > hi + tol):
            raise InputFormatError(f"{t.min():g}-{t.max():g} s outside {lo:g}-{hi:g} s",
                                   field="times", expected="times within the loads' span")

        def interp(x: Array) -> Array:
            return np.stack([np.interp(t, self.times, x[:, k]) for k in range(3)], axis=1)

        return Loads(times=t.copy(), force_body=interp(self.force_body),
                     moment_body=interp(self.moment_body), force_lab=interp(self.force_lab),
                     moment_lab=interp(self.moment_lab))


QUANTITIES: tuple[str, ...] = ("axial_force", "bending_moment", "torsional_moment",
                               "force_magnitude", "moment_magnitude")
UNITS: dict[str, str] = {"axial_force": "N", "bending_moment": "N·m", "torsional_moment": "N·m",
                         "force_magnitude": "N", "moment_magnitude": "N·m"}
# Quantities whose span is the max (not max − min) of the desired signal (§12).
SPAN_IS_MAX: frozenset[str] = frozenset({"bending_moment"})
# Signed quantities: errors at the desired max and at the desired min are reported too (the
# reference splits the IR torsion like this).
SIGNED: frozenset[str] = frozenset({"axial_force", "torsional_moment"})


def _cross(a: Array, b: Array) -> Array:
    """Row-wise cross product of (N, 3) and (N, 3) or (3,) arrays (faster than np.cross)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def loads_from_kinematics(R_lab_humerus: ArrayLike, kin: Kinematics,
                          model: ProsthesisModel) -> Loads:
    """Newton–Euler on the lumped body from already-computed humerus kinematics.

    ``R_lab_humerus`` (N, 3, 3) are the humerus orientations. ``kin`` gives the GH-centre
    acceleration and the humerus ω and α in body axes. See the module docstring for the
    equations and the sign convention.
    """
    R = np.asarray(R_lab_humerus, dtype=float)
    n = len(kin.times)
    if R.shape != (n, 3, 3):
        raise KinematicsError(f"R_lab_humerus: expected ({n}, 3, 3), got {R.shape}")
    m = model.mass
    c = model.com
    r = model.interface_offset + c                 # GH centre → CoM, humerus axes
    inertia = model.inertia
    w, alpha = kin.w_body, kin.alpha_body
    g_body = -model.g * R[:, 2, :]                 # Rᵀ (0, 0, −g)
    a_com = kin.a_body + _cross(alpha, r) + _cross(w, _cross(w, r))
    force_b = m * (a_com - g_body)
    moment_b = alpha @ inertia + _cross(w, w @ inertia) + _cross(c, force_b)   # I symmetric
    force_lab = np.einsum("nij,nj->ni", R, force_b)
    moment_lab = np.einsum("nij,nj->ni", R, moment_b)
    return Loads(times=np.asarray(kin.times, dtype=float).copy(), force_body=force_b,
                 moment_body=moment_b, force_lab=force_lab, moment_lab=moment_lab)


def interface_loads(times: ArrayLike, T_lab_humerus: ArrayLike,
                    model: ProsthesisModel) -> Loads:
    """Interface loads (the bone on the prosthesis) for a humerus motion.

    ``times`` (N,) s, strictly increasing, N ≥ 3. ``T_lab_humerus`` (N, 4, 4) are the humerus
    poses in the z-up lab frame (m), with the origin at the GH centre and z proximal. The poses
    are differentiated with :func:`humrep_lab.motion.kinematics.kinematics` (three-point scheme,
    non-uniform times allowed). Raises :class:`KinematicsError` for non-finite poses or too few
    frames.
    """
    traj = Trajectory(times=np.asarray(times, dtype=float), T_lab_humerus=T_lab_humerus)
    return loads_from_kinematics(traj.T_lab_humerus[:, :3, :3], kinematics(traj), model)


def trajectory_loads(traj: Trajectory, model: ProsthesisModel | None = None) -> Loads:
    """Interface loads for a :class:`Trajectory`. Without ``model``, the model is
    :meth:`ProsthesisModel.for_activity` of the trajectory's activity and humerus length."""
    if model is None:
        from humrep_lab.motion.activities import activity_of
        if traj.humerus_length is None:
            raise InputFormatError("the trajectory has no humerus_length; pass a model",
                                   field="humerus_length")
        model = ProsthesisModel.for_activity(activity_of(traj), traj.humerus_length)
    return interface_loads(traj.times, traj.T_lab_humerus, model)


# -- comparison ------------------------------------------------------------------------------
def _peak_settings(activity: Activity | None, name: str) -> tuple[float, float]:
    """(prominence, width) for ``findpeaks`` on the desired signal (seed_pipeline.md §12)."""
    if activity is Activity.IR:
        return 0.2, 2.0
    if activity is Activity.JJ and name == "bending_moment":
        return 1.0, 15.0
    return 1.0, 5.0


def _window_indices(n: int, window: tuple[int, int] | slice | None) -> Array:
    if window is None:
        return np.arange(n)
    if isinstance(window, slice):
        idx = np.arange(n)[window]
    else:
        start, end = window
        if not (0 <= start < end <= n):
            raise InputFormatError(f"{window!r} for {n} frames", field="window",
                                   expected="0 <= start < end <= N (half-open frame range)")
        idx = np.arange(start, end)
    if len(idx) == 0:
        raise InputFormatError(f"{window!r} selects no frames", field="window")
    return idx


def _take(loads: Loads, idx: Array) -> Loads:
    return Loads(times=loads.times[idx], force_body=loads.force_body[idx],
                 moment_body=loads.moment_body[idx], force_lab=loads.force_lab[idx],
                 moment_lab=loads.moment_lab[idx])


def _pct(value: float, span: float) -> float:
    return float(100.0 * value / span) if span > 0 else float("nan")


def kinetic_errors(desired: Loads, achieved: Loads, window: tuple[int, int] | slice | None = None,
                   *, activity: Activity | str | None = None, top: int = 5,
                   peak_distance: int = 10) -> dict[str, dict[str, Any]]:
    """Errors of the achieved loads against the desired ones, per quantity of :data:`QUANTITIES`.

    **Time base.** ``achieved`` should be aligned to ``desired`` by the caller. If its times
    differ from ``desired.times``, it is linearly interpolated onto them (:meth:`Loads.at`).
    Desired frames outside the achieved time span are left out of the statistics.

    ``window`` selects desired frames: a half-open ``(start, end)`` frame range or a slice. The
    default is all frames. With d = desired − achieved, each quantity gets (in its unit, with
    ``*_pct`` = % of span):

    - ``span``: max − min of the desired signal in the window. For the bending moment it is the
      desired max (seed_pipeline.md §12).
    - ``mae``, ``rms``, ``mean``, ``max_abs`` of d, and ``mae_pct`` (the normalised MAE).
    - ``error_at_peak``: |d| at the frame of the largest desired |value|. Also ``peak_time``
      (s), ``peak_desired``, ``peak_achieved`` and ``error_at_peak_pct`` (the normalised
      error-at-peak of the paper).
    - ``top_times``, ``top_errors`` and ``top_errors_pct``: the same at up to ``top`` desired
      peaks. These are local maxima of |desired|, found with ``scipy.signal.find_peaks``
      (``distance=peak_distance`` frames, and the reference's prominence/width: 1 / 5, or 0.2 / 2
      for IR, and width 15 for the JJ bending moment), ordered by height. ``top_mean_pct`` is
      their mean. The lists are not zero-padded (the reference padded with zeros, which biased
      the means low).
    - signed quantities (axial force, torsion) also get ``error_at_max`` / ``error_at_min``:
      |d| at the desired max and at the desired min (the IR "first/second half" split).
    - ``n_frames``, ``t_start``, ``t_end``: the frames used.
    """
    act = None if activity is None else (
        activity if isinstance(activity, Activity) else parse_activity(activity))
    idx = _window_indices(len(desired), window)
    same_base = len(achieved.times) == len(desired.times) and np.allclose(
        achieved.times, desired.times, rtol=0, atol=1e-9)
    if not same_base:
        lo, hi = achieved.times[0], achieved.times[-1]
        t_d = desired.times[idx]
        idx = idx[(t_d >= lo) & (t_d <= hi)]
    if len(idx) < 2:
        raise InputFormatError(f"{len(idx)} desired frame(s) to compare (window and achieved "
                               "span)", field="window", expected="at least 2 frames")
    t = desired.times[idx]
    # achieved on the windowed desired frames: sliced, or interpolated onto their times
    ach = _take(achieved, idx) if same_base else achieved.at(t)
    out: dict[str, dict[str, Any]] = {}
    for name in QUANTITIES:
        des = desired.scalar(name)[idx]
        got = ach.scalar(name)
        d = des - got
        ad = np.abs(d)
        span = float(des.max()) if name in SPAN_IS_MAX else float(des.max() - des.min())
        mae = float(ad.mean())
        k = int(np.argmax(np.abs(des)))
        stats: dict[str, Any] = {
            "unit": UNITS[name], "n_frames": len(idx), "t_start": float(t[0]),
            "t_end": float(t[-1]), "span": span, "mae": mae, "mae_pct": _pct(mae, span),
            "rms": float(np.sqrt(np.mean(d * d))), "mean": float(d.mean()),
            "max_abs": float(ad.max()), "error_at_peak": float(ad[k]),
            "error_at_peak_pct": _pct(float(ad[k]), span), "peak_time": float(t[k]),
            "peak_desired": float(des[k]), "peak_achieved": float(got[k]),
        }
        prominence, width = _peak_settings(act, name)
        pk, _ = find_peaks(np.abs(des), distance=max(1, int(peak_distance)),
                               prominence=prominence, width=width)
        order = np.argsort(-np.abs(des[pk]), kind="stable")[:top]
        pk = pk[order]
        stats["top_times"] = [float(x) for x in t[pk]]
        stats["top_errors"] = [float(x) for x in ad[pk]]
        stats["top_errors_pct"] = [_pct(float(x), span) for x in ad[pk]]
        stats["top_mean_pct"] = (float(np.mean(stats["top_errors_pct"])) if len(pk)
                                 else float("nan"))
        if name in SIGNED:
            stats["error_at_max"] = float(ad[int(np.argmax(des))])
            stats["error_at_min"] = float(ad[int(np.argmin(des))])
            stats["error_at_max_pct"] = _pct(stats["error_at_max"], span)
            stats["error_at_min_pct"] = _pct(stats["error_at_min"], span)
        out[name] = stats
    return out


__all__ = [
    "ELBOW_FLEXION_DEG",
    "QUANTITIES",
    "Loads",
    "ProsthesisModel",
    "Segment",
    "cylinder_inertia",
    "interface_loads",
    "kinetic_errors",
    "loads_from_kinematics",
    "parallel_axis",
    "trajectory_loads",
]
