"""Normalised mean absolute error (nMAE) of achieved against desired, and the study's goals.

For each variable (position, orientation, linear/angular velocity, linear/angular acceleration),
with desired d_i and achieved a_i (3-vectors in the (ML, AP, IS) axes, i over the window):

* per axis ``nMAE_k = mean_i |e_ik| / span(d_k) * 100 %`` with ``e = d - a``; for orientation e
  is the geodesic error ``rotvec(R_d R_a^T)`` (as the reference, §11.6), not a difference of
  rotation vectors;
* ``magnitude_of_difference = mean_i |e_i| / span(|d|) * 100 %``: the Euclidean norm of the error
  vector (for orientation the geodesic angle), which sees direction errors;
* ``difference_of_magnitudes = mean_i | |d_i| - |a_i| | / span(|d|) * 100 %``: the reference's
  scalar (§11.6), blind to direction errors (kept for comparison with the paper's figures);
* ``span(x) = max - min`` over the window, for components *and* magnitudes as the paper states
  (the reference used ``max`` for magnitudes, an inconsistency of §14.2.11; ``"max"`` is
  available as ``magnitude_span``). A zero span gives NaN (reported as null, and no pass).

Goals (paper §2.7 / §4): pose (position, orientation) 5 %, velocity 10 %, acceleration 15 %.
A variable passes when the chosen metric (``pass_metric``) is at or under its goal:
``"magnitude_of_difference"`` (default), ``"difference_of_magnitudes"`` (the paper's), or
``"all"`` (every axis and both magnitudes).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.verify.signals import AXES, VARIABLES

Array = NDArray[np.float64]
MagnitudeSpan = Literal["range", "max"]
PassMetric = Literal["magnitude_of_difference", "difference_of_magnitudes", "all"]

GOALS_PERCENT: dict[str, float] = {"pose": 5.0, "velocity": 10.0, "acceleration": 15.0}
LOAD_GOAL_PERCENT: float = 10.0
"""Interface loads: normalised MAE and error at peak each within 10 % (our goal; the study
reported the loads' errors without one)."""
GOAL_OF: dict[str, str] = {
    "position": "pose", "orientation": "pose",
    "linear_velocity": "velocity", "angular_velocity": "velocity",
    "linear_acceleration": "acceleration", "angular_acceleration": "acceleration"}
METRICS = (*AXES, "magnitude_of_difference", "difference_of_magnitudes")


def span(x: ArrayLike, axis: int = 0) -> Array:
    """``max - min`` along ``axis``."""
    x = np.asarray(x, dtype=float)
    return np.max(x, axis=axis) - np.min(x, axis=axis)


def nmae_percent(error: ArrayLike, norm: ArrayLike) -> Array:
    """``mean |error| / norm * 100`` along axis 0 (NaN where the normaliser is not > 0)."""
    e = np.asarray(error, dtype=float)
    n = np.asarray(norm, dtype=float)
    mae = np.mean(np.abs(e), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(n > 0, mae / np.where(n > 0, n, 1.0) * 100.0, np.nan)


def variable_nmae(desired: ArrayLike, achieved: ArrayLike, error: ArrayLike | None = None, *,
                  magnitude_span: MagnitudeSpan = "range") -> tuple[dict[str, float],
                                                                      dict[str, float]]:
    """nMAE (%) of one variable, desired and achieved (N, 3); ``error`` (N, 3) defaults to
    ``desired - achieved``. Returns ``({ML, AP, IS, magnitude_of_difference,
    difference_of_magnitudes}: %, {ML, AP, IS, magnitude}: span in SI units)``."""
    d = np.asarray(desired, dtype=float)
    a = np.asarray(achieved, dtype=float)
    if d.shape != a.shape or d.ndim != 2 or d.shape[1] != 3 or len(d) == 0:
        raise ValueError(f"desired, achieved: expected two (N, 3) arrays with N >= 1, "
                         f"got {d.shape} and {a.shape}")
    e = d - a if error is None else np.asarray(error, dtype=float)
    if e.shape != d.shape:
        raise ValueError(f"error: expected {d.shape}, got {e.shape}")
    md, ma = np.linalg.norm(d, axis=1), np.linalg.norm(a, axis=1)
    s_axes = span(d)
    s_mag = float(span(md)) if magnitude_span == "range" else float(np.max(md))
    per_axis = nmae_percent(e, s_axes)
    out = {ax: float(v) for ax, v in zip(AXES, per_axis, strict=True)}
    out["magnitude_of_difference"] = float(nmae_percent(np.linalg.norm(e, axis=1), s_mag))
    out["difference_of_magnitudes"] = float(nmae_percent(md - ma, s_mag))
    spans = {ax: float(v) for ax, v in zip(AXES, s_axes, strict=True)}
    spans["magnitude"] = s_mag
    return out, spans


def passes(nmae: Mapping[str, Mapping[str, float]], pass_metric: PassMetric =
           "magnitude_of_difference",
           goals: Mapping[str, float] = GOALS_PERCENT) -> dict[str, bool]:
    """Per variable: is the chosen nMAE at or under the goal of its kind (NaN fails)."""
    out = {}
    for var in VARIABLES:
        goal = goals[GOAL_OF[var]]
        keys = METRICS if pass_metric == "all" else (pass_metric,)
        vals = np.array([nmae[var][k] for k in keys], dtype=float)
        out[var] = bool(np.all(np.isfinite(vals)) and np.all(vals <= goal))
    return out
