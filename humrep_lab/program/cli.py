"""``humrep program`` (build), ``humrep program check`` (validate) and ``humrep simulate``."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from humrep_lab import __version__
from humrep_lab.cliargs import number
from humrep_lab.errors import InputFormatError
from humrep_lab.motion.settings import DEFAULT_HUMERUS_LENGTH_M
from humrep_lab.program.refine_defaults import VIRTUAL_ITERATIONS, VIRTUAL_LOAD_WEIGHT

_fraction = number(float, minimum=0, inclusive=False, maximum=1, what="a fraction in (0, 1]")
_cnt = number(int, minimum=0, maximum=100, what="a CNT value 0..100")
_positive = number(float, minimum=0, inclusive=False, what="a number > 0")
_nonneg = number(float, minimum=0, what="a number >= 0")
_index = number(int, minimum=0, what="a frame number >= 0")
_rate = number(float, minimum=0, inclusive=False, what="a rate > 0 Hz")
_length = number(float, minimum=0, inclusive=False, what="a length > 0 m")


def _unit_name(source: Path) -> tuple[str, Path | None, Path]:
    """(trial name, mapping report or None, joints file) of a ``program`` input: a mapping
    folder, a ``.joints.parquet`` or a ``.joints.txt``. Temporaries of interrupted writes are
    not reports."""
    from humrep_lab.mapping.report import find_report

    if source.is_dir():
        report = find_report(source)
        name = report.name[: -len(".mapping.json")]
        return name, report, source / f"{name}.joints.parquet"
    if not source.exists():
        raise InputFormatError("no such file or folder", path=source,
                               expected="a mapping folder, <name>.joints.parquet or .joints.txt")
    if not source.name.endswith((".joints.parquet", ".txt")):
        raise InputFormatError("unknown input", path=source,
                               expected="a mapping folder, <name>.joints.parquet or .joints.txt")
    name = source.name.split(".joints.")[0] if ".joints." in source.name else source.stem
    report = source.with_name(f"{name}.mapping.json")
    return name, (report if report.exists() else None), source


def _read_report(path: Path) -> dict:
    """A ``<name>.mapping.json`` checked for what ``program`` uses; only a feasible one."""
    from humrep_lab.mapping.report import read_report

    report = read_report(path)
    if report.get("feasible") is not True:
        raise InputFormatError("the mapping is not feasible: no program is written from it",
                               path=path, field="feasible",
                               expected="a feasible mapping (humrep map exit 0)")
    return report


def _mapping_source(source: Path, args: argparse.Namespace):
    """(name, times, q, T_EE_H, humerus_length, mapping_json or None) from a mapping folder,
    a ``.joints.parquet`` or a ``.joints.txt`` (with --rate, --toolframe, --humerus-length).

    A joints file that belongs to a ``map`` run (its report or manifest beside it) is used only
    if the run's manifest vouches for it: present, feasible, every hash matching — so joints of
    an earlier run are never paired with a later report."""
    import numpy as np

    from humrep_lab.manifest import StaleResultError, manifest_path, read_manifest
    from humrep_lab.motion.formats.seed import read_joint_table, read_joints, read_tool_frames

    name, report_path, jpath = _unit_name(source)
    report = _read_report(report_path) if report_path is not None else None
    if report is not None or manifest_path(jpath.parent, name).exists():
        man = read_manifest(jpath.parent, name, kind="map",
                            require=(f"{name}.mapping.json",))
        if not man.feasible:
            raise StaleResultError(f"{man.path}: the mapping is not feasible: no program is "
                                   "written from it")
        if jpath.name not in man.files:
            raise StaleResultError(f"{jpath}: not an output of the mapping {man.path.name} "
                                   "vouches for (stale or from another run)")
    if jpath.name.endswith(".joints.parquet"):
        times, q = read_joint_table(jpath)
    else:
        q = read_joints(jpath)
        times = np.arange(len(q)) / args.rate
    if report is not None:
        T_EE_H = np.array(report["T_EE_H"], dtype=float)
        length = report.get("humerus_length_m") or args.humerus_length
    else:
        T_EE_H = read_tool_frames(args.toolframe)[0] if args.toolframe else np.eye(4)
        length = args.humerus_length
    if length is None:
        length = DEFAULT_HUMERUS_LENGTH_M
        print(f"warning: {source}: no humerus length recorded or given; assuming {length:g} m "
              "for the distal point, recorded as humerus_length_assumed_m", file=sys.stderr)
        args.humerus_length_assumed_m = length
    return name, times, q, T_EE_H, float(length), report


def program_unit(prog_name: str) -> tuple[str, tuple[str, ...]]:
    """The manifest name and the files of one ``program`` run."""
    from humrep_lab.program.motion_program import init_name

    return (f"{prog_name}.program",
            (f"{prog_name}.LS", f"{init_name(prog_name)}.LS", f"{prog_name}.program.json"))


def _program(args: argparse.Namespace) -> int:
    if args.items[0] == "refine":
        from humrep_lab.program.refine_cli import run_refine

        if len(args.items) != 1:
            raise InputFormatError("unexpected arguments", field="refine",
                                   expected="humrep program refine --desired TRIAL --mapping "
                                   "M.json --program FILE.LS (--achieved RUN | --plant P) "
                                   "--out DIR")
        return run_refine(args)
    if args.items[0] == "check":
        if len(args.items) != 2:
            raise InputFormatError("expected one program", field="check",
                                   expected="humrep program check FILE.LS")
        return _check(Path(args.items[1]), getattr(args, "cell", None))
    if len(args.items) != 1:
        raise InputFormatError(f"{len(args.items)} inputs", field="MAPPING_DIR_OR_JOINTS",
                               expected="one mapping folder or joints file")
    from humrep_lab.fileio import atomic_write, output_folder
    from humrep_lab.manifest import invalidate, write_manifest
    from humrep_lab.program.motion_program import ProgramSettings, build_program, to_tp
    from instruments.fanuc.ls import MAX_NAME_LENGTH, program_name, save_ls, validate

    source = Path(args.items[0])
    name = _unit_name(source)[0]
    out = output_folder(args.out)
    # names leave room for the _INIT suffix of the start program
    prog_name = args.name or program_name(name, max_length=MAX_NAME_LENGTH - len("_INIT"))
    unit, unit_files = program_unit(prog_name)
    # a failed or invalid run leaves no earlier program that `program check` could pass
    invalidate(out, unit, unit_files)
    name, times, q, T_EE_H, length, report = _mapping_source(source, args)
    settings = ProgramSettings(keep=args.keep, uniform=args.uniform, cnt=args.cnt,
                               timing=args.timing, move=args.move,
                               speed_multiplier=args.multiplier,
                               speed_unit=args.speed_unit, utool=args.utool,
                               uframe=args.uframe, itp_quantize=not args.no_itp,
                               min_segment_s=None if args.min_segment_ms is None
                               else args.min_segment_ms / 1000.0)
    choice = None
    if args.waypoints == "auto" and not args.uniform and args.timing == "sec":
        from humrep_lab.program.choose import choose_waypoints

        mp, choice = choose_waypoints(times, q, T_EE_H, length, prog_name, settings)
        settings = mp.settings
    else:
        if args.waypoints == "uniform":
            settings = dataclasses.replace(settings, uniform=True)
        mp = build_program(times, q, T_EE_H, length, prog_name, settings)
        settings = mp.settings
    main, init = to_tp(mp)
    check = validate(main, init=init)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    if check.ok:
        written = [save_ls(init, out).name, save_ls(main, out, init=init).name]
    summary = {
        "name": prog_name, "source": str(source), "files": written,
        "valid": check.ok, "problems": [str(p) for p in check.problems],
        "frames": len(times), "points_kept": len(mp.q),
        "keep_fraction": round(len(mp.q) / len(times), 4),
        "method": mp.subsample.method,
        "programmed_duration_s": round(float(mp.durations_s.sum()), 6),
        "segment_ms": {"min": round(float(mp.durations_s.min()) * 1e3, 3),
                       "max": round(float(mp.durations_s.max()) * 1e3, 3),
                       "mean": round(float(mp.durations_s.mean()) * 1e3, 3)},
        "itp_timing_error_ms": round(mp.timing_error_s * 1e3, 3),
        "subsampling_errors": {k: round(v, 4) for k, v in mp.subsample.errors.summary().items()},
        "waypoint_choice": choice,
        "indices": mp.indices.tolist(),
        "durations_s": [round(float(d), 6) for d in mp.durations_s],
        "T_EE_H": mp.T_EE_H.tolist(), "humerus_length_m": length,
        "humerus_length_assumed_m": getattr(args, "humerus_length_assumed_m", None),
        "mapping": report and {"file": report.get("file"), "T_R_MC": report["placement"]["T_R_MC"]},
        "settings": {**{k: getattr(settings, k) for k in settings.__dataclass_fields__},
                     "min_segment_in_effect_s": settings.min_segment},
        "humrep_lab_version": __version__,
    }
    with atomic_write(out / f"{prog_name}.program.json") as f:
        json.dump(summary, f, indent=2)
    if not check.ok:
        print(f"error: {prog_name} is not valid, nothing written for upload:", file=sys.stderr)
        for p in check.errors:
            print(f"  {p}", file=sys.stderr)
        return 1
    write_manifest(out, unit, "program", [*written, f"{prog_name}.program.json"],
                   feasible=True, settings=summary["settings"])
    line = {k: summary[k] for k in ("name", "files", "valid", "points_kept",
                                    "programmed_duration_s", "segment_ms", "subsampling_errors")}
    line["waypoints"] = choice["reason"] if choice else mp.subsample.method
    print(json.dumps(line))
    return 0


def _specimen_beside(path: Path):
    """(specimen, T_EE_H) from ``NAME.program.json`` beside a program, else (None, None)."""
    meta = path.with_suffix(".program.json")
    if not meta.exists():
        return None, None
    import numpy as np

    from humrep_lab.cell.specimen import Specimen
    from humrep_lab.motion.activities import parse_activity
    from humrep_lab.motion.trajectory import DEFAULT_HUMERUS_LENGTH_M

    try:
        data = json.loads(meta.read_text())
        T = np.asarray(data["T_EE_H"], dtype=float)
        source = (data.get("mapping") or {}).get("file") or data.get("source") or ""
        length = float(data.get("humerus_length_m") or DEFAULT_HUMERUS_LENGTH_M)
    except (ValueError, KeyError, TypeError) as exc:
        raise InputFormatError(f"not a program report ({exc})", path=meta) from None
    activity = parse_activity(Path(str(source)).name, strict=False)
    return Specimen.for_activity(activity, length), T


def _check(path: Path, cell_path: str | None = None) -> int:
    from humrep_lab.cell.cell import default_cell, load_cell
    from instruments.fanuc.clearance import check_clearance
    from instruments.fanuc.ls import load_ls, validate

    _check_unit(path)
    program = load_ls(path)
    init_path = path.with_name(f"{path.stem}_INIT{path.suffix}")
    init = load_ls(init_path) if init_path.exists() and not path.stem.endswith("_INIT") else None
    report = validate(program, init=init)
    behind, predicted = [], None
    if report.ok:
        from humrep_lab.program.predict import falling_behind

        behind, predicted = falling_behind(program, init)
    cell = load_cell(cell_path) if cell_path else default_cell()
    specimen, T_EE_H = _specimen_beside(path)
    found, clearance = check_clearance(program, init=init, cell=cell, specimen=specimen,
                                       T_EE_H=T_EE_H)
    problems = (*report.problems, *found)
    errors = [str(p) for p in problems if p.severity == "error"]
    print(json.dumps({"file": str(path), "valid": not errors,
                      "init": str(init_path) if init is not None else None,
                      "errors": errors,
                      "warnings": [str(p) for p in problems if p.severity == "warning"]
                      + behind,
                      "predicted": predicted, "clearance": clearance}))
    return 0 if not errors else 1


def _check_unit(path: Path) -> None:
    """Refuse a program ``humrep program`` wrote whose unit is stale or half-replaced: its
    report or manifest is beside it, and the manifest does not vouch for the file's bytes."""
    from humrep_lab.manifest import StaleResultError, manifest_path, read_manifest

    stem = path.stem[: -len("_INIT")] if path.stem.upper().endswith("_INIT") else path.stem
    unit = program_unit(stem)[0]
    ours = (path.with_name(f"{stem}.program.json").exists()
            or manifest_path(path.parent, unit).exists())
    if not ours or not path.exists():
        return                                   # a hand-written or exported program
    man = read_manifest(path.parent, unit, kind="program")
    if path.name not in man.files:
        raise StaleResultError(f"{path}: not among the programs {man.path.name} vouches for "
                               "(stale or from another run)")


