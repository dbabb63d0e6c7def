"""The session's own exception types."""

from __future__ import annotations

from humrep_lab.errors import HumrepError


class SessionError(HumrepError):
    """A session cannot do what was asked (bad protocol, illegal transition, missing input)."""


class InstrumentFault(HumrepError):
    """An instrument fault that suspends the running step (tracker lost the body, controller
    alarm, socket dropped). The step may be resumed as a new attempt once the cause is fixed."""

    def __init__(self, instrument: str, reason: str) -> None:
        self.instrument = instrument
        self.reason = reason
        super().__init__(f"{instrument}: {reason}")


class AbortRequested(HumrepError):
    """The operator or a protocol asked to abort; raised inside the step that was running."""


class ConsentRefused(HumrepError):
    """The operator (or the protocol) did not allow the robot to move."""
