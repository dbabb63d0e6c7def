"""Synthetic trials with a known answer for the mapping tests.

A smooth joint path ``q(t)`` (FANUC sinusoids around a comfortable configuration) is turned into
flange poses by FK, into humerus poses by a known tool frame, and into a z-up "lab" by the
inverse of a known placement (a yaw about gravity plus a translation). The mapping must recover
a placement at least as good as the true one, and at the true placement the evaluation must
give back ``q(t)`` itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from numpy.typing import NDArray

from humrep_lab.geometry import inv, make_pose, rot_y, rot_z
from humrep_lab.mapping.optimize import MappingResult, map_trajectory
from humrep_lab.robot import fanuc_to_urdf, fk, m20ia

Array = NDArray[np.float64]

MODEL = m20ia()
# Controller limits, written out here from the M-20iA manual (not read from the model).
LOWER_DEG = np.array([-170.0, -100.0, -185.0, -200.0, -140.0, -270.0])
UPPER_DEG = np.array([170.0, 160.0, 273.12, 200.0, 140.0, 270.0])
VEL_DEG_S = np.array([195.0, 175.0, 180.0, 360.0, 360.0, 550.0])

CENTRE_DEG = (10.0, 20.0, -10.0, 30.0, -60.0, 45.0)
SMALL_AMP_DEG = (10.0, 8.0, 10.0, 20.0, 15.0, 20.0)
FREQ_HZ = (0.5, 0.7, 0.6, 0.8, 0.5, 0.9)
PHASE = (0.0, 1.0, 2.0, 0.5, 1.5, 2.5)
# A more vigorous motion: fast enough that 3x its speed cannot be placed within the limits.
VIGOROUS_AMP_DEG = (15.0, 15.0, 15.0, 30.0, 20.0, 30.0)
VIGOROUS_FREQ_HZ = (1.0, 1.0, 1.0, 1.2, 1.0, 1.2)

# Humerus in the flange: shaft across the flange, head 12 cm off-axis (a rigid, generic frame).
TOOL = make_pose(rot_y(np.pi / 2) @ rot_z(np.radians(20.0)), [0.12, 0.01, 0.10])
TRUE_YAW = np.radians(35.0)
TRUE_SHIFT = np.array([0.2, -0.3, 0.1])


@dataclass(frozen=True)
class Synthetic:
    """A trial with a known joint path: everything the tests compare against."""

    times: Array        # (N,) s
    q: Array            # (N, 6) URDF rad, the true joint path
    T_R_EE: Array       # (N, 4, 4) flange in base (FK of q)
    T_EE_H: Array       # (4, 4) tool frame
    T_R_MC: Array       # (4, 4) true placement (lab -> base)
    T_MC_H: Array       # (N, 4, 4) humerus in the lab
    x_true: Array       # (yaw, centroid in base) of the true placement

    def slowed(self, factor: float) -> Synthetic:
        """The same poses played ``factor`` times slower (times stretched)."""
        return Synthetic(self.times * factor, self.q, self.T_R_EE, self.T_EE_H, self.T_R_MC,
                         self.T_MC_H, self.x_true)


def joint_path(centre_deg=CENTRE_DEG, amp_deg=SMALL_AMP_DEG, freq_hz=FREQ_HZ, n: int = 150,
               rate: float = 100.0) -> tuple[Array, Array]:
    """Times (N,) and URDF joints (N, 6) of FANUC sinusoids ``centre + amp sin(2π f t + φ)``."""
    t = np.arange(n) / rate
    J = np.radians(centre_deg) + np.radians(amp_deg) * np.sin(
        2.0 * np.pi * np.asarray(freq_hz) * t[:, None] + np.asarray(PHASE))
    return t, fanuc_to_urdf(J)


def synthetic(times: Array, q: Array, T_EE_H: Array = TOOL, yaw: float = TRUE_YAW,
              shift: Array = TRUE_SHIFT) -> Synthetic:
    """Humerus poses in a lab placed by ``Trans(shift) Rz(yaw)`` in the robot base."""
    T_R_EE = fk(MODEL, q)
    T_R_MC = make_pose(rot_z(yaw), shift)
    T_MC_H = inv(T_R_MC) @ T_R_EE @ T_EE_H
    c = T_MC_H[:, :3, 3].mean(axis=0)                    # humerus-path centroid in the lab
    x_true = np.concatenate([[yaw], T_R_MC[:3, :3] @ c + T_R_MC[:3, 3]])
    return Synthetic(times, q, T_R_EE, np.asarray(T_EE_H, float), T_R_MC, T_MC_H, x_true)


def hand_utilisation(q: Array, times: Array) -> Array:
    """|forward-difference speed| / limit (N-1, 6), FANUC J3 = θ3 − θ2, J3 also on URDF θ3."""
    qd = np.diff(q, axis=0) / np.diff(times)[:, None]
    j = qd.copy()
    j[:, 2] = qd[:, 2] - qd[:, 1]
    u = np.abs(j) / np.radians(VEL_DEG_S)
    u[:, 2] = np.maximum(u[:, 2], np.abs(qd[:, 2]) / np.radians(VEL_DEG_S[2]))
    return u


def hand_cost(u: Array) -> float:
    """Sum of (exp(7u) − 1) / 400 (every u here is below the 1.2 breakpoint)."""
    assert np.all(u <= 1.2)
    return float(np.sum((np.exp(7.0 * u) - 1.0) / 400.0))


def hand_position_margin_deg(q: Array) -> Array:
    """Smallest distance (deg) to the controller limits per joint over the path (6,)."""
    j = np.degrees(q).copy()
    j[:, 2] = j[:, 2] - j[:, 1]
    return np.minimum((j - LOWER_DEG).min(axis=0), (UPPER_DEG - j).min(axis=0))


def equal_modulo_turns(a: Array, b: Array, tol: float = 1e-9) -> bool:
    """a − b is, per joint, one constant whole number of turns over the whole path."""
    d = (a - b) / (2.0 * np.pi)
    k = np.round(d[0])
    return bool(np.all(np.abs(d - k) * 2.0 * np.pi < tol))


@pytest.fixture(scope="session")
def smooth() -> Synthetic:
    """1.5 s at 100 Hz around FANUC (10, 20, −10, 30, −60, 45)°, well within every limit."""
    return synthetic(*joint_path())


@pytest.fixture(scope="session")
def smooth_mapped(smooth: Synthetic) -> MappingResult:
    return map_trajectory(smooth.times, smooth.T_MC_H, smooth.T_EE_H)


@pytest.fixture(scope="session")
def vigorous() -> Synthetic:
    """A faster motion (peaks near half the limits at its own speed)."""
    return synthetic(*joint_path(amp_deg=VIGOROUS_AMP_DEG, freq_hz=VIGOROUS_FREQ_HZ))
