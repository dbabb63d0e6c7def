"""Our own tabular trajectory files: CSV (text) and Parquet, the same columns in both.

Columns (float64, SI, one row per frame):

- ``t``: time in s;
- ``hum_px, hum_py, hum_pz``: humerus origin (glenohumeral centre) in the lab, m;
- ``hum_r11, hum_r12, hum_r13, hum_r21, ..., hum_r33``: R_lab_humerus **row-major**
  (``hum_rIJ = R[I-1, J-1]``; columns of R are the humerus axes in lab coordinates);
- optional ``tho_px ... tho_r33``: the thorax, same layout. NaN marks missing data (e.g. a
  thorax known only in orientation has NaN ``tho_p*``).

Metadata (keys ``format``, ``format_version``, ``humrep_version``, ``side``, ``subject``,
``activity``, ``trial``, ``source``, ``humerus_length`` (m or null), ``events`` ({name: [t, ...]})
are JSON values: in the CSV as ``# key: value`` comment lines before the column header, in the
Parquet file as the JSON object under the schema-metadata key ``humrep``. The CSV prints floats
at repr precision, so both round trips are exact. Humerus columns must be finite; rotations
without NaN must be rigid within :data:`~humrep_lab.motion.formats._text.RIGID_TOL`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab import __version__
from humrep_lab.errors import InputFormatError
from humrep_lab.fileio import atomic_path, atomic_write
from humrep_lab.geometry import make_pose
from humrep_lab.motion.formats._text import (
    check_finite,
    check_increasing,
    check_rotations,
    parse_rows,
    read_text,
    split_lines,
)
from humrep_lab.motion.trajectory import Side, Trajectory

Array = NDArray[np.float64]

FORMAT = "humrep-trajectory"
FORMAT_VERSION = 1
PARQUET_KEY = b"humrep"


def _pose_columns(prefix: str) -> list[str]:
    return [f"{prefix}_p{a}" for a in "xyz"] + [f"{prefix}_r{i}{j}" for i in "123" for j in "123"]


HUMERUS_COLUMNS = _pose_columns("hum")
THORAX_COLUMNS = _pose_columns("tho")
COLUMNS = ["t", *HUMERUS_COLUMNS]
COLUMNS_WITH_THORAX = [*COLUMNS, *THORAX_COLUMNS]


# -- Trajectory <-> columns + metadata ----------------------------------------------------
def _flatten(T: Array) -> Array:
    return np.concatenate([T[:, :3, 3], T[:, :3, :3].reshape(-1, 9)], axis=1)


def to_columns(traj: Trajectory) -> tuple[list[str], Array, dict[str, Any]]:
    """(column names, values (N, C), metadata) of a trajectory, as both formats store it."""
    if not np.isfinite(traj.T_lab_humerus).all():
        raise ValueError("T_lab_humerus: expected finite poses")
    blocks = [traj.times[:, None], _flatten(traj.T_lab_humerus)]
    names = list(COLUMNS)
    if traj.T_lab_thorax is not None:
        if np.isinf(traj.T_lab_thorax).any():
            raise ValueError("T_lab_thorax: infinite values (NaN marks missing data)")
        blocks.append(_flatten(traj.T_lab_thorax))
        names = list(COLUMNS_WITH_THORAX)
    meta = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "humrep_version": __version__,
        "side": traj.side, "subject": traj.subject, "activity": traj.activity,
        "trial": traj.trial, "source": traj.source, "humerus_length": traj.humerus_length,
        "events": {k: list(v) for k, v in traj.events.items()},
    }
    return names, np.concatenate(blocks, axis=1), meta


def _meta_error(problem: str, key: str, path: Path, line: int | None, expected: str) -> None:
    raise InputFormatError(problem, path=path, line=line, field=key, expected=expected)


def _check_meta(meta: Mapping[str, Any], lines: Mapping[str, int], path: Path) -> None:
    def ln(k: str) -> int | None:
        return lines.get(k)

    if meta.get("format", FORMAT) != FORMAT:
        _meta_error(f"format {meta['format']!r}", "format", path, ln("format"), repr(FORMAT))
    v = meta.get("format_version", FORMAT_VERSION)
    if not isinstance(v, int) or isinstance(v, bool) or v > FORMAT_VERSION or v < 1:
        _meta_error(f"format_version {v!r}", "format_version", path, ln("format_version"),
                    f"an integer from 1 to {FORMAT_VERSION}")
    for key in ("subject", "activity", "trial", "source", "humrep_version"):
        if not isinstance(meta.get(key, ""), str):
            _meta_error(f"{meta[key]!r}", key, path, ln(key), "a JSON string")
    if meta.get("side") not in (None, "right", "left"):
        _meta_error(f"{meta['side']!r}", "side", path, ln("side"), '"right", "left" or null')
    hl = meta.get("humerus_length")
    if hl is not None and (isinstance(hl, bool) or not isinstance(hl, int | float)
                           or not (np.isfinite(hl) and hl > 0)):
        _meta_error(f"{hl!r}", "humerus_length", path, ln("humerus_length"),
                    "a length > 0 m or null")
    ev = meta.get("events", {})
    ok = isinstance(ev, dict) and all(
        isinstance(x, list) and all(isinstance(t, int | float) and not isinstance(t, bool)
                                    for t in x) for x in ev.values())
    if not ok:
        _meta_error("malformed events", "events", path, ln("events"),
                    'a JSON object {"name": [t, ...]} of times in s')


def from_columns(names: Sequence[str], values: Array, meta: Mapping[str, Any], *,
                 path: Path, lines: Sequence[int] | None, header_line: int | None = None,
                 meta_lines: Mapping[str, int] | None = None,
                 side: Side | None = None) -> Trajectory:
    """Trajectory from stored columns; every problem is an InputFormatError.

    ``lines`` are the 1-based text lines of the rows (None for Parquet: rows are then named in
    the message instead).
    """
    _check_meta(meta, meta_lines or {}, path)
    names = list(names)
    dup = sorted({c for c in names if names.count(c) > 1})
    if dup:
        raise InputFormatError(f"duplicate column {dup[0]!r}", path=path, line=header_line,
                               field=dup[0], expected="each column once")
    has_thorax = any(c.startswith("tho_") for c in names)
    want = COLUMNS_WITH_THORAX if has_thorax else COLUMNS
    missing = [c for c in want if c not in names]
    unknown = [c for c in names if c not in want]
    if missing or unknown:
        raise InputFormatError(
            f"missing column {missing[0]!r}" if missing else f"unknown column {unknown[0]!r}",
            path=path, line=header_line, field=(missing or unknown)[0],
            expected=f"columns {', '.join(COLUMNS)} and optionally tho_px ... tho_r33")
    vals = values[:, [names.index(c) for c in want]]
    row_lines = list(lines) if lines is not None else list(range(1, len(vals) + 1))
    try:
        _check_values(vals, want, row_lines, path, has_thorax)
    except InputFormatError as e:
        if lines is None and e.line is not None:  # Parquet: a row, not a line
            raise InputFormatError(f"row {e.line}: {e.problem}", path=path, field=e.field,
                                   expected=e.expected) from None
        raise
    hum = make_pose(vals[:, 4:13].reshape(-1, 3, 3), vals[:, 1:4])
    tho = make_pose(vals[:, 16:25].reshape(-1, 3, 3), vals[:, 13:16]) if has_thorax else None
    file_side = meta.get("side")
    if side is not None and file_side is not None and side != file_side:
        raise InputFormatError(f"file says side {file_side!r}, caller asked for {side!r}",
                               path=path, field="side", expected="the same side")
    try:
        return Trajectory(
            times=vals[:, 0], T_lab_humerus=hum, T_lab_thorax=tho,
            humerus_length=None if meta.get("humerus_length") is None
            else float(meta["humerus_length"]),
            side=file_side if file_side is not None else side,
            subject=meta.get("subject", ""), activity=meta.get("activity", ""),
            trial=meta.get("trial", ""), source=meta.get("source", ""),
            events={k: tuple(v) for k, v in meta.get("events", {}).items()})
    except ValueError as e:
        raise InputFormatError(str(e), path=path) from None


def _check_values(vals: Array, names: list[str], lines: list[int], path: Path,
                  has_thorax: bool) -> None:
    check_finite(vals[:, :13], lines, names[:13], path=path)
    if has_thorax:
        inf = np.isinf(vals[:, 13:])
        if inf.any():
            r, c = np.argwhere(inf)[0]
            raise InputFormatError(f"infinite value {vals[r, 13 + c]!r}", path=path,
                                   line=lines[r], field=names[13 + c],
                                   expected="a finite number or nan (missing)")
    check_increasing(vals[:, 0], lines, "t", path=path)
    check_rotations(vals[:, 4:13].reshape(-1, 3, 3), lines, "hum_r11..hum_r33", path=path)
    if has_thorax:
        check_rotations(vals[:, 16:25].reshape(-1, 3, 3), lines, "tho_r11..tho_r33",
                        path=path, allow_nan=True)


# -- CSV ----------------------------------------------------------------------------------
def _extra(metadata: Mapping[str, str] | None, reserved: Mapping[str, Any]) -> dict[str, str]:
    """Caller metadata (e.g. provenance), checked: string keys and values, no reserved key."""
    extra = dict(metadata or {})
    for k, v in extra.items():
        if not isinstance(k, str) or not k or any(ch in k for ch in ":\r\n") or k in reserved \
                or k == PARQUET_KEY.decode():
            raise ValueError(f"metadata: key {k!r} is reserved or not a plain name")
        if not isinstance(v, str):
            raise ValueError(f"metadata[{k!r}]: expected a string, got {type(v).__name__}")
    return extra


def write_csv(traj: Trajectory, path: str | Path, *,
              metadata: Mapping[str, str] | None = None) -> None:
    """Write ``traj`` as our CSV: ``# key: JSON`` metadata lines, a header, repr floats.

    ``metadata`` adds caller entries (string values, e.g. provenance) as further ``# key:``
    lines; readers ignore keys they do not know.
    """
    names, vals, meta = to_columns(traj)
    meta = {**meta, **_extra(metadata, meta)}
    head = "".join(f"# {k}: {json.dumps(v)}\n" for k, v in meta.items())
    body = "".join(",".join(map(repr, row)) + "\n" for row in vals.tolist())
    with atomic_write(path, newline="") as fh:
        fh.write(head + ",".join(names) + "\n" + body)


def read_csv(path: str | Path, *, side: Side | None = None) -> Trajectory:
    """Read our CSV (see the module docstring)."""
    path = Path(path)
    lines = split_lines(read_text(path))
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise InputFormatError("empty file", path=path,
                               expected="'# key: value' lines, a column header, data rows")
    meta: dict[str, Any] = {}
    meta_lines: dict[str, int] = {}
    k = 0
    while k < len(lines) and lines[k].startswith("#"):
        body = lines[k][1:].strip()
        if body:
            key, sep, value = body.partition(":")
            key = key.strip()
            if not sep or not key:
                raise InputFormatError("comment is not 'key: value'", path=path, line=k + 1,
                                       expected="'# key: JSON value'")
            try:
                meta[key] = json.loads(value)
            except (ValueError, RecursionError):
                raise InputFormatError("value is not JSON", path=path, line=k + 1, field=key,
                                       expected='a JSON value (strings in "quotes")') from None
            meta_lines[key] = k + 1
        k += 1
    if k == len(lines):
        raise InputFormatError("no column header", path=path, line=k,
                               expected=f"a header line {','.join(COLUMNS)}[,tho_...]")
    header_line = k + 1
    names = [c.strip() for c in lines[k].split(",")]
    rows, numbers = [], []
    for n, ln in enumerate(lines[k + 1:], start=k + 2):
        cells = ln.split(",")
        if len(cells) != len(names):
            raise InputFormatError(
                f"{len(cells)} columns" if ln.strip() else "empty line", path=path, line=n,
                expected=f"{len(names)} comma-separated columns (header, line {header_line})")
        rows.append(cells)
        numbers.append(n)
    vals = parse_rows(rows, numbers, names, path=path).reshape(len(rows), len(names))
    return from_columns(names, vals, meta, path=path, lines=numbers, header_line=header_line,
                        meta_lines=meta_lines, side=side)


# -- Parquet ------------------------------------------------------------------------------
def float64_column(values: ArrayLike):
    """A float64 Arrow array of ``values`` (NaN stays NaN, not null), built from the buffer:
    ``pyarrow.array`` would import pandas (≈ 0.35 s of every command's start) to check whether
    ``values`` is a pandas object."""
    import pyarrow as pa

    x = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    return pa.Array.from_buffers(pa.float64(), len(x), [None, pa.py_buffer(x)])


def float64_values(column) -> Array:
    """A (chunked) Arrow numeric column as a float64 numpy vector (nulls: NaN). float64 chunks
    without nulls are read from their buffer: ``to_numpy`` would import pandas (≈ 0.35 s)."""
    import pyarrow as pa

    parts = []
    for chunk in getattr(column, "chunks", [column]):
        if chunk.null_count == 0 and pa.types.is_float64(chunk.type):
            parts.append(np.frombuffer(chunk.buffers()[1], dtype=np.float64, count=len(chunk),
                                       offset=chunk.offset * 8))
        else:
            parts.append(chunk.to_numpy(zero_copy_only=False).astype(float))
    return np.concatenate(parts) if parts else np.zeros(0)


def read_parquet_table(path: str | Path, columns: Sequence[str] | None = None):
    """The Arrow table of a Parquet file (``columns``: only those), read without
    ``pyarrow.dataset`` (which ``pyarrow.parquet.read_table`` imports, with pandas)."""
    import pyarrow.parquet as pq

    with pq.ParquetFile(path) as f:
        return f.read(columns=None if columns is None else list(columns))


def write_parquet(traj: Trajectory, path: str | Path, *,
                  metadata: Mapping[str, str] | None = None) -> None:
    """Write ``traj`` as Parquet: float64 columns, metadata JSON under schema key ``humrep``.

    ``metadata`` adds caller entries (string values) as further schema-metadata keys.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    names, vals, meta = to_columns(traj)
    extra = _extra(metadata, meta)
    table = pa.table({n: float64_column(vals[:, i]) for i, n in enumerate(names)})
    table = table.replace_schema_metadata(
        {PARQUET_KEY: json.dumps(meta).encode(),
         **{k.encode(): v.encode() for k, v in extra.items()}})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def read_parquet(path: str | Path, *, side: Side | None = None) -> Trajectory:
    """Read our Parquet file (see the module docstring)."""
    import pyarrow as pa

    path = Path(path)
    if not path.is_file():
        raise InputFormatError("no such file", path=path)
    try:
        table = read_parquet_table(path)
    except (pa.ArrowException, OSError, ValueError) as e:
        raise InputFormatError(f"not a readable Parquet file ({e})", path=path) from None
    raw = (table.schema.metadata or {}).get(PARQUET_KEY)
    if raw is None:
        raise InputFormatError("no 'humrep' schema metadata", path=path,
                               expected="a file written by humrep_lab")
    try:
        meta = json.loads(raw)
    except (ValueError, RecursionError):
        raise InputFormatError("schema metadata 'humrep' is not JSON", path=path) from None
    if not isinstance(meta, dict):
        raise InputFormatError("schema metadata 'humrep' is not a JSON object", path=path)
    cols = []
    for name in table.column_names:
        col = table.column(name)
        if not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type)):
            raise InputFormatError(f"column type {col.type}", path=path, field=name,
                                   expected="float64")
        cols.append(float64_values(col))
    vals = np.stack(cols, axis=1) if cols else np.zeros((table.num_rows, 0))
    return from_columns(table.column_names, vals, meta, path=path, lines=None, side=side)
