"""What the lab needs of a motion tracker and a trigger box: small Protocols and their data.

Used by calibration, recording and the session engine; implemented by the OAPI driver
(:mod:`instruments.optotrak.driver`), the simulated tracker (:mod:`instruments.optotrak.sim`)
and the serial trigger box (:mod:`instruments.optotrak.trigger`). Units at this interface are SI:
positions in metres in the tracker frame ``OT`` (the OAPI's millimetres are converted inside the
driver); a missing marker is NaN (never the OAPI's −3.697314e28); the tracker's frame number is
the capture clock, ``t_device_s = frame_number / frame_rate_hz`` on the tracker's own clock, and
``t_host_s`` (``time.monotonic()`` at receipt) is secondary metadata.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

# Per-marker status bits (``TrackerFrame.marker_flags``).
MARKER_MISSING = 0x1            # not seen in this frame (its coordinates are NaN)

# Per-frame status bits (``TrackerFrame.frame_flags``): the OAPI's own values, plus our gap bit.
FRAME_BUFFER_OVERRUN = 0x1      # the device buffer overflowed: frames were lost
FRAME_OVERRUN = 0x2             # the device could not finish a frame in its period
FRAME_TOOL_CONFIG_CHANGED = 0x10  # a strober or tool was plugged/unplugged: re-configure
FRAME_DATA_MISSED = 0x20        # the device missed frame data
FRAME_GAP_BEFORE = 0x100        # frame numbers were skipped between the previous frame and this


@dataclass(frozen=True)
class RigidBodyDefinition:
    """A rigid body: its markers in its own frame (m) and where they sit in the marker list."""

    name: str
    markers_body_m: np.ndarray          # (K, 3) marker positions in the body frame, m
    first_marker: int                   # index of its first marker in the strober chain (0-based)
    normals_body: np.ndarray | None = None  # (K, 3) unit LED normals in the body frame, if known


@dataclass(frozen=True)
class TrackerSettings:
    """Collection settings (the OAPI's OptotrakSetupCollection arguments, SI/physical units)."""

    n_markers: int
    frame_rate_hz: float = 100.0
    marker_rate_hz: float = 3000.0
    duty_cycle: float = 0.35
    voltage: float = 7.0
    rigid_bodies: tuple[RigidBodyDefinition, ...] = ()


@dataclass(frozen=True)
class RigidBodyPose:
    """A rigid body's 6D pose in one frame; NaN pose when it could not be determined."""

    T_OT_body: np.ndarray               # (4, 4) pose of the body in the tracker frame, m
    rms_error_m: float                  # fit residual reported for this frame (NaN if none)
    n_markers_used: int


@dataclass(frozen=True)
class TrackerFrame:
    """One tracker frame: 3D markers (NaN where missing) and the rigid bodies' poses."""

    frame_number: int
    t_device_s: float
    t_host_s: float
    markers_m: np.ndarray               # (M, 3) in OT, m; NaN rows where missing
    marker_flags: np.ndarray            # (M,) uint8 per-marker status flags (0 = fine)
    bodies: Mapping[str, RigidBodyPose] = field(default_factory=dict)
    frame_flags: int = 0                # FRAME_* bits (0 = fine)


@runtime_checkable
class Tracker(Protocol):
    """A motion tracker (scikit-surgery's narrow tracker shape, as a Protocol).

    ``get_frames`` returns the frames that arrived since the last call, oldest first, each frame
    number once (duplicates dropped), waiting at most ``timeout_s`` for the first one.
    """

    def configure(self, settings: TrackerSettings) -> None: ...

    def start(self) -> None: ...

    def stop(self) -> None: ...

    def get_frames(self, timeout_s: float) -> list[TrackerFrame]: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class TriggerEdge:
    """A trigger edge as the box reports it, stamped on the host clock (``time.monotonic``)."""

    sequence: int
    t_host_s: float


@runtime_checkable
class TriggerBox(Protocol):
    """A serial trigger box that starts the tracker capture and signals the robot together."""

    def identify(self) -> str: ...

    def arm(self) -> None: ...

    def fire(self) -> TriggerEdge: ...

    def close(self) -> None: ...
