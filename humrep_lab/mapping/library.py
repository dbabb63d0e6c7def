"""Library mode: map every trial of a folder against every tool frame, on all cores.

Writes per trial the usual mapping outputs, plus ``feasibility.csv`` (trials × tool frames:
peak velocity utilisation, empty where the mapping failed), ``library.json`` (the matrix, the
recommended tool-frame set, settings, version). The recommendation is the smallest set of
tool frames that covers the most trials (exact search over small sets, greedy beyond).
"""

from __future__ import annotations

import itertools
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from humrep_lab import __version__
from humrep_lab.errors import HumrepError, InputFormatError
from humrep_lab.fileio import atomic_path, atomic_write, is_temporary
from humrep_lab.mapping.optimize import MappingSettings, settings_dict
from humrep_lab.mapping.report import SUFFIXES, finite, trial_name

TRIAL_SUFFIXES = tuple(s for s in SUFFIXES if s not in (".txt",))


def find_trials(folder: Path) -> list[Path]:
    """Trial files below ``folder`` (recursively), sorted; outputs of ours and temporaries of
    interrupted writes are skipped."""
    if not folder.is_dir():
        raise InputFormatError("not a folder", path=folder, expected="a folder of trials")
    out = []
    for p in sorted(folder.rglob("*")):
        name = p.name
        if (not p.is_file() or is_temporary(p) or ".joints." in name
                or name.endswith((".mapping.json", ".manifest.json"))
                or name == "feasibility.csv"):
            continue
        if name.endswith(TRIAL_SUFFIXES) or name.endswith("._V3D.c3d.txt"):
            out.append(p)
    return out


@dataclass(frozen=True)
class Preparation:
    """What is done to each trial before mapping (the ``motion convert`` steps): the activity
    window (``window``) or an explicit ``start_s``/``end_s``, glitch repair, progression
    removal, resampling, and ``to_right``: left arms mirrored into the right-arm convention
    (``motion convert --to-right``) so that axial rotation and torsion mean the same in every
    trial of the library. Nothing by default."""

    window: bool = False
    start_s: float | None = None
    end_s: float | None = None
    despike: bool = False
    remove_progression: bool = False
    rate_hz: float | None = None
    to_right: bool = False

    @property
    def active(self) -> bool:
        """Whether ``prepare`` has anything to do (mirroring is done before it)."""
        return replace(self, to_right=False) != Preparation()


def unique_names(paths: list[Path], root: Path) -> dict[Path, str]:
    """Output names per trial: the trial name, with the format (``14_14_amc``) when two
    trials share it, and the sub-folders below ``root`` too if that is not enough."""
    base = {p: trial_name(p) for p in paths}
    count: dict[str, int] = {}
    for n in base.values():
        count[n] = count.get(n, 0) + 1
    names = {p: (n if count[n] == 1 else f"{n}_{p.name[len(n):].lstrip('.').replace('.', '_')}")
             for p, n in base.items()}
    seen: dict[str, int] = {}
    for n in names.values():
        seen[n] = seen.get(n, 0) + 1
    for p, n in names.items():
        if seen[n] > 1:
            rel = p.parent.relative_to(root).parts if p.is_relative_to(root) else p.parent.parts
            names[p] = "_".join((*rel, n)) if rel else n
    return names


