"""The Visual3D export of the AADL dataset, ``<trial>._V3D.c3d.txt`` (seed_pipeline.md §1.1).

Layout: tab-separated text, **5 header rows** (Visual3D's file / signal name / signal type /
folder / ``ITEM``-component rows), then one row per frame. Column 1 is the frame number; the data
columns after it are (1-based, frame column not counted):

====== =====================================================================================
1-3    humerus origin (glenohumeral centre) in the lab, m
4-12   humerus rotation R_lab_humerus, **column-major** (R11 R21 R31 R12 ... R33)
13-21  thorax rotation R_lab_thorax, same layout (all cells empty: no thorax)
22     humerus length, m (first non-empty, non-zero cell; optional)
23...  event columns: event times in s down the column, empty cells after the last event
====== =====================================================================================

The file carries no sampling period. Times are ``(frame - 1) / rate_hz`` (so frame 1 is t = 0 s,
the seed's ``idx = floor(t / period + 1)``), with ``rate_hz`` defaulting to
:data:`DEFAULT_RATE_HZ` = 200 Hz: the AADL trials were recorded with Vicon at 200 Hz, a 5 ms
period (Aliaj et al. 2020, §2.1 and §2.6). Without frame numbers the row index is used.

Events are named by their signal name (header row 2; ``event<k>`` if blank). When the activity
is known from the file name and no ``start``/``end`` events exist, they are derived as the seed's
``readV3DExport`` does (§13): JJ_free/JO_free first and last time of column 23; JL/IR90 the first
cell of columns 23 and 24.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from humrep_lab.errors import InputFormatError
from humrep_lab.fileio import atomic_write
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

DEFAULT_RATE_HZ = 200.0
HEADER_ROWS = 5
N_FIXED = 21          # position (3) + humerus rotation (9) + thorax rotation (9)
LENGTH_COL = 21       # 0-based data column of the humerus length
FIRST_EVENT_COL = 22  # 0-based data column of the first event column

ACTIVITIES = ("JJ_free", "IR90", "JO_free", "JL")  # the seed's search order (fileNameParser)

_POS = [f"hum_p{a}" for a in "xyz"]
_HUM = [f"hum_R{r}{c}" for c in "123" for r in "123"]
_THO = [f"tho_R{r}{c}" for c in "123" for r in "123"]


def parse_trial_name(name: str) -> tuple[str, str, str]:
    """(subject, activity, trial) from a file name, as the seed's ``fileNameParser`` (§1.2).

    The first of ``JJ_free``, ``IR90``, ``JO_free``, ``JL`` (case-insensitive) is the activity
    (returned in that canonical spelling); the subject is the 3 characters ending one before it,
    the trial the 2 characters after it (past one ``_``). Unknown parts are ``""``.

    >>> parse_trial_name("UEK_015_JJ_free_01._V3D.c3d.txt")
    ('015', 'JJ_free', '01')
    """
    base = Path(name).name
    low = base.lower()
    for act in ACTIVITIES:
        m = low.find(act.lower())
        if m < 0:
            continue
        subject = base[max(m - 4, 0): max(m - 1, 0)]
        rest = base[m + len(act):]
        if rest.startswith("_"):
            rest = rest[1:]
        trial = rest[:2] if re.fullmatch(r"[0-9A-Za-z]{2}", rest[:2]) else ""
        return subject, act, trial
    return "", "", ""


def _derived_window(activity: str, columns: list[list[float]]) -> dict[str, tuple[float, ...]]:
    """``start``/``end`` events by the seed's per-activity rule (§13), if the data allow it."""
    if not columns or not columns[0]:
        return {}
    if activity in ("JJ_free", "JO_free"):
        return {"start": (columns[0][0],), "end": (columns[0][-1],)}
    if activity in ("JL", "IR90") and len(columns) > 1 and columns[1]:
        return {"start": (columns[0][0],), "end": (columns[1][0],)}
    return {}


