"""The reference pipeline's files (seed_pipeline.md §1.3-1.5), read and written.

- ``<t>.smoothFrames.txt``: CSV, no header, 17 columns per frame: ``dt`` (s since the previous
  frame, 0 on the first row), then T_lab_humerus row-major (T11 T12 T13 T14 T21 ... T44), m.
  Written like the seed (``dlmwrite``, 10 significant digits). Times restart at 0 on reading
  (the first ``dt`` is ignored, as the seed's C++ readers do).
- ``<t>.joints.txt``: CSV, no header, N x 6 joint angles (rad, URDF convention). Read at any
  precision; written at repr precision (the seed's 6 digits lose up to 5e-6 rad).
- tool frames (pose of the humerus in the flange frame, T_EE_H): CSV of 16 numbers per row,
  row-major 4x4 in m (the C++ ``Toolframes`` file, one or many rows), or CSV of
  ``x, y, z`` (mm) and ``w, p, r`` (deg, FANUC WPR) per row with an optional header line, or the
  seed's XML (``<HumerusToolframe>`` with ``x y z`` mm and ``w p r`` deg children). Every tool
  frame must be rigid within :data:`~humrep_lab.motion.formats._text.RIGID_TOL`.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.errors import InputFormatError
from humrep_lab.fileio import atomic_path, atomic_write
from humrep_lab.geometry import check_poses, is_rigid
from humrep_lab.motion.formats._text import (
    RIGID_TOL,
    check_finite,
    check_rotations,
    parse_rows,
    read_text,
    split_lines,
    to_float,
)
from humrep_lab.motion.formats.v3d import parse_trial_name
from humrep_lab.motion.trajectory import Side, Trajectory
from humrep_lab.robot.conventions import from_xyzwpr, to_xyzwpr

Array = NDArray[np.float64]

SMOOTH_FRAMES_DIGITS = 10  # dlmwrite precision of the seed
MATRIX_FIELDS = [f"T{r}{c}" for r in "1234" for c in "1234"]
JOINT_FIELDS = [f"theta{k}" for k in range(1, 7)]
XYZWPR_FIELDS = ["x", "y", "z", "w", "p", "r"]
XYZWPR_HEADER = "x_mm,y_mm,z_mm,w_deg,p_deg,r_deg"


def _csv_rows(path: Path, ncols: int, fields: list[str], what: str,
              *, skip_header: bool = False) -> tuple[Array, list[int]]:
    """Numbers (N, ncols) of a header-less CSV (blank lines at the end ignored)."""
    lines = split_lines(read_text(path))
    while lines and not lines[-1].strip():
        lines.pop()
    start = 0
    if skip_header and lines and re.match(r"\s*[A-Za-z_]", lines[0]):
        cells = lines[0].split(",")
        if len(cells) != ncols:
            raise InputFormatError(f"{len(cells)} header columns", path=path, line=1,
                                   expected=f"{ncols} ({', '.join(fields)})")
        start = 1
    if len(lines) <= start:
        raise InputFormatError("empty file", path=path, expected=what)
    rows, numbers = [], []
    for k, ln in enumerate(lines[start:], start=start + 1):
        cells = ln.split(",")
        if len(cells) != ncols:
            raise InputFormatError(
                f"{len(cells)} comma-separated columns" if ln.strip() else "empty line",
                path=path, line=k, expected=f"{ncols} columns ({what})")
        rows.append(cells)
        numbers.append(k)
    vals = parse_rows(rows, numbers, fields, path=path)
    check_finite(vals, numbers, fields, path=path)
    return vals, numbers


def _check_matrices(T: Array, lines: list[int], path: Path) -> None:
    """Bottom row [0 0 0 1] and a rigid rotation block, within RIGID_TOL."""
    bottom = np.abs(T[:, 3, :] - [0.0, 0.0, 0.0, 1.0]).max(axis=1) > RIGID_TOL
    if bottom.any():
        r = int(np.flatnonzero(bottom)[0])
        raise InputFormatError(f"bottom row {T[r, 3].tolist()}", path=path, line=lines[r],
                               field="T41..T44", expected="0, 0, 0, 1")
    check_rotations(T[:, :3, :3], lines, "T11..T33", path=path)


# -- smoothFrames -----------------------------------------------------------------------
def read_smooth_frames(path: str | Path, *, side: Side | None = None) -> Trajectory:
    """Read ``<t>.smoothFrames.txt`` (humerus in the lab, m; times from ``dt``, starting at 0)."""
    path = Path(path)
    vals, lines = _csv_rows(path, 17, ["dt", *MATRIX_FIELDS],
                            "dt, then the 4x4 humerus pose row-major")
    dt = vals[:, 0]
    bad = np.flatnonzero(dt[1:] <= 0)
    if len(bad):
        r = int(bad[0]) + 1
        raise InputFormatError(f"dt = {dt[r]!r} s", path=path, line=lines[r], field="dt",
                               expected="time since the previous frame > 0 s")
    T = vals[:, 1:].reshape(-1, 4, 4)
    _check_matrices(T, lines, path)
    times = np.concatenate([[0.0], np.cumsum(dt[1:])])
    subject, activity, trial = parse_trial_name(path.name)
    try:
        return Trajectory(times=times, T_lab_humerus=T, side=side, subject=subject,
                          activity=activity, trial=trial, source=path.name)
    except ValueError as e:
        raise InputFormatError(str(e), path=path) from None


def write_smooth_frames(traj: Trajectory, path: str | Path, *,
                        digits: int = SMOOTH_FRAMES_DIGITS) -> None:
    """Write ``traj`` as ``.smoothFrames.txt`` (``%.{digits}g``; 10 as the seed).

    Only the humerus poses and the time steps are stored: the time origin, thorax and
    metadata are not part of the format.
    """
    T = traj.T_lab_humerus
    if not np.isfinite(T).all():
        raise ValueError("T_lab_humerus: expected finite poses")
    dt = np.concatenate([[0.0], np.diff(traj.times)]) if len(traj) else np.zeros(0)
    data = np.concatenate([dt[:, None], T.reshape(-1, 16)], axis=1)
    with atomic_write(path, newline="") as fh:
        np.savetxt(fh, data, fmt=f"%.{int(digits)}g", delimiter=",", newline="\n")


# -- joints -----------------------------------------------------------------------------
def read_joints(path: str | Path) -> Array:
    """Joint trajectory (N, 6) in rad (URDF convention) from a ``.joints.txt`` CSV.

    The last row must end with a line break (as every row we write does): a file cut in the
    middle of a number still parses, and its joints would become a program."""
    path = Path(path)
    vals, rows = _csv_rows(path, 6, JOINT_FIELDS, "6 joint angles in rad")
    text = read_text(path)
    if not text.endswith(("\n", "\r")):
        raise InputFormatError("the last line has no line end: the file is truncated (cut in "
                               "the middle of a row?)", path=path, line=rows[-1],
                               expected="complete rows, each ending with a line break")
    return vals


def _repr_lines(a: Array) -> str:
    return "".join(",".join(map(repr, row)) + "\n" for row in a.tolist())


def write_joints(path: str | Path, q: ArrayLike) -> None:
    """Write joints (N, 6) rad as a header-less CSV at repr (round-trip) precision."""
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 6:
        raise ValueError(f"q: expected (N, 6), got {q.shape}")
    if not np.isfinite(q).all():
        raise ValueError("q: expected finite joint angles")
    with atomic_write(path, newline="") as fh:
        fh.write(_repr_lines(q))


JOINT_TABLE_COLUMNS = ("t", "q1", "q2", "q3", "q4", "q5", "q6")
"""Columns of a joint table (Parquet): time in s and the six joints in rad, URDF convention."""


def write_joint_table(path: str | Path, times: ArrayLike, q: ArrayLike,
                      extra: dict[str, ArrayLike] | None = None,
                      metadata: dict | None = None) -> None:
    """Write ``t, q1..q6`` (s, rad URDF) and optional extra columns as Parquet, atomically;
    ``metadata`` (JSON-able: settings, version, provenance) goes under the schema key
    ``humrep``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from humrep_lab.motion.formats.table import float64_column

    q = np.asarray(q, dtype=float)
    columns = {"t": np.asarray(times, dtype=float),
               **{f"q{k + 1}": q[:, k] for k in range(6)}, **(extra or {})}
    lengths = {len(np.asarray(v).reshape(-1)) for v in columns.values()}
    if len(lengths) != 1:
        raise ValueError(f"joint table columns of different lengths {sorted(lengths)}")
    table = pa.table({k: float64_column(v) for k, v in columns.items()})
    if metadata is not None:
        import json

        from humrep_lab.fileio import json_safe
        table = table.replace_schema_metadata({"humrep": json.dumps(json_safe(metadata))})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def read_joint_table(path: str | Path) -> tuple[Array, Array]:
    """(times (N,) s, joints (N, 6) rad URDF) from a Parquet joint table."""
    import pyarrow as pa

    from humrep_lab.motion.formats.table import float64_values, read_parquet_table

    if not Path(path).exists():
        raise InputFormatError("no such file", path=path)
    try:
        table = read_parquet_table(path, JOINT_TABLE_COLUMNS)
        cols = [float64_values(table.column(c)) for c in JOINT_TABLE_COLUMNS]
    except (OSError, KeyError, ValueError, pa.ArrowException) as exc:
        raise InputFormatError(f"not a joint trajectory ({exc})", path=path,
                               expected="Parquet columns t, q1..q6") from None
    return cols[0], np.stack(cols[1:], axis=1).reshape(-1, 6)


