"""Non-physiological spikes in recorded humerus orientations, and their repair.

Skeleton solvers (and marker swaps) produce single-frame glitches — typically a humerus twist
flip and back — that no arm can make: the mapper then diagnoses them as joint-speed limits.
Between neighbouring frames k, k+1 the humerus turns by the angle θ_k = |log(R_kᵀ R_k+1)| at
the mean angular speed ω_k = θ_k / Δt_k; the angular acceleration at frame i is
|ω⃗_i − ω⃗_i−1| / Δt (body-axis angular velocity vectors).

**Detection** (:func:`detect_glitches`): an interval is *bad* when ω_k exceeds
``max_angular_speed_deg_s`` or θ_k exceeds ``max_jump_deg``. A *glitch* is a run of at most
``max_run_frames`` frames entered and left through bad intervals, whose bridge (the frame before
the run to the frame after it) is itself a physiological motion: the run went somewhere and
came back. Bad intervals not paired that way are reported as *jumps* (a real fast motion or a
step in the data: not repaired). Frames where the angular acceleration exceeds
``max_angular_acc_deg_s2`` are reported too.

**Thresholds** (defaults, stated once in :class:`GlitchSettings`): 3000 °/s — above the humeral
angular speeds of daily activities and of running and throwing in recreational subjects
(hundreds to ~2000 °/s), below the tens of thousands of °/s a one-frame twist flip needs at
100–200 Hz; elite pitching internal rotation (up to ~7000 °/s) needs a higher setting. 30° per
frame (3000–6000 °/s at 100–200 Hz). 2·10⁵ °/s² (about ten times the differentiated noise of a
0.5° jitter at 120 Hz).

**Repair** (:func:`despike`): the frames of each glitch are replaced by interpolation across
it — positions linear in time, orientations on SO(3) (R_a · exp(s · log(R_aᵀ R_b))) — and
the repaired frames are listed for the provenance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from humrep_lab.geometry import exp_so3, log_so3
from humrep_lab.motion.trajectory import Trajectory

Array = NDArray[np.float64]


@dataclass(frozen=True)
class GlitchSettings:
    """Thresholds of the detection (module docstring for the reasons)."""

    max_angular_speed_deg_s: float = 3000.0
    max_jump_deg: float = 30.0
    max_angular_acc_deg_s2: float = 2.0e5
    max_run_frames: int = 5


@dataclass(frozen=True)
class Glitch:
    """Frames ``start``..``end`` (inclusive) of a repairable spike, with its largest jump."""

    start: int
    end: int
    jump_deg: float
    speed_deg_s: float


@dataclass(frozen=True)
class GlitchReport:
    """What :func:`detect_glitches` found: glitches (repairable runs), unpaired jumps (interval
    indices k: between frames k and k+1) and frames of excessive angular acceleration."""

    glitches: tuple[Glitch, ...]
    jumps: tuple[int, ...]
    acc_frames: tuple[int, ...]
    times: Array
    settings: GlitchSettings

    @property
    def frames(self) -> tuple[int, ...]:
        """Every frame of every glitch, sorted."""
        return tuple(i for g in self.glitches for i in range(g.start, g.end + 1))

    @property
    def clean(self) -> bool:
        return not (self.glitches or self.jumps or self.acc_frames)

    def describe(self, limit: int = 5) -> list[str]:
        """One line per finding (at most ``limit`` of each kind), naming frames and times."""
        t = self.times
        out = []
        for g in self.glitches[:limit]:
            span = (f"frame {g.start}" if g.start == g.end else f"frames {g.start}-{g.end}")
            out.append(f"glitch at {span} (t = {t[g.start]:.3f} s): orientation jump "
                       f"{g.jump_deg:.0f} deg ({g.speed_deg_s:.0f} deg/s) and back")
        if len(self.glitches) > limit:
            out.append(f"... and {len(self.glitches) - limit} more glitches")
        for k in self.jumps[:limit]:
            out.append(f"jump between frames {k} and {k + 1} (t = {t[k]:.3f} s) beyond the "
                       "human range, not repaired")
        if len(self.jumps) > limit:
            out.append(f"... and {len(self.jumps) - limit} more jumps")
        if self.acc_frames:
            shown = ", ".join(str(i) for i in self.acc_frames[:limit])
            more = f" and {len(self.acc_frames) - limit} more" if len(self.acc_frames) > limit \
                else ""
            out.append(f"angular acceleration beyond "
                       f"{self.settings.max_angular_acc_deg_s2:.0f} deg/s^2 at frames "
                       f"{shown}{more}")
        return out

    def as_dict(self) -> dict:
        """JSON-able summary (for ``motion info --json`` and ``mapping.json``)."""
        return {"glitches": [{"start": g.start, "end": g.end,
                              "t_s": round(float(self.times[g.start]), 6),
                              "jump_deg": round(g.jump_deg, 3),
                              "speed_deg_s": round(g.speed_deg_s, 1)} for g in self.glitches],
                "glitch_frames": list(self.frames), "jumps": list(self.jumps),
                "acc_frames": list(self.acc_frames), "messages": self.describe()}


def _steps(R: Array, dt: Array) -> tuple[Array, Array]:
    """Body angular velocity vectors (N−1, 3) rad/s and angles (N−1,) rad between frames."""
    rel = log_so3(np.swapaxes(R[:-1], 1, 2) @ R[1:])
    return rel / dt[:, None], np.linalg.norm(rel, axis=1)


def detect_glitches(traj: Trajectory, settings: GlitchSettings | None = None) -> GlitchReport:
    """Find non-physiological spikes in the humerus orientations (module docstring). Frames
    with NaN are ignored (they neither make nor hide a glitch)."""
    s = settings or GlitchSettings()
    t = np.asarray(traj.times, dtype=float)
    R = traj.T_lab_humerus[:, :3, :3]
    if len(t) < 3:
        return GlitchReport((), (), (), t, s)
    dt = np.diff(t)
    w, theta = _steps(R, dt)
    speed = np.linalg.norm(w, axis=1)
    with np.errstate(invalid="ignore"):
        bad = (speed > np.radians(s.max_angular_speed_deg_s)) | (theta > np.radians(
            s.max_jump_deg))
        acc = np.linalg.norm(np.diff(w, axis=0), axis=1) / (0.5 * (dt[1:] + dt[:-1]))
        acc_frames = np.flatnonzero(acc > np.radians(s.max_angular_acc_deg_s2)) + 1
    bad_k = np.flatnonzero(bad)
    glitches: list[Glitch] = []
    used = np.zeros(len(bad_k), dtype=bool)
    j = 0
    while j < len(bad_k) - 1:
        a, b = bad_k[j] + 1, bad_k[j + 1]          # run of frames a..b between the two
        if b - a + 1 <= s.max_run_frames:
            before, after = a - 1, b + 1
            bridge = np.linalg.norm(log_so3(R[before].T @ R[after]))
            span = t[after] - t[before]
            ok = (bridge <= np.radians(s.max_jump_deg) * (after - before)
                  and bridge / span <= np.radians(s.max_angular_speed_deg_s))
            if ok:
                ks = np.arange(a - 1, b + 1)
                glitches.append(Glitch(int(a), int(b), float(np.degrees(theta[ks].max())),
                                       float(np.degrees(speed[ks].max()))))
                used[j] = used[j + 1] = True
                j += 2
                continue
        j += 1
    in_glitch = np.zeros(len(t), dtype=bool)
    for g in glitches:
        in_glitch[g.start - 1:g.end + 2] = True          # the glitch and its neighbours
    acc_only = tuple(int(i) for i in acc_frames if not in_glitch[i])
    return GlitchReport(tuple(glitches), tuple(int(k) for k in bad_k[~used]), acc_only, t, s)


def despike(traj: Trajectory, report: GlitchReport | None = None
            ) -> tuple[Trajectory, dict]:
    """Repair every glitch of ``report`` (default: :func:`detect_glitches` with its default
    settings) by interpolation across it (module docstring); returns the trajectory and a
    provenance record listing the frames changed. Jumps are left as they are."""
    report = report or detect_glitches(traj)
    T = traj.T_lab_humerus.copy()
    t = traj.times
    for g in report.glitches:
        a, b = g.start - 1, g.end + 1
        s = (t[g.start:g.end + 1] - t[a]) / (t[b] - t[a])
        step = log_so3(T[a, :3, :3].T @ T[b, :3, :3])
        T[g.start:g.end + 1, :3, :3] = T[a, :3, :3] @ exp_so3(s[:, None] * step)
        T[g.start:g.end + 1, :3, 3] = (1 - s)[:, None] * T[a, :3, 3] + s[:, None] * T[b, :3, 3]
    record = {"op": "despike", "method": "linear position, SO(3) interpolation across glitches",
              "settings": {k: getattr(report.settings, k)
                           for k in report.settings.__dataclass_fields__},
              "frames_repaired": list(report.frames),
              "glitches": report.as_dict()["glitches"],
              "jumps_not_repaired": list(report.jumps)}
    return traj.replace(T_lab_humerus=T), record