MAX_SIMULATED_S = 3600.0     # the controller model samples every 8 ms: a bound on its memory


def _refuse_endless(program, path: Path) -> None:
    """Refuse a program whose programmed motion times add up to more than an hour (e.g. a
    ``999999999999sec`` segment): no replay lasts that long, and simulating it would not fit in
    memory."""
    from instruments.fanuc.tp import Motion

    total = 0.0
    for item in program.body:
        if isinstance(item, Motion) and item.unit in ("sec", "msec"):
            seconds = item.speed / (1000.0 if item.unit == "msec" else 1.0)
            total += seconds
            if total > MAX_SIMULATED_S:
                raise InputFormatError(
                    f"motion times add up to more than {MAX_SIMULATED_S:g} s (segment "
                    f"P[{item.position}]: {item.speed:g} {item.unit})", path=path,
                    field=f"/MN line {item.line}",
                    expected=f"a replay shorter than {MAX_SIMULATED_S:g} s")


def _simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from humrep_lab.fileio import output_file, refuse_overwriting_input
    from humrep_lab.geometry import log_so3
    from humrep_lab.motion.formats.seed import read_joint_table, write_joint_table
    from humrep_lab.robot import fk, m20ia
    from instruments.fanuc.controller_model import simulate
    from instruments.fanuc.ls import load_ls

    path = Path(args.program)
    refuse_overwriting_input([path], args.out)
    output_file(args.out)
    program = load_ls(path)
    _refuse_endless(program, path)
    settings = None
    if args.plant:
        from instruments.fanuc.plant import load_plant

        settings = load_plant(args.plant).controller_settings()
    run = simulate(program, settings=settings)
    write_joint_table(args.out, run.times, run.q,
                      extra={f"qd{k + 1}": run.qd[:, k] for k in range(6)})
    peak = run.peak_velocity_utilisation()
    summary = {"program": program.name, "out": str(args.out),
               "executed_on": f"plant {args.plant}" if args.plant else "planner model",
               "programmed_duration_s": round(run.programmed_duration_s, 4),
               "achieved_duration_s": round(run.achieved_duration_s, 4),
               "slowdown": round(run.slowdown, 4),
               "peak_vel_utilisation": round(float(np.max(peak)), 4),
               "warnings": len(run.warnings)}
    meta = path.with_name(f"{program.name}.program.json")
    if meta.exists():
        info = json.loads(meta.read_text())
        src = Path(info["source"])
        if src.is_dir():
            src = next(src.glob("*.joints.parquet"), src)
        if src.name.endswith(".joints.parquet") and src.exists():
            t_m, q_m = read_joint_table(src)
            T_EE_H = np.array(info["T_EE_H"], dtype=float)
            model = m20ia()
            # the replay starts when the robot leaves P[1] (the first line only settles there)
            t0 = float(run.segment_start_times[1]) if len(run.segment_start_times) > 1 else 0.0
            t_rel = run.times - t0
            span = t_m[-1] - t_m[0]
            replay = run.achieved_duration_s - t0
            # on the recorded clock, and with the achieved clock stretched back onto it (which
            # separates the path error from falling behind)
            for key, scale in (("tracking_vs_mapped", 1.0),
                               ("tracking_vs_mapped_time_scaled",
                                span / replay if replay > 0 else 1.0)):
                t_d = t_rel * scale
                keep = (t_d >= 0) & (t_d <= span)
                q_d = np.stack([np.interp(t_d[keep] + t_m[0], t_m, q_m[:, k])
                                for k in range(6)], axis=1)
                T_a = fk(model, run.q[keep], T_EE_H)
                T_d = fk(model, q_d, T_EE_H)
                pos = np.linalg.norm(T_a[:, :3, 3] - T_d[:, :3, 3], axis=1) * 1e3
                rot = np.degrees(np.linalg.norm(
                    log_so3(np.swapaxes(T_d[:, :3, :3], 1, 2) @ T_a[:, :3, :3]), axis=1))
                summary[key] = {
                    "max_pos_err_mm": round(float(pos.max()), 3),
                    "rms_pos_err_mm": round(float(np.sqrt(np.mean(pos ** 2))), 3),
                    "max_rot_err_deg": round(float(rot.max()), 3),
                    "rms_rot_err_deg": round(float(np.sqrt(np.mean(rot ** 2))), 3)}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{program.name}: programmed {summary['programmed_duration_s']} s, achieved "
              f"{summary['achieved_duration_s']} s (x{summary['slowdown']}), peak joint speed "
              f"{summary['peak_vel_utilisation']:.0%} of its limit; wrote {args.out}")
        for w in run.warnings[:10]:
            print(f"  {w}")
        if "tracking_vs_mapped" in summary:
            tr, ts = summary["tracking_vs_mapped"], summary["tracking_vs_mapped_time_scaled"]
            print(f"  humerus vs mapped trajectory: max {tr['max_pos_err_mm']} mm, "
                  f"{tr['max_rot_err_deg']} deg on the recorded clock; "
                  f"{ts['max_pos_err_mm']} mm, {ts['max_rot_err_deg']} deg time-scaled")
    return 0


