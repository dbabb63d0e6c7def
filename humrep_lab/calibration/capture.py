"""Frame-calibration captures: what the robot and the tracker recorded, in one Parquet file.

One row per tracker frame taken while the robot rested at a station of the motion plan:

- ``station`` (int, 0-based station of the plan), ``t`` (s, the tracker's clock:
  frame number / frame rate);
- ``q1..q6``: the robot joints at that station (rad, URDF convention), the median of the
  controller's joint stream over the rest;
- ``hs_px hs_py hs_pz`` (m) and ``hs_r11 … hs_r33`` (row-major): the hemisphere pose
  ``T_OT_HS`` as the tracker reported it (NaN when undetermined);
- ``m<k>_x m<k>_y m<k>_z`` for k = 0..K−1: the hemisphere's markers in OT (m, NaN if unseen).

Schema metadata ``humrep`` (JSON): ``format`` ("humrep.calibration.capture"), ``version``,
``markers_HS`` (K × 3 body definition, m), ``source`` (e.g. "sim", "lab"), ``settings`` of the
capture, and for simulated captures nothing of the truth (that is written beside it, by the
simulator's caller). Recomputing a calibration from a capture needs nothing else.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from humrep_lab import __version__
from humrep_lab.errors import InputFormatError
from humrep_lab.fileio import atomic_path, json_safe

Array = NDArray[np.float64]

FORMAT = "humrep.calibration.capture"
PARQUET_KEY = b"humrep"
_POSE = ("hs_px", "hs_py", "hs_pz", *(f"hs_r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)))


@dataclass(frozen=True, eq=False)
class FrameCapture:
    """Captured observations for the frame identification (see the module docstring).

    ``station`` (N,) int; ``t`` (N,) s; ``q`` (N, 6) rad URDF; ``T_OT_HS`` (N, 4, 4) m;
    ``markers_OT`` (N, K, 3) m or None; ``markers_HS`` (K, 3) m or None.
    """

    station: NDArray[np.int64]
    t: Array
    q: Array
    T_OT_HS: Array
    markers_OT: Array | None = None
    markers_HS: Array | None = None
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.station)
        if self.q.shape != (n, 6) or self.T_OT_HS.shape != (n, 4, 4) or self.t.shape != (n,):
            raise ValueError(f"FrameCapture: inconsistent shapes station {self.station.shape}, "
                             f"t {self.t.shape}, q {self.q.shape}, T_OT_HS {self.T_OT_HS.shape}")
        if (self.markers_OT is None) != (self.markers_HS is None):
            raise ValueError("FrameCapture: markers_OT and markers_HS go together")
        if self.markers_OT is not None and self.markers_HS is not None and (
                self.markers_OT.shape != (n, len(self.markers_HS), 3)):
            raise ValueError(f"FrameCapture: markers_OT {self.markers_OT.shape} does not match "
                             f"{n} rows and markers_HS {self.markers_HS.shape}")

    def __len__(self) -> int:
        return len(self.station)

    @property
    def n_stations(self) -> int:
        return len(np.unique(self.station))


def write_capture(capture: FrameCapture, path: str | Path, settings: dict | None = None) -> Path:
    """Write ``capture`` as Parquet (atomically) and return the path."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols: dict[str, pa.Array] = {
        "station": pa.array(capture.station.astype(np.int64)),
        "t": pa.array(capture.t.astype(float))}
    for k in range(6):
        cols[f"q{k + 1}"] = pa.array(capture.q[:, k].astype(float))
    T = capture.T_OT_HS
    vals = np.column_stack([T[:, :3, 3], T[:, :3, :3].reshape(-1, 9)])
    for i, name in enumerate(_POSE):
        cols[name] = pa.array(vals[:, i])
    if capture.markers_OT is not None:
        for k in range(capture.markers_OT.shape[1]):
            for a, axis in enumerate("xyz"):
                cols[f"m{k}_{axis}"] = pa.array(capture.markers_OT[:, k, a])
    meta = {"format": FORMAT, "version": __version__, "source": capture.source,
            "markers_HS": capture.markers_HS, "settings": settings or {}, **capture.meta}
    table = pa.table(cols).replace_schema_metadata(
        {PARQUET_KEY: json.dumps(json_safe(meta)).encode()})
    path = Path(path)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


def read_capture(path: str | Path) -> FrameCapture:
    """Read a capture written by :func:`write_capture`; errors name the file and the field."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.is_file():
        raise InputFormatError("no such file", path=path)
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise InputFormatError(f"not a readable Parquet file ({exc})", path=path) from None
    try:
        meta = json.loads((table.schema.metadata or {}).get(PARQUET_KEY, b"null"))
    except ValueError:
        meta = None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise InputFormatError("not a calibration capture", path=path, field="humrep metadata",
                               expected=f'format "{FORMAT}"')
    names = set(table.column_names)
    need = ["station", "t", *(f"q{k}" for k in range(1, 7)), *_POSE]
    for name in need:
        if name not in names:
            raise InputFormatError("column missing", path=path, field=name)

    def col(name: str) -> Array:
        c = table.column(name)
        if not (pa.types.is_floating(c.type) or pa.types.is_integer(c.type)):
            raise InputFormatError(f"column type {c.type}", path=path, field=name,
                                   expected="numbers")
        return c.to_numpy(zero_copy_only=False).astype(float)

    station = col("station")
    if not np.isfinite(station).all() or np.any(station < 0):
        raise InputFormatError("station numbers must be integers >= 0", path=path,
                               field="station")
    q = np.column_stack([col(f"q{k}") for k in range(1, 7)])
    if not np.isfinite(q).all():
        row = int(np.flatnonzero(~np.isfinite(q).all(axis=1))[0])
        raise InputFormatError(f"joints not finite in row {row}", path=path, field="q1..q6")
    pose = np.column_stack([col(c) for c in _POSE])
    n = len(station)
    T = np.zeros((n, 4, 4))
    T[:, :3, 3] = pose[:, :3]
    T[:, :3, :3] = pose[:, 3:].reshape(n, 3, 3)
    T[:, 3, 3] = 1.0
    markers_HS = meta.get("markers_HS")
    markers_OT = None
    if markers_HS is not None:
        P = np.asarray(markers_HS, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3:
            raise InputFormatError(f"markers_HS shape {P.shape}", path=path,
                                   field="markers_HS", expected="(K, 3) metres")
        try:
            markers_OT = np.stack([np.column_stack([col(f"m{k}_{a}") for a in "xyz"])
                                   for k in range(len(P))], axis=1)
        except KeyError as exc:
            raise InputFormatError("marker column missing", path=path, field=str(exc)) from None
        markers_HS = P
    rest = {k: v for k, v in meta.items()
            if k not in ("format", "version", "source", "markers_HS")}
    return FrameCapture(station=station.astype(np.int64), t=col("t"), q=q, T_OT_HS=T,
                        markers_OT=markers_OT, markers_HS=markers_HS,
                        source=str(meta.get("source", "")), meta=rest)
