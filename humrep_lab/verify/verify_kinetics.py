"""Kinetics of a verification: the interface loads of the desired and the achieved motion.

Both are computed from the humerus poses the verification compared (lab frame): the desired on
its own frames, the achieved on its own uniform samples and clock (physical time, so a slow
robot gives smaller inertial loads, as it would on the bench; ``VerificationResult.
achieved_track``), then taken at the compared achieved times and compared frame by frame, i.e.
on the desired clock after the time alignment. Differentiating the achieved poses after
interpolating them onto the desired frames would not do: interpolated poses are piecewise
linear between samples, so their second differences jitter by the order of the acceleration
itself (a 6 % bending-moment error at peak from that alone on an 8 ms robot stream compared
with a 200 Hz trial). Written as ``kinetics.parquet`` and ``kinetics.json``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pandas as pd

from humrep_lab import __version__
from humrep_lab.fileio import atomic_path, json_safe, write_json
from humrep_lab.motion.activities import parse_activity
from humrep_lab.motion.settings import DEFAULT_HUMERUS_LENGTH_M
from humrep_lab.verify.kinetics import (
    ELBOW_FLEXION_DEG,
    Loads,
    ProsthesisModel,
    interface_loads,
    kinetic_errors,
)
from humrep_lab.verify.metrics import LOAD_GOAL_PERCENT
from humrep_lab.verify.verification import VerificationResult

COLUMNS = {"axial_force": "axial_force_N", "bending_moment": "bending_moment_Nm",
           "torsional_moment": "torsional_moment_Nm"}


def verification_loads(result: VerificationResult, humerus_length: float | None
                       ) -> tuple[ProsthesisModel, Loads, Loads, dict[str, Any]]:
    """(model, desired loads, achieved loads on the desired clock, errors) of a verification;
    ``humerus_length`` (m) None: :data:`DEFAULT_HUMERUS_LENGTH_M`."""
    activity = parse_activity(result.activity, strict=False)
    model = ProsthesisModel.for_activity(activity, humerus_length or DEFAULT_HUMERUS_LENGTH_M)
    desired = interface_loads(result.times, result.T_lab_humerus_desired, model)
    # differentiated on the achieved's own samples, then taken at the compared times
    achieved = interface_loads(*result.achieved_track, model).at(result.achieved_times)
    achieved = dataclasses.replace(achieved, times=desired.times)
    return model, desired, achieved, kinetic_errors(desired, achieved, activity=activity)


def write_kinetics(result: VerificationResult, humerus_length: float | None,
                   out_dir: str | Path) -> dict[str, Any]:
    """Write ``kinetics.parquet`` (t, desired_/achieved_ axial force N, bending and torsional
    moments N·m) and ``kinetics.json`` (model, errors); return the JSON document.
    ``humerus_length`` (m) is the trial's; None (the trial has none): the model assumes
    :data:`DEFAULT_HUMERUS_LENGTH_M`, recorded as ``humerus_length_assumed_m``."""
    out = Path(out_dir)
    assumed = None if humerus_length else DEFAULT_HUMERUS_LENGTH_M
    humerus_length = humerus_length or DEFAULT_HUMERUS_LENGTH_M
    model, desired, achieved, errors = verification_loads(result, humerus_length)
    frame = pd.DataFrame({"t": desired.times})
    for src, loads in (("desired", desired), ("achieved", achieved)):
        for name, col in COLUMNS.items():
            frame[f"{src}_{col}"] = loads.scalar(name)
    with atomic_path(out / "kinetics.parquet") as tmp:
        frame.to_parquet(tmp, index=False)
    doc = {
        "activity": result.activity,
        "humerus_length_assumed_m": assumed,
        "model": {"humerus_length_m": humerus_length, "mass_kg": model.mass,
                  "elbow_flexion_deg": ELBOW_FLEXION_DEG.get(
                      parse_activity(result.activity, strict=False)),
                  "com_from_interface_m": [float(v) for v in model.com]},
        "peaks": {name: {"desired": float(abs(desired.scalar(name)).max()),
                         "achieved": float(abs(achieved.scalar(name)).max())}
                  for name in COLUMNS},
        "errors": {name: {"nmae_percent": e["mae_pct"],
                          "error_at_peak_percent": e["error_at_peak_pct"],
                          "span": e["span"], **{k: v for k, v in e.items()}}
                   for name, e in errors.items()},
        "goals_percent": {"nmae": LOAD_GOAL_PERCENT, "error_at_peak": LOAD_GOAL_PERCENT},
        "pass": {name: bool(abs(e["mae_pct"]) <= LOAD_GOAL_PERCENT
                            and abs(e["error_at_peak_pct"]) <= LOAD_GOAL_PERCENT)
                 for name, e in errors.items() if name in COLUMNS},
        "humrep_lab_version": __version__,
    }
    write_json(out / "kinetics.json", doc)
    return json_safe(doc)