# -- tool frames ------------------------------------------------------------------------
def check_tool_frames(T: ArrayLike, name: str = "tool frame") -> Array:
    """Tool frames as (K, 4, 4); raise ``ValueError`` naming the first non-rigid one."""
    T = check_poses(T, name)
    flat = T.reshape(-1, 4, 4)
    with np.errstate(all="ignore"):
        ok = is_rigid(flat, tol=RIGID_TOL)
    if not ok.all():
        k = int(np.flatnonzero(~ok)[0])
        raise ValueError(f"{name} {k}: not a rigid transform (rotation orthonormal with det +1 "
                         f"and bottom row 0 0 0 1 within {RIGID_TOL:g})")
    return flat


def read_tool_frames(path: str | Path) -> Array:
    """Tool frames (K, 4, 4) in m from a CSV of 16 numbers per row (row-major 4x4)."""
    path = Path(path)
    vals, lines = _csv_rows(path, 16, MATRIX_FIELDS, "16 numbers, a 4x4 pose row-major, m")
    T = vals.reshape(-1, 4, 4)
    _check_matrices(T, lines, path)
    return T


def write_tool_frames(path: str | Path, T: ArrayLike) -> None:
    """Write tool frames (4, 4) or (K, 4, 4) in m, one row-major row each, repr precision."""
    flat = check_tool_frames(T)
    with atomic_write(path, newline="") as fh:
        fh.write(_repr_lines(flat.reshape(-1, 16)))


