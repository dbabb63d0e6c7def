"""Shared parsing helpers of the text readers: every problem becomes an InputFormatError.

Line numbers are 1-based as in an editor (lines split at ``\\n``, a trailing ``\\r`` dropped).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import is_rigid

Array = NDArray[np.float64]

#: Tolerance of the rigidity check on rotations read from text: max |R^T R - I| and |det R - 1|.
#: Loose enough for exports printed with 6 decimals (error ~1e-6), tight enough to reject a
#: wrong layout (a transposed or shuffled matrix fails by O(1)).
RIGID_TOL = 1e-4

_NUMBER = re.compile(r"[+-]?(\d+\.?\d*([eE][+-]?\d+)?|\.\d+([eE][+-]?\d+)?|nan|inf|infinity)",
                     re.IGNORECASE)


def read_text(path: str | Path) -> str:
    """The file's text (UTF-8, with BOM, else Latin-1); missing/unreadable/binary -> error."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise InputFormatError("no such file", path=p) from None
    except IsADirectoryError:
        raise InputFormatError("is a directory", path=p, expected="a file") from None
    except OSError as e:
        raise InputFormatError(f"cannot read file ({e.strerror})", path=p) from None
    if b"\x00" in data:
        raise InputFormatError("contains NUL bytes (a binary file?)", path=p,
                               expected="a text file")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return data.decode("latin-1")  # Windows exports (Visual3D) put cp1252 paths in headers


def split_lines(text: str) -> list[str]:
    """Lines of ``text`` split at ``\\n`` with a trailing ``\\r`` removed (index + 1 = line)."""
    return [ln[:-1] if ln.endswith("\r") else ln for ln in text.split("\n")]


def to_float(cell: str, *, path: Path | str, line: int | None, field: str) -> float:
    """One number from a cell (surrounding blanks allowed); anything else -> InputFormatError."""
    s = cell.strip()
    if not _NUMBER.fullmatch(s):
        shown = s if len(s) <= 20 else s[:17] + "..."
        raise InputFormatError(f"not a number: {shown!r}" if s else "empty cell",
                               path=path, line=line, field=field, expected="a number")
    return float(s)


def parse_rows(
    rows: Sequence[Sequence[str]],
    lines: Sequence[int],
    fields: Sequence[str],
    *,
    path: Path | str,
    allow_empty: bool = False,
) -> Array:
    """Numbers (N, len(fields)) from cells; empty cells are NaN only if ``allow_empty``."""
    out = np.empty((len(rows), len(fields)))
    for r, (cells, ln) in enumerate(zip(rows, lines, strict=True)):
        for c, cell in enumerate(cells):
            if allow_empty and not cell.strip():
                out[r, c] = np.nan
            else:
                out[r, c] = to_float(cell, path=path, line=ln, field=fields[c])
    return out


def check_finite(values: Array, lines: Sequence[int], fields: Sequence[str], *,
                 path: Path | str) -> None:
    """Raise on the first NaN/inf cell, naming its line and column."""
    bad = ~np.isfinite(values)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise InputFormatError(f"non-finite value {values[r, c]!r}", path=path,
                               line=int(lines[r]), field=fields[c], expected="a finite number")


def check_rotations(R: Array, lines: Sequence[int], field: str, *, path: Path | str,
                    allow_nan: bool = False) -> None:
    """Raise on the first rotation (N, 3, 3) that is not rigid within :data:`RIGID_TOL`.

    With ``allow_nan`` a rotation containing NaN counts as missing and is not checked.
    """
    if len(R) == 0:
        return
    T = np.zeros((len(R), 4, 4))
    T[:, :3, :3] = R
    T[:, 3, 3] = 1.0
    with np.errstate(all="ignore"):
        ok = is_rigid(T, tol=RIGID_TOL)
    if allow_nan:
        ok |= np.isnan(R).any(axis=(1, 2))
    if not ok.all():
        r = int(np.flatnonzero(~ok)[0])
        Rr = R[r]
        with np.errstate(all="ignore"):
            err = float(np.abs(Rr.T @ Rr - np.eye(3)).max()) if np.isfinite(Rr).all() else np.nan
            det = float(np.linalg.det(Rr)) if np.isfinite(Rr).all() else np.nan
        raise InputFormatError(
            f"not a rotation matrix (max |R^T R - I| = {err:.3g}, det = {det:.6g})",
            path=path, line=int(lines[r]), field=field,
            expected=f"orthonormal with det +1 within {RIGID_TOL:g}")


def check_increasing(times: Array, lines: Sequence[int], field: str, *,
                     path: Path | str) -> None:
    """Raise at the first time that does not increase strictly."""
    if len(times) < 2:
        return
    bad = np.flatnonzero(~(np.diff(times) > 0))
    if len(bad):
        r = int(bad[0]) + 1
        raise InputFormatError(
            f"time {times[r]!r} s does not increase (previous {times[r - 1]!r} s)",
            path=path, line=int(lines[r]), field=field, expected="strictly increasing times")
