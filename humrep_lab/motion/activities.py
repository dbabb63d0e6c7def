"""Activities, their per-activity settings, and the frame window replicated for each.

The reference study replicated four activities of the AADL dataset (seed_pipeline.md §13):
jumping jacks ``JJ``, jug lift ``JL``, jogging ``JO`` (heel strike to maximum humerus flexion,
with a 30-frame ramp-up/slow-down) and rapid internal rotation ``IR`` (10-frame ramp). Anything
else is ``GENERIC`` (smoothed like a jumping jack, not augmented).

Windows are half-open frame ranges ``[start, end)`` (Python slices). The reference computed
1-based indices as ``floor(t / period + 1)`` and sliced inclusively; we take the frame *nearest*
to each event time on the trajectory's own clock (``floor`` of a float quotient such as
``0.35 / 0.005 = 69.999...`` lost a frame), and the end-event frame is included (``end`` is one
past it). Fixes of §14.2.1: the smoothing margin is added for every smoothed activity (the
reference widened only JL), and a margin that leaves the capture is clipped (the reference
skipped the trial).

Event names read from ``Trajectory.events`` (times in s on the ``times`` clock):
``"start"``/``"end"`` (first start, last end), else ``"events"`` (first and last entry, the
Visual3D column-23 list), and for jogging ``"heel_strike"``.
"""

from __future__ import annotations

import enum
import re
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from humrep_lab.errors import InputFormatError
from humrep_lab.motion.trajectory import Trajectory

PadMode = Literal["hold", "odd"]


class Activity(enum.StrEnum):
    """Activity codes of the reference pipeline (``Activities.m``) plus ``GENERIC``."""

    JJ = "JJ"
    JL = "JL"
    JO = "JO"
    IR = "IR"
    GENERIC = "GENERIC"

    @property
    def description(self) -> str:
        """Human-readable name."""
        return _DESCRIPTIONS[self]


_DESCRIPTIONS = {
    Activity.JJ: "jumping jacks",
    Activity.JL: "jug lift",
    Activity.JO: "jogging",
    Activity.IR: "rapid internal rotation",
    Activity.GENERIC: "generic motion",
}

# Codes as whole tokens (not inside a word: "JOHN" is not jogging), and spelled-out names.
_CODE_RE = re.compile(r"(?<![a-z])(jj|jl|jo|ir)(?![a-z])", re.IGNORECASE)
_WORDS: tuple[tuple[str, Activity], ...] = (
    ("jumping_jack", Activity.JJ), ("jumpingjack", Activity.JJ), ("jumpjack", Activity.JJ),
    ("jug_lift", Activity.JL), ("juglift", Activity.JL),
    ("jogging", Activity.JO), ("jog", Activity.JO), ("running", Activity.JO),
    ("internal_rotation", Activity.IR), ("internalrotation", Activity.IR),
    ("generic", Activity.GENERIC),
)


def parse_activity(name: str, *, strict: bool = True) -> Activity:
    """The activity named in ``name``, case-insensitively.

    Accepts codes as tokens (``"JJ_free"``, ``"IR90"``, ``"jo_free"``, trial names like
    ``"UEK_015_JJ_free_01"``) and spelled-out names (``"jumping jacks"``, ``"jog"``).
    Unknown names raise :class:`InputFormatError` when ``strict``, else give ``GENERIC``.

    >>> parse_activity("UEK_015_JJ_free_01"), parse_activity("ir90"), parse_activity("Jogging")
    (<Activity.JJ: 'JJ'>, <Activity.IR: 'IR'>, <Activity.JO: 'JO'>)
    """
    text = str(name).strip()
    m = _CODE_RE.search(text)
    if m:
        return Activity(m.group(1).upper())
    flat = re.sub(r"[\s\-]+", "_", text.lower())
    for word, activity in _WORDS:
        if word in flat or word in flat.replace("_", ""):
            return activity
    if strict:
        raise InputFormatError(
            f"unknown activity {name!r}", field="activity",
            expected="JJ, JL, JO, IR or GENERIC (e.g. JJ_free, IR90, JO_free)")
    return Activity.GENERIC


def activity_of(traj: Trajectory) -> Activity:
    """The trajectory's activity from its metadata (``activity``, then ``trial``, ``source``);
    ``GENERIC`` when none names one."""
    for text in (traj.activity, traj.trial, traj.source):
        if text:
            act = parse_activity(text, strict=False)
            if act is not Activity.GENERIC:
                return act
    return Activity.GENERIC


