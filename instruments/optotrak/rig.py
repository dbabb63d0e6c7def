"""NDI ``.rig`` marker description files, and rigid bodies defined from a static capture.

A ``.rig`` file (as NDI's tools, MOTOM and the Volker Franz toolbox write it) is text::

             Marker Description File

    Real 3D
    4       ;Number of markers
    1       ;Number of different views
    Front
    Marker       X          Y         Z      Views
    1   -12.5498  -36.1208  78.2332   1
    ...
    Normals                      (optional: one unit vector per marker)
    Marker       X          Y         Z
    1    0.0000  0.0000  1.0000
    ...
    MaxSensorError
    0.20
    Max3dError
    0.50

Coordinates are mm in the body frame (the reported 6D pose maps them into the tracker frame).
Parameters (``MaxSensorError``, ``Max3dError``, ``MarkerAngle``, ``3dRmsError``, ...) are a
keyword followed by its value on the same or the next line; they are kept in file order.
The reader accepts normal rows with or without the leading marker number.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from humrep_lab.errors import InputFormatError
from humrep_lab.fileio import atomic_write
from instruments.optotrak.interface import RigidBodyDefinition

MM = 1e-3
_NUM = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


@dataclass(frozen=True, eq=False)
class RigFile:
    """The content of a ``.rig`` file, in the file's own units (mm)."""

    markers_mm: np.ndarray                       # (K, 3)
    views: tuple[tuple[int, ...], ...]           # per marker, the 1-based views it is seen in
    view_names: tuple[str, ...] = ("Front",)
    normals: np.ndarray | None = None            # (K, 3) unit vectors, or None
    parameters: dict[str, float] = field(default_factory=dict)

    def definition(self, name: str, first_marker: int = 0) -> RigidBodyDefinition:
        """The rigid body in SI units (m) for :class:`~instruments.optotrak.interface.Tracker`."""
        return RigidBodyDefinition(name, self.markers_mm * MM, first_marker,
                                   None if self.normals is None else self.normals.copy())

    @classmethod
    def from_definition(cls, body: RigidBodyDefinition,
                        parameters: dict[str, float] | None = None) -> RigFile:
        k = len(body.markers_body_m)
        normals = None if body.normals_body is None else np.asarray(body.normals_body, float)
        return cls(np.asarray(body.markers_body_m, float) / MM, tuple((1,) for _ in range(k)),
                   ("Front",), normals, dict(parameters or {}))


def _fmt(v: float) -> str:
    return repr(float(v))


def format_rig(rig: RigFile) -> str:
    """The text of ``rig`` (shortest exact float repr: a read gives back the same numbers)."""
    k = len(rig.markers_mm)
    lines = ["         Marker Description File", "", "Real 3D",
             f"{k}       ;Number of markers",
             f"{len(rig.view_names)}       ;Number of different views"]
    lines += list(rig.view_names)
    lines.append("Marker       X          Y         Z      Views")
    for i, (p, v) in enumerate(zip(rig.markers_mm, rig.views, strict=True)):
        lines.append(f"{i + 1}  {_fmt(p[0])}  {_fmt(p[1])}  {_fmt(p[2])}  "
                     + " ".join(str(x) for x in v))
    if rig.normals is not None:
        lines += ["", "Normals", "", "Marker       X          Y         Z"]
        for i, n in enumerate(rig.normals):
            lines.append(f"{i + 1}  {_fmt(n[0])}  {_fmt(n[1])}  {_fmt(n[2])}")
    if rig.parameters:
        lines.append("")
    for key, value in rig.parameters.items():
        lines += [key, _fmt(value)]
    return "\n".join(lines) + "\n"


def write_rig(path: str | Path, rig: RigFile) -> None:
    """Write ``rig`` atomically."""
    with atomic_write(path, encoding="ascii", newline="\n") as f:
        f.write(format_rig(rig))


