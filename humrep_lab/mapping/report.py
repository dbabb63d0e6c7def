"""Mapping outputs: ``<name>.joints.txt`` (reference format), ``<name>.joints.parquet``
(times + joints) and ``<name>.mapping.json`` (the report users read), all written atomically."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from humrep_lab import __version__
from humrep_lab.cell.specimen import Specimen
from humrep_lab.fileio import atomic_write
from humrep_lab.manifest import invalidate, write_manifest
from humrep_lab.mapping.optimize import JOINTS, MappingResult, settings_dict
from humrep_lab.mapping.sweep import SweepResult
from humrep_lab.motion.formats.seed import write_joint_table, write_joints
from humrep_lab.motion.settings import DEFAULT_HUMERUS_LENGTH_M
from humrep_lab.robot.conventions import to_xyzwpr

SUFFIXES = (".smoothFrames.txt", "._V3D.c3d.txt", ".txt", ".csv", ".parquet", ".amc", ".c3d")


def trial_name(path: str | Path) -> str:
    """File name without the motion-format suffix: ``a/b/UEK_015_JJ_01.smoothFrames.txt`` →
    ``UEK_015_JJ_01``."""
    name = Path(path).name
    for suffix in SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)]
    return Path(name).stem


def finite(value: float, digits: int = 6) -> float | None:
    """A JSON-safe number: rounded, or None for NaN/inf."""
    return round(float(value), digits) if np.isfinite(value) else None


def _per_joint(values: np.ndarray, digits: int = 6) -> dict[str, float | None]:
    return {j: finite(v, digits) for j, v in zip(JOINTS, values, strict=True)}


def result_summary(r: MappingResult) -> dict:
    """The figures of one mapping as JSON-able data (units in the key names)."""
    times = r.times
    peak_t = [float(times[k]) if k >= 0 else None for k in r.peak_frame]
    branch = {"index": r.branch, "wrist": r.branch >> 2, "shoulder": (r.branch >> 1) & 1,
              "elbow": r.branch & 1}
    return {
        "feasible": r.feasible,
        "reasons": list(r.reasons),
        "cost": finite(r.cost),
        "max_vel_utilisation": finite(r.max_utilisation),
        "peak_vel_utilisation": _per_joint(r.peak_utilisation),
        "peak_time_s": dict(zip(JOINTS, peak_t, strict=True)),
        "position_margin_deg": _per_joint(np.degrees(r.position_margin), 3),
        "reach_margin_m": finite(r.reach_margin_m),
        "singular_frames": r.singular_frames,
        "min_slowdown": finite(r.min_slowdown, 4),
        "max_pos_err_mm": finite(r.max_pos_err_mm, 12),
        "max_rot_err_deg": finite(r.max_rot_err_deg, 12),
        "placement": {"yaw_deg": round(float(np.degrees(r.x[0])), 6),
                      "centroid_in_base_m": [round(float(v), 6) for v in r.x[1:]],
                      "T_R_MC": r.T_R_MC.tolist()},
        "branch": branch,
        "T_EE_H": r.T_EE_H.tolist(),
        "T_EE_H_xyzwpr_mm_deg": [round(float(v), 6) for v in to_xyzwpr(r.T_EE_H)],
        "evaluations": r.evaluations,
        "solve_seconds": round(r.seconds, 4),
        "clearance": clearance_summary(r),
        "visibility": visibility_summary(r),
        "tolerance": None if r.tolerance_mm_deg is None else {
            "pos_mm": r.tolerance_mm_deg[0], "rot_deg": r.tolerance_mm_deg[1],
            "exact_peak_vel_utilisation": _per_joint(r.exact_peak_utilisation)},
    }


def clearance_summary(r: MappingResult) -> dict | None:
    """Minimum clearance of a mapping (m), the pair of shapes, the frame and time, the depth
    when they overlap, the margin, and whether it clears; None when not checked."""
    if r.scene is None:
        return None
    k = r.clearance_frame
    return {"min_m": finite(r.min_clearance_m), "margin_m": r.scene.margin,
            "pair": r.clearance_pair, "frame": k if k >= 0 else None,
            "time_s": float(r.times[k]) if k >= 0 else None,
            "depth_m": (finite(max(0.0, -r.min_clearance_m))
                        if np.isfinite(r.min_clearance_m) else None),
            "clear": bool(np.isfinite(r.min_clearance_m)
                          and r.min_clearance_m >= r.scene.margin)}


def visibility_summary(r: MappingResult) -> dict | None:
    """The hemisphere's worst frame for the tracker: visible markers there, the margin (deg,
    cone minus the angle of the ``min_visible``-th best facing marker) against the required
    one, the smallest visible count over all frames; None when not checked."""
    v = r.visibility
    if v is None:
        return None
    k = v.frame
    req = v.required
    counts = v.visible_per_frame[np.isfinite(v.margin_per_frame)]
    return {"frame": k if k >= 0 else None, "time_s": float(r.times[k]) if k >= 0 else None,
            "visible_markers": v.n_visible if k >= 0 else None, "markers": req.n_markers,
            "min_visible": req.min_visible,
            "fewest_visible_markers": int(counts.min()) if len(counts) else None,
            "min_margin_deg": finite(np.degrees(v.min_margin), 4),
            "worst_angle_deg": finite(v.worst_angle_deg, 4), "cone_deg": req.cone_deg,
            "margin_deg": req.margin_deg, "visible": v.visible}


REPORT_EXPECTED = "a <name>.mapping.json written by humrep map"


def find_report(folder: str | Path) -> Path:
    """The one ``<name>.mapping.json`` in ``folder`` (temporaries of interrupted writes are not
    reports)."""
    from humrep_lab.errors import InputFormatError
    from humrep_lab.fileio import is_temporary

    found = sorted(p for p in Path(folder).glob("*.mapping.json") if not is_temporary(p))
    if len(found) != 1:
        raise InputFormatError(f"{len(found)} mapping reports in the folder", path=folder,
                               expected="exactly one <name>.mapping.json")
    return found[0]


def read_report(path: str | Path) -> dict:
    """A ``<name>.mapping.json`` (or the one in a folder), checked for what later stages use:
    ``T_EE_H`` and ``placement.T_R_MC`` finite 4x4 poses, ``humerus_length_m`` null or in
    (0, 1) m, ``feasible`` a boolean. One :class:`InputFormatError` naming the file otherwise."""
    from humrep_lab.errors import InputFormatError
    from humrep_lab.fileio import read_json_object

    path = find_report(path) if Path(path).is_dir() else Path(path)
    report = read_json_object(path, REPORT_EXPECTED)
    try:
        T = np.array(report["T_EE_H"], dtype=float)
        T_R_MC = np.array(report["placement"]["T_R_MC"], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputFormatError(f"not a mapping report: missing or malformed field "
                               f"({exc.__class__.__name__}: {exc})",
                               path=path, field="T_EE_H/placement.T_R_MC",
                               expected="4x4 lists of numbers") from None
    for field, M in (("T_EE_H", T), ("placement.T_R_MC", T_R_MC)):
        if M.shape != (4, 4) or not np.isfinite(M).all():
            raise InputFormatError(f"shape {M.shape}" + (", not all finite"
                                                         if M.shape == (4, 4) else ""),
                                   path=path, field=field, expected="a finite 4x4 pose")
    length = report.get("humerus_length_m")
    if length is not None and not (isinstance(length, int | float) and 0 < length < 1.0):
        raise InputFormatError(f"{length!r}", path=path, field="humerus_length_m",
                               expected="null or a length in metres in (0, 1)")
    if not isinstance(report.get("feasible", False), bool):
        raise InputFormatError(f"{report['feasible']!r}", path=path, field="feasible",
                               expected="true or false")
    return report


def read_warm_start(path: str | Path) -> tuple[np.ndarray, int]:
    """Placement ``x`` and branch of a previous ``<name>.mapping.json`` (for ``--warm-start``)."""
    from humrep_lab.errors import InputFormatError
    from humrep_lab.fileio import read_json_object

    data = read_json_object(path, REPORT_EXPECTED)
    try:
        pl = data["placement"]
        x = np.r_[np.radians(float(pl["yaw_deg"])), [float(v) for v in pl["centroid_in_base_m"]]]
        branch = int(data["branch"]["index"])
    except (ValueError, KeyError, TypeError) as exc:
        raise InputFormatError(f"not a mapping report ({exc.__class__.__name__}: {exc})",
                               path=path, expected="a <name>.mapping.json written by humrep map"
                               ) from None
    if x.shape != (4,) or not np.isfinite(x).all() or not 0 <= branch < 8:
        raise InputFormatError("placement or branch out of range", path=path,
                               field="placement/branch")
    return x, branch


def write_outputs(sweep: SweepResult, trial_path: str | Path, out_dir: str | Path,
                  *, humerus_length: float | None = None,
                  write_joints_when_infeasible: bool = False, specimen: Specimen | None = None,
                  name: str | None = None, extra: dict | None = None) -> dict:
    """Write the chosen mapping's files into ``out_dir`` as one unit; return the report.

    The unit it replaces is invalidated first (manifest, then its files: an infeasible result
    leaves no earlier joints behind); the manifest (``<name>.manifest.json``) is written last.

    ``humerus_length`` (m, from the trial) is recorded for the later stages (the distal point
    used by the subsampling)."""
    out = Path(out_dir)
    name = name or trial_name(trial_path)
    r = sweep.chosen
    report = {
        "file": str(trial_path),
        "frames": len(r.times),
        "duration_s": float(r.times[-1] - r.times[0]),
        "toolframe_index": sweep.best,
        "toolframe_label": sweep.labels[sweep.best],
        "humerus_length_m": humerus_length,
        # the trial had none: later stages (virtual tool frames, distal point) assume this
        "humerus_length_assumed_m": None if humerus_length else DEFAULT_HUMERUS_LENGTH_M,
        **result_summary(r),
        "sweep": [{"toolframe_index": k, "label": lab, "feasible": x.feasible,
                   "cost": finite(x.cost, 4),
                   "max_vel_utilisation": finite(x.max_utilisation, 4),
                   "min_slowdown": finite(x.min_slowdown, 4),
                   "min_clearance_m": finite(x.min_clearance_m, 4),
                   "min_visibility_margin_deg": (None if x.visibility is None else
                                                 finite(np.degrees(x.visibility.min_margin), 4)),
                   "reasons": list(x.reasons)}
                  for k, (lab, x) in enumerate(zip(sweep.labels, sweep.results, strict=True))],
        "feasible_toolframes": [k for k, x in enumerate(sweep.results) if x.feasible],
        "cell": r.settings.cell.as_dict(),
        "specimen": None if specimen is None else specimen.as_dict(),
        **(extra or {}),
        "settings": settings_dict(r.settings),
        "joints_convention": "URDF, rad (FANUC J3 = q3 - q2)",
        "humrep_lab_version": __version__,
    }
    invalidate(out, name, unit_files(name))       # nothing of an earlier run survives
    wrote = []
    if r.feasible or write_joints_when_infeasible:
        write_joints(out / f"{name}.joints.txt", r.q)
        write_joint_table(out / f"{name}.joints.parquet", r.times, r.q)
        wrote = [f"{name}.joints.txt", f"{name}.joints.parquet"]
    report["outputs"] = [*wrote, f"{name}.mapping.json", f"{name}.manifest.json"]
    with atomic_write(out / f"{name}.mapping.json") as f:
        json.dump(report, f, indent=2, allow_nan=False)
    write_manifest(out, name, "map", [*wrote, f"{name}.mapping.json"],
                   feasible=bool(r.feasible), settings=report["settings"])
    return report


def unit_files(name: str) -> tuple[str, ...]:
    """The files one ``map`` run writes for trial ``name`` (besides its manifest)."""
    return (f"{name}.joints.txt", f"{name}.joints.parquet", f"{name}.mapping.json")
