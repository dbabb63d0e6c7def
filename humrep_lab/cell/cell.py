"""The robot cell: floor, pedestal, keep-out boxes, clearance margin, tracker pose (TOML).

Everything is expressed in ``base_link`` (the robot's mounting plane, URDF root; FANUC's
``base`` is 0.525 m above it), in metres. **Default** (:func:`default_cell`): the robot
floor-mounted, the floor in ``base_link``'s plane, no pedestal, no keep-out box, a 50 mm
clearance margin, no tracker pose. A study states its cell in a file::

    [cell]
    name = "bench 2"
    floor_z_m = -0.60          # floor height in base_link (the pedestal's top is base_link)
    margin_m = 0.05            # every link and the specimen keep this far from everything

    [cell.pedestal]            # a box from the floor up to base_link's plane
    size_m = [0.8, 0.8]        # footprint x, y
    center_m = [0.0, 0.0]      # footprint centre, default on the J1 axis

    [[cell.keep_out]]          # any number: tables, the tracker stand, ...
    name = "table"
    center_m = [1.3, 0.0, -0.2]
    size_m = [0.8, 1.2, 0.8]
    yaw_deg = 0.0              # rotation about base_link z

    [cell.tracker]             # optional: the tracker (OT) in the robot base (R, FANUC world)
    T_R_OT = [[1, 0, 0, 2.5], [0, 1, 0, 0], [0, 0, 1, 0.4], [0, 0, 0, 1]]

Used by the mapping's clearance constraints, ``program check`` and (later) the controller's
clearance alarms; :mod:`humrep_lab.cell.clearance` turns a cell into compiled geometry.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from humrep_lab.errors import InputFormatError

DEFAULT_MARGIN_M = 0.05


@dataclass(frozen=True)
class Box:
    """A keep-out box in ``base_link``: centre (m), full size (m), yaw about z (rad)."""

    name: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0

    def __post_init__(self) -> None:
        if len(self.center) != 3 or len(self.size) != 3:
            raise InputFormatError(f"{self.name}: center/size need 3 numbers", field="keep_out")
        if not all(math.isfinite(v) for v in (*self.center, *self.size, self.yaw)):
            raise InputFormatError(f"{self.name}: non-finite value", field="keep_out")
        if min(self.size) <= 0:
            raise InputFormatError(f"{self.name}: size {self.size}", field="keep_out.size_m",
                                   expected="three sizes > 0 m")

    @property
    def T_baselink_box(self) -> np.ndarray:
        """Pose (4, 4) of the box frame (centre, axes along its edges) in ``base_link``."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        T = np.eye(4)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:3, 3] = self.center
        return T


@dataclass(frozen=True)
class Pedestal:
    """The robot's pedestal: a box from the floor up to ``base_link``'s plane."""

    size: tuple[float, float] = (0.8, 0.8)
    center: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class Cell:
    """A robot cell (see the module docstring; every default stated here, once)."""

    name: str = "default: floor-mounted robot, floor in base_link's plane"
    floor_z: float = 0.0                         # m, floor height in base_link
    pedestal: Pedestal | None = None
    keep_out: tuple[Box, ...] = ()
    margin: float = DEFAULT_MARGIN_M             # m
    T_R_OT: tuple[tuple[float, ...], ...] | None = None   # tracker in base (FANUC world), m

    def __post_init__(self) -> None:
        if not (math.isfinite(self.floor_z) and self.floor_z <= 0.0):
            raise InputFormatError(f"{self.floor_z!r}", field="cell.floor_z_m",
                                   expected="a floor at or below base_link (<= 0 m)")
        if not (math.isfinite(self.margin) and 0.0 <= self.margin < 1.0):
            raise InputFormatError(f"{self.margin!r}", field="cell.margin_m",
                                   expected="0 <= margin < 1 m")
        if self.pedestal is not None and self.floor_z >= 0.0:
            raise InputFormatError("a pedestal needs a floor below base_link",
                                   field="cell.floor_z_m", expected="< 0 m with a pedestal")
        if self.T_R_OT is not None:
            T = np.asarray(self.T_R_OT, dtype=float)
            object.__setattr__(self, "T_R_OT", tuple(tuple(float(v) for v in r) for r in T))
            if T.shape != (4, 4) or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3),
                                                     atol=1e-6):
                raise InputFormatError("not a rigid 4x4 pose", field="cell.tracker.T_R_OT")

    @property
    def obstacles(self) -> tuple[Box, ...]:
        """Every box the robot and specimen must keep out of: the pedestal, then keep-outs."""
        boxes = list(self.keep_out)
        if self.pedestal is not None:
            h = -self.floor_z
            ped = Box("pedestal", (*self.pedestal.center, -h / 2), (*self.pedestal.size, h))
            boxes.insert(0, ped)
        return tuple(boxes)

    def as_dict(self) -> dict[str, Any]:
        """JSON-able description (for reports)."""
        return {"name": self.name, "floor_z_m": self.floor_z, "margin_m": self.margin,
                "pedestal": None if self.pedestal is None else {
                    "size_m": list(self.pedestal.size), "center_m": list(self.pedestal.center)},
                "keep_out": [{"name": b.name, "center_m": list(b.center), "size_m": list(b.size),
                              "yaw_deg": math.degrees(b.yaw)} for b in self.keep_out],
                "T_R_OT": None if self.T_R_OT is None else [list(r) for r in self.T_R_OT]}