def _check_parser(prog: str) -> argparse.ArgumentParser:
    """The help of ``program check`` (parsed by ``program`` itself, which takes ``check FILE.LS``
    as its positional items)."""
    c = argparse.ArgumentParser(
        prog=f"{prog} check", description="validate a FANUC .LS program (ours or hand-written): "
        "joint limits in the controller's convention, timed segment speeds, CNT/%/ACC, "
        "positions, UF/UT, reachability, the start pose against NAME_INIT.LS beside it; a "
        "program humrep wrote is also checked against its manifest (stale or edited: exit 2). "
        "Exit 0 valid, 1 invalid, 2 unreadable or stale.")
    c.add_argument("file", metavar="FILE.LS", help="the program to validate")
    return c


class _ProgramHelp(argparse.Action):
    """``-h``: the help of ``program``, or of ``program check`` after ``check``."""

    def __call__(self, parser, namespace, values, option_string=None):
        items = getattr(namespace, "items", None) or []
        if items[:1] == ["check"]:
            _check_parser(parser.prog).print_help()
        else:
            parser.print_help()
        parser.exit()


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``program`` and ``simulate`` to the top-level parser."""
    p = sub.add_parser("program", help="write FANUC .LS programs from a mapping "
                                       "(or: program check FILE.LS; program refine ...)",
                       add_help=False)
    p.add_argument("-h", "--help", action=_ProgramHelp, nargs=0,
                   help="show this help (`program check --help`: the check's) and exit")
    p.add_argument("items", nargs="+", metavar="MAPPING_DIR_OR_JOINTS",
                   help="a mapping folder or joints file; or `check FILE.LS`; or `refine`")
    p.add_argument("--out", default=".", metavar="DIR",
                   help="output folder (default: the current folder)")
    p.add_argument("--keep", type=_fraction, default=0.2, metavar="F",
                   help="fraction of frames kept as waypoints, 0 < F <= 1 (default: 0.2)")
    p.add_argument("--uniform", action="store_true",
                   help="uniform instead of non-uniform waypoints (default: non-uniform)")
    p.add_argument("--waypoints", choices=("auto", "nonuniform", "uniform"), default="auto",
                   help="auto (default, sec timing): build uniform, non-uniform and non-uniform "
                        "with the minimum segment, predict each replay on the planner's "
                        "controller model, keep the best on the study's metrics")
    p.add_argument("--cnt", type=_cnt, default=100,
                   help="CNT termination 0..100 of every waypoint but the last (default: 100)")
    p.add_argument("--timing", choices=("sec", "speed"), default="sec",
                   help="segment times (sec) or the reference's speeds (default: sec)")
    p.add_argument("--move", choices=("J", "L"), default="J",
                   help="motion type for --timing sec (default: J)")
    p.add_argument("--multiplier", type=_positive, default=1.0, metavar="M",
                   help="speed multiplier for --timing speed, the reference's (default: 1.0)")
    p.add_argument("--speed-unit", choices=("deg/sec", "mm/sec"), default="deg/sec",
                   help="unit of --timing speed, the reference's two program writers "
                        "(default: deg/sec)")
    p.add_argument("--utool", type=_index, default=1, help="UTOOL number (default: 1)")
    p.add_argument("--uframe", type=_index, default=0, help="UFRAME number (default: 0)")
    p.add_argument("--name", default=None,
                   help="program name (default: from the trial, leaving room for _INIT)")
    p.add_argument("--min-segment-ms", type=_nonneg, default=None, metavar="MS",
                   help="drop waypoints closer than MS ms to the previous one and time no "
                        "segment shorter (default: the controller model's line processing "
                        "time, 24 ms); 0 keeps the subsampling's choice")
    p.add_argument("--no-itp", action="store_true",
                   help="keep the recorded segment times instead of whole 8 ms ticks "
                        "(default: whole ticks)")
    p.add_argument("--rate", type=_rate, default=200.0, metavar="HZ",
                   help="sampling rate in Hz of a bare .joints.txt (default: 200)")
    p.add_argument("--toolframe", default=None, metavar="TF.csv",
                   help="tool frame of a bare joints file (default: identity)")
    p.add_argument("--humerus-length", type=_length, default=None,
                   metavar="M", help="humerus length in m if the mapping has none (default: "
                                     f"the mapping's, else {DEFAULT_HUMERUS_LENGTH_M} with a "
                                     "warning)")
    r = p.add_argument_group("program refine (iterative learning from runs)")
    r.add_argument("--desired", default=None, metavar="TRIAL", help="the desired trial")
    r.add_argument("--mapping", default=None, metavar="M.json",
                   help="the mapping report (its .joints.parquet beside it)")
    r.add_argument("--program", default=None, metavar="FILE.LS",
                   help="the program that was run (NAME.program.json beside it is used)")
    r.add_argument("--achieved", default=None, metavar="RUN.parquet",
                   help="what the robot did (t, q1..q6 on the controller's clock): one "
                        "refinement step")
    r.add_argument("--plant", default=None, metavar="plant.toml",
                   help="iterate on a simulated controller (humrep sim plant)")
    r.add_argument("--iterations", type=int, default=3, metavar="N",
                   help="refinements at most with --plant (default 3)")
    r.add_argument("--virtual-iterations", type=int, default=VIRTUAL_ITERATIONS,
                   metavar="V",
                   help="before each refined run (with --achieved: before the next program), "
                        "identify the controller model's constants from the runs so far and "
                        f"refine up to V times on that model (default {VIRTUAL_ITERATIONS}; "
                        "0: off, one learning step per run)")
    r.add_argument("--virtual-load-weight", type=float, default=VIRTUAL_LOAD_WEIGHT,
                   metavar="W",
                   help="weight of the interface loads' error in the virtual iterations' "
                        f"update (default {VIRTUAL_LOAD_WEIGHT:g}; 0: joint errors only)")
    r.add_argument("--json", action="store_true", help="one JSON line")
    p.add_argument("--cell", metavar="CELL.toml", default=None,
                   help="program check: the robot cell for the clearance checks (default: "
                        "floor-mounted robot, floor in base_link's plane, 50 mm margin)")
    p.set_defaults(func=_program)

    s = sub.add_parser("simulate", help="predict the execution of a .LS program")
    s.add_argument("program", metavar="FILE.LS", help="the program (.LS) to simulate")
    s.add_argument("--out", required=True, metavar="ACHIEVED.parquet",
                   help="achieved joints at the 8 ms interpolation rate (Parquet)")
    s.add_argument("--plant", default=None, metavar="plant.toml",
                   help="execute on a simulated controller with these constants (humrep sim "
                        "plant) instead of the planner's assumed ones (default: the planner's)")
    s.add_argument("--json", action="store_true", help="print one JSON line")
    s.set_defaults(func=_simulate)
