"""What the lab needs of a robot controller: a small Protocol, its states and its data.

Used by calibration, recording and the session engine; implemented by the real driver
(FTP + KAREL socket, :mod:`instruments.fanuc.client`) and served over loopback by the simulated
controller (:mod:`instruments.fanuc.sim`). Units at this interface are the package's own: joints
in rad, URDF convention (the controller's J3 = θ3 − θ2 is converted inside the driver), times in
seconds. Controller time is the controller's own clock; host time is ``time.monotonic()`` of the
receiving process at receipt (secondary metadata, never the time base of a measurement).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np


class ProgramState(enum.Enum):
    """State of the controller's program execution, as the controller reports it."""

    IDLE = "idle"          # no program running (none selected, or it ended normally)
    RUNNING = "running"
    PAUSED = "paused"
    ABORTED = "aborted"    # ended by ABORT (operator, client or fault)
    ALARM = "alarm"        # stopped by an alarm; ``error_code``/``error_text`` say which


@dataclass(frozen=True)
class ControllerStatus:
    """One STATUS answer: the state, the program and line executing, and the last error."""

    state: ProgramState
    program: str = ""              # program name, upper case; "" when none
    line: int = 0                  # line of /MN executing (1-based); 0 when none
    error_code: int = 0            # controller error code (facility * 1000 + number); 0 = none
    error_text: str = ""           # the controller's own error text, e.g. "MOTN-017 Limit error"
    controller_time_s: float = 0.0  # the controller's clock when it answered


@dataclass(frozen=True)
class UploadResult:
    """A program on the controller, read back and compared with what was sent."""

    name: str                      # program name on the controller (upper case)
    device: str                    # e.g. "MD:"
    n_bytes: int
    verified: bool                 # /MN and /POS read back equal to what was sent


@dataclass(frozen=True)
class JointSamples:
    """A page of joint samples from the controller's stream, oldest first.

    ``seq`` counts samples from the start of the stream (gaps mean lost samples);
    ``t_controller_s`` is the controller's timestamp of each sample, ``t_host_s`` the host's
    receive time; ``q`` is (N, 6) rad in the URDF convention.
    """

    seq: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    t_controller_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    t_host_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    q: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))

    def __len__(self) -> int:
        return int(self.seq.shape[0])


@runtime_checkable
class JointStream(Protocol):
    """An open joint stream; ``read`` returns what arrived (possibly nothing) within the timeout."""

    def read(self, timeout_s: float) -> JointSamples: ...

    def close(self) -> None: ...


@runtime_checkable
class RobotController(Protocol):
    """The robot controller as the lab uses it. Every call has a timeout inside the driver and
    raises :class:`humrep_lab.errors.HumrepError` subclasses naming the controller state.

    The robot moves only through :meth:`run`, which requires ``confirm=True`` from the caller
    (the operator in the TUI, or a protocol's explicit consent). :meth:`abort` is always
    available, also while another call is blocked.
    """

    def upload(self, ls_path: Path) -> UploadResult: ...

    def run(self, name: str, *, confirm: bool) -> None: ...

    def pause(self) -> None: ...

    def resume(self) -> None: ...

    def abort(self) -> None: ...

    def status(self) -> ControllerStatus: ...

    def open_joint_stream(self) -> JointStream: ...

    def close(self) -> None: ...
