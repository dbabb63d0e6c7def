"""The command line under bad input and bad places to write: one line on stderr naming the file,
exit 2 (1 only for a valid negative result, 3 for an internal error), never a traceback."""

from __future__ import annotations

import argparse
import errno
import json
from pathlib import Path

import numpy as np
import pytest

import humrep_lab.fileio
import humrep_lab.mapping.sweep
from humrep_lab.cli import EXIT_INTERNAL, build_parser, main
from humrep_lab.fileio import atomic_write, is_temporary
from humrep_lab.geometry import make_pose
from humrep_lab.motion import Trajectory
from humrep_lab.motion.formats.seed import write_tool_frames
from humrep_lab.motion.io import write_trajectory


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line(err: str, *names: str) -> None:
    """A single error line (after any warnings), no traceback or numpy repr, naming each of
    ``names``."""
    err = "".join(line for line in err.splitlines(keepends=True)
                  if not line.startswith(("warning: ", "compiling the numba kernels")))
    assert err.count("\n") == 1 and err.startswith("error: "), err
    assert "Traceback" not in err and "np.float64" not in err
    for name in names:
        assert str(name) in err, (name, err)


@pytest.fixture(scope="module")
def chain(tmp_path_factory, smooth):
    """A trial, its tool frame, a feasible mapping folder and its programs."""
    d = tmp_path_factory.mktemp("chain")
    tf = d / "tf.csv"
    write_tool_frames(tf, smooth.T_EE_H)
    trial = d / "S02_JJ_01.csv"
    write_trajectory(Trajectory(times=smooth.times, T_lab_humerus=smooth.T_MC_H), trial)
    assert main(["map", str(trial), "--toolframe", str(tf), "--out", str(d / "map")]) == 0
    assert main(["program", str(d / "map"), "--out", str(d / "prog")]) == 0
    return {"dir": d, "tf": tf, "trial": trial, "map": d / "map", "prog": d / "prog",
            "ls": d / "prog" / "S02_JJ_01.LS"}


