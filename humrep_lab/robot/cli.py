"""``humrep robot fk`` and ``humrep robot ik``: one JSON object on stdout.

``fk --joints J1,...,J6 [--fanuc] [--deg]`` prints ``{"T_base_tool0": [[4 rows of 4]]}`` in m;
``--fanuc`` means the joints are in the controller's convention (J3 = θ3 − θ2), ``--deg`` that
they are in degrees. ``ik --pose X,Y,Z,W,P,R`` (tool0 in base; mm and deg, FANUC WPR) prints
``{"solutions": [[6 joints], ...]}``: every valid solution, rad, URDF convention (exit code 1
and a one-line reason on stderr when there is none).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import TYPE_CHECKING

from humrep_lab.errors import InputFormatError

if TYPE_CHECKING:
    import numpy as np


def _numbers(text: str, n: int, option: str, what: str) -> np.ndarray:
    import numpy as np

    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        bad = next(p for p in parts if not _is_float(p))
        raise InputFormatError(f"{bad!r} is not a number", field=option,
                               expected=f"{n} comma-separated numbers: {what}") from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise InputFormatError(f"got {len(values)} value(s) {text!r}", field=option,
                               expected=f"{n} finite comma-separated numbers: {what}")
    return np.array(values)


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _fk(args: argparse.Namespace) -> int:
    import numpy as np

    from humrep_lab.robot import fanuc_to_urdf, fk, m20ia

    q = _numbers(args.joints, 6, "--joints", "J1..J6")
    if args.deg:
        q = np.radians(q)
    if args.fanuc:
        q = fanuc_to_urdf(q)
    T = fk(m20ia(), q)
    print(json.dumps({"T_base_tool0": np.round(T, 15).tolist()}))
    return 0


def _ik(args: argparse.Namespace) -> int:
    import numpy as np

    from humrep_lab.kernels import IK_KERNELS, notify_if_compiling
    from humrep_lab.robot import OUT_OF_LIMITS, SINGULAR, UNREACHABLE, ik, m20ia
    from humrep_lab.robot.conventions import from_xyzwpr

    pose = _numbers(args.pose, 6, "--pose", "X,Y,Z mm and W,P,R deg")
    notify_if_compiling(kernels=IK_KERNELS)      # the IK kernel's first compile takes seconds
    sol = ik(m20ia(), from_xyzwpr(pose))
    q = sol.q[0][sol.valid[0]]
    print(json.dumps({"solutions": q.tolist()}))
    if len(q) == 0:
        status = sol.status[0]
        print("no valid solution: "
              f"{int(np.count_nonzero(status & UNREACHABLE))} of {status.size} slots unreachable, "
              f"{int(np.count_nonzero(status & OUT_OF_LIMITS))} outside the joint limits, "
              f"{int(np.count_nonzero(status & SINGULAR))} singular", file=sys.stderr)
        return 1
    return 0


def register(sub: argparse._SubParsersAction) -> argparse._SubParsersAction:
    """Add the ``robot`` command group to the top-level parser; returns its subparsers (the
    controller commands of :mod:`instruments.fanuc.cli` join them)."""
    p = sub.add_parser("robot", help="M-20iA kinematics (JSON on stdout) and the controller: "
                       "upload, run, abort, status, stream")
    rsub = p.add_subparsers(dest="robot_command", metavar="SUBCOMMAND", required=True)
    f = rsub.add_parser("fk", help="tool0 pose in base for a joint vector")
    f.add_argument("--joints", required=True, metavar="J1,J2,J3,J4,J5,J6",
                   help="six joint values (rad, URDF convention unless --deg/--fanuc)")
    f.add_argument("--fanuc", action="store_true",
                   help="joints are in the controller's convention (J3 = θ3 − θ2)")
    f.add_argument("--deg", action="store_true", help="joints are in degrees")
    f.set_defaults(func=_fk)
    i = rsub.add_parser("ik", help="every valid joint solution for a tool0 pose in base")
    i.add_argument("--pose", required=True, metavar="X,Y,Z,W,P,R",
                   help="tool0 in base: X, Y, Z in mm, W, P, R in deg (FANUC fixed-axis)")
    i.set_defaults(func=_ik)
    return rsub
