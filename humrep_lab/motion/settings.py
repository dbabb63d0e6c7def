"""Settings and defaults of the motion stage that the command line needs to build its parser.

Kept free of numpy (standard library only) so that ``humrep --help`` and the argument parsing
of every command stay fast; the modules that compute with them re-export them.
"""

from __future__ import annotations

from dataclasses import dataclass

DEFAULT_HUMERUS_LENGTH_M = 0.30
"""Bone length (m) used where a trial does not record one (an adult humerus, GH centre to the
epicondyle midpoint; the CMU/HDM05/pyomeca subjects here measure 0.25–0.33 m)."""

AUTO = -1
"""``ConvertSettings.augment`` (``--augment`` without a value): the activity's default ramp."""

PROVENANCE_KEY = "humrep_provenance"
"""Parquet schema-metadata key / CSV comment key of a converted trial's provenance record."""


STUDY_LOWPASS_HZ = 6.0
"""The cut-off (Hz) of the low-pass the study's desired data had at capture (AADL: 4th-order
Butterworth, 6 Hz, Aliaj et al. 2020 §2.1); the demos and the benchmarks prepare trials so."""


@dataclass(frozen=True)
class ConvertSettings:
    """What ``humrep motion convert`` does, in order: window → despike → remove progression →
    low-pass → slow down → resample → smooth → augment (:func:`humrep_lab.motion.prepare.
    prepare`; with a slow-down and a resampling, smoothing runs before the resampling, in the
    recorded sampling).

    ``start_s``/``end_s`` (s, trajectory clock) override the activity's event window;
    ``activity`` overrides the one in the trajectory's metadata; ``rate_hz`` resamples
    (``None``: keep); ``augment`` is ramp frames per side (0: none, ``AUTO``: the activity's);
    ``despike`` repairs glitches (:mod:`humrep_lab.motion.glitches`); ``slow_down`` F >= 1
    stretches time by F (speeds scale by 1/F, accelerations and inertial loads by 1/F²);
    ``lowpass_hz`` low-passes the poses on the recorded clock (4th-order Butterworth, zero
    phase; ``None``: not), as the study's desired data were at capture (AADL, 6 Hz): the
    verification low-passes the achieved at 8 Hz and not the desired, so desired content above
    that is an error no replay avoids.
    """

    start_s: float | None = None
    end_s: float | None = None
    activity: str | None = None
    rate_hz: float | None = None
    smooth: bool = False
    augment: int = 0
    remove_progression: bool = False
    despike: bool = False
    slow_down: float = 1.0     # F >= 1: time stretched by F (accelerations scale by 1/F^2)
    lowpass_hz: float | None = None
