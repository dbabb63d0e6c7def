"""The simulated lab: the instruments' simulators on one :class:`SimClock`, at fixed addresses.

``humrep sim lab`` runs it in the foreground; ``--sim`` on an instrument command means "this
lab, on this machine". It holds the simulated controller (:mod:`instruments.fanuc.sim`), the
simulated trigger box on a pseudo-terminal (:mod:`instruments.optotrak.sim_trigger`), and the
simulated tracker in the ``tracker`` slot: ``tracker_factory(clock, robot)`` gets
the lab clock and the controller's :class:`~instruments.simclock.RobotStateSource` (ground truth
the tracker observes through its calibration chain) and returns an object with ``close()``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from instruments.fanuc.controller_model import ControllerSettings
from instruments.fanuc.settings import SIM_LAB, FanucSettings
from instruments.fanuc.sim import SimControllerServer, SimControllerSettings, SimFaults
from instruments.optotrak.sim_trigger import SimulatedTriggerBox
from instruments.simclock import RobotStateSource, SimClock


@dataclass(frozen=True)
class SimLabSettings:
    """Where the lab's simulators listen (the driver settings ``--sim`` uses) and their set-up."""

    controller: FanucSettings = SIM_LAB
    controller_sim: SimControllerSettings = field(default_factory=SimControllerSettings)

    @classmethod
    def on_free_ports(cls) -> SimLabSettings:
        """Every server on a free port (tests; read the bound ones from ``SimLab``)."""
        return cls(controller=FanucSettings(ftp_port=0, command_port=0, stream_port=0,
                                            abort_port=0))


class SimLab:
    """The controller simulator (and, when given, the tracker) on one clock; close() stops all."""

    def __init__(self, settings: SimLabSettings | None = None, *,
                 plant: ControllerSettings | None = None, clock: SimClock | None = None,
                 faults: SimFaults | None = None,
                 clearance: Callable[[np.ndarray], np.ndarray] | None = None,
                 tracker_factory: Callable[[SimClock, RobotStateSource], Any] | None = None
                 ) -> None:
        from dataclasses import replace

        self.settings = settings or SimLabSettings()
        self.clock = clock or SimClock()
        c = self.settings.controller
        sim_settings = replace(self.settings.controller_sim, host=c.host, ftp_port=c.ftp_port,
                               command_port=c.command_port, stream_port=c.stream_port,
                               abort_port=c.abort_port)
        self.controller = SimControllerServer(sim_settings, plant=plant, clock=self.clock,
                                              faults=faults, clearance=clearance)
        self.tracker: Any = None
        self.trigger: SimulatedTriggerBox | None = None
        try:
            if tracker_factory is not None:
                self.tracker = tracker_factory(self.clock, self.controller.controller)
            self.trigger = SimulatedTriggerBox()
        except BaseException:
            self.close()
            raise

    def driver_settings(self) -> FanucSettings:
        """Driver settings for this lab's controller (the ports actually bound)."""
        from dataclasses import replace

        a = self.controller.addresses()
        return replace(self.settings.controller, host=a["ftp"][0], ftp_port=a["ftp"][1],
                       command_port=a["command"][1], stream_port=a["stream"][1],
                       abort_port=a["abort"][1])

    def addresses(self) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {"controller": {
            k: f"{h}:{p}" for k, (h, p) in self.controller.addresses().items()}}
        if self.tracker is not None and hasattr(self.tracker, "addresses"):
            out["tracker"] = self.tracker.addresses()
        if self.trigger is not None:
            out["trigger_box"] = {"port": self.trigger.port}
        return out

    def close(self) -> None:
        try:
            if self.trigger is not None:
                self.trigger.close()
            if self.tracker is not None and hasattr(self.tracker, "close"):
                self.tracker.close()
        finally:
            self.controller.close()

    def __enter__(self) -> SimLab:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["SimLab", "SimLabSettings"]