# -- settings --------------------------------------------------------------------------------
@dataclass(frozen=True)
class ActivitySettings:
    """Desired-trajectory preparation for one activity (seed_pipeline.md §3, §2, §13).

    Frames are samples of the trajectory's own rate. ``gauss_window`` is the Gaussian window
    (σ = window/5, as Matlab ``smoothdata``); ``pad_length``/``pad_removal`` the padding before
    and trimming after smoothing; ``pad_mode`` ``"hold"`` pads with stationary frames (the
    reference: the ends come to rest) and ``"odd"`` by odd reflection (keeps the end velocity,
    used before a ramp). ``margin_frames`` widens the event window on each side so smoothing
    sees real data beyond it; ``augment_frames`` is the ramp-up/slow-down length per side.
    """

    activity: Activity = Activity.GENERIC
    smooth: bool = True
    gauss_window: int = 15
    pad_length: int = 10
    pad_removal: int = 7
    pad_mode: PadMode = "hold"
    margin_frames: int = 15
    augment_frames: int = 0

    def __post_init__(self) -> None:
        for name in ("gauss_window", "pad_length", "pad_removal", "margin_frames",
                     "augment_frames"):
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or value < 0:
                raise InputFormatError(f"{value!r} is not a non-negative integer", field=name)
        if self.pad_removal > self.pad_length:
            raise InputFormatError(
                f"pad_removal {self.pad_removal} > pad_length {self.pad_length}",
                field="pad_removal", expected="pad_removal <= pad_length")
        if self.pad_mode not in ("hold", "odd"):
            raise InputFormatError(f"{self.pad_mode!r}", field="pad_mode",
                                   expected="'hold' or 'odd'")


# Only what differs from the dataclass defaults is stated here (each default stated once).
# Augmented activities: the event window is kept exactly (the ramp joins its ends), and smoothing
# pads by odd reflection so the ramp starts from the real end velocity.
SETTINGS: dict[Activity, ActivitySettings] = {
    Activity.JJ: ActivitySettings(Activity.JJ),
    Activity.JL: ActivitySettings(Activity.JL),
    Activity.JO: ActivitySettings(Activity.JO, augment_frames=30, margin_frames=0,
                                  pad_mode="odd"),
    Activity.IR: ActivitySettings(Activity.IR, augment_frames=10, margin_frames=0,
                                  pad_mode="odd"),
    Activity.GENERIC: ActivitySettings(Activity.GENERIC),
}


def settings_for(activity: Activity | str) -> ActivitySettings:
    """Default :class:`ActivitySettings` of an activity (code or name)."""
    act = activity if isinstance(activity, Activity) else parse_activity(activity)
    return SETTINGS[act]


# -- windows ---------------------------------------------------------------------------------
def nearest_frame(traj: Trajectory, t: float) -> int:
    """Index of the frame nearest to time ``t`` (s); ties go to the earlier frame."""
    times = traj.times
    k = int(np.searchsorted(times, t))
    if k <= 0:
        return 0
    if k >= len(times):
        return len(times) - 1
    return k - 1 if (t - times[k - 1]) <= (times[k] - t) else k


def _event_bounds(traj: Trajectory) -> tuple[float, float] | None:
    ev = traj.events
    start = ev.get("start") or ev.get("events")
    end = ev.get("end") or ev.get("events")
    if not start or not end:
        return None
    return min(start), max(end)


def humerus_flexion(traj: Trajectory) -> NDArray[np.float64]:
    """Humerus flexion relative to the thorax (N,), rad: the angle of the humeral shaft in the
    thorax sagittal plane, 0 hanging down, +π/2 pointing forward, negative in extension.

    Assumes an ISB thorax frame (x anterior, y superior, z right) and the humerus z axis along
    the shaft pointing proximally. Raises :class:`InputFormatError` without a thorax.
    """
    if traj.T_lab_thorax is None:
        raise InputFormatError("humerus flexion needs the thorax orientation", field="thorax")
    z_lab = traj.T_lab_humerus[:, :3, 2]
    R_lab_thorax = traj.T_lab_thorax[:, :3, :3]
    u = np.einsum("nji,nj->ni", R_lab_thorax, z_lab)  # shaft (proximal) in thorax axes
    return np.arctan2(-u[:, 0], u[:, 1])


