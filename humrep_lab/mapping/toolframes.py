"""Humerus tool frames ``T_EE_H``: the pose of the humerus frame in the flange (tool0) frame.

The study clamped the bone in a cylindrical fixture on the flange and generated 35 *virtual*
tool frames besides the measured one by rotating the humerus about its long axis in 30° steps
at 3 clamp positions: about 1" distal to the humeral head, at midshaft, and about 1" proximal to
the epicondyle midpoint (paper §2.5). The fixture description below makes that explicit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from humrep_lab.geometry import check_poses, is_rigid, make_pose, rot_x, rot_y, rot_z
from humrep_lab.motion.trajectory import DEFAULT_HUMERUS_LENGTH_M

Array = NDArray[np.float64]

INCH = 0.0254


def _default_clamp() -> Array:
    # Cylinder axis across the flange (along tool0 x), 0.10 m out from the flange face: an
    # axis along tool0 z would make the axial rotations mere J6 offsets.
    return make_pose(rot_y(np.pi / 2), [0.0, 0.0, 0.10])


@dataclass(frozen=True)
class Fixture:
    """A cylindrical clamp on the flange holding the humerus along the clamp axis.

    ``T_EE_clamp``: clamp frame in tool0 (its z is the cylinder axis, origin at the clamp
    centre); default: axis along tool0 x, centre 0.10 m out along tool0 z (an assumption: the
    study gives no fixture drawing). ``humerus_length``: GH centre to epicondyle
    midpoint, m. ``head_radius``: GH centre to the head's surface along the shaft, m.
    ``head_outward``: the humeral head points away from the flange (humerus z = clamp z);
    otherwise towards it. ``n_rotations``: steps of the axial rotation (12 → 30°).
    """

    T_EE_clamp: Array = field(default_factory=_default_clamp)
    humerus_length: float = DEFAULT_HUMERUS_LENGTH_M
    head_radius: float = 0.023
    head_outward: bool = True
    n_rotations: int = 12

    def clamp_distances(self) -> tuple[float, float, float]:
        """Distances (m) from the GH centre to the clamp centre along the shaft:
        1" distal to the head, midshaft, 1" proximal to the epicondyles."""
        L = self.humerus_length
        return (self.head_radius + INCH, 0.5 * L, L - INCH)


@dataclass(frozen=True)
class ToolFrameSet:
    """Tool frames (K, 4, 4) with a label each (what clamp position and axial rotation)."""

    T_EE_H: Array
    labels: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.labels)


def virtual_toolframes(fixture: Fixture | None = None) -> ToolFrameSet:
    """The paper's virtual tool frames: 3 clamp positions × ``n_rotations`` axial rotations.

    Order: clamp position major (proximal, midshaft, distal), rotation minor (0°, 30°, ...).
    """
    fx = fixture or Fixture()
    if not (fx.humerus_length > 2 * INCH + fx.head_radius):
        raise ValueError(f"Fixture.humerus_length: expected > {2 * INCH + fx.head_radius} m, "
                         f"got {fx.humerus_length}")
    angles = 2.0 * np.pi * np.arange(fx.n_rotations) / fx.n_rotations
    frames, labels = [], []
    flip = np.eye(3) if fx.head_outward else rot_x(np.pi)
    for name, d in zip(("proximal", "midshaft", "distal"), fx.clamp_distances(), strict=True):
        for a in angles:
            # head = clamp centre + d along the humerus z (proximal) axis
            T_clamp_H = make_pose(flip @ rot_z(a), flip @ np.array([0.0, 0.0, d]))
            frames.append(fx.T_EE_clamp @ T_clamp_H)
            labels.append(f"{name} clamp, {np.degrees(a):.0f} deg")
    return ToolFrameSet(T_EE_H=np.stack(frames), labels=tuple(labels))


def check_toolframe(T_EE_H: Array, name: str = "T_EE_H") -> Array:
    """Return a validated (4, 4) rigid tool frame or raise ``ValueError`` naming it."""
    T = check_poses(T_EE_H, name)
    if T.shape != (4, 4):
        raise ValueError(f"{name}: expected (4, 4), got {T.shape}")
    if not is_rigid(T, tol=1e-6):
        raise ValueError(f"{name}: not a rigid transform (rotation not orthonormal with det +1, "
                         "or last row not [0 0 0 1])")
    return T
