"""One clock for the simulated lab, so the simulated controller and tracker agree on time.

The simulators run in real time; ``SimClock.now()`` is seconds since the lab started on the host's
monotonic clock. Each simulated device derives its *own* clock from it (its offset and drift are
the device's ground truth, never visible to the code under test).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass
class SimClock:
    """Seconds since ``start`` on ``time.monotonic()``."""

    start: float = field(default_factory=time.monotonic)

    def now(self) -> float:
        return time.monotonic() - self.start


@runtime_checkable
class RobotStateSource(Protocol):
    """The simulated robot's true joints (rad, URDF) at lab time ``t_s`` (ground truth)."""

    def true_joints_at(self, t_s: float) -> np.ndarray: ...