def read_tool_frames_xyzwpr(path: str | Path) -> Array:
    """Tool frames (K, 4, 4) in m from CSV rows ``x, y, z`` (mm), ``w, p, r`` (deg)."""
    vals, _ = _csv_rows(Path(path), 6, XYZWPR_FIELDS, "x, y, z mm and w, p, r deg",
                        skip_header=True)
    return from_xyzwpr(vals)


def write_tool_frames_xyzwpr(path: str | Path, T: ArrayLike) -> None:
    """Write tool frames (4, 4) or (K, 4, 4) as ``x_mm,...,r_deg`` CSV rows (with header)."""
    flat = check_tool_frames(T)
    with atomic_write(path, newline="") as fh:
        fh.write(XYZWPR_HEADER + "\n" + _repr_lines(to_xyzwpr(flat)))


def read_tool_frame_xml(path: str | Path) -> Array:
    """One tool frame (4, 4) in m from the seed's XML (``x y z`` mm, ``w p r`` deg children)."""
    path = Path(path)
    text = read_text(path)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise InputFormatError(f"not well-formed XML ({e})", path=path,
                               line=e.position[0]) from None
    values = []
    for tag in XYZWPR_FIELDS:
        el = root.find(tag)
        if el is None:
            raise InputFormatError(f"missing <{tag}>", path=path, field=tag,
                                   expected="children x y z (mm) and w p r (deg)")
        values.append(to_float(el.text or "", path=path, line=_xml_line(text, tag),
                               field=tag))
    v = np.array(values)
    if not np.isfinite(v).all():
        k = int(np.flatnonzero(~np.isfinite(v))[0])
        raise InputFormatError(f"non-finite value {v[k]!r}", path=path,
                               line=_xml_line(text, XYZWPR_FIELDS[k]),
                               field=XYZWPR_FIELDS[k], expected="a finite number")
    return from_xyzwpr(v)


def _xml_line(text: str, tag: str) -> int | None:
    m = re.search(rf"<{tag}\b", text)
    return text.count("\n", 0, m.start()) + 1 if m else None
