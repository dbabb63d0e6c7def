"""Errors of the Optotrak instrument (tracker, OAPI binding, trigger box).

Each message says what was being attempted, in which state, and carries the device's own text
(the OAPI's ``OptotrakGetErrorString``, the trigger box's ``ERR`` line) where there is one.
"""

from __future__ import annotations

from humrep_lab.errors import HumrepError


class TrackerError(HumrepError):
    """The tracker failed or was used wrongly."""


class TrackerStateError(TrackerError):
    """A call that the tracker's current state does not allow (names both states)."""


class TrackerConfigError(TrackerError, ValueError):
    """Collection settings outside what the Certus accepts (rate, duty cycle, voltage, ...)."""


class OapiError(TrackerError):
    """An OAPI call returned an error code; ``code`` and the OAPI's own ``oapi_text``."""

    def __init__(self, message: str, *, function: str = "", code: int | None = None,
                 oapi_text: str = "") -> None:
        self.function = function
        self.code = code
        self.oapi_text = oapi_text
        super().__init__(message)


class OapiTimeout(OapiError):
    """An OAPI call did not return within its timeout (e.g. a wrong camera file)."""


class TriggerBoxError(HumrepError):
    """The trigger box answered with an error or something the protocol does not allow."""


class TriggerTimeout(TriggerBoxError):
    """The trigger box did not answer in time."""
