"""The robot's joint acceleration capability, learned from the runs → a slow-down recommendation.

No program makes a robot accelerate faster than it can. When the desired joint accelerations
exceed what the controller allows (on the plants: ``v_max / τ`` of its moving-average filter),
the controller stretches the segments where they peak and the refinement cannot reach the
goals, whatever it programs. This module tells the lab so, from the runs alone (achieved joints
on the controller's clock — a plant, the joint stream), never from the controller's constants.

Per run and joint (FANUC convention, the axes the controller limits; rad/s²) the **peak
achieved acceleration** ``P_rj`` of the run: the highest ``|q̈|`` (second differences of the
run's own samples, ITP-rate on the controller) held for two consecutive samples. The robot did
reach it, so ``â_j = max_r P_rj`` is a lower bound of the capability. It is taken as the
capability itself only when the runs show *saturation*: at least ``min_runs`` runs peak within
``consistency`` (c) of ``â_j`` (the level is reached again and again while the refinement
changes the program — a limit, not one program's chance), that level is the highest any joint
showed relative to its speed limit (within c: a moving-average filter of length τ limits every
joint to ``v_max,j / τ``, so the joint that reaches ``â_j / v_max,j`` highest is the one at the
filter's limit; a joint merely attenuated by the filter stays below it), **and** the desired
peak ``D_j`` (the mapped joints' ``max |q̈|`` over the program's frames) is above it. The
spread of those runs' peaks (≤ c·â) is the estimate's uncertainty. A joint is *acceleration-
limited* when saturated and ``D_j > (1 + c) · â_j``: beyond the uncertainty. Per-axis limits of
other ratios would be missed (no false alarm, a missed one).

The recommendation, when some joint is limited: the smallest slow-down ``F`` (recorded time ×
F: desired accelerations × 1/F², speeds × 1/F) with ``D_j / F² ≤ â_j / (1 + margin)`` on every
limited joint, i.e. ``F = sqrt((1 + margin) · max_j D_j / â_j)``, as ``humrep motion convert
--slow-down F`` applies it. It costs the study's loads: the inertial loads scale by 1/F² too, so
it is reported, never applied.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from humrep_lab.errors import HumrepError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class CapabilitySettings:
    """Settings of the capability estimate (each default stated once)."""

    consistency: float = 0.10
    """Runs whose peak acceleration is within this fraction of the highest run's reach the same
    level (saturation evidence)."""
    min_runs: int = 2
    """Runs that must reach that level before it is taken as the capability."""
    margin: float = 0.10
    """The recommended slow-down brings the desired peaks to 1 / (1 + margin) of the estimate."""
    sustain: int = 2
    """A run's peak is the highest |q̈| held for this many consecutive samples: a one-sample
    spike (a measured stream's noise; the plants' positions show one-tick excursions up to 9 %
    above the limit their speed check holds) is not the robot's capability."""

    def __post_init__(self) -> None:
        if not (0 < self.consistency < 1 and self.min_runs >= 1 and 0 <= self.margin < 1
                and self.sustain >= 1):
            raise HumrepError(f"consistency in (0, 1), min_runs >= 1, margin in [0, 1) and "
                              f"sustain >= 1 expected, got {self.consistency}, "
                              f"{self.min_runs}, {self.margin}, {self.sustain}")


