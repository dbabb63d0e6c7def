"""What the Certus accepts for a collection, checked before anything is sent to it.

Limits from the OAPI header and MOTOM's help text (``../shared/reference/optotrak.md`` §1.4):
frame rate 1 … 4600 / (markers + 2) Hz, marker rate ≤ 4608.3 Hz, 1 … 512 markers, duty cycle
0.10 … 0.85, strober voltage 5.5 … 12 V.
"""

from __future__ import annotations

from instruments.optotrak.errors import TrackerConfigError
from instruments.optotrak.interface import TrackerSettings

MAX_MARKER_RATE_HZ = 4608.3
MAX_MARKERS = 512
DUTY_CYCLE = (0.10, 0.85)
VOLTAGE_V = (5.5, 12.0)


def max_frame_rate_hz(n_markers: int) -> float:
    """The Certus' highest frame rate for ``n_markers`` markers, 4600 / (n + 2) Hz.

    >>> round(max_frame_rate_hz(11), 1)    # hemisphere (7) + probe (4)
    353.8
    """
    return 4600.0 / (n_markers + 2)


def check_settings(s: TrackerSettings, *, rate_limit: bool = True) -> None:
    """Raise :class:`TrackerConfigError` naming the first setting the Certus would refuse.

    ``rate_limit=False`` skips the frame-rate ceiling only (headroom benchmarks on fakes).
    """
    if not 1 <= s.n_markers <= MAX_MARKERS:
        raise TrackerConfigError(f"n_markers = {s.n_markers}: expected 1 … {MAX_MARKERS}")
    if s.frame_rate_hz < 1.0:
        raise TrackerConfigError(f"frame_rate_hz = {s.frame_rate_hz:g}: expected ≥ 1 Hz")
    top = max_frame_rate_hz(s.n_markers)
    if rate_limit and s.frame_rate_hz > top:
        raise TrackerConfigError(f"frame_rate_hz = {s.frame_rate_hz:g}: expected ≤ 4600/"
                                 f"({s.n_markers} markers + 2) = {top:.1f} Hz")
    if not 0 < s.marker_rate_hz <= MAX_MARKER_RATE_HZ:
        raise TrackerConfigError(f"marker_rate_hz = {s.marker_rate_hz:g}: expected 0 … "
                                 f"{MAX_MARKER_RATE_HZ} Hz")
    if not DUTY_CYCLE[0] <= s.duty_cycle <= DUTY_CYCLE[1]:
        raise TrackerConfigError(f"duty_cycle = {s.duty_cycle:g}: expected {DUTY_CYCLE[0]} … "
                                 f"{DUTY_CYCLE[1]}")
    if not VOLTAGE_V[0] <= s.voltage <= VOLTAGE_V[1]:
        raise TrackerConfigError(f"voltage = {s.voltage:g} V: expected {VOLTAGE_V[0]} … "
                                 f"{VOLTAGE_V[1]} V (do not overdrive the IREDs)")
    names = set()
    for b in s.rigid_bodies:
        k = len(b.markers_body_m)
        if b.name in names:
            raise TrackerConfigError(f"rigid body {b.name!r}: defined twice")
        names.add(b.name)
        if k < 3:
            raise TrackerConfigError(f"rigid body {b.name!r}: {k} markers (expected ≥ 3)")
        if b.first_marker < 0 or b.first_marker + k > s.n_markers:
            raise TrackerConfigError(
                f"rigid body {b.name!r}: markers {b.first_marker} … {b.first_marker + k - 1} "
                f"(expected within the {s.n_markers} configured markers)")