def read_rig(path: str | Path) -> RigFile:
    """Read a ``.rig`` file (errors name the file, line and field)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="latin-1")
    except OSError as exc:
        raise InputFormatError(f"cannot read ({exc.strerror})", path=path) from exc
    return parse_rig(text, path)


def _count(tok: str, where: dict, field_name: str) -> int:
    word = tok.split(";")[0].split()
    if len(word) != 1 or not (word[0].isascii() and word[0].isdigit()):   # not "¹"
        raise InputFormatError(f"{tok.strip()!r}", **where, field=field_name,
                               expected="a whole number")
    return int(word[0])


def _floats(parts: list[str], where: dict, field_name: str) -> list[float]:
    if not all(_NUM.match(p) for p in parts):
        raise InputFormatError(f"{' '.join(parts)!r}", **where, field=field_name,
                               expected="numbers")
    vals = [float(p) for p in parts]
    if not np.isfinite(vals).all():
        raise InputFormatError("not finite", **where, field=field_name, expected="finite mm")
    return vals


def parse_rig(text: str, path: str | Path = "<rig>") -> RigFile:
    """Parse the text of a ``.rig`` file."""
    rows = [(i + 1, ln.strip()) for i, ln in enumerate(text.splitlines())]
    rows = [(n, s) for n, s in rows if s]
    pos = 0

    def nxt(what: str) -> tuple[int, str]:
        nonlocal pos
        if pos >= len(rows):
            raise InputFormatError("file ends early", path=path, field=what)
        pos += 1
        return rows[pos - 1]

    n, s = nxt("header")
    if s.lower() != "marker description file":
        raise InputFormatError(repr(s), path=path, line=n, field="header",
                               expected="'Marker Description File'")
    n, s = nxt("type")
    if s.lower() != "real 3d":
        raise InputFormatError(repr(s), path=path, line=n, field="type", expected="'Real 3D'")
    n, s = nxt("number of markers")
    k = _count(s, {"path": path, "line": n}, "number of markers")
    n, s = nxt("number of views")
    nv = _count(s, {"path": path, "line": n}, "number of views")
    if k < 1 or k > 512 or nv < 1 or nv > 64:
        raise InputFormatError(f"{k} markers, {nv} views", path=path, line=n,
                               expected="1 … 512 markers and 1 … 64 views")
    names = tuple(nxt("view name")[1] for _ in range(nv))
    n, s = nxt("marker table header")
    if not s.lower().startswith("marker"):
        raise InputFormatError(repr(s), path=path, line=n, field="marker table header",
                               expected="'Marker X Y Z Views'")
    markers, views = [], []
    for i in range(k):
        n, s = nxt(f"marker {i + 1}")
        parts = s.split()
        where = {"path": path, "line": n}
        if len(parts) < 5 or parts[0] != str(i + 1):
            raise InputFormatError(repr(s), **where, field=f"marker {i + 1}",
                                   expected=f"'{i + 1} X Y Z VIEW...'")
        markers.append(_floats(parts[1:4], where, f"marker {i + 1}"))
        if not all(p.isdigit() and 1 <= int(p) <= nv for p in parts[4:]):
            raise InputFormatError(repr(" ".join(parts[4:])), **where,
                                   field=f"marker {i + 1} views", expected=f"view numbers 1 … {nv}")
        views.append(tuple(int(p) for p in parts[4:]))
    normals = None
    params: dict[str, float] = {}
    while pos < len(rows):
        n, s = nxt("section")
        if s.lower() == "normals":
            if normals is not None:
                raise InputFormatError("a second Normals section", path=path, line=n)
            n2, s2 = nxt("normals table header")
            if not s2.lower().startswith("marker"):
                raise InputFormatError(repr(s2), path=path, line=n2,
                                       field="normals table header", expected="'Marker X Y Z'")
            vecs = []
            for i in range(k):
                n3, s3 = nxt(f"normal {i + 1}")
                parts = s3.split()
                if len(parts) == 4 and parts[0] == str(i + 1):
                    parts = parts[1:]
                if len(parts) != 3:
                    raise InputFormatError(repr(s3), path=path, line=n3, field=f"normal {i + 1}",
                                           expected="X Y Z")
                vecs.append(_floats(parts, {"path": path, "line": n3}, f"normal {i + 1}"))
            normals = np.array(vecs)
            continue
        parts = s.split()
        key = parts[0]
        if not re.match(r"^[A-Za-z0-9_]+$", key) or len(parts) > 2:
            raise InputFormatError(repr(s), path=path, line=n, field="parameter",
                                   expected="a keyword and its value")
        if len(parts) == 2:
            value_s, vn = parts[1], n
        else:
            vn, value_s = nxt(f"{key} value")
        if key in params:
            raise InputFormatError("given twice", path=path, line=n, field=key)
        params[key] = _floats([value_s], {"path": path, "line": vn}, key)[0]
    return RigFile(np.array(markers, dtype=float), tuple(views), names, normals, params)


@dataclass(frozen=True, eq=False)
class CaptureDefinition:
    """A rigid body defined from a static capture, with how still the markers were."""

    body: RigidBodyDefinition
    T_OT_body: np.ndarray          # (4, 4) pose of the new body frame during the capture
    spread_m: np.ndarray           # (K,) RMS distance of each marker from its mean position
    n_frames: int


def define_from_capture(markers_m: np.ndarray, name: str, first_marker: int = 0, *,
                        axes_markers: tuple[int, int, int] = (0, 1, 2),
                        origin: str = "centroid", max_spread_m: float = 0.5e-3,
                        min_frames: int = 10, normals_OT: np.ndarray | None = None
                        ) -> CaptureDefinition:
    """Define a rigid body from frames (N, K, 3) (m, tracker frame) of a static marker set.

    Frames where any of the K markers is missing are left out. Each marker's position is its
    mean; a marker whose RMS spread exceeds ``max_spread_m`` means the set moved (error). Body
    axes from three markers ``(o, a, b)``: x from o to a, z normal to the plane o-a-b, y = z × x;
    origin at the markers' centroid or at marker o (``origin="marker"``). ``normals_OT`` (K, 3)
    are rotated into the body frame when given.
    """
    X = np.asarray(markers_m, dtype=float)
    if X.ndim != 3 or X.shape[2] != 3 or X.shape[1] < 3:
        raise InputFormatError(f"markers of shape {X.shape}", field="markers",
                               expected="(frames, K ≥ 3, 3)")
    ok = np.isfinite(X).all(axis=(1, 2))
    n = int(ok.sum())
    if n < min_frames:
        raise InputFormatError(f"{n} frames with all {X.shape[1]} markers visible",
                               field="capture", expected=f"at least {min_frames}")
    X = X[ok]
    mean = X.mean(axis=0)
    spread = np.sqrt(((X - mean) ** 2).sum(-1).mean(0))
    worst = int(np.argmax(spread))
    if spread[worst] > max_spread_m:
        raise InputFormatError(
            f"marker {worst} moved by {spread[worst] * 1e3:.3f} mm RMS during the capture",
            field="capture", expected=f"a static set (≤ {max_spread_m * 1e3:g} mm)")
    o, a, b = axes_markers
    x = mean[a] - mean[o]
    z = np.cross(x, mean[b] - mean[o])
    if np.linalg.norm(x) < 1e-6 or np.linalg.norm(z) < 1e-12:
        raise InputFormatError(f"markers {axes_markers} are collinear or coincide",
                               field="axes_markers", expected="three markers spanning a plane")
    x /= np.linalg.norm(x)
    z /= np.linalg.norm(z)
    R = np.column_stack([x, np.cross(z, x), z])
    p = mean.mean(axis=0) if origin == "centroid" else mean[o]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    body_m = (mean - p) @ R
    normals = None if normals_OT is None else np.asarray(normals_OT, float) @ R
    return CaptureDefinition(RigidBodyDefinition(name, body_m, first_marker, normals), T, spread,
                             n)