def read_v3d(path: str | Path, *, rate_hz: float | None = None,
             side: Side | None = None) -> Trajectory:
    """Read a Visual3D export into a Trajectory (lab frame, m, s); see the module docstring."""
    path = Path(path)
    rate = DEFAULT_RATE_HZ if rate_hz is None else float(rate_hz)
    if not (np.isfinite(rate) and rate > 0):
        raise InputFormatError(f"rate_hz = {rate_hz!r}", path=path, field="rate_hz",
                               expected="a finite rate > 0 Hz")
    lines = split_lines(read_text(path))
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise InputFormatError("empty file", path=path,
                               expected=f"{HEADER_ROWS} header rows and one row per frame")
    if len(lines) <= HEADER_ROWS:
        raise InputFormatError(f"only {len(lines)} line(s): no frame rows", path=path,
                               line=len(lines),
                               expected=f"{HEADER_ROWS} header rows, then one row per frame")
    header = [ln.split("\t") for ln in lines[:HEADER_ROWS]]
    ncol = max(len(_strip_trailing(h)) for h in header)
    if ncol < 1 + N_FIXED:
        raise InputFormatError(
            f"{ncol} tab-separated header columns", path=path, line=HEADER_ROWS,
            expected=f"at least {1 + N_FIXED} (frame, humerus position and rotation, thorax "
                     "rotation)")
    names = header[1] + [""] * (ncol - len(header[1]))
    rows: list[list[str]] = []
    line_numbers: list[int] = []
    for k, ln in enumerate(lines[HEADER_ROWS:], start=HEADER_ROWS + 1):
        if not ln.strip():
            raise InputFormatError("empty line inside the data", path=path, line=k,
                                   expected="one tab-separated row per frame")
        cells = ln.split("\t")
        if len(cells) > ncol:
            extra = [c for c in cells[ncol:] if c.strip()]
            if extra:
                raise InputFormatError(f"{len(_strip_trailing(cells))} columns", path=path,
                                       line=k, expected=f"at most {ncol} columns (header)")
            cells = cells[:ncol]
        if len(cells) < 1 + N_FIXED:
            raise InputFormatError(f"{len(cells)} columns", path=path, line=k,
                                   expected=f"at least {1 + N_FIXED} tab-separated columns")
        rows.append(cells + [""] * (ncol - len(cells)))
        line_numbers.append(k)

    fields = ["frame", *_POS, *_HUM, *_THO]
    fields += ["humerus_length"] + [
        names[1 + j].strip() or f"event{j - FIRST_EVENT_COL + 1}"
        for j in range(FIRST_EVENT_COL, ncol - 1)]
    fields = fields[:ncol]
    vals = parse_rows(rows, line_numbers, fields, path=path, allow_empty=True)
    empty = np.array([[not c.strip() for c in r] for r in rows], dtype=bool).reshape(vals.shape)
    data, data_empty = vals[:, 1:], empty[:, 1:]
    n = len(data)

    # humerus: every cell present and finite
    hum_fields = fields[1:13]
    if data_empty[:, :12].any():
        r, c = np.argwhere(data_empty[:, :12])[0]
        raise InputFormatError("empty cell", path=path, line=line_numbers[r],
                               field=hum_fields[c], expected="a number")
    check_finite(data[:, :12], line_numbers, hum_fields, path=path)
    R_h = data[:, 3:12].reshape(n, 3, 3).transpose(0, 2, 1)  # column-major -> R[i, row, col]
    check_rotations(R_h, line_numbers, "hum_R11..hum_R33", path=path)

    # thorax: all empty/NaN/zero -> absent; otherwise every cell present, finite and rigid
    tho = data[:, 12:21]
    tho_missing = data_empty[:, 12:21] | np.isnan(tho)
    T_tho = None
    if not (tho_missing.all() or np.all(np.where(tho_missing, 0.0, tho) == 0.0)):
        if data_empty[:, 12:21].any():
            r, c = np.argwhere(data_empty[:, 12:21])[0]
            raise InputFormatError("empty cell", path=path, line=line_numbers[r],
                                   field=_THO[c], expected="a number (or no thorax at all)")
        check_finite(tho, line_numbers, _THO, path=path)
        R_t = tho.reshape(n, 3, 3).transpose(0, 2, 1)
        check_rotations(R_t, line_numbers, "tho_R11..tho_R33", path=path)
        T_tho = make_pose(R_t, np.full((n, 3), np.nan))

    # frame numbers -> times
    frames = vals[:, 0]
    if empty[:, 0].all():
        times = np.arange(n) / rate
    else:
        if empty[:, 0].any():
            r = int(np.flatnonzero(empty[:, 0])[0])
            raise InputFormatError("empty cell", path=path, line=line_numbers[r],
                                   field="frame", expected="a frame number on every row")
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(frames) | (frames != np.round(frames))
        if bad.any():
            r = int(np.flatnonzero(bad)[0])
            raise InputFormatError(f"frame number {frames[r]!r}", path=path,
                                   line=line_numbers[r], field="frame",
                                   expected="an integer frame number")
        check_increasing(frames, line_numbers, "frame", path=path)
        times = (frames - 1.0) / rate

    # humerus length: the non-empty, non-zero cells (the seed keeps only those)
    length = None
    if data.shape[1] > LENGTH_COL:
        col = data[:, LENGTH_COL]
        present = ~data_empty[:, LENGTH_COL] & (col != 0)
        if present.any():
            check_finite(col[present][:, None], [line_numbers[i] for i in
                                                 np.flatnonzero(present)],
                         ["humerus_length"], path=path)
            vals_l = col[present]
            first = int(np.flatnonzero(present)[0])
            if vals_l.min() <= 0:
                r = int(np.flatnonzero(present & (col <= 0))[0])
                raise InputFormatError(f"humerus length {col[r]!r} m", path=path,
                                       line=line_numbers[r], field="humerus_length",
                                       expected="a length > 0 m")
            if vals_l.max() - vals_l.min() > 1e-3:
                raise InputFormatError(
                    f"humerus lengths from {vals_l.min():g} to {vals_l.max():g} m", path=path,
                    line=line_numbers[first], field="humerus_length",
                    expected="one value (all non-empty cells within 1 mm)")
            length = float(vals_l[0])

    # events
    events: dict[str, tuple[float, ...]] = {}
    columns: list[list[float]] = []
    for j in range(FIRST_EVENT_COL, data.shape[1]):
        present = ~data_empty[:, j]
        ev = data[present, j]
        check_finite(ev[:, None], [line_numbers[i] for i in np.flatnonzero(present)],
                     [fields[1 + j]], path=path)
        name = fields[1 + j]
        base, k = name, 2
        while name in events:
            name, k = f"{base}_{k}", k + 1
        events[name] = tuple(float(x) for x in ev)
        columns.append(list(events[name]))
    subject, activity, trial = parse_trial_name(path.name)
    if "start" not in events and "end" not in events:
        events.update(_derived_window(activity, columns))
    try:
        return Trajectory(times=times, T_lab_humerus=make_pose(R_h, data[:, :3]),
                          T_lab_thorax=T_tho, humerus_length=length, side=side,
                          subject=subject, activity=activity, trial=trial, source=path.name,
                          events=events)
    except ValueError as e:  # e.g. a bad side argument
        raise InputFormatError(str(e), path=path) from None


