"""The Trajectory: a recorded humerus (and optionally thorax) motion in the lab frame.

All quantities are SI: times in s, positions in m. ``T_lab_humerus[i]`` is the pose of the
humerus frame (origin at the glenohumeral centre, z along the shaft pointing proximally, ISB
Y_h) in the motion-capture lab frame at ``times[i]``. ``T_lab_thorax`` is optional; when a source
gives only the thorax orientation its translation column is NaN.

The lab frame is **z-up**: gravity points along -z of the lab. Readers of y-up sources (CMU/HDM05
ASF/AMC) rotate their data into this convention, so that later stages (placement about the
gravity axis, kinetics) can rely on it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from humrep_lab.geometry import check_poses
from humrep_lab.motion.settings import DEFAULT_HUMERUS_LENGTH_M

Array = NDArray[np.float64]
Side = Literal["right", "left"]



@dataclass(frozen=True, eq=False)
class Trajectory:
    """A humerus trajectory: times (N,), poses (N, 4, 4) in the lab frame, and metadata.

    ``events`` maps an event name (e.g. ``"start"``, ``"end"``, ``"heel_strike"``) to event
    times in s on the same clock as ``times``. Instances are immutable; derive new ones with
    :meth:`replace`.
    """

    times: Array
    T_lab_humerus: Array
    T_lab_thorax: Array | None = None
    humerus_length: float | None = None
    side: Side | None = None
    subject: str = ""
    activity: str = ""
    trial: str = ""
    source: str = ""
    events: Mapping[str, tuple[float, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=float)
        if times.ndim != 1:
            raise ValueError(f"times: expected (N,), got {times.shape}")
        poses = check_poses(self.T_lab_humerus, "T_lab_humerus", stack=True)
        if len(poses) != len(times):
            raise ValueError(
                f"T_lab_humerus: expected ({len(times)}, 4, 4) to match times, got {poses.shape}")
        if len(times) > 1 and not np.all(np.diff(times) > 0):
            raise ValueError("times: expected strictly increasing values")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "T_lab_humerus", poses)
        if self.T_lab_thorax is not None:
            thorax = check_poses(self.T_lab_thorax, "T_lab_thorax", stack=True)
            if thorax.shape != poses.shape:
                raise ValueError(
                    f"T_lab_thorax: expected {poses.shape} to match T_lab_humerus, "
                    f"got {thorax.shape}")
            object.__setattr__(self, "T_lab_thorax", thorax)
        if self.side not in (None, "right", "left"):
            raise ValueError(f"side: expected 'right', 'left' or None, got {self.side!r}")
        if self.humerus_length is not None and not (0 < self.humerus_length < np.inf):
            raise ValueError(f"humerus_length: expected > 0 m, got {self.humerus_length!r}")
        object.__setattr__(
            self, "events", {str(k): tuple(float(t) for t in v) for k, v in self.events.items()})

    # -- basic properties ---------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.times)

    @property
    def n_frames(self) -> int:
        """Number of frames N."""
        return len(self.times)

    @property
    def duration(self) -> float:
        """Time from the first to the last frame in s (0 for fewer than two frames)."""
        return float(self.times[-1] - self.times[0]) if len(self.times) > 1 else 0.0

    @property
    def rate(self) -> float:
        """Median sampling rate in Hz (NaN for fewer than two frames)."""
        if len(self.times) < 2:
            return float("nan")
        return float(1.0 / np.median(np.diff(self.times)))

    @property
    def humerus_length_or_default(self) -> float:
        """``humerus_length`` if recorded, else :data:`DEFAULT_HUMERUS_LENGTH_M` (m)."""
        return float(self.humerus_length or DEFAULT_HUMERUS_LENGTH_M)

    def replace(self, **changes: object) -> Trajectory:
        """A copy with the given fields changed (validated again)."""
        return dataclasses.replace(self, **changes)
