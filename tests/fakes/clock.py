"""A hand-driven lab clock: ``sleep`` advances it, so simulated time costs no real time."""

from __future__ import annotations

from dataclasses import dataclass

from instruments.simclock import SimClock


@dataclass
class ManualClock(SimClock):
    """``now()`` is ``t``; :meth:`sleep` (give it to a simulator) moves it on."""

    t: float = 0.0

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += max(seconds, 1e-6)
