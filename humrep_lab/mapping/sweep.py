"""Map one trial against many tool frames and pick the one to use.

Tool frames are solved in order, each seeded with the previous optimum besides its own grid
(neighbouring virtual tool frames differ by a 30° axial turn, so their optima are close).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from humrep_lab.cell.specimen import Specimen
from humrep_lab.cell.visibility import Visibility
from humrep_lab.errors import InputFormatError
from humrep_lab.mapping.optimize import MappingResult, MappingSettings, map_trajectory
from humrep_lab.motion.trajectory import Trajectory
from humrep_lab.robot.model import RobotModel

Array = NDArray[np.float64]


@dataclass(frozen=True)
class SweepResult:
    """Results per tool frame, in input order, and the index of the chosen one."""

    results: tuple[MappingResult, ...]
    labels: tuple[str, ...]
    best: int

    @property
    def chosen(self) -> MappingResult:
        return self.results[self.best]

    @property
    def feasible(self) -> NDArray[np.bool_]:
        return np.array([r.feasible for r in self.results])


def check_trial(traj: Trajectory, path: str | Path) -> None:
    """Refuse a trial that cannot be mapped: fewer than 3 frames, NaN/inf humerus poses, or
    implausible units (:mod:`humrep_lab.motion.plausibility`)."""
    from humrep_lab.motion.plausibility import check_plausible

    if len(traj) < 3:
        raise InputFormatError(f"{len(traj)} frame(s)", path=path,
                               expected="at least 3 frames to map")
    bad = ~np.isfinite(traj.T_lab_humerus).all(axis=(1, 2))
    if bad.any():
        first = np.flatnonzero(bad)[:5].tolist()
        raise InputFormatError(f"{int(bad.sum())} humerus pose(s) are NaN/inf (frames {first})",
                               path=path, expected="finite poses: fill or window out gaps first")
    check_plausible(traj, path)


def choose(results: tuple[MappingResult, ...] | list[MappingResult]) -> int:
    """Index of the result to use: feasible first, then lowest cost, then lowest peak."""
    keys = [(not r.feasible, r.cost if np.isfinite(r.cost) else np.inf, r.max_utilisation)
            for r in results]
    return min(range(len(results)), key=keys.__getitem__)


def map_toolframes(times: Array, T_MC_H: Array, T_EE_H: Array, labels: tuple[str, ...],
                   *, model: RobotModel | None = None, settings: MappingSettings | None = None,
                   warm_start: tuple[Array, int] | None = None,
                   progress: Callable[[int, int], None] | None = None,
                   specimen: Specimen | None = None,
                   visibility: Visibility | None = None) -> SweepResult:
    """Map the trial with every tool frame ``T_EE_H`` (K, 4, 4); ``progress(done, total)``.
    ``specimen``: what the flange carries, for the clearance constraints (robot alone if None).
    ``visibility``: the tracker and the hemisphere on the flange, which must stay visible at
    every frame (:mod:`humrep_lab.cell.visibility`; None: not checked).

    With ``warm_start`` (placement x, branch) every tool frame is refined locally from it.
    """
    results: list[MappingResult] = []
    for k, T in enumerate(np.asarray(T_EE_H, dtype=float)):
        seeds = () if not results else ((results[-1].x, results[-1].branch),)
        results.append(map_trajectory(times, T_MC_H, T, model=model, settings=settings,
                                      seeds=seeds if warm_start is None else (),
                                      warm_start=warm_start, specimen=specimen,
                                      visibility=visibility))
        if progress is not None:
            progress(k + 1, len(T_EE_H))
    res = tuple(results)
    return SweepResult(results=res, labels=tuple(labels), best=choose(res))


def speed_only(r: MappingResult) -> bool:
    """True when every reason a mapping fails is a joint speed (a slow-down can fix it)."""
    return bool(r.reasons) and all(" speed " in x and "undefined" not in x for x in r.reasons)


def smallest_slowdown(sweep: SweepResult) -> float:
    """The smallest uniform slow-down over the whole tool-frame sweep: 1 when some tool frame
    is feasible, else the least ``min_slowdown`` of the tool frames that fail on speed alone
    (NaN if none does)."""
    if sweep.feasible.any():
        return 1.0
    f = [r.min_slowdown for r in sweep.results if speed_only(r) and np.isfinite(r.min_slowdown)]
    return float(min(f)) if f else float("nan")


def map_slowed(times: Array, T_MC_H: Array, T_EE_H: Array, labels: tuple[str, ...],
               factor: float | str, *, step: float = 1.03, max_factor: float = 10.0,
               **kwargs) -> tuple[float, SweepResult]:
    """Map the trial slowed down by ``factor`` (time × F; speeds × 1/F, accelerations and
    inertial loads × 1/F²), or with ``"auto"`` by the smallest factor over the sweep: the
    sweep at full speed gives :func:`smallest_slowdown`; the trial is re-mapped at that factor
    (a new placement may need a little more: the factor grows by ``step`` until some tool frame
    is feasible, up to ``max_factor``). Returns (factor, sweep of the slowed trial)."""
    t0 = times[0]
    if factor != "auto":
        F = float(factor)
        return F, map_toolframes(t0 + F * (times - t0), T_MC_H, T_EE_H, labels, **kwargs)
    sweep = map_toolframes(times, T_MC_H, T_EE_H, labels, **kwargs)
    F = smallest_slowdown(sweep)
    if F == 1.0 or not np.isfinite(F):
        return (1.0 if F == 1.0 else float("nan")), sweep
    while True:
        slowed = map_toolframes(t0 + F * (times - t0), T_MC_H, T_EE_H, labels, **kwargs)
        if slowed.feasible.any() or F * step > max_factor:
            return F, slowed
        F *= step