# -- places to write ----------------------------------------------------------------------
def test_out_is_a_file_or_under_a_file(chain, capsys, tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    for argv, name in (
            (["map", chain["trial"], "--toolframe", chain["tf"], "--out", afile], afile),
            (["map", chain["trial"], "--toolframe", chain["tf"], "--out", afile / "d"], afile),
            (["program", chain["map"], "--out", afile], afile),
            (["simulate", chain["ls"], "--out", tmp_path], tmp_path),
            (["simulate", chain["ls"], "--out", afile / "a.parquet"], afile),
            (["motion", "convert", chain["trial"], "--out", afile / "b.csv"], afile),
            (["verify", "--desired", chain["trial"], "--achieved", chain["trial"],
              "--out", afile], afile)):
        code, _, err = run(capsys, *argv)
        assert code == 2, (argv, err)
        one_line(err, name)
    assert afile.read_text() == "x"


@pytest.mark.parametrize("code_name, reason", [("ENOSPC", "No space left on device"),
                                               ("EROFS", "Read-only file system"),
                                               ("EACCES", "Permission denied")])
def test_write_failures_are_one_line_and_leave_nothing(chain, capsys, tmp_path, monkeypatch,
                                                       code_name, reason):
    """A full disk or a read-only folder, injected into the atomic writer (CI runs as any user,
    so real permissions or a tiny file system cannot be relied on)."""
    def fail(fd):
        raise OSError(getattr(errno, code_name), reason)

    out = tmp_path / "out.csv"
    out.write_text("earlier result")
    monkeypatch.setattr(humrep_lab.fileio.os, "fsync", fail)
    code, _, err = run(capsys, "motion", "convert", chain["trial"], "--out", out)
    assert code == 2
    one_line(err, out, reason)
    assert out.read_text() == "earlier result"
    assert not [p for p in tmp_path.iterdir() if is_temporary(p)]
    with pytest.raises(humrep_lab.errors.OutputError, match=reason), \
            atomic_write(tmp_path / "x.txt") as f:
        f.write("data")


def test_temp_file_cannot_be_created(chain, capsys, tmp_path, monkeypatch):
    def refuse(path, suffix):
        raise PermissionError(errno.EACCES, "Permission denied", str(path))

    monkeypatch.setattr(humrep_lab.fileio, "_create_temp", refuse)
    code, _, err = run(capsys, "map", chain["trial"], "--toolframe", chain["tf"],
                       "--out", tmp_path / "m")
    assert code == 2
    one_line(err, tmp_path / "m", "Permission denied")


def test_internal_error_has_its_own_exit_code(chain, capsys, tmp_path, monkeypatch):
    def bug(*args, **kwargs):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(humrep_lab.mapping.sweep, "map_toolframes", bug)
    argv = ["map", chain["trial"], "--toolframe", chain["tf"], "--out", tmp_path]
    code, _, err = run(capsys, *argv)
    assert code == EXIT_INTERNAL == 3
    err = err.splitlines(keepends=True)[-1]               # after the humerus-length warning
    assert err.startswith("internal error: ZeroDivisionError")
    assert "--traceback" in err and "HUMREP_TRACEBACK" in err
    with pytest.raises(ZeroDivisionError):
        main([str(a) for a in argv] + ["--traceback"])
    monkeypatch.setenv("HUMREP_TRACEBACK", "1")
    with pytest.raises(ZeroDivisionError):
        main([str(a) for a in argv])


# -- corrupt inputs -----------------------------------------------------------------------
CORRUPT = {
    "empty": b"",
    "garbage": b"\x00\x01 not json at all",
    "wrong shape": None,             # T_EE_H 3x3
    "NaN": None,                     # T_EE_H with NaN
    "not an object": b"[1, 2, 3]",
    "not UTF-8": b"\xff\xfe{\"T_EE_H\": 1}",
}


@pytest.mark.parametrize("variant", list(CORRUPT))
def test_corrupt_mapping_report(chain, capsys, tmp_path, variant):
    folder = tmp_path / "map"
    folder.mkdir()
    for p in chain["map"].iterdir():
        (folder / p.name).write_bytes(p.read_bytes())
    report = folder / "S02_JJ_01.mapping.json"
    data = CORRUPT[variant]
    if data is None:
        doc = json.loads(report.read_text())
        doc["T_EE_H"] = (np.eye(3).tolist() if variant == "wrong shape"
                         else [[float("nan")] * 4] * 4)
        data = json.dumps(doc).encode()        # Python writes NaN: not strict JSON
    report.write_bytes(data)
    for argv in (["program", folder, "--out", tmp_path / "p"],
                 ["verify", "--desired", chain["trial"], "--achieved", chain["trial"],
                  "--mapping", report, "--out", tmp_path / "v"],
                 ["map", chain["trial"], "--toolframe", chain["tf"], "--warm-start", report,
                  "--out", tmp_path / "w"]):
        if variant == "wrong shape" and argv[0] == "map":
            continue                    # a warm start reads only the placement and branch
        code, _, err = run(capsys, *argv)
        assert code == 2, (variant, argv[0], err)
        one_line(err, report)


def test_verify_accepts_the_mapping_folder(chain, capsys, tmp_path):
    run_pq = tmp_path / "run.parquet"
    assert run(capsys, "simulate", chain["ls"], "--out", run_pq)[0] == 0
    results = []
    for mapping in (chain["map"], chain["map"] / "S02_JJ_01.mapping.json"):
        out = tmp_path / f"v{len(results)}"
        code, text, err = run(capsys, "verify", "--desired", chain["trial"], "--achieved",
                              run_pq, "--mapping", mapping, "--out", out, "--json",
                              "--no-kinetics")
        assert code in (0, 1), err
        results.append(json.loads(text)["nmae_percent"])
    assert results[0] == results[1]


def test_report_of_a_non_utf8_verification(capsys, tmp_path):
    v = tmp_path / "v"
    v.mkdir()
    (v / "verification.json").write_bytes(b"\xff\xfe{}")
    code, _, err = run(capsys, "report", v)
    assert code == 2
    one_line(err, v / "verification.json")


@pytest.mark.parametrize("argv, flag", [
    (["map", "T.csv", "--toolframes", "-3", "--out", "o"], "--toolframes"),
    (["library", "map", ".", "--jobs", "-2", "--out", "o"], "--jobs"),
    (["motion", "convert", "T.csv", "--rate", "0", "--out", "o.csv"], "--rate"),
    (["program", "m", "--rate", "0"], "--rate"),
    (["program", "m", "--keep", "0"], "--keep"),
    (["program", "m", "--keep", "1.5"], "--keep"),
    (["program", "m", "--cnt", "101"], "--cnt"),
    (["program", "m", "--humerus-length", "-0.3"], "--humerus-length"),
    (["verify", "--desired", "a", "--achieved", "b", "--out", "o", "--order", "0"], "--order"),
])
def test_out_of_range_options(capsys, argv, flag):
    code, _, err = run(capsys, *argv)
    assert code == 2
    one_line(err, flag)


def test_endless_program_and_huge_time_gap(chain, capsys, tmp_path, smooth):
    ls = tmp_path / "ENDLESS.LS"
    text = chain["ls"].read_text()
    assert "J P[3] " in text
    head, tail = text.split("J P[3] ", 1)
    ls.write_text(head + "J P[3] 999999999999sec " + tail.split(" ", 1)[1]
                  .replace("/PROG  S02_JJ_01", "/PROG  ENDLESS"))
    code, _, err = run(capsys, "simulate", ls, "--out", tmp_path / "run.parquet")
    assert code == 2
    one_line(err, ls, "3600 s")
    t = smooth.times.copy()
    t[60:] += 1e9
    gap = tmp_path / "gap.csv"
    write_trajectory(Trajectory(times=t, T_lab_humerus=smooth.T_MC_H), gap)
    for argv in (["map", gap, "--toolframe", chain["tf"], "--out", tmp_path / "m"],
                 ["motion", "convert", gap, "--rate", "200", "--out", tmp_path / "g.csv"]):
        code, _, err = run(capsys, *argv)
        assert code == 2
        one_line(err, gap, "time gap")


# -- silently accepted input ----------------------------------------------------------------
def test_units_mistakes_are_refused_with_the_likely_cause(chain, capsys, tmp_path, smooth):
    T = smooth.T_MC_H
    cases = {
        "mm.csv": (smooth.times, make_pose(T[:, :3, :3], T[:, :3, 3] * 1000.0), "millimetres"),
        "ms.csv": (smooth.times * 1000.0, T, "milliseconds"),
    }
    for name, (times, poses, cause) in cases.items():
        path = tmp_path / name
        write_trajectory(Trajectory(times=times, T_lab_humerus=poses), path)
        code, _, err = run(capsys, "map", path, "--toolframe", chain["tf"], "--out",
                           tmp_path / "m")
        assert code == 2
        one_line(err, path, cause)
        code, out, _ = run(capsys, "motion", "info", path, "--json")
        assert code == 0 and any(cause in p for p in json.loads(out)["implausible"])
    code, out, _ = run(capsys, "motion", "info", chain["trial"], "--json")
    assert json.loads(out)["implausible"] == []


def test_infeasible_text_never_prints_nan(chain, capsys, tmp_path):
    n = 60
    far = make_pose(np.broadcast_to(np.diag([1.0, -1.0, -1.0]), (n, 3, 3)),
                    np.c_[np.linspace(0.0, 5.0, n), np.zeros(n), np.ones(n)])
    path = tmp_path / "far.csv"
    write_trajectory(Trajectory(times=np.arange(n) / 100.0, T_lab_humerus=far), path)
    code, out, err = run(capsys, "map", path, "--toolframe", chain["tf"], "--out", tmp_path)
    assert code == 1, err
    assert "nan" not in out.lower() and "not computed" in out


# -- one consistent CLI -------------------------------------------------------------------
def _options(parser: argparse.ArgumentParser, path=()):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _options(sub, (*path, name))
        elif not isinstance(action, argparse._HelpAction | argparse._VersionAction):
            yield " ".join(path), action


def test_every_option_has_help_with_its_default():
    """Every argument of every command has help, and every option with a default states it
    (the instrument groups robot, sim, tracker, record and replay included)."""
    missing = []
    for command, a in _options(build_parser()):
        flag = a.option_strings[0] if a.option_strings else a.dest
        has_default = (a.option_strings and a.default is not None
                       and not isinstance(a, argparse._StoreTrueAction))
        if not a.help or (has_default and "default" not in a.help):
            missing.append(f"{command} {flag}")
    assert missing == []


def test_program_check_help_is_its_own(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["program", "check", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "program check" in out and "FILE.LS" in out and "--keep" not in out


def test_result_commands_print_one_json_line(chain, capsys, tmp_path):
    code, out, err = run(capsys, "motion", "convert", chain["trial"], "--out",
                         tmp_path / "c.parquet", "--json")
    assert code == 0, err
    line = json.loads(out)
    assert line["out"] == str(tmp_path / "c.parquet") and line["frames"] == 150
    code, out, err = run(capsys, "motion", "plot", chain["trial"], "--out",
                         tmp_path / "c.png", "--json")
    assert code == 0, err
    assert json.loads(out)["out"] == str(tmp_path / "c.png")
    assert (tmp_path / "c.png").stat().st_size > 0
    run_pq = tmp_path / "run.parquet"
    assert run(capsys, "simulate", chain["ls"], "--out", run_pq)[0] == 0
    v = tmp_path / "v"
    assert run(capsys, "verify", "--desired", chain["trial"], "--achieved", run_pq,
               "--mapping", chain["map"], "--out", v, "--no-kinetics")[0] in (0, 1)
    code, out, err = run(capsys, "report", v, "--out", tmp_path / "r", "--json")
    assert code == 0, err
    line = json.loads(out)
    assert line["trials"] == 1 and Path(line["index"]).exists()


def test_missing_humerus_length_is_warned_once_and_recorded(chain, capsys, tmp_path):
    code, _, err = run(capsys, "map", chain["trial"], "--toolframes", "3",
                       "--out", tmp_path / "m")
    assert code in (0, 1)
    assert err.count("humerus length") == 1 and "0.3 m" in err
    report = json.loads((tmp_path / "m" / "S02_JJ_01.mapping.json").read_text())
    assert report["humerus_length_assumed_m"] == 0.3
    if code == 0:
        code, _, err = run(capsys, "program", tmp_path / "m", "--out", tmp_path / "p")
        assert code == 0, err
        prog = json.loads((tmp_path / "p" / "S02_JJ_01.program.json").read_text())
        assert prog["humerus_length_assumed_m"] == 0.3


def test_skipped_steps_say_so(chain, capsys, tmp_path):
    """A trial without events gets no activity window: the output says the step was skipped."""
    code, out, err = run(capsys, "motion", "convert", chain["trial"], "--out",
                         tmp_path / "w.csv")
    assert code == 0, err
    assert "activity_window (skipped: no events found" in out
    code, out, err = run(capsys, "motion", "convert", chain["trial"], "--out",
                         tmp_path / "w.parquet", "--json")
    assert code == 0, err
    line = json.loads(out)
    assert "activity_window" not in line["operations"]
    assert "no events found" in line["skipped"]["activity_window"]
