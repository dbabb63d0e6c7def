"""Fast start: building the ``humrep`` parser and parsing any command line imports no heavy
dependency (numpy, scipy, pandas, numba, matplotlib...); those load only inside the function
that runs a command. Structural (``sys.modules`` in a fresh interpreter), never a timing.
The time itself is measured by ``benchmarks/bench_cli_startup.py``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numpy", "scipy", "pandas", "pyarrow", "numba", "matplotlib", "ezc3d", "pinocchio",
         "nlopt", "mcap", "rerun", "textual")
STAGE_CLIS = ("humrep_lab.cli", "humrep_lab.robot.cli", "humrep_lab.motion.cli",
              "humrep_lab.mapping.cli", "humrep_lab.program.cli", "humrep_lab.verify.cli",
              "humrep_lab.verify.report_cli", "humrep_lab.demo", "humrep_lab.motion.settings",
              "humrep_lab.session.cli", "humrep_lab.tui.cli", "humrep_lab.calibration.cli",
              "humrep_lab.sim_cli", "instruments.fanuc.cli", "instruments.optotrak.cli")
# command lines parsed (not run): every command and the options whose types run at parse time
ARGVS = (
    ["map", "t.parquet", "--out", "o", "--toolframes", "36", "--pos-tol-mm", "1"],
    ["library", "map", "d", "--out", "o"],
    ["robot", "fk", "--joints", "0,0,0,0,0,0"],
    ["robot", "ik", "--pose", "1,2,3,4,5,6"],
    ["motion", "info", "f.c3d", "--json"],
    ["motion", "convert", "f.c3d", "--out", "o.csv", "--rate", "200", "--start", "0",
     "--augment", "--smooth"],
    ["motion", "plot", "f.c3d", "--out", "p.png"],
    ["program", "m", "--out", "o"],
    ["simulate", "P.LS", "--out", "a.parquet"],
    ["verify", "--desired", "d", "--achieved", "a", "--out", "o", "--cutoff", "6"],
    ["report", "v"],
    ["demo", "--toolframes", "3"],
    ["calibrate", "frames", "--sim", "--out", "o", "--joint-offsets", "2,3"],
    ["calibrate", "humerus", "--points", "p.csv", "--out", "o", "--mapping", "m.json"],
    ["robot", "upload", "P.LS", "--sim"],
    ["robot", "run", "P", "--confirm", "--host", "h"],
    ["robot", "status", "--json", "--sim"],
    ["robot", "stream", "--seconds", "1", "--out", "j.parquet", "--sim"],
    ["sim", "controller", "--port", "59002", "--seconds", "1"],
    ["sim", "lab"],
    ["tracker", "status", "--sim", "--rate", "200"],
    ["tracker", "capture", "--seconds", "2", "--out", "c.parquet", "--rig", "a.rig"],
    ["tracker", "pivot", "--out", "p.json", "--threshold-mm", "0.3"],
)


def _imported_heavy(code: str) -> dict:
    """Run ``code`` in a fresh interpreter; the heavy top-level packages it imported."""
    probe = textwrap.dedent(code) + textwrap.dedent(f"""
        import json, sys
        print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r}))))
        """)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         env=env, timeout=120, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.timeout(180)
def test_building_the_parser_and_parsing_imports_nothing_heavy():
    heavy = _imported_heavy(f"""
        import humrep_lab.cli as cli
        parser = cli.build_parser()
        for argv in {ARGVS!r}:
            parser.parse_args(argv)
        """)
    assert heavy == []


@pytest.mark.timeout(180)
@pytest.mark.parametrize("module", STAGE_CLIS)
def test_each_stage_cli_imports_nothing_heavy(module):
    assert _imported_heavy(f"import {module}") == []


@pytest.mark.timeout(180)
def test_the_probe_sees_a_heavy_import():
    """The check above can fail: running a command's function does import numpy."""
    heavy = _imported_heavy("""
        import humrep_lab.cli as cli
        args = cli.build_parser().parse_args(["robot", "fk", "--joints", "0,0,0,0,0,0"])
        args.func(args)
        """)
    assert "numpy" in heavy


def test_lazy_package_exports_match_all():
    import humrep_lab.motion as motion
    import humrep_lab.robot as robot

    assert sorted(robot._EXPORTS) == sorted(robot.__all__)
    for pkg in (robot, motion):
        for name in pkg.__all__:
            assert getattr(pkg, name) is not None
        with pytest.raises(AttributeError, match="no attribute"):
            pkg.no_such_name  # noqa: B018


def test_version_and_help_run_without_heavy_imports():
    heavy = _imported_heavy("""
        import contextlib, io
        import humrep_lab.cli as cli
        for argv in (["--version"], ["--help"], ["map", "--help"], ["motion", "convert", "-h"]):
            with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
                cli.main(argv)
        """)
    assert heavy == []


def _help_texts(parser) -> dict[str, str]:
    """Help text of every (nested) subcommand, by its full name."""
    import argparse

    out = {}
    todo = [("", parser)]
    while todo:
        name, p = todo.pop()
        out[name] = p.format_help()
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                todo += [(f"{name} {k}".strip(), v) for k, v in action.choices.items()]
    return out


def test_the_stage_table_is_what_each_stage_registers():
    import argparse
    import importlib

    import humrep_lab.cli as cli

    for module, commands in cli.STAGES:
        parser = cli._Parser(prog="humrep")
        sub = parser.add_subparsers(dest="command", parser_class=cli._Parser)
        importlib.import_module(module).register(sub)
        assert tuple(sub.choices) == commands, module
    full = cli.build_parser()
    sub = next(a for a in full._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) == cli.COMMANDS


def test_a_command_parses_as_with_the_full_parser():
    """``humrep CMD`` builds CMD's stage only: every help text and subcommand is the same."""
    import humrep_lab.cli as cli

    full = _help_texts(cli.build_parser())
    for command in sorted(cli.COMMANDS):
        one = _help_texts(cli.build_parser(command))
        assert ({k: v for k, v in one.items() if k.split(" ")[0] == command}
                == {k: v for k, v in full.items() if k.split(" ")[0] == command}), command
    assert _help_texts(cli.build_parser("no-such-command")) == full


@pytest.mark.timeout(180)
def test_map_imports_no_other_stage():
    probe = textwrap.dedent("""
        import contextlib, io, json, sys
        import humrep_lab.cli as cli
        with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
            cli.main(["map", "--help"])
        print(json.dumps(sorted(m for m, _ in cli.STAGES if m in sys.modules)))
        """)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         env=env, timeout=120, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == ["humrep_lab.mapping.cli"]