def default_cell(margin: float = DEFAULT_MARGIN_M) -> Cell:
    """The cell assumed when a study states none (module docstring)."""
    return Cell(margin=margin)


def _floats(value: Any, n: int, where: str, path: Path) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        vals = ()
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise InputFormatError(f"{value!r}", path=path, field=where,
                               expected=f"{n} finite numbers")
    return vals


def _number(table: dict, key: str, default: float, where: str, path: Path) -> float:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputFormatError(f"{value!r}", path=path, field=f"{where}.{key}",
                               expected="a number")
    return float(value)


_KNOWN = {"name", "floor_z_m", "margin_m", "pedestal", "keep_out", "tracker"}


def read_toml(path: Path) -> dict:
    """A TOML file's tables; a missing or malformed file is an :class:`InputFormatError`."""
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputFormatError("no such file", path=path) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputFormatError(f"not valid TOML: {exc}", path=path) from None


def load_cell(path: str | Path) -> Cell:
    """Read a cell TOML file (format in the module docstring); errors name the field."""
    path = Path(path)
    data = read_toml(path)
    try:
        return _cell_from(data, path)
    except InputFormatError as exc:
        if exc.path is not None:
            raise
        raise InputFormatError(exc.problem, path=path, field=exc.field,
                               expected=exc.expected) from None


def _cell_from(data: dict, path: Path) -> Cell:
    cell = data.get("cell")
    if not isinstance(cell, dict):
        raise InputFormatError("no [cell] table", path=path, field="cell")
    unknown = sorted(set(cell) - _KNOWN)
    if unknown:
        raise InputFormatError(f"unknown key(s) {unknown}", path=path, field="cell",
                               expected=f"keys among {sorted(_KNOWN)}")
    pedestal = None
    if "pedestal" in cell:
        ped = cell["pedestal"]
        if not isinstance(ped, dict):
            raise InputFormatError(f"{ped!r}", path=path, field="cell.pedestal",
                                   expected="a table")
        pedestal = Pedestal(
            size=_floats(ped.get("size_m", Pedestal.size), 2, "cell.pedestal.size_m", path),
            center=_floats(ped.get("center_m", Pedestal.center), 2, "cell.pedestal.center_m",
                           path))
    boxes = []
    for k, b in enumerate(cell.get("keep_out", [])):
        where = f"cell.keep_out[{k}]"
        if not isinstance(b, dict):
            raise InputFormatError(f"{b!r}", path=path, field=where, expected="a table")
        boxes.append(Box(name=str(b.get("name", f"keep_out_{k}")),
                         center=_floats(b.get("center_m"), 3, f"{where}.center_m", path),
                         size=_floats(b.get("size_m"), 3, f"{where}.size_m", path),
                         yaw=math.radians(_number(b, "yaw_deg", 0.0, where, path))))
    T_R_OT = None
    if "tracker" in cell:
        rows = cell["tracker"].get("T_R_OT") if isinstance(cell["tracker"], dict) else None
        if not isinstance(rows, list) or len(rows) != 4:
            raise InputFormatError(f"{rows!r}", path=path, field="cell.tracker.T_R_OT",
                                   expected="4 rows of 4 numbers")
        T_R_OT = tuple(_floats(r, 4, "cell.tracker.T_R_OT", path) for r in rows)
    return Cell(name=str(cell.get("name", path.stem)),
                floor_z=_number(cell, "floor_z_m", Cell.floor_z, "cell", path),
                pedestal=pedestal, keep_out=tuple(boxes),
                margin=_number(cell, "margin_m", Cell.margin, "cell", path), T_R_OT=T_R_OT)


def cell_toml(cell: Cell) -> str:
    """The TOML text of a cell (``load_cell`` reads it back to an equal cell)."""
    lines = ["[cell]", f"name = {_q(cell.name)}", f"floor_z_m = {float(cell.floor_z)!r}",
             f"margin_m = {float(cell.margin)!r}"]
    if cell.pedestal is not None:
        lines += ["", "[cell.pedestal]", f"size_m = {_list(cell.pedestal.size)}",
                  f"center_m = {_list(cell.pedestal.center)}"]
    if cell.T_R_OT is not None:
        rows = ", ".join(_list(r) for r in cell.T_R_OT)
        lines += ["", "[cell.tracker]", f"T_R_OT = [{rows}]"]
    for b in cell.keep_out:
        lines += ["", "[[cell.keep_out]]", f"name = {_q(b.name)}",
                  f"center_m = {_list(b.center)}", f"size_m = {_list(b.size)}",
                  f"yaw_deg = {math.degrees(b.yaw)!r}"]
    return "\n".join(lines) + "\n"


def _list(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def _q(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


__all__ = [
    "DEFAULT_MARGIN_M",
    "Box",
    "Cell",
    "Pedestal",
    "cell_toml",
    "default_cell",
    "load_cell",
]
