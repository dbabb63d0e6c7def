"""File formats: round trips, known layouts, clear errors, and fuzzing of every text reader."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import exp_so3, make_pose, rot_z
from humrep_lab.motion.formats import seed, table, v3d
from humrep_lab.motion.trajectory import Trajectory
from tests.tolerances import CLOSED_FORM

V3D_NAME = "UEK_015_JJ_free_01._V3D.c3d.txt"


def make_traj(rng: np.random.Generator, n: int = 12, *, thorax: bool = True,
              rate: float = 200.0, **kw: object) -> Trajectory:
    """A random trajectory on a uniform grid (thorax known in orientation only)."""
    t = np.arange(n) / rate
    T = make_pose(exp_so3(rng.normal(size=(n, 3))), rng.normal(scale=0.5, size=(n, 3)))
    tho = make_pose(exp_so3(rng.normal(size=(n, 3))), np.full((n, 3), np.nan)) if thorax else None
    meta = {"humerus_length": 0.31, "side": "right", "subject": "015", "activity": "JJ_free",
            "trial": "01", "source": V3D_NAME,
            "events": {"LHS": (0.005, 0.02, 0.04), "RHS": (0.01,)}}
    meta.update(kw)
    return Trajectory(times=t, T_lab_humerus=T, T_lab_thorax=tho, **meta)  # type: ignore[arg-type]


def _same_poses(a: np.ndarray | None, b: np.ndarray | None, tol: float) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return bool(np.array_equal(np.isnan(a), np.isnan(b))
                and np.nanmax(np.abs(a - b), initial=0.0) <= tol)


def _raises_at(fn: Callable[[], object], *, line: int | None = None, field: str | None = None,
               match: str | None = None) -> InputFormatError:
    with pytest.raises(InputFormatError, match=match) as info:
        fn()
    err = info.value
    if line is not None:
        assert err.line == line, str(err)
    if field is not None:
        assert err.field == field, str(err)
    assert err.path is not None, str(err)
    return err


# -- Visual3D export ------------------------------------------------------------------------
def _v3d_text(rows: list[list[str]], names: list[str] | None = None) -> str:
    ncol = max(len(r) for r in rows)
    names = names or ["HUM_PROX"] * 3 + ["HUM_ROT"] * 9 + ["THX_ROT"] * 9 + ["HUM_LENGTH"] + [
        f"EV{k}" for k in range(ncol - 23)]
    header = [
        [""] + ["C:\\data\\UEK_015_JJ_free_01.c3d"] * (ncol - 1),
        ["", *names],
        [""] + ["LINK_MODEL_BASED"] * (ncol - 1),
        [""] + ["ORIGINAL"] * (ncol - 1),
        ["ITEM"] + ["X"] * (ncol - 1),
    ]
    return "\n".join("\t".join(r) for r in header + rows) + "\n"


def _v3d_row(frame: int, p: list[float], R_h: np.ndarray, R_t: np.ndarray | None,
             extra: list[str]) -> list[str]:
    cells = [str(frame)] + [repr(x) for x in p]
    cells += [repr(x) for x in R_h.T.ravel().tolist()]  # column-major
    cells += [repr(x) for x in R_t.T.ravel().tolist()] if R_t is not None else [""] * 9
    return cells + extra


def test_v3d_known_layout_column_major_and_default_rate(tmp_path: Path) -> None:
    R = rot_z(np.pi / 2)  # humerus x-axis along lab y
    rows = [_v3d_row(101 + k, [0.1 * k, 0.2, 0.9], R, np.eye(3),
                     ["0.3" if k == 0 else "", ["0.51", "0.6"][k] if k < 2 else "", ""])
            for k in range(3)]
    path = tmp_path / V3D_NAME
    path.write_text(_v3d_text(rows))
    traj = v3d.read_v3d(path)
    assert np.abs(traj.times - np.array([0.5, 0.505, 0.51])).max() < 1e-12  # (frame-1)/200
    assert np.abs(traj.T_lab_humerus[0, :3, 0] - [0.0, 1.0, 0.0]).max() < 1e-15
    assert np.abs(traj.T_lab_humerus[2, :3, 3] - [0.2, 0.2, 0.9]).max() < 1e-15
    assert traj.T_lab_thorax is not None and np.isnan(traj.T_lab_thorax[:, :3, 3]).all()
    assert abs(traj.humerus_length - 0.3) < 1e-15
    assert (traj.subject, traj.activity, traj.trial) == ("015", "JJ_free", "01")
    assert traj.events["EV0"] == (0.51, 0.6) and traj.events["EV1"] == ()
    # JJ_free: start/end are the first and last time of column 23
    assert traj.events["start"] == (0.51,) and traj.events["end"] == (0.6,)
    assert abs(v3d.read_v3d(path, rate_hz=100.0).times[1] - 1.01) < 1e-12


def test_v3d_jl_window_and_missing_thorax(tmp_path: Path) -> None:
    rows = [_v3d_row(1 + k, [0.0, 0.0, 1.0], np.eye(3), None,
                     ["", ["1.5", "9.0"][k] if k < 2 else "", "2.5" if k == 0 else ""])
            for k in range(4)]
    path = tmp_path / "ABC_123_JL_02._V3D.c3d.txt"
    path.write_text(_v3d_text(rows))
    traj = v3d.read_v3d(path, side="left")
    assert traj.T_lab_thorax is None and traj.humerus_length is None and traj.side == "left"
    assert traj.activity == "JL" and traj.trial == "02" and traj.subject == "123"
    assert traj.events["start"] == (1.5,) and traj.events["end"] == (2.5,)


def test_v3d_without_frame_numbers_uses_row_index(tmp_path: Path) -> None:
    rows = [["", *_v3d_row(0, [0.0, 0.0, 0.0], np.eye(3), np.eye(3), [])[1:]] for _ in range(3)]
    path = tmp_path / "trial.txt"
    path.write_text(_v3d_text(rows))
    assert np.abs(v3d.read_v3d(path, rate_hz=50).times - [0.0, 0.02, 0.04]).max() < 1e-15


@pytest.mark.parametrize("thorax", [True, False])
def test_v3d_round_trip(tmp_path: Path, rng: np.random.Generator, thorax: bool) -> None:
    traj = make_traj(rng, 15, thorax=thorax)
    path = tmp_path / V3D_NAME
    v3d.write_v3d(traj, path)
    lines = path.read_text().split("\n")
    assert lines[4].startswith("ITEM\t") and len(lines[5].split("\t")) == 1 + 21 + 1 + 2
    back = v3d.read_v3d(path, side="right")
    assert np.abs(back.times - traj.times).max() < 1e-12
    assert _same_poses(back.T_lab_humerus, traj.T_lab_humerus, 0.0)
    assert _same_poses(back.T_lab_thorax, traj.T_lab_thorax, 0.0)
    assert back.humerus_length == traj.humerus_length
    assert back.events["LHS"] == traj.events["LHS"] and back.events["RHS"] == traj.events["RHS"]
    assert (back.subject, back.activity, back.trial) == ("015", "JJ_free", "01")
    # writing what was read reproduces the same events (derived start/end included)
    v3d.write_v3d(back, tmp_path / "again._V3D.c3d.txt")
    assert v3d.read_v3d(tmp_path / "again._V3D.c3d.txt").events == back.events


def test_v3d_writer_refuses_off_grid_times(tmp_path: Path, rng: np.random.Generator) -> None:
    traj = make_traj(rng, 5)
    with pytest.raises(ValueError, match="frame grid"):
        v3d.write_v3d(traj, tmp_path / "a.txt", rate_hz=300.0)


def _good_v3d(n: int = 4) -> list[list[str]]:
    return [_v3d_row(1 + k, [0.1, 0.2, 0.3], rot_z(0.1 * k), np.eye(3), ["0.3", "0.0"])
            for k in range(n)]


@pytest.mark.parametrize(("mutate", "line", "field", "match"), [
    (lambda r: r[1].__setitem__(2, "abc"), 7, "hum_py", "not a number"),
    (lambda r: r[2].__setitem__(5, ""), 8, "hum_R21", "empty cell"),
    (lambda r: r[0].__setitem__(1, "nan"), 6, "hum_px", "non-finite"),
    (lambda r: r[3].__setitem__(4, "inf"), 9, "hum_R11", "non-finite"),
    (lambda r: r[1].__setitem__(4, "2.0"), 7, "hum_R11..hum_R33", "not a rotation"),
    (lambda r: r[2].__setitem__(14, "0.5"), 8, "tho_R11..tho_R33", "not a rotation"),
    (lambda r: r[2].__setitem__(0, "2"), 8, "frame", "does not increase"),
    (lambda r: r[2].__setitem__(0, "2.5"), 8, "frame", "frame number"),
    (lambda r: r.__setitem__(1, r[1][:15]), 7, None, "columns"),
    (lambda r: r[0].__setitem__(22, "-0.2"), 6, "humerus_length", "length"),
    (lambda r: r[3].__setitem__(23, "nan"), 9, "EV0", "non-finite"),
])
def test_v3d_errors_name_line_and_field(tmp_path: Path, mutate: Callable, line: int,
                                        field: str | None, match: str) -> None:
    rows = _good_v3d()
    mutate(rows)
    path = tmp_path / "t._V3D.c3d.txt"
    path.write_text(_v3d_text(rows))
    _raises_at(lambda: v3d.read_v3d(path), line=line, field=field, match=match)


def test_v3d_empty_and_header_only(tmp_path: Path) -> None:
    path = tmp_path / "t.txt"
    path.write_text("")
    _raises_at(lambda: v3d.read_v3d(path), match="empty file")
    path.write_text("\n".join(_v3d_text(_good_v3d()).split("\n")[:5]))
    _raises_at(lambda: v3d.read_v3d(path), line=5, match="no frame rows")
    path.write_text("a\tb\nc\n\n\n\n1\t2\n")
    _raises_at(lambda: v3d.read_v3d(path), line=5, match="header columns")
    _raises_at(lambda: v3d.read_v3d(tmp_path / "missing.txt"), match="no such file")
    with pytest.raises(InputFormatError, match="rate_hz"):
        v3d.read_v3d(path, rate_hz=-1.0)


def test_parse_trial_name() -> None:
    assert v3d.parse_trial_name("UEK_015_JJ_Free_01._V3D.c3d.txt") == ("015", "JJ_free", "01")
    assert v3d.parse_trial_name("/x/UEK_007_IR90_03.smoothFrames.txt") == ("007", "IR90", "03")
    assert v3d.parse_trial_name("unknown.txt") == ("", "", "")


# -- smoothFrames ---------------------------------------------------------------------------
def test_smooth_frames_layout_and_round_trip(tmp_path: Path, rng: np.random.Generator) -> None:
    traj = make_traj(rng, 20).replace(times=0.25 + np.arange(20) / 200.0)
    path = tmp_path / "UEK_015_JO_free_02.smoothFrames.txt"
    seed.write_smooth_frames(traj, path)
    lines = path.read_text().splitlines()
    assert len(lines) == 20 and all(len(ln.split(",")) == 17 for ln in lines)
    assert float(lines[0].split(",")[0]) == 0.0 and abs(float(lines[1].split(",")[0])
                                                        - 0.005) < 1e-15
    cell = lines[3].split(",")[1]
    assert len(cell.lstrip("-").replace(".", "").split("e")[0].lstrip("0")) <= 10
    first = np.array(lines[0].split(","), dtype=float)[1:].reshape(4, 4)
    assert np.abs(first - traj.T_lab_humerus[0]).max() < 1e-9  # row-major
    back = seed.read_smooth_frames(path, side="right")
    assert np.abs(back.times - (traj.times - 0.25)).max() < 1e-9  # time origin restarts at 0
    assert np.abs(back.T_lab_humerus - traj.T_lab_humerus).max() < 5e-9
    assert (back.subject, back.activity, back.trial, back.side) == ("015", "JO_free", "02",
                                                                     "right")


def _smooth_text(n: int = 3) -> list[str]:
    return ["0," + ",".join(repr(x) for x in np.eye(4).ravel().tolist())] + [
        "0.005," + ",".join(repr(x) for x in np.eye(4).ravel().tolist()) for _ in range(n - 1)]


@pytest.mark.parametrize(("k", "cell", "value", "field", "match"), [
    (1, 0, "0", "dt", "dt"),
    (2, 0, "-0.01", "dt", "dt"),
    (1, 5, "nan", "T21", "non-finite"),
    (2, 16, "2", "T41..T44", "bottom row"),
    (0, 2, "0.5", "T11..T33", "not a rotation"),
    (1, 3, "x", "T13", "not a number"),
])
def test_smooth_frames_errors(tmp_path: Path, k: int, cell: int, value: str, field: str,
                              match: str) -> None:
    lines = _smooth_text()
    cells = lines[k].split(",")
    cells[cell] = value
    lines[k] = ",".join(cells)
    path = tmp_path / "a.smoothFrames.txt"
    path.write_text("\n".join(lines))
    _raises_at(lambda: seed.read_smooth_frames(path), line=k + 1, field=field, match=match)


def test_smooth_frames_structure_errors(tmp_path: Path) -> None:
    path = tmp_path / "a.smoothFrames.txt"
    path.write_text("\n \n")
    _raises_at(lambda: seed.read_smooth_frames(path), match="empty file")
    lines = _smooth_text()
    lines[1] += ",1"
    path.write_text("\n".join(lines))
    _raises_at(lambda: seed.read_smooth_frames(path), line=2, match="18 comma-separated")
    path.write_text("\n".join([lines[0], "", lines[2]]))
    _raises_at(lambda: seed.read_smooth_frames(path), line=2, match="empty line")


# -- joints ---------------------------------------------------------------------------------
def test_joints_round_trip_exact_and_seed_precision(tmp_path: Path,
                                                    rng: np.random.Generator) -> None:
    q = rng.uniform(-3, 3, size=(30, 6))
    seed.write_joints(tmp_path / "a.joints.txt", q)
    assert np.array_equal(seed.read_joints(tmp_path / "a.joints.txt"), q)
    (tmp_path / "b.joints.txt").write_text("0.123457,-1.5,2,3e-05,  -0.5 ,1\r\n")
    assert np.allclose(seed.read_joints(tmp_path / "b.joints.txt"),
                       [[0.123457, -1.5, 2, 3e-5, -0.5, 1]], rtol=0, atol=1e-15)
    (tmp_path / "c.joints.txt").write_text("1,2,3,4,5,6\n1,2,3,4,5\n")
    _raises_at(lambda: seed.read_joints(tmp_path / "c.joints.txt"), line=2, match="5 comma")
    (tmp_path / "d.joints.txt").write_text("1,2,3,inf,5,6\n")
    _raises_at(lambda: seed.read_joints(tmp_path / "d.joints.txt"), line=1, field="theta4")
    with pytest.raises(ValueError, match="N, 6"):
        seed.write_joints(tmp_path / "e.joints.txt", np.zeros((3, 5)))


# -- tool frames ----------------------------------------------------------------------------
def test_tool_frames_csv_one_and_many_rows(tmp_path: Path, rng: np.random.Generator) -> None:
    T = make_pose(exp_so3(rng.normal(size=(5, 3))), rng.normal(scale=0.2, size=(5, 3)))
    seed.write_tool_frames(tmp_path / "tf.csv", T)
    assert np.array_equal(seed.read_tool_frames(tmp_path / "tf.csv"), T)
    seed.write_tool_frames(tmp_path / "one.csv", T[0])
    back = seed.read_tool_frames(tmp_path / "one.csv")
    assert back.shape == (1, 4, 4) and np.array_equal(back[0], T[0])


def test_tool_frames_xyzwpr_and_xml(tmp_path: Path, rng: np.random.Generator) -> None:
    T = make_pose(exp_so3(rng.normal(size=(3, 3))), rng.normal(scale=0.2, size=(3, 3)))
    seed.write_tool_frames_xyzwpr(tmp_path / "tf.csv", T)
    assert (tmp_path / "tf.csv").read_text().startswith("x_mm,y_mm,z_mm,w_deg,p_deg,r_deg\n")
    assert np.abs(seed.read_tool_frames_xyzwpr(tmp_path / "tf.csv") - T).max() < 1e-12
    (tmp_path / "raw.csv").write_text("100,0,50,0,0,90\n")  # no header, mm and deg
    T1 = seed.read_tool_frames_xyzwpr(tmp_path / "raw.csv")[0]
    assert np.abs(T1[:3, 3] - [0.1, 0.0, 0.05]).max() < CLOSED_FORM
    assert np.abs(T1[:3, 0] - [0.0, 1.0, 0.0]).max() < CLOSED_FORM
    (tmp_path / "t.toolframe.xml").write_text(
        "<HumerusToolframe>\n <x>100</x><y>0</y><z>50</z>\n <w>0</w><p>0</p><r>90</r>\n"
        "</HumerusToolframe>\n")
    assert np.abs(seed.read_tool_frame_xml(tmp_path / "t.toolframe.xml") - T1).max() < CLOSED_FORM
    (tmp_path / "bad.xml").write_text("<HumerusToolframe>\n<x>1</x>\n<y>2\n")
    _raises_at(lambda: seed.read_tool_frame_xml(tmp_path / "bad.xml"), match="XML")
    (tmp_path / "bad2.xml").write_text("<a><x>1</x><y>0</y><z>0</z>\n<w>q</w><p>0</p><r>0</r></a>")
    _raises_at(lambda: seed.read_tool_frame_xml(tmp_path / "bad2.xml"), line=2, field="w")


def test_tool_frame_must_be_rigid(tmp_path: Path) -> None:
    T = np.eye(4)
    T[0, 0] = 1.01
    (tmp_path / "tf.csv").write_text(
        ",".join(repr(x) for x in np.eye(4).ravel().tolist()) + "\n"
        + ",".join(repr(x) for x in T.ravel().tolist()) + "\n")
    _raises_at(lambda: seed.read_tool_frames(tmp_path / "tf.csv"), line=2, field="T11..T33",
               match="not a rotation")
    with pytest.raises(ValueError, match="tool frame 0: not a rigid"):
        seed.write_tool_frames(tmp_path / "out.csv", T)
    assert not (tmp_path / "out.csv").exists()


# -- our CSV / Parquet -----------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
@pytest.mark.parametrize("thorax", [True, False])
def test_table_round_trip_exact(tmp_path: Path, rng: np.random.Generator, suffix: str,
                                thorax: bool) -> None:
    traj = make_traj(rng, 25, thorax=thorax)
    traj = traj.replace(times=traj.times * (1 + 1e-3 * rng.random()) + 0.1)  # awkward floats
    path = tmp_path / f"x{suffix}"
    (table.write_csv if suffix == ".csv" else table.write_parquet)(traj, path)
    back = (table.read_csv if suffix == ".csv" else table.read_parquet)(path)
    assert np.array_equal(back.times, traj.times)
    assert _same_poses(back.T_lab_humerus, traj.T_lab_humerus, 0.0)
    assert _same_poses(back.T_lab_thorax, traj.T_lab_thorax, 0.0)
    for key in ("side", "subject", "activity", "trial", "source", "humerus_length", "events"):
        assert getattr(back, key) == getattr(traj, key), key


def test_csv_layout(tmp_path: Path, rng: np.random.Generator) -> None:
    traj = make_traj(rng, 3)
    table.write_csv(traj, tmp_path / "x.csv")
    lines = (tmp_path / "x.csv").read_text().splitlines()
    meta = {ln[2:].split(":", 1)[0]: json.loads(ln.split(":", 1)[1]) for ln in lines
            if ln.startswith("#")}
    assert meta["format"] == "humrep-trajectory" and meta["side"] == "right"
    assert meta["events"]["LHS"] == [0.005, 0.02, 0.04] and "humrep_version" in meta
    header = lines[len(meta)].split(",")
    assert header[:5] == ["t", "hum_px", "hum_py", "hum_pz", "hum_r11"]
    assert header[-1] == "tho_r33" and len(header) == 25
    row = np.array(lines[len(meta) + 1].split(","), dtype=float)
    assert np.array_equal(row[4:13].reshape(3, 3), traj.T_lab_humerus[0, :3, :3])  # row-major


def _csv_lines(rng: np.random.Generator) -> list[str]:
    traj = make_traj(rng, 4)
    _, vals, meta = table.to_columns(traj)
    head = [f"# {k}: {json.dumps(v)}" for k, v in meta.items()]
    return head + [",".join(table.COLUMNS_WITH_THORAX)] + [
        ",".join(map(repr, r)) for r in vals.tolist()]


def test_csv_errors(tmp_path: Path, rng: np.random.Generator) -> None:
    path = tmp_path / "x.csv"
    base = _csv_lines(rng)
    nmeta = sum(ln.startswith("#") for ln in base)

    def check(lines: list[str], **kw: object) -> None:
        path.write_text("\n".join(lines) + "\n")
        _raises_at(lambda: table.read_csv(path), **kw)  # type: ignore[arg-type]

    bad = list(base)
    bad[1] = "# subject: UEK"
    check(bad, line=2, field="subject", match="not JSON")
    bad = list(base)
    bad[nmeta] = bad[nmeta].replace("hum_pz", "hum_pw")
    check(bad, line=nmeta + 1, field="hum_pz", match="missing column")
    bad = list(base)
    bad[nmeta + 2] = bad[nmeta + 2].replace(bad[nmeta + 2].split(",")[1], "inf", 1)
    check(bad, line=nmeta + 3, field="hum_px", match="non-finite")
    bad = list(base)
    cells = bad[nmeta + 3].split(",")
    cells[0] = "0.0"
    bad[nmeta + 3] = ",".join(cells)
    check(bad, line=nmeta + 4, field="t", match="does not increase")
    bad = list(base)
    cells = bad[nmeta + 1].split(",")
    cells[20] = "inf"
    bad[nmeta + 1] = ",".join(cells)
    check(bad, line=nmeta + 2, field="tho_r22", match="infinite")
    bad = list(base)
    bad[nmeta + 1] += ",1"
    check(bad, line=nmeta + 2, match="26 columns")
    bad = [ln.replace('"side": ', "") if ln.startswith("# side") else ln for ln in base]
    bad = [ln.replace("# side: \"right\"", "# side: \"up\"") for ln in bad]
    check(bad, field="side", match="up")
    check(base[:nmeta], match="no column header")
    check([], match="empty file")
    path.write_text("\n".join(base) + "\n")
    _raises_at(lambda: table.read_csv(path, side="left"), field="side", match="left")
    assert table.read_csv(path, side="right").side == "right"


def test_parquet_errors(tmp_path: Path, rng: np.random.Generator) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    (tmp_path / "junk.parquet").write_bytes(b"PAR1 not really")
    _raises_at(lambda: table.read_parquet(tmp_path / "junk.parquet"), match="Parquet")
    pq.write_table(pa.table({"t": [0.0]}), tmp_path / "plain.parquet")
    _raises_at(lambda: table.read_parquet(tmp_path / "plain.parquet"), match="metadata")
    traj = make_traj(rng, 4)
    names, vals, meta = table.to_columns(traj)
    vals[2, 5] = 3.0  # hum_r12 breaks rigidity in row 3
    t = pa.table({n: vals[:, i] for i, n in enumerate(names)}).replace_schema_metadata(
        {b"humrep": json.dumps(meta).encode()})
    pq.write_table(t, tmp_path / "bad.parquet")
    err = _raises_at(lambda: table.read_parquet(tmp_path / "bad.parquet"),
                     field="hum_r11..hum_r33", match="row 3")
    assert err.line is None


# -- fuzzing: nothing but InputFormatError escapes a text reader -----------------------------
def _mutations() -> st.SearchStrategy[list[tuple[int, int, str]]]:
    return st.lists(st.tuples(st.integers(0, 3), st.integers(0, 10**6),
                              st.text(alphabet=st.sampled_from(list("0123456789.,-+eE\t\n "
                                                                    "naif#:\"{}[]x<>/\r")),
                                      max_size=8)),
                    min_size=1, max_size=6)


def _mutate(text: str, ops: list[tuple[int, int, str]]) -> str:
    for kind, pos, s in ops:
        i = pos % (len(text) + 1)
        if kind == 0:      # insert
            text = text[:i] + s + text[i:]
        elif kind == 1:    # delete a few characters
            text = text[:i] + text[i + 1 + len(s):]
        elif kind == 2:    # replace
            text = text[:i] + s + text[i + len(s):]
        else:              # duplicate or drop a line
            lines = text.split("\n")
            j = pos % len(lines)
            lines = lines[:j] + lines[j + 1:] if s else [*lines[:j], lines[j], *lines[j:]]
            text = "\n".join(lines)
    return text


def _valid_texts(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[str, Callable]]:
    rng = np.random.default_rng(7)
    d = tmp_path_factory.mktemp("fuzz_src")
    traj = make_traj(rng, 4)
    v3d.write_v3d(traj, d / V3D_NAME)
    seed.write_smooth_frames(traj, d / "a.smoothFrames.txt")
    seed.write_joints(d / "a.joints.txt", rng.normal(size=(4, 6)))
    seed.write_tool_frames(d / "tf.csv", traj.T_lab_humerus[:2])
    seed.write_tool_frames_xyzwpr(d / "wpr.csv", traj.T_lab_humerus[:2])
    table.write_csv(traj, d / "t.csv")
    xml = "<HumerusToolframe><x>1</x><y>2</y><z>3</z><w>4</w><p>5</p><r>6</r></HumerusToolframe>"
    return {
        "v3d": ((d / V3D_NAME).read_text(), v3d.read_v3d),
        "smoothFrames": ((d / "a.smoothFrames.txt").read_text(), seed.read_smooth_frames),
        "joints": ((d / "a.joints.txt").read_text(), seed.read_joints),
        "toolframes": ((d / "tf.csv").read_text(), seed.read_tool_frames),
        "xyzwpr": ((d / "wpr.csv").read_text(), seed.read_tool_frames_xyzwpr),
        "xml": (xml, seed.read_tool_frame_xml),
        "csv": ((d / "t.csv").read_text(), table.read_csv),
    }


@pytest.fixture(scope="module")
def valid_texts(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[str, Callable]]:
    return _valid_texts(tmp_path_factory)


READERS = ["v3d", "smoothFrames", "joints", "toolframes", "xyzwpr", "xml", "csv"]


@pytest.mark.parametrize("kind", READERS)
def test_fuzz_sources_are_valid(valid_texts: dict, tmp_path: Path, kind: str) -> None:
    text, reader = valid_texts[kind]
    path = tmp_path / ("UEK_015_JJ_free_01._V3D.c3d.txt" if kind == "v3d" else "f.txt")
    path.write_text(text)
    reader(path)  # the unmutated file reads


@pytest.mark.parametrize("kind", READERS)
@settings(max_examples=300, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ops=_mutations())
def test_fuzz_mutated_text_only_input_format_errors(valid_texts: dict, tmp_path: Path,
                                                    kind: str, ops: list) -> None:
    text, reader = valid_texts[kind]
    path = tmp_path / "f._V3D.c3d.txt"
    path.write_text(_mutate(text, ops), newline="")
    with contextlib.suppress(InputFormatError):
        reader(path)


@pytest.mark.parametrize("kind", READERS)
@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=400))
def test_fuzz_random_bytes_only_input_format_errors(valid_texts: dict, tmp_path: Path,
                                                    kind: str, data: bytes) -> None:
    _, reader = valid_texts[kind]
    path = tmp_path / "f._V3D.c3d.txt"
    path.write_bytes(data)
    with contextlib.suppress(InputFormatError):
        reader(path)