def _jogging_window(traj: Trajectory) -> tuple[int, int] | None:
    """Heel strike to the following maximum humerus flexion (both needed)."""
    strikes = traj.events.get("heel_strike")
    if not strikes or traj.T_lab_thorax is None:
        return None
    flex = humerus_flexion(traj)
    idx = sorted({nearest_frame(traj, t) for t in strikes
                  if traj.times[0] <= t <= traj.times[-1]})
    bounds = [*idx, len(traj)]
    for k, start in enumerate(idx):
        seg = flex[start:bounds[k + 1]]
        if len(seg) < 2 or not np.isfinite(seg).any():
            continue
        peak = start + int(np.nanargmax(seg))
        if peak > start:
            return start, peak + 1
    return None


def activity_window(
    traj: Trajectory, activity: Activity | str | None = None, *, margin: int | None = None
) -> tuple[int, int]:
    """Frame window ``[start, end)`` of the replicated motion of ``traj``.

    ``activity`` defaults to :func:`activity_of`. Jogging with ``"heel_strike"`` events and a
    thorax: first heel strike followed by a flexion maximum, to that maximum. Otherwise the
    ``"start"``/``"end"`` (or ``"events"``) event frames; without events the whole trial.
    The window is widened by ``margin`` frames per side (default: the activity's
    ``margin_frames``), clipped to the capture. Raises :class:`InputFormatError` if the events
    lie outside the trial or are in the wrong order.
    """
    act = activity_of(traj) if activity is None else (
        activity if isinstance(activity, Activity) else parse_activity(activity))
    n = len(traj)
    if n == 0:
        raise InputFormatError("empty trajectory", field="times")
    margin = SETTINGS[act].margin_frames if margin is None else int(margin)
    window = _jogging_window(traj) if act is Activity.JO else None
    if window is None:
        bounds = _event_bounds(traj)
        if bounds is None:
            return 0, n
        t0, t1 = bounds
        tol = 0.5 / traj.rate if n > 1 else 0.0
        if t0 > traj.times[-1] + tol or t1 < traj.times[0] - tol:
            raise InputFormatError(
                f"events {t0:.4f}-{t1:.4f} s lie outside the trial "
                f"({traj.times[0]:.4f}-{traj.times[-1]:.4f} s)", path=traj.source or None,
                field="events")
        if t1 < t0:
            raise InputFormatError(f"end event {t1:.4f} s before start {t0:.4f} s",
                                   path=traj.source or None, field="events")
        window = nearest_frame(traj, t0), nearest_frame(traj, t1) + 1
    start, end = window
    return max(0, start - margin), min(n, end + margin)


def window_frames(traj: Trajectory, start: int, end: int) -> Trajectory:
    """Frames ``[start, end)`` of ``traj`` (clock unchanged; events outside the range dropped)."""
    n = len(traj)
    if not (0 <= start < end <= n):
        raise InputFormatError(f"frame window [{start}, {end}) is empty or outside 0..{n}",
                               field="window")
    times = traj.times[start:end]
    lo, hi = times[0], times[-1]
    events = {k: tuple(t for t in v if lo <= t <= hi) for k, v in traj.events.items()}
    return traj.replace(
        times=times.copy(), T_lab_humerus=traj.T_lab_humerus[start:end].copy(),
        T_lab_thorax=None if traj.T_lab_thorax is None else traj.T_lab_thorax[start:end].copy(),
        events={k: v for k, v in events.items() if v})


def window(traj: Trajectory, start_s: float | None = None, end_s: float | None = None
           ) -> Trajectory:
    """Frames with ``start_s <= t <= end_s`` (s, on the trajectory clock; ``None`` = open).

    Bounds are matched to within 1e-6 of a sample period, so ``window(traj, 0.35, 0.7)`` keeps
    the frames at exactly 0.35 s and 0.7 s. Raises :class:`InputFormatError` if the window is
    empty, reversed or outside the trial.
    """
    times = traj.times
    if len(times) == 0:
        raise InputFormatError("empty trajectory", field="times")
    lo = times[0] if start_s is None else float(start_s)
    hi = times[-1] if end_s is None else float(end_s)
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise InputFormatError(f"window bounds must be finite, got {lo!r}, {hi!r}",
                               field="window")
    if hi <= lo:
        raise InputFormatError(f"window end {hi:g} s is not after start {lo:g} s",
                               field="window", expected="start < end")
    eps = 1e-6 / traj.rate if len(times) > 1 else 1e-9
    start = int(np.searchsorted(times, lo - eps, side="left"))
    end = int(np.searchsorted(times, hi + eps, side="right"))
    if end - start < 1:
        raise InputFormatError(
            f"window {lo:g}-{hi:g} s holds no frames (trial spans "
            f"{times[0]:g}-{times[-1]:g} s)", field="window")
    return window_frames(traj, start, end)
