"""The controller driver's errors: each names what was attempted and the controller's own text.

All are :class:`humrep_lab.errors.HumrepError` subclasses (the CLI prints them on one line).
"""

from __future__ import annotations

from humrep_lab.errors import HumrepError


class ControllerError(HumrepError):
    """Something the controller refused or could not do; ``code``/``text`` are its own."""

    def __init__(self, message: str, *, code: int = 0, text: str = "") -> None:
        super().__init__(message)
        self.code = code
        self.text = text


class ControllerConnectionError(ControllerError):
    """The controller could not be reached or the connection broke (with a checklist)."""


class ControllerTimeoutError(ControllerError):
    """No answer within the call's timeout (the controller's state must be asked again)."""


class ControllerLoginError(ControllerError):
    """The FTP server refused the login."""


class ProgramInUseError(ControllerError):
    """The program is selected, running or paused and may not be replaced."""


class WriteProtectedError(ControllerError):
    """The program on the controller is write protected."""


class DeviceFullError(ControllerError):
    """The controller's program device has no room for the program."""


class ProgramLoadError(ControllerError):
    """The controller did not turn the uploaded .LS into a program (load/translation error)."""


class ReadbackMismatchError(ControllerError):
    """The program read back from the controller differs from what was sent."""


class ConfirmationRequired(ControllerError):
    """RUN without the operator's explicit confirmation."""


class ProgramStoppedError(ControllerError):
    """A program being waited for ended in an alarm or was aborted (``code``/``text``: the
    controller's)."""


class ProgramOverdueError(ControllerError):
    """A program being waited for was still running (or paused) past the time allowed."""


__all__ = [
    "ConfirmationRequired", "ControllerConnectionError", "ControllerError", "ControllerLoginError",
    "ControllerTimeoutError", "DeviceFullError", "ProgramInUseError", "ProgramLoadError",
    "ProgramOverdueError", "ProgramStoppedError", "ReadbackMismatchError", "WriteProtectedError",
]