def _map_one(path: str, out_dir: str, n_toolframes: int, side: str | None,
             name: str | None = None, prep: Preparation | None = None,
             cell_path: str | None = None) -> dict:
    """Worker: map one trial against the tool frames; never raises for bad input."""
    from humrep_lab.cell.cell import load_cell
    from humrep_lab.cell.specimen import specimen_for_trajectory
    from humrep_lab.mapping.report import write_outputs
    from humrep_lab.mapping.sweep import check_trial, map_toolframes
    from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes
    from humrep_lab.motion.io import read_trajectory

    p = Path(path)
    prep = prep or Preparation()
    try:
        traj = read_trajectory(p, side=side)  # type: ignore[arg-type]
        arm = traj.side
        mirrored = prep.to_right and arm == "left"
        if mirrored:
            from humrep_lab.motion.mirror import MIRROR_OPERATION, mirror_to_right

            traj = mirror_to_right(traj)
        provenance = None
        if prep.active:
            from humrep_lab.motion.prepare import ConvertSettings, prepare

            start = prep.start_s
            if start is None and prep.end_s is None and not prep.window:
                start = float(traj.times[0])          # no window: the whole trial
            traj, provenance = prepare(traj, ConvertSettings(
                start_s=start, end_s=prep.end_s, rate_hz=prep.rate_hz, despike=prep.despike,
                remove_progression=prep.remove_progression))
        if mirrored:
            provenance = provenance or {"operations": []}
            provenance["operations"].insert(0, dict(MIRROR_OPERATION))
        check_trial(traj, p)
        vt = virtual_toolframes(Fixture(humerus_length=traj.humerus_length_or_default,
                                        n_rotations=n_toolframes // 3))
        settings = MappingSettings(cell=load_cell(cell_path)) if cell_path else None
        specimen = specimen_for_trajectory(traj)
        sweep = map_toolframes(traj.times, traj.T_lab_humerus, vt.T_EE_H, vt.labels,
                               settings=settings, specimen=specimen)
        report = write_outputs(sweep, p, out_dir, humerus_length=traj.humerus_length,
                               specimen=specimen, name=name,
                               extra={"preparation": provenance})
    except HumrepError as exc:
        return {"file": path, "error": str(exc)}
    return {"file": path, "name": name or trial_name(p), "side": arm, "mirrored": mirrored,
            "labels": list(vt.labels),
            "utilisation": [x.max_utilisation if x.feasible else None for x in sweep.results],
            "feasible": [bool(x.feasible) for x in sweep.results],
            "best": report["toolframe_index"], "best_utilisation": report["max_vel_utilisation"],
            "min_slowdown": report["min_slowdown"], "reasons": report["reasons"],
            "seconds": sum(x.seconds for x in sweep.results)}


def arm_sides(rows: list[dict]) -> dict[str, int]:
    """How many mapped trials are of each arm, as mapped: ``right`` (right arms and mirrored
    left arms), ``left_unmirrored``, and ``mirrored`` (of the right ones). Trials of unknown
    side count as right (the readers' default)."""
    mirrored = sum(bool(r.get("mirrored")) for r in rows)
    left = sum(r.get("side") == "left" and not r.get("mirrored") for r in rows)
    return {"right": len(rows) - left, "left_unmirrored": left, "mirrored": mirrored}


def recommend(feasible: np.ndarray, exact_up_to: int = 3) -> tuple[list[int], int]:
    """Smallest set of tool frames (columns) covering the most trials (rows).

    Exact for sets of up to ``exact_up_to`` tool frames; greedy after that.
    """
    n_trials, n_tf = feasible.shape
    coverable = int(feasible.any(axis=1).sum())
    if coverable == 0:
        return [], 0
    for size in range(1, min(exact_up_to, n_tf) + 1):
        best, best_cov = None, -1
        for combo in itertools.combinations(range(n_tf), size):
            cov = int(feasible[:, combo].any(axis=1).sum())
            if cov > best_cov:
                best, best_cov = list(combo), cov
        if best_cov == coverable:
            return best, best_cov  # type: ignore[return-value]
    chosen: list[int] = []
    covered = np.zeros(n_trials, dtype=bool)
    while covered.sum() < coverable:
        gains = (feasible & ~covered[:, None]).sum(axis=0)
        k = int(np.argmax(gains))
        chosen.append(k)
        covered |= feasible[:, k]
    return chosen, int(covered.sum())


def _eta(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    return f"{m}:{s:02d}"


def map_library(trials_dir: Path, out_dir: Path, *, n_toolframes: int = 36, jobs: int = 0,
                side: str | None = None, prep: Preparation | None = None,
                cell_path: str | None = None) -> dict:
    """Map every trial in ``trials_dir``; write per-trial outputs and the library report.

    Output names are unique (:func:`unique_names`); ``prep`` prepares every trial as
    ``motion convert`` would; ``cell_path`` is a cell TOML (default cell without)."""
    if n_toolframes <= 0 or n_toolframes % 3:
        raise InputFormatError(f"{n_toolframes}", field="--toolframes",
                               expected="a positive multiple of 3")
    trials = find_trials(trials_dir)
    if not trials:
        raise InputFormatError("no trial files found", path=trials_dir,
                               expected=f"files ending in {', '.join(TRIAL_SUFFIXES)}")
    jobs = jobs or os.cpu_count() or 1
    from humrep_lab.cell.cell import load_cell

    settings = MappingSettings(cell=load_cell(cell_path)) if cell_path else MappingSettings()
    names = unique_names(trials, trials_dir)
    t0 = time.perf_counter()
    rows: list[dict] = []
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(_map_one, str(p), str(out_dir), n_toolframes, side, names[p],
                               prep, cell_path) for p in trials]
        for k, fut in enumerate(as_completed(futures), start=1):
            row = fut.result()
            rows.append(row)
            what = (f"error: {row['error']}" if "error" in row else
                    f"{sum(row['feasible'])}/{len(row['feasible'])} tool frames feasible")
            elapsed = time.perf_counter() - t0
            eta = elapsed / k * (len(trials) - k)
            print(f"[{k}/{len(trials)} {100 * k / len(trials):3.0f}%, {_eta(elapsed)} elapsed, "
                  f"ETA {_eta(eta)}] {Path(row['file']).name}: {what}", file=sys.stderr,
                  flush=True)
    wall = time.perf_counter() - t0
    rows.sort(key=lambda r: r["file"])
    ok = [r for r in rows if "error" not in r]
    labels = ok[0]["labels"] if ok else []
    feas = np.array([r["feasible"] for r in ok], dtype=bool).reshape(len(ok), len(labels))
    chosen, covered = recommend(feas) if ok else ([], 0)
    matrix = pd.DataFrame([[finite(u, 4) if u is not None else None for u in r["utilisation"]]
                           for r in ok], index=[r["name"] for r in ok],
                          columns=[f"tf{k}" for k in range(len(labels))])
    with atomic_path(out_dir / "feasibility.csv") as tmp:
        matrix.to_csv(tmp, index_label="trial")
    sides = arm_sides(ok)
    if sides["left_unmirrored"] and sides["right"]:
        print(f"warning: {sides['left_unmirrored']} left-arm and {sides['right']} right-arm "
              "trials pooled: axial rotation and torsion have opposite signs between them "
              "(--to-right mirrors the left arms)", file=sys.stderr, flush=True)
    summary = {"trials": len(trials), "mapped": len(ok), "errors": len(rows) - len(ok),
               "toolframes": len(labels), "jobs": jobs, "seconds": round(wall, 3),
               "feasible_trials": int(feas.any(axis=1).sum()) if ok else 0,
               "recommended_toolframes": chosen, "covered_trials": covered}
    report = {
        "summary": summary,
        "toolframe_labels": labels,
        "recommended": [{"toolframe_index": k, "label": labels[k],
                         "trials": [r["name"] for r, f in zip(ok, feas[:, k], strict=True) if f]}
                        for k in chosen],
        "sides": sides,
        "trials": [{key: r.get(key) for key in ("file", "name", "side", "mirrored", "best",
                                                "best_utilisation",
                                                "min_slowdown", "reasons", "error")}
                   | ({"feasible_toolframes": [k for k, f in enumerate(r["feasible"]) if f]}
                      if "feasible" in r else {})
                   for r in rows],
        "settings": settings_dict(settings),
        "preparation": asdict(prep or Preparation()),
        "output_names": {str(p): names[p] for p in trials},
        "humrep_lab_version": __version__,
    }
    with atomic_write(out_dir / "library.json") as f:
        json.dump(report, f, indent=2, allow_nan=False)
    return report
