"""The conversion pipeline of ``humrep motion convert`` (also used by the demo and the
benchmarks): window → despike → remove progression → low-pass → slow down → resample →
smooth → augment, with a provenance
record of what was done (JSON-able, stored in the output's metadata)."""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

import numpy as np

from humrep_lab import __version__
from humrep_lab.errors import InputFormatError
from humrep_lab.motion.activities import (
    activity_of,
    activity_window,
    parse_activity,
    settings_for,
    window,
    window_frames,
)
from humrep_lab.motion.augmentation import augment
from humrep_lab.motion.glitches import despike
from humrep_lab.motion.kinematics import resample
from humrep_lab.motion.progression import remove_progression
from humrep_lab.motion.settings import AUTO, ConvertSettings
from humrep_lab.motion.smoothing import smooth_butterworth, smooth_gaussian
from humrep_lab.motion.trajectory import Trajectory

__all__ = ["AUTO", "ConvertSettings", "prepare"]

LOWPASS_ORDER = 4
"""Order of the ``lowpass_hz`` Butterworth filter before its forward-backward doubling (the
study's capture: 4th order, 6 Hz)."""


def prepare(traj: Trajectory, settings: ConvertSettings) -> tuple[Trajectory, dict[str, Any]]:
    """Apply ``settings`` to ``traj``; returns the result and a provenance record (JSON-able)."""
    ops: list[dict[str, Any]] = []
    if settings.activity is not None:
        act = parse_activity(settings.activity)
        traj = traj.replace(activity=settings.activity)
    else:
        act = activity_of(traj)
    act_settings = settings_for(act)

    if settings.start_s is not None or settings.end_s is not None:
        traj = window(traj, settings.start_s, settings.end_s)
        ops.append({"op": "window", "start_s": settings.start_s, "end_s": settings.end_s,
                    "frames": len(traj)})
    else:
        start, end = activity_window(traj, act)
        if (start, end) != (0, len(traj)):
            # what the margin actually widened on each side (clipped at the capture's ends), in
            # frames of this clock and in s, so verification can trim exactly that
            s0, e0 = activity_window(traj, act, margin=0)
            rate = traj.rate if len(traj) > 1 else 1.0
            widened = (s0 - start, end - e0)
            traj = window_frames(traj, start, end)
            ops.append({"op": "activity_window", "activity": act.value,
                        "margin_frames": act_settings.margin_frames, "frames": len(traj),
                        "widened_frames": list(widened),
                        "widened_s": [round(w / rate, 9) for w in widened]})
        else:                        # said, not silent: the whole trial goes on
            ops.append({"op": "activity_window", "activity": act.value, "skipped":
                        "no events found for a window: the whole trial is kept",
                        "frames": len(traj)})

    if settings.despike:
        traj, record = despike(traj)
        ops.append({**record, "frames": len(traj)})

    if settings.remove_progression:
        traj, v = remove_progression(traj)
        ops.append({"op": "remove_progression", "velocity_m_s": [round(float(c), 6) for c in v],
                    "note": "constant horizontal velocity removed: accelerations unchanged"})

    if settings.lowpass_hz is not None:
        hz = settings.lowpass_hz
        if not (math.isfinite(hz) and hz > 0):
            raise InputFormatError(f"{hz!r}", field="--lowpass", expected="a cut-off > 0 Hz")
        traj = smooth_butterworth(traj, hz, LOWPASS_ORDER)
        ops.append({"op": "lowpass", "method": "butterworth", "order": LOWPASS_ORDER,
                    "zero_phase": True, "cutoff_hz": hz, "frames": len(traj),
                    "note": "on the recorded clock, as the study's desired data were at "
                            "capture (AADL, 6 Hz)"})

    slow = settings.slow_down
    if not (math.isfinite(slow) and slow >= 1.0):
        raise InputFormatError(f"{slow!r}", field="--slow-down", expected="a factor >= 1")
    if slow != 1.0:
        t0 = traj.times[0]
        traj = traj.replace(times=t0 + slow * (traj.times - t0),
                            events={k: tuple(t0 + slow * (np.asarray(v) - t0))
                                    for k, v in traj.events.items()})
        ops.append({"op": "slow_down", "factor": slow,
                    "note": f"time x {slow:g}: speeds x 1/{slow:g}, accelerations and "
                            f"inertial loads x 1/{slow:g}^2"})
    n_aug_early = act_settings.augment_frames if settings.augment == AUTO else settings.augment
    smooth_first = settings.smooth and slow != 1.0 and settings.rate_hz is not None
    if smooth_first:
        a = act_settings
        pad = "odd" if n_aug_early > 0 else a.pad_mode
        traj = smooth_gaussian(traj, a.gauss_window, a.pad_length, a.pad_removal, pad)
        ops.append({"op": "smooth", "method": "gaussian", "window": a.gauss_window,
                    "sigma": a.gauss_window / 5, "pad_length": a.pad_length,
                    "pad_removal": a.pad_removal, "pad_mode": pad,
                    "note": "before resampling: in the recorded sampling", "frames": len(traj)})

    if settings.rate_hz is not None:
        rate = settings.rate_hz
        if not (math.isfinite(rate) and rate > 0):
            raise InputFormatError(f"{rate!r}", field="--rate", expected="a rate > 0 Hz")
        traj = resample(traj, rate)
        ops.append({"op": "resample", "rate_hz": rate, "method": "linear position, slerp",
                    "frames": len(traj)})

    n_aug = act_settings.augment_frames if settings.augment == AUTO else settings.augment
    if n_aug < 0:
        raise InputFormatError(f"{settings.augment!r}", field="--augment",
                               expected="a number of frames >= 0")
    if settings.augment == AUTO and n_aug == 0:
        raise InputFormatError(
            f"activity {act.value} has no default ramp length", field="--augment",
            expected="an explicit number of frames (e.g. --augment 30)")

    if settings.smooth and not smooth_first:
        # before a ramp the ends must keep their velocity: odd-reflection padding
        pad_mode = "odd" if n_aug > 0 else act_settings.pad_mode
        traj = smooth_gaussian(traj, act_settings.gauss_window, act_settings.pad_length,
                               act_settings.pad_removal, pad_mode)
        ops.append({"op": "smooth", "method": "gaussian",
                    "window": act_settings.gauss_window, "sigma": act_settings.gauss_window / 5,
                    "pad_length": act_settings.pad_length,
                    "pad_removal": act_settings.pad_removal, "pad_mode": pad_mode,
                    "frames": len(traj)})

    if n_aug > 0:
        traj = augment(traj, n_aug)
        ops.append({"op": "augment", "frames_per_side": n_aug, "profile": "cubic velocity",
                    "frames": len(traj)})

    provenance = {"humrep_lab_version": __version__, "command": "humrep motion convert",
                  "activity": act.value, "settings": asdict(settings), "operations": ops}
    return traj, provenance
