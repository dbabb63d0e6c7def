"""``humrep replay SESSION_DIR``: re-derive every step's results from the session's raw files
and report any difference from what was stored.

Raw files and what is re-derived from them:

* probe pivot: ``pivot_frames.parquet`` (the probe's poses) → its tip offset and residual;
* frame calibration: ``capture.parquet`` (joints + tracked hemisphere per station) → the
  identification (T_R_OT, T_EE_HS) with the settings recorded in ``frames.json``;
* humerus digitizing: ``points.csv`` (probe tips) → the GH centre and T_HS_H, T_EE_H;
* verification of every run and of the best refinement: its ``capture.mcap`` alone →
  synchronization, verification (nMAE of every variable) and kinetics.

A difference is reported when a re-derived number differs from the stored one by more than
``rtol`` relative (1e-9 by default: the computations are deterministic, so on one machine
they agree to the last bit; another CPU or BLAS may round differently in the last digits).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from humrep_lab.fileio import write_json
from humrep_lab.session.protocol import StepSpec
from humrep_lab.session.store import SessionStore

RTOL = 1e-9


@dataclass
class StepReplay:
    step: str
    kind: str
    status: str                      # same, different, skipped
    compared: dict[str, float] = field(default_factory=dict)   # quantity -> max relative diff
    note: str = ""


def _rel(a: Any, b: Any) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return float("inf")
    both_nan = np.isnan(a) & np.isnan(b)
    scale = np.maximum(np.abs(b), 1.0)
    d = np.where(both_nan, 0.0, np.abs(a - b) / scale)
    return float(np.nan_to_num(d, nan=np.inf).max(initial=0.0))


def _frames(path: Path) -> dict[str, float]:
    from humrep_lab.calibration.capture import read_capture
    from humrep_lab.calibration.frames import FrameSettings
    from humrep_lab.calibration.results import identify_capture

    stored = json.loads((path / "frames.json").read_text())
    s = dict(stored.get("settings", {}))
    s = {k: (tuple(v) if isinstance(v, list) else v) for k, v in s.items()}
    res, _ = identify_capture(read_capture(path / "capture.parquet"), FrameSettings(**s))
    return {"T_R_OT": _rel(res.T_R_OT, stored["T_R_OT"]),
            "T_EE_HS": _rel(res.T_EE_HS, stored["T_EE_HS"])}


def _pivot(path: Path) -> dict[str, float]:
    from humrep_lab.calibration.probe import rederive_pivot

    r, stored = rederive_pivot(path)
    return {"tip_probe_m": _rel(r.tip_probe_m, stored["tip_probe_m"]),
            "rms_mm": _rel(r.rms_m * 1e3, stored["rms_mm"])}


def _humerus(path: Path, frames_dir: Path | None) -> dict[str, float]:
    from humrep_lab.calibration.humerus import (
        HumerusSettings,
        calibrate_humerus,
        read_points,
    )

    stored = json.loads((path / "humerus.json").read_text())
    pts = read_points(path / "points.csv")
    X = None
    if frames_dir is not None:
        X = np.asarray(json.loads((frames_dir / "frames.json").read_text())["T_EE_HS"])
    s = {k: (tuple(v) if isinstance(v, list) else v)
         for k, v in stored.get("settings", {}).items()}
    res = calibrate_humerus(pts["head"], pts["medial"], pts["lateral"], T_EE_HS=X,
                            settings=HumerusSettings(**s))
    out = {"T_HS_H": _rel(res.T_HS_H, stored["T_HS_H"])}
    if res.T_EE_H is not None and stored.get("T_EE_H") is not None:
        out["T_EE_H"] = _rel(res.T_EE_H, stored["T_EE_H"])
    return out


def _verification(capture: Path, stored_dir: Path, out: Path) -> dict[str, float]:
    from humrep_lab.recording.reader import read_capture
    from humrep_lab.recording.replay import derive

    derive(read_capture(capture), out, name=capture.name, report=False)
    new = json.loads((out / "verification" / "verification.json").read_text())
    old = json.loads((stored_dir / "verification.json").read_text())
    diffs = {f"nmae.{var}": _rel(new["nmae_percent"][var]["magnitude_of_difference"],
                                 old["nmae_percent"][var]["magnitude_of_difference"])
             for var in old["nmae_percent"]}
    kin_new, kin_old = out / "verification" / "kinetics.json", stored_dir / "kinetics.json"
    if kin_new.exists() and kin_old.exists():
        kn, ko = json.loads(kin_new.read_text()), json.loads(kin_old.read_text())
        for name in ko.get("peaks", {}):
            diffs[f"peak.{name}"] = _rel(kn["peaks"][name]["desired"],
                                         ko["peaks"][name]["desired"])
    return diffs


def replay_session(root: str | Path, out: str | Path, *, rtol: float = RTOL) -> dict[str, Any]:
    """Re-derive the session's step results into ``out``; returns (and writes) the comparison
    (``replay.json``): per step the quantities compared and their largest relative difference."""
    from humrep_lab.session.protocol import load_protocol

    store = SessionStore.open(root)
    steps = load_protocol(store.protocol_path()).steps()
    out = Path(out)
    done: dict[str, Path] = {}
    rows: list[StepReplay] = []

    def prior(kind: str, spec: StepSpec) -> Path | None:
        for s in reversed(steps[: spec.index - 1]):
            if s.kind == kind and (s.trial is None or (s.trial == spec.trial
                                                       and s.repetition == spec.repetition)):
                return done.get(s.name)
        return None

    for spec in steps:
        found = store.completed(spec)
        if found is None:
            rows.append(StepReplay(spec.name, spec.kind, "skipped", note="not completed"))
            continue
        path, rec = found
        done[spec.name] = path
        compared: dict[str, float] | None = None
        if spec.kind == "calibrate_frames":
            compared = _frames(path)
        elif spec.kind == "pivot_probe":
            compared = _pivot(path)
        elif spec.kind == "digitize_humerus":
            compared = _humerus(path, next((done[s.name] for s in steps
                                            if s.kind == "calibrate_frames"
                                            and s.name in done), None))
        elif spec.kind == "verify" and prior("run", spec) is not None:
            compared = _verification(prior("run", spec) / "capture.mcap",
                                     path / "verification", out / spec.name)
        elif spec.kind == "refine" and "capture" in rec.outputs:
            compared = _verification(path / rec.outputs["capture"],
                                     path / rec.outputs["verification"], out / spec.name)
        if compared is None:
            rows.append(StepReplay(spec.name, spec.kind, "skipped",
                                   note="no raw data to re-derive from"))
            continue
        worst = max(compared.values(), default=0.0)
        rows.append(StepReplay(spec.name, spec.kind, "same" if worst <= rtol else "different",
                               compared))
    doc = {"session": str(store.root), "rtol": rtol,
           "steps": [r.__dict__ for r in rows],
           "different": [r.step for r in rows if r.status == "different"],
           "rederived": [r.step for r in rows if r.status != "skipped"]}
    write_json(out / "replay.json", doc)
    return doc
