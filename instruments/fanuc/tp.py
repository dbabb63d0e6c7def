"""The data model of a FANUC TP program, shared by the .LS writer/parser and the controller model.

Units are FANUC's here, because this is the controller boundary: joint positions in degrees in
the controller's convention (J3 = θ3 − θ2), Cartesian positions in mm and W/P/R degrees.
Conversions to SI/URDF happen in :mod:`humrep_lab.robot.conventions` and
:mod:`instruments.fanuc.units`, nowhere else.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

SpeedUnit = Literal["%", "mm/sec", "cm/min", "inch/min", "deg/sec", "sec", "msec"]
MotionKind = Literal["J", "L", "C"]


@dataclass(frozen=True)
class JointPosition:
    """``P[index]`` in joint representation: six joints in deg, controller convention.

    ``uframe``/``utool`` None: ``UF : F``/``UT : F`` in the file (no frame recorded, as
    controllers write for untaught positions); untaught values are NaN. ``extended``: extended
    axes of group 1 (``E1=...``) as (value, unit); ``groups``: other motion groups (``GP2:``...)
    as (group number, their lines verbatim). Both are kept, not modelled: see ``validate``.
    """

    index: int
    joints_deg: tuple[float, float, float, float, float, float]
    uframe: int | None = 0
    utool: int | None = 1
    comment: str = ""
    extended: tuple[tuple[float, str], ...] = ()
    groups: tuple[tuple[int, tuple[str, ...]], ...] = ()


@dataclass(frozen=True)
class CartesianPosition:
    """``P[index]`` in Cartesian representation: X, Y, Z mm and W, P, R deg, with CONFIG
    (``uframe``, ``utool``, ``extended``, ``groups`` as in :class:`JointPosition`)."""

    index: int
    xyzwpr: tuple[float, float, float, float, float, float]
    config: str = "N U T, 0, 0, 0"
    uframe: int | None = 0
    utool: int | None = 1
    comment: str = ""
    extended: tuple[tuple[float, str], ...] = ()
    groups: tuple[tuple[int, tuple[str, ...]], ...] = ()


Position = JointPosition | CartesianPosition


@dataclass(frozen=True)
class Motion:
    """A motion line ``J P[3] 0.024sec CNT100 ACC100 ;``.

    ``cnt`` is None for FINE, else the CNT value 0..100; ``acc`` the ACC option or None;
    ``via`` the first position of a circular move (``C``); ``options`` any further motion
    options verbatim, in order (``Wjnt``, ``Offset,PR[1]``, ...); ``line`` the /MN line number
    (1-based) it came from, for messages only (not compared).
    """

    kind: MotionKind
    position: int
    speed: float
    unit: SpeedUnit
    cnt: int | None = None
    acc: int | None = None
    via: int | None = None
    line: int = field(default=0, compare=False)
    options: tuple[str, ...] = ()


@dataclass(frozen=True)
class Instruction:
    """Any non-motion /MN line, kept verbatim without its number and the final `` ;``
    (``UFRAME_NUM=0``, ``UTOOL_NUM=1``, ``WAIT 0.50(sec)``, ``! comment``, ``R[1]=5``, ...).

    Motion lines the model cannot hold (``J PR[1] R[1]% CNT R[2]``: position-register targets,
    register or named speeds, CNT R[], CR/CD) are kept here too, starting with their motion
    letter; ``line`` is for messages only (not compared).
    """

    text: str
    line: int = field(default=0, compare=False)


@dataclass(frozen=True)
class TPProgram:
    """A TP program: name, /ATTR fields, /MN body and /POS positions (by index).

    ``attributes`` holds /ATTR fields that differ from the writer's defaults (``OWNER``,
    ``PROTECT``, TCD members such as ``PAUSE_REQUEST`` by their own names, unknown fields),
    values verbatim without the final ``;``; ``comment`` and ``default_group`` have their own
    fields, and PROG_SIZE, CREATE, MODIFIED, LINE_COUNT, MEMORY_SIZE are computed on writing.
    """

    name: str
    body: tuple[Motion | Instruction, ...]
    positions: Mapping[int, Position]
    comment: str = ""
    attributes: Mapping[str, str] = field(default_factory=dict)
    default_group: str = "1,*,*,*,*"
    appl: tuple[str, ...] | None = None  # /APPL block lines verbatim; None = no /APPL section

    def motions(self) -> list[Motion]:
        """The motion lines, in program order."""
        return [b for b in self.body if isinstance(b, Motion)]

    def joint_targets_deg(self) -> NDArray[np.float64]:
        """(K, 6) joint targets of the motion lines in order (controller convention, deg).

        Raises ``ValueError`` if a motion targets a missing or Cartesian position.
        """
        out = []
        for m in self.motions():
            p = self.positions.get(m.position)
            if not isinstance(p, JointPosition):
                raise ValueError(f"/MN line {m.line}: P[{m.position}] is "
                                 f"{'missing' if p is None else 'Cartesian'}, expected joints")
            out.append(p.joints_deg)
        return np.array(out, dtype=float).reshape(-1, 6)
