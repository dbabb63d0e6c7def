"""``humrep program refine``: iterations of program → run → metrics → program, kept in a folder.

OUT/iter_00 … iter_NN each hold ``NAME.LS`` + ``NAME_INIT.LS`` (the program of that iteration),
``run.parquet`` (what was executed: ``t, q1..q6``), ``metrics.json``; ``OUT/refine.json`` holds
every iteration's metrics, the best iteration, the settings and ``capability``: the joint
acceleration capability the runs showed, and when the desired exceeds it the slow-down that
would fit (``program/capability.py``; printed, never applied). With ``--achieved`` the given
run is iteration 0's and the refined program is written as iteration 1 (not yet run). One JSON
line on stdout with ``--json``. Exit 0 when the goals are met, 1 when not (files written).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from humrep_lab.errors import InputFormatError


def _require(args: argparse.Namespace, *names: str) -> None:
    for n in names:
        if getattr(args, n) is None:
            raise InputFormatError("missing", field=f"--{n}",
                                   expected="humrep program refine --desired TRIAL --mapping "
                                            "M.json --program FILE.LS (--achieved RUN | --plant "
                                            "P) --out DIR")


def load_inputs(desired_path: Path, mapping_path: Path, program_path: Path):
    """(trial, T_R_MC, Desired, MotionProgram) from the command's files."""
    import numpy as np

    from humrep_lab.motion.activities import Activity, activity_of, parse_activity
    from humrep_lab.motion.formats.seed import read_joint_table
    from humrep_lab.motion.io import read_trajectory
    from humrep_lab.program.motion_program import ProgramSettings
    from humrep_lab.program.refine import Desired, program_from_tp
    from humrep_lab.verify.cli import _read_mapping
    from instruments.fanuc.ls import load_ls

    trial = read_trajectory(desired_path)
    if activity_of(trial) is Activity.GENERIC:
        named = parse_activity(desired_path.name, strict=False)
        if named is not Activity.GENERIC:
            trial = trial.replace(activity=named.value)
    T_R_MC, T_EE_H = _read_mapping(mapping_path)
    report = json.loads(mapping_path.read_text())
    stem = mapping_path.name[: -len(".mapping.json")] if mapping_path.name.endswith(
        ".mapping.json") else mapping_path.stem
    joints = mapping_path.with_name(f"{stem}.joints.parquet")
    t, q = read_joint_table(joints)
    length = float(report.get("humerus_length_m") or trial.humerus_length_or_default)
    desired = Desired(times=t, q=q, T_EE_H=T_EE_H, humerus_length=length)
    tp = load_ls(program_path)
    meta_path = program_path.with_name(f"{tp.name}.program.json")
    indices, settings = None, None
    if meta_path.exists():
        meta = json.loads(meta_path.read_text())
        indices = np.asarray(meta.get("indices"), dtype=np.intp) if meta.get("indices") \
            else None
        known = set(ProgramSettings.__dataclass_fields__)
        settings = ProgramSettings(**{k: v for k, v in meta.get("settings", {}).items()
                                      if k in known})
    mp = program_from_tp(tp, desired, indices=indices, settings=settings)
    return trial, T_R_MC, desired, mp


def _write_iteration(out: Path, k: int, mp, run_t=None, run_q=None, metrics=None) -> Path:
    from humrep_lab.fileio import write_json
    from humrep_lab.motion.formats.seed import write_joint_table
    from humrep_lab.program.motion_program import to_tp
    from instruments.fanuc.ls import save_ls

    d = out / f"iter_{k:02d}"
    d.mkdir(parents=True, exist_ok=True)
    main, init = to_tp(mp)
    save_ls(init, d)
    save_ls(main, d, init=init)
    write_json(d / f"{mp.name}.program.json", {
        "name": mp.name, "indices": mp.indices.tolist(),
        "durations_s": [round(float(x), 6) for x in mp.durations_s],
        "settings": {k2: getattr(mp.settings, k2) for k2 in mp.settings.__dataclass_fields__}})
    if run_t is not None:
        write_joint_table(d / "run.parquet", run_t, run_q)
    if metrics is not None:
        write_json(d / "metrics.json", metrics)
    return d


