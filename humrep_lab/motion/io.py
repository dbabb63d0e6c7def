"""Read and write a Trajectory by file name: one entry point for every motion format.

========================== ======================================================= =========
name                       format                                                  write
========================== ======================================================= =========
``*.smoothFrames.txt``     reference pipeline desired humerus frames (§1.3)        yes
``*._V3D.c3d.txt``, ``.txt`` Visual3D export of the AADL dataset (§1.1)              no
``*.csv``                  our CSV (``formats.table``)                             yes
``*.parquet``              our Parquet (``formats.table``)                         yes
``*.amc``                  ASF/AMC skeleton (the ``.asf`` is found beside it)      no
``*.c3d``                  C3D markers                                             no
========================== ======================================================= =========
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Mapping
from pathlib import Path

from humrep_lab.errors import InputFormatError
from humrep_lab.motion.trajectory import Side, Trajectory

READ_KINDS = ".smoothFrames.txt, ._V3D.c3d.txt or other .txt (Visual3D export), .csv, .parquet, " \
             ".amc, .c3d"
WRITE_KINDS = ".smoothFrames.txt, .csv, .parquet"


def _kind(path: Path) -> str:
    name = path.name.lower()
    if name.endswith(".smoothframes.txt"):
        return "smoothFrames"
    if re.search(r"\.joints\w*\.txt$", name):  # .joints, .jointsS0, .jointsTrajOpt, ...
        return "joints"
    for ext in (".txt", ".csv", ".parquet", ".amc", ".c3d"):
        if name.endswith(ext):
            return ext[1:]
    return ""


def read_trajectory(path: str | Path, *, side: Side | None = None,
                    rate_hz: float | None = None) -> Trajectory:
    """Read a trajectory, choosing the reader by file name (table in the module docstring).

    ``side`` sets the arm where the file does not say it (``"right"`` by default for skeleton
    and marker sources); ``rate_hz`` is the sampling rate of a Visual3D export (default 200 Hz)
    and is refused for formats that carry their own times.
    """
    path = Path(path)
    kind = _kind(path)
    if kind == "joints":
        raise InputFormatError("a joint-space file, not a trajectory", path=path,
                               expected=f"one of {READ_KINDS} (read joints with "
                               "formats.seed.read_joints)")
    if not kind:
        raise InputFormatError("unknown kind of motion file", path=path,
                               expected=f"one of {READ_KINDS}")
    if not path.exists():
        raise InputFormatError("no such file", path=path)
    if rate_hz is not None and kind not in ("txt", "amc"):
        raise InputFormatError(f"rate_hz = {rate_hz!r} given, but this file carries its own times",
                               path=path, field="rate_hz",
                               expected="rate_hz only for Visual3D exports (and AMC)")
    if kind == "smoothFrames":
        from humrep_lab.motion.formats.seed import read_smooth_frames
        return read_smooth_frames(path, side=side)
    if kind == "txt":
        from humrep_lab.motion.formats.v3d import read_v3d
        return read_v3d(path, rate_hz=rate_hz, side=side)
    if kind == "csv":
        from humrep_lab.motion.formats.table import read_csv
        return read_csv(path, side=side)
    if kind == "parquet":
        from humrep_lab.motion.formats.table import read_parquet
        return read_parquet(path, side=side)
    module, func = {"amc": ("asf_amc", "read_amc_trajectory"),
                    "c3d": ("c3d", "read_c3d_trajectory")}[kind]
    try:
        mod = __import__(f"humrep_lab.motion.formats.{module}", fromlist=[func])
        reader = getattr(mod, func)
    except (ImportError, AttributeError):
        raise InputFormatError(f"no reader for .{kind} files is installed "
                               f"(humrep_lab.motion.formats.{module}.{func})",
                               path=path) from None
    kwargs: dict[str, object] = {"side": side or "right"}
    if rate_hz is not None:
        params = inspect.signature(reader).parameters
        name = next((n for n in ("rate_hz", "rate") if n in params), None)
        if name is None:
            raise InputFormatError(f"rate_hz = {rate_hz!r} is not supported for .{kind} files",
                                   path=path, field="rate_hz")
        kwargs[name] = rate_hz
    return reader(path, **kwargs)


def read_provenance(path: str | Path) -> dict | None:
    """The provenance record (``humrep_provenance``, written by ``humrep motion convert``, the
    demo and the session's prepare step) of one of our ``.parquet``/``.csv`` trials, or
    ``None`` when the file has none or is of another kind. Raises :class:`InputFormatError`
    when the record is there but not a JSON object."""
    import json

    from humrep_lab.motion.settings import PROVENANCE_KEY

    path = Path(path)
    kind = _kind(path)
    raw: str | None = None
    if kind == "parquet":
        import pyarrow.parquet as pq

        try:
            meta = pq.read_schema(path).metadata or {}
        except (OSError, ValueError):
            return None
        value = meta.get(PROVENANCE_KEY.encode())
        raw = None if value is None else value.decode("utf-8", "replace")
    elif kind == "csv":
        try:
            with open(path, encoding="utf-8", errors="replace") as fh:
                for line in fh:
                    if not line.startswith("#"):
                        break
                    key, sep, value = line[1:].strip().partition(":")
                    if sep and key.strip() == PROVENANCE_KEY:
                        raw = json.loads(value)
                        break
        except (OSError, ValueError):
            return None
    if raw is None:
        return None
    try:
        doc = json.loads(raw) if isinstance(raw, str) else raw
    except ValueError:
        doc = None
    if not isinstance(doc, dict):
        raise InputFormatError("is not a JSON object", path=path, field=PROVENANCE_KEY)
    return doc


def write_trajectory(traj: Trajectory, path: str | Path, *,
                     metadata: Mapping[str, str] | None = None) -> None:
    """Write a trajectory, choosing the format by file name (atomically: temp file + rename).

    ``metadata`` (string values, e.g. provenance JSON) goes into the CSV comment header or the
    Parquet schema metadata; ``.smoothFrames.txt`` has no place for it and keeps only the
    humerus poses and time steps (seed format).
    """
    path = Path(path)
    kind = _kind(path)
    if kind == "smoothFrames":
        from humrep_lab.motion.formats.seed import write_smooth_frames
        write_smooth_frames(traj, path)
    elif kind == "csv":
        from humrep_lab.motion.formats.table import write_csv
        write_csv(traj, path, metadata=metadata)
    elif kind == "parquet":
        from humrep_lab.motion.formats.table import write_parquet
        write_parquet(traj, path, metadata=metadata)
    else:
        raise InputFormatError("cannot write this kind of file", path=path,
                               expected=f"one of {WRITE_KINDS}")
