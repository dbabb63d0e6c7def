"""The replay's context for the report: the achieved joints against their limits, and the
mapping and program that produced the replay.

``context.json`` (written by ``humrep verify`` beside ``verification.json``)::

    {"joints": {"J1": {"min_deg", "max_deg", "lower_deg", "upper_deg", "min_margin_deg",
                       "peak_speed_deg_s", "speed_limit_deg_s", "peak_speed_utilisation"}, ...}
                or null,
     "mapping": {"file", "toolframe", "max_vel_utilisation", "position_margin_deg",
                 "max_pos_err_mm", "placement"} or null,
     "program": {"file", "name", "points_kept", "segment_ms", "programmed_duration_s",
                 "waypoints", "itp_timing_error_ms", "valid"} or null,
     "humrep_lab_version": ...}

and ``joints.parquet`` (``t`` s, ``q1..q6`` URDF rad) when the achieved motion is a joint
trajectory. Positions are reported in the controller's convention (J3 = θ3 − θ2, where the
limits are defined), speeds as the utilisation of the limits with the model's J3 rule.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from humrep_lab import __version__
from humrep_lab.fileio import atomic_path, write_json

Array = NDArray[np.float64]
CONTEXT_FILE = "context.json"
JOINTS_FILE = "joints.parquet"
JOINT_NAMES = ("J1", "J2", "J3", "J4", "J5", "J6")


def joint_summary(t: Array, q: Array, model: Any = None) -> dict[str, dict[str, float]]:
    """Per joint: the range used (deg, FANUC convention), the limits, the smallest margin to a
    limit (deg) and the peak speed (deg/s) with its utilisation of the speed limit; ``t`` (N,)
    s, ``q`` (N, 6) URDF rad. Speeds by central differences on the run's own clock."""
    from humrep_lab.robot.conventions import urdf_to_fanuc
    from humrep_lab.robot.limits import position_margin, velocity_utilisation
    from humrep_lab.robot.model import m20ia

    model = model or m20ia()
    lim = model.limits
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    qf = urdf_to_fanuc(q)
    qd = np.gradient(q, t, axis=0) if len(t) > 1 else np.zeros_like(q)
    util = velocity_utilisation(qd, lim)
    speed = np.abs(urdf_to_fanuc(qd))
    margin = position_margin(q, lim)
    out = {}
    for j, name in enumerate(JOINT_NAMES):
        out[name] = {
            "min_deg": round(float(np.degrees(qf[:, j].min())), 4),
            "max_deg": round(float(np.degrees(qf[:, j].max())), 4),
            "lower_deg": round(float(np.degrees(lim.lower[j])), 4),
            "upper_deg": round(float(np.degrees(lim.upper[j])), 4),
            "min_margin_deg": round(float(np.degrees(margin[:, j].min())), 4),
            "peak_speed_deg_s": round(float(np.degrees(speed[:, j].max())), 3),
            "speed_limit_deg_s": round(float(np.degrees(lim.velocity[j])), 3),
            "peak_speed_utilisation": round(float(util[:, j].max()), 4),
        }
    return out


def load_json_object(path: Path | None) -> dict | None:
    """The JSON object in ``path``, or None when absent, unreadable or not an object."""
    if path is None or not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def mapping_summary(path: Path | None) -> dict | None:
    """The figures of a ``<name>.mapping.json`` the report shows (None without one)."""
    doc = load_json_object(path)
    if doc is None:
        return None
    label = doc.get("toolframe_label")
    return {"file": str(path), "toolframe": None if label is None
            else f"{doc.get('toolframe_index')}: {label}",
            "max_vel_utilisation": doc.get("max_vel_utilisation"),
            "position_margin_deg": doc.get("position_margin_deg"),
            "max_pos_err_mm": doc.get("max_pos_err_mm"),
            "placement": {k: v for k, v in (doc.get("placement") or {}).items()
                          if k != "T_R_MC"}}


def program_summary(path: Path | None) -> dict | None:
    """The figures of a ``NAME.program.json`` the report shows (None without one)."""
    doc = load_json_object(path)
    if doc is None:
        return None
    choice = doc.get("waypoint_choice")
    return {"file": str(path), "name": doc.get("name"), "points_kept": doc.get("points_kept"),
            "frames": doc.get("frames"), "segment_ms": doc.get("segment_ms"),
            "programmed_duration_s": doc.get("programmed_duration_s"),
            "waypoints": (choice or {}).get("reason") if isinstance(choice, dict)
            else doc.get("method"),
            "itp_timing_error_ms": doc.get("itp_timing_error_ms"), "valid": doc.get("valid")}


def find_program_json(achieved: Path) -> Path | None:
    """The single ``*.program.json`` beside an achieved run (a ``humrep simulate`` output in a
    program folder), else None."""
    found = sorted(achieved.parent.glob("*.program.json"))
    return found[0] if len(found) == 1 else None


def write_context(out_dir: str | Path, *, joints: tuple[Array, Array] | None = None,
                  mapping: Path | None = None, program: Path | None = None) -> dict:
    """Write ``context.json`` (and ``joints.parquet`` with ``joints`` = (t, q)) into
    ``out_dir``; returns the document."""
    import pandas as pd

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"joints": None if joints is None else joint_summary(*joints),
           "mapping": mapping_summary(mapping), "program": program_summary(program),
           "humrep_lab_version": __version__}
    if joints is not None:
        t, q = joints
        cols = {"t": np.asarray(t, dtype=float)}
        cols.update({f"q{j + 1}": np.asarray(q, dtype=float)[:, j] for j in range(6)})
        with atomic_path(out / JOINTS_FILE) as tmp:
            pd.DataFrame(cols).to_parquet(tmp, index=False)
    write_json(out / CONTEXT_FILE, doc)
    return doc


__all__ = ["CONTEXT_FILE", "JOINTS_FILE", "find_program_json", "joint_summary",
           "load_json_object",
           "mapping_summary", "program_summary", "write_context"]
