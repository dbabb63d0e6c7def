"""The command-line layer itself, fuzzed: random argument lists over every command, with garbage
files of every input kind, give exit code 0, 1 or 2 and a one-line message, never a traceback
or an internal error (exit 3). The readers are fuzzed on their own; this catches what the CLI
does with what they return."""

from __future__ import annotations

import io
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from humrep_lab.cli import main

COMMANDS = [["motion", "info"], ["motion", "convert"], ["motion", "plot"], ["map"],
            ["library", "map"], ["program"], ["program", "check"], ["simulate"], ["verify"],
            ["report"], ["robot", "fk"], ["robot", "ik"]]
OPTIONS = ["--out", "--toolframe", "--toolframes", "--side", "--warm-start", "--pos-tol-mm",
           "--rot-tol-deg", "--json", "--jobs", "--rate", "--keep", "--cnt", "--timing",
           "--move", "--multiplier", "--utool", "--uframe", "--name", "--min-segment-ms",
           "--humerus-length", "--start", "--end", "--activity", "--smooth", "--augment",
           "--desired", "--achieved", "--mapping", "--cutoff", "--order", "--trim",
           "--joints", "--pose", "--deg", "--fanuc", "--uniform", "--no-itp", "--frame-fit"]
NUMBERS = ["0", "-1", "-3", "1e9", "nan", "inf", "0.5", "36", "999999999999", "1,2,3",
           "0,0,0,0,0,0", "-2", "abc", ""]
SUFFIXES = [".csv", ".parquet", ".smoothFrames.txt", "._V3D.c3d.txt", ".c3d", ".amc",
            ".joints.txt", ".joints.parquet", ".mapping.json", ".LS", ".json", ".png", ""]


@pytest.fixture(scope="module")
def garbage(tmp_path_factory):
    """Files of every input kind holding garbage, plus a folder and a missing name."""
    d = tmp_path_factory.mktemp("fuzz")
    contents = [b"", b"\x00\xff\xfe garbage", b"1,2,3\n4,5", b"{\"T_EE_H\": [[1]]}",
                b"/PROG  X\n/MN\n   1:JP[1] 1sec CNT100 ;\n/POS\n/END\n", b"t,hum_px\n0,nan\n"]
    paths = []
    for k, suffix in enumerate(SUFFIXES):
        p = d / f"trial_{k}{suffix}"
        p.write_bytes(contents[k % len(contents)])
        paths.append(str(p))
    (d / "folder").mkdir()
    (d / "folder" / "x.mapping.json").write_bytes(b"[]")
    paths += [str(d / "folder"), str(d / "missing.csv"), str(d / "trial_0.csv" / "under")]
    return paths


@settings(max_examples=120, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_random_argv_never_crashes(garbage, data, tmp_path_factory):
    out_dir = tmp_path_factory.mktemp("out")
    values = st.sampled_from(garbage + NUMBERS + [str(out_dir), str(out_dir / "o.csv")])
    argv = list(data.draw(st.sampled_from(COMMANDS)))
    argv += data.draw(st.lists(values, max_size=2))
    for _ in range(data.draw(st.integers(0, 4))):
        argv.append(data.draw(st.sampled_from(OPTIONS)))
        if data.draw(st.booleans()):
            argv.append(data.draw(values))
    if "--out" not in argv and data.draw(st.booleans()):
        argv += ["--out", str(out_dir / "result")]
    err, out = io.StringIO(), io.StringIO()
    try:
        with redirect_stderr(err), redirect_stdout(out):
            code = main(argv)
    except SystemExit as exc:            # --help somewhere in the list
        code = exc.code or 0
    text = err.getvalue()
    assert code in (0, 1, 2), (argv, text)
    assert "Traceback" not in text and "np.float64" not in text, (argv, text)
    if code == 2:
        errors = [line for line in text.splitlines() if line.startswith("error: ")]
        assert len(errors) == 1, (argv, text)
    assert not any(Path(p).name.startswith(".") and ".humrep-tmp-" in p
                   for p in map(str, out_dir.rglob("*")))
