"""Tracker frames as a Parquet table (until the MCAP recorder of ``recording/`` exists).

One row per frame: ``frame`` (tracker frame number, the capture clock), ``t_device_s``,
``t_host_s`` (``time.monotonic`` at receipt), ``frame_flags``; per marker i ``m{i}_x m{i}_y
m{i}_z`` (m, tracker frame OT; NaN where missing) and ``m{i}_flags``; per rigid body B
``B_r11 … B_r33`` (rotation OT←B, row-major), ``B_px B_py B_pz`` (m), ``B_rms_m``, ``B_n``
(markers used). The schema-metadata key ``humrep`` holds JSON: format, version, the collection
settings, the source (driver or simulator) and caller entries.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from humrep_lab import __version__
from humrep_lab.errors import InputFormatError
from humrep_lab.fileio import atomic_path, json_safe
from instruments.optotrak.interface import TrackerFrame, TrackerSettings

FORMAT = "humrep-tracker-frames"
KEY = b"humrep"
_R = [f"r{i}{j}" for i in range(1, 4) for j in range(1, 4)]


def settings_dict(s: TrackerSettings) -> dict[str, Any]:
    return {"n_markers": s.n_markers, "frame_rate_hz": s.frame_rate_hz,
            "marker_rate_hz": s.marker_rate_hz, "duty_cycle": s.duty_cycle,
            "voltage": s.voltage,
            "rigid_bodies": [{"name": b.name, "first_marker": b.first_marker,
                              "markers_body_m": np.asarray(b.markers_body_m).tolist()}
                             for b in s.rigid_bodies]}


def frames_columns(frames: Sequence[TrackerFrame], settings: TrackerSettings
                   ) -> dict[str, np.ndarray]:
    """The table's columns from frames (stacked once, then sliced per column)."""
    n, m = len(frames), settings.n_markers
    cols: dict[str, np.ndarray] = {
        "frame": np.array([f.frame_number for f in frames], dtype=np.int64),
        "t_device_s": np.array([f.t_device_s for f in frames], dtype=float),
        "t_host_s": np.array([f.t_host_s for f in frames], dtype=float),
        "frame_flags": np.array([f.frame_flags for f in frames], dtype=np.int32),
    }
    X = np.array([f.markers_m for f in frames], dtype=float).reshape(n, m, 3)
    F = np.array([f.marker_flags for f in frames], dtype=np.uint8).reshape(n, m)
    for i in range(m):
        for a, axis in enumerate("xyz"):
            cols[f"m{i}_{axis}"] = X[:, i, a]
        cols[f"m{i}_flags"] = F[:, i]
    for b in settings.rigid_bodies:
        T = np.array([f.bodies[b.name].T_OT_body for f in frames], dtype=float).reshape(n, 4, 4)
        for k, name in enumerate(_R):
            cols[f"{b.name}_{name}"] = T[:, k // 3, k % 3]
        for a, axis in enumerate("xyz"):
            cols[f"{b.name}_p{axis}"] = T[:, a, 3]
        cols[f"{b.name}_rms_m"] = np.array([f.bodies[b.name].rms_error_m for f in frames])
        cols[f"{b.name}_n"] = np.array([f.bodies[b.name].n_markers_used for f in frames],
                                       dtype=np.int32)
    return cols


def write_frames(path: str | Path, frames: Sequence[TrackerFrame], settings: TrackerSettings,
                 metadata: Mapping[str, Any] | None = None) -> None:
    """Write frames as Parquet, atomically, with settings and version in the metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = frames_columns(frames, settings)
    meta = {"format": FORMAT, "humrep_lab_version": __version__,
            "settings": settings_dict(settings), **dict(metadata or {})}
    table = pa.table(cols).replace_schema_metadata(
        {KEY: json.dumps(json_safe(meta), allow_nan=False).encode()})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def read_frames(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Columns and metadata of a frames file."""
    import pyarrow.parquet as pq

    path = Path(path)
    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as exc:
        raise InputFormatError(f"not a readable Parquet file ({exc})", path=path) from exc
    raw = (table.schema.metadata or {}).get(KEY)
    meta = json.loads(raw) if raw else {}
    if meta.get("format") != FORMAT:
        raise InputFormatError("not a tracker frames file", path=path, field="humrep.format",
                               expected=FORMAT)
    return {c: table.column(c).to_numpy() for c in table.column_names}, meta


def body_poses(cols: Mapping[str, np.ndarray], body: str) -> np.ndarray:
    """A rigid body's poses ``T_OT_body`` (N, 4, 4) back from a frames table's columns (NaN
    where it was undetermined); the inverse of :func:`frames_columns` for one body."""
    missing = [c for c in (*(f"{body}_{r}" for r in _R), f"{body}_px") if c not in cols]
    if missing:
        raise InputFormatError(f"no rigid body {body!r} in the frames table",
                               field=missing[0], expected=f"{body}_r11 … {body}_pz columns")
    n = len(cols[f"{body}_px"])
    T = np.zeros((n, 4, 4))
    for k, name in enumerate(_R):
        T[:, k // 3, k % 3] = cols[f"{body}_{name}"]
    for a, axis in enumerate("xyz"):
        T[:, a, 3] = cols[f"{body}_p{axis}"]
    T[:, 3, 3] = 1.0
    return T