def run_refine(args: argparse.Namespace) -> int:
    """Handler of ``humrep program refine``."""
    from humrep_lab import __version__
    from humrep_lab.fileio import write_json
    from humrep_lab.motion.formats.seed import read_joint_table
    from humrep_lab.program.motion_program import to_tp
    from humrep_lab.program.refine import (
        Iteration,
        RefineSettings,
        RefineState,
        assess_run,
        best_iteration,
        goals_met,
        next_program,
        refine,
    )
    from humrep_lab.robot.model import m20ia

    _require(args, "desired", "mapping", "program")
    if (args.achieved is None) == (args.plant is None):
        raise InputFormatError("give exactly one of --achieved RUN.parquet or --plant "
                               "plant.toml", field="--achieved/--plant")
    if args.iterations < 0:
        raise InputFormatError(f"{args.iterations}", field="--iterations", expected=">= 0")
    if args.virtual_iterations < 0:
        raise InputFormatError(f"{args.virtual_iterations}", field="--virtual-iterations",
                               expected=">= 0")
    if not args.virtual_load_weight >= 0:
        raise InputFormatError(f"{args.virtual_load_weight}", field="--virtual-load-weight",
                               expected=">= 0")
    out = Path(args.out)
    trial, T_R_MC, desired, mp = load_inputs(Path(args.desired), Path(args.mapping),
                                             Path(args.program))
    settings = RefineSettings(iterations=args.iterations,
                              virtual_iterations=args.virtual_iterations,
                              virtual_load_weight=args.virtual_load_weight)
    from humrep_lab.verify.verification import settings_for_trial

    vsettings = settings_for_trial(Path(args.desired), trial)   # the trial's own trim
    rows: list[dict] = []
    if args.plant:
        from instruments.fanuc.controller_model import simulate
        from instruments.fanuc.plant import load_plant

        plant = load_plant(args.plant).controller_settings()

        def execute(p):
            run = simulate(to_tp(p)[0], settings=plant)
            return run.times, run.q

        def keep(it):
            _write_iteration(out, it.index, it.program, it.run_t, it.run_q, it.metrics)
            rows.append({"iteration": it.index, **it.metrics})

        its = refine(trial, T_R_MC, desired, mp, execute, settings, on_iteration=keep,
                     verify_settings=vsettings)
        best = best_iteration(its)
        best_index, ok = best.index, goals_met(best.metrics)
        executed_on = f"plant {args.plant} (simulated controller)"
        next_doc = None
    else:
        model = m20ia()
        run_t, run_q = read_joint_table(Path(args.achieved))
        state = RefineState(mp.settings.min_segment)
        metrics, m = assess_run(trial, T_R_MC, desired, mp, run_t, run_q, state, settings,
                                model, vsettings)
        _write_iteration(out, 0, mp, run_t, run_q, metrics)
        rows.append({"iteration": 0, **metrics})
        # the next program as refine() makes it: on the identified model first, if asked
        nxt, virtual, _ = next_program(trial, T_R_MC, desired,
                                       [Iteration(0, mp, run_t, run_q, metrics)], mp, m, state,
                                       settings, model, vsettings)
        _write_iteration(out, 1, nxt)
        next_doc = {"path_update": state.history[-1]["path_update"], "virtual": virtual}
        best_index, ok = 0, goals_met(metrics)
        executed_on = f"run {args.achieved}"
    capability = rows[-1]["capability"]      # over every run (program/capability.py)
    doc = {"program": str(args.program), "desired": str(args.desired),
           "mapping": str(args.mapping), "executed_on": executed_on,
           "iterations": rows, "best_iteration": best_index, "goals_met": ok,
           "capability": capability,
           "next_program": next_doc,
           "settings": {k: getattr(settings, k) for k in settings.__dataclass_fields__},
           "humrep_lab_version": __version__}
    write_json(out / "refine.json", doc)
    line = {"out": str(out), "executed_on": executed_on, "best_iteration": best_index,
            "goals_met": ok, "capability": capability,
            "iterations": [{k: r[k] for k in ("iteration", "points", "nmae_percent",
                                              "duration_error_percent", "tempo_error_percent",
                                              "loads", "score", "goal_score",
                                              "operator_filter_ms") if k in r}
                           for r in rows]}
    if args.json:
        print(json.dumps(line))
    else:
        for r in rows:
            nm = r["nmae_percent"]
            print(f"iteration {r['iteration']}: {r['points']} points, duration "
                  f"{r['duration_error_percent']:+.2f} %, nMAE % " + ", ".join(
                      f"{k} {v:.1f}" for k, v in nm.items()) + "; peak loads % " + ", ".join(
                      f"{k} {v['peak_error_percent']:+.1f}" for k, v in r["loads"].items()))
        if capability["recommendation"]:
            print(f"capability: {capability['recommendation']}")
        print(f"best iteration {best_index}; goals {'met' if ok else 'NOT met'}; wrote {out}")
    return 0 if ok else 1