def joint_accelerations(t: Array, q: Array) -> Array:
    """Joint accelerations (M, 6) rad/s², FANUC convention, of joints ``q`` (M, 6) URDF rad at
    times ``t`` (M,) s (second differences; central on the interior)."""
    from humrep_lab.robot.conventions import urdf_to_fanuc

    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    if q.shape != (len(t), 6) or len(t) < 3:
        raise HumrepError(f"joints: expected times (M >= 3,) and joints (M, 6), got {t.shape} "
                          f"and {q.shape}")
    dt = np.diff(t)
    v = np.diff(q, axis=0) / dt[:, None]                 # (M-1,) at mid-intervals
    a = np.diff(v, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
    return urdf_to_fanuc(a)


def peak_acceleration(t: Array, q: Array, sustain: int = 1) -> Array:
    """Peak |joint acceleration| (6,) rad/s², FANUC convention, of a run or a trajectory:
    the highest level held for ``sustain`` consecutive samples (1: the plain maximum)."""
    a = np.abs(joint_accelerations(t, q))
    if sustain > 1:
        if len(a) < sustain:
            raise HumrepError(f"joints: {len(a) + 2} samples, at least {sustain + 2} expected")
        a = np.lib.stride_tricks.sliding_window_view(a, sustain, axis=0).min(axis=-1)
    return a.max(axis=0)


@dataclass(frozen=True, eq=False)
class Capability:
    """The apparent joint acceleration capability (6,) rad/s² (FANUC convention) and what it
    means for the desired."""

    limit: Array
    """Estimated capability ``â`` per joint: the highest run's peak (a lower bound where not
    ``saturated``)."""
    spread: Array
    """Uncertainty: highest minus lowest peak of the runs at that level (0 for one run)."""
    runs_at_level: NDArray[np.intp]
    saturated: NDArray[np.bool_]
    desired_peak: Array
    limited: NDArray[np.bool_]
    runs: int
    margin: float

    @property
    def ratio(self) -> Array:
        """Desired peak / estimated capability per joint (> 1: asks for more than shown)."""
        return self.desired_peak / np.maximum(self.limit, 1e-12)

    @property
    def slow_down(self) -> float | None:
        """The smallest slow-down F with ``D_j / F² ≤ â_j / (1 + margin)`` on every limited
        joint; None when no joint is limited."""
        if not self.limited.any():
            return None
        return float(np.sqrt((1.0 + self.margin) * np.max(self.ratio[self.limited])))

    def recommendation(self) -> str | None:
        """One line for the lab, or None when the desired is within the estimated capability."""
        f = self.slow_down
        if f is None:
            return None
        js = ", ".join(f"J{j + 1} {self.ratio[j]:.2f}x" for j in np.flatnonzero(self.limited))
        f = float(np.ceil(f * 100 - 1e-9) / 100)           # rounded up: still enough
        arg = f"--slow-down {f:.2f}"
        return (f"the desired accelerations exceed what the robot showed in {self.runs} runs "
                f"({js} its apparent limit): no program can reach them; slow the trial down "
                f"by F = {f:.2f} (humrep map {arg}, or motion convert {arg}, then a new "
                f"program) — it also scales the accelerations and the inertial loads by "
                f"1/F^2 = {1.0 / f ** 2:.2f}: your decision, not applied")

    def as_dict(self) -> dict:
        """JSON form (rad/s², FANUC convention)."""
        f = self.slow_down
        return {"joints": [{"joint": j + 1,
                            "limit_rad_s2": round(float(self.limit[j]), 4),
                            "spread_rad_s2": round(float(self.spread[j]), 4),
                            "runs_at_level": int(self.runs_at_level[j]),
                            "saturated": bool(self.saturated[j]),
                            "desired_peak_rad_s2": round(float(self.desired_peak[j]), 4),
                            "ratio": round(float(self.ratio[j]), 4),
                            "limited": bool(self.limited[j])} for j in range(6)],
                "runs": self.runs, "acceleration_limited": bool(self.limited.any()),
                "slow_down": None if f is None else round(f, 4),
                "loads_scale": None if f is None else round(1.0 / f ** 2, 4),
                "recommendation": self.recommendation(), "margin": self.margin,
                "convention": "FANUC joint axes, rad/s^2"}


def estimate_capability(desired_peak: Array, run_peaks: list[Array] | Array,
                        velocity_limits: Array,
                        settings: CapabilitySettings = CapabilitySettings()) -> Capability:
    """The capability from the runs' peak accelerations ``run_peaks`` (R, 6) and the desired's
    ``desired_peak`` (6,), both rad/s², and the joint speed limits ``velocity_limits`` (6,)
    rad/s, all FANUC convention (see the module docstring)."""
    P = np.atleast_2d(np.asarray(run_peaks, dtype=float))
    D = np.asarray(desired_peak, dtype=float)
    v = np.asarray(velocity_limits, dtype=float)
    if P.ndim != 2 or P.shape[1] != 6 or len(P) < 1 or D.shape != (6,) or v.shape != (6,) \
            or not np.all(v > 0):
        raise HumrepError(f"run peaks (R >= 1, 6), desired peak (6,) and speed limits (6,) > 0 "
                          f"expected, got {P.shape}, {D.shape} and {v.shape}")
    c = settings.consistency
    a = P.max(axis=0)
    at = (1.0 - c) * a <= P
    n = at.sum(axis=0)
    lowest = np.where(at, P, np.inf).min(axis=0)
    spread = a - lowest
    # the level a limit would set, in 1/s (acceleration over speed limit): the highest any
    # joint showed; a joint saturates only at (within c of) that level
    level = a / v
    top = level >= (1.0 - c) * level.max()
    saturated = (n >= settings.min_runs) & top & (a < D)
    limited = saturated & ((1.0 + c) * a < D)
    return Capability(limit=a, spread=spread, runs_at_level=n.astype(np.intp),
                      saturated=saturated, desired_peak=D, limited=limited, runs=len(P),
                      margin=settings.margin)


def desired_peak(times: Array, q: Array, indices: NDArray[np.intp]) -> Array:
    """The desired's peak |q̈| (6,) rad/s², FANUC convention, over the frames a program covers
    (``indices`` its waypoints' mapped frames)."""
    i0, i1 = int(indices[0]), int(indices[-1])
    return peak_acceleration(times[i0:i1 + 1], q[i0:i1 + 1])


__all__ = ["Capability", "CapabilitySettings", "desired_peak", "estimate_capability",
           "joint_accelerations", "peak_acceleration"]