def _strip_trailing(cells: list[str]) -> list[str]:
    k = len(cells)
    while k > 0 and not cells[k - 1].strip():
        k -= 1
    return cells[:k]


def write_v3d(traj: Trajectory, path: str | Path, *,
              rate_hz: float = DEFAULT_RATE_HZ) -> None:
    """Write ``traj`` in the Visual3D export layout (floats at repr precision).

    Frame numbers are ``round(t * rate_hz) + 1`` and must fall on integers (within 1e-6 frame).
    The thorax translation is not stored (the export has none). Events are written in their
    order, one column each. Raises ``ValueError`` for what the layout cannot hold.
    """
    path = Path(path)
    n = len(traj)
    if n == 0:
        raise ValueError("write_v3d: the trajectory has no frames")
    f = traj.times * rate_hz
    frames = np.round(f)
    if np.abs(f - frames).max() > 1e-6:
        raise ValueError(f"times: not on the frame grid of {rate_hz} Hz (resample first)")
    T = traj.T_lab_humerus
    if not np.isfinite(T).all():
        raise ValueError("T_lab_humerus: expected finite poses")
    cols: list[list[str]] = [[str(int(x) + 1) for x in frames]]
    cols += [[repr(x) for x in T[:, k, 3].tolist()] for k in range(3)]
    cols += [[repr(x) for x in T[:, r, c].tolist()] for c in range(3) for r in range(3)]
    if traj.T_lab_thorax is not None:
        Rt = traj.T_lab_thorax[:, :3, :3]
        if not np.isfinite(Rt).all():
            raise ValueError("T_lab_thorax: the export needs a finite thorax rotation per frame")
        cols += [[repr(x) for x in Rt[:, r, c].tolist()] for c in range(3) for r in range(3)]
    else:
        cols += [[""] * n for _ in range(9)]
    cols.append([repr(float(traj.humerus_length))] + [""] * (n - 1)
                if traj.humerus_length is not None else [""] * n)
    for name, ts in traj.events.items():
        if len(ts) > n:
            raise ValueError(f"events[{name!r}]: {len(ts)} times do not fit in {n} rows")
        if not name.strip() or any(ch in name for ch in "\t\r\n"):
            raise ValueError(f"events: name {name!r} cannot be a Visual3D column name")
        cols.append([repr(float(x)) for x in ts] + [""] * (n - len(ts)))
    n_ev = len(traj.events)
    src = re.sub(r"[\t\r\n]", " ", traj.source or path.name)
    header = [
        [""] + [src] * (len(cols) - 1),
        [""] + ["HUM_PROX"] * 3 + ["HUM_ROT"] * 9 + ["THX_ROT"] * 9 + ["HUM_LENGTH"]
        + list(traj.events),
        [""] + ["LINK_MODEL_BASED"] * 21 + ["METRIC"] + ["EVENT_LABEL"] * n_ev,
        [""] + ["ORIGINAL"] * (len(cols) - 1),
        ["ITEM", "X", "Y", "Z"] + [str(k) for k in range(9)] * 2 + ["X"] * (1 + n_ev),
    ]
    body = ["\t".join(row) for row in zip(*cols, strict=True)]
    with atomic_write(path, newline="") as fh:
        fh.write("\n".join(["\t".join(h) for h in header] + body) + "\n")
