"""``humrep robot upload|run|abort|status|stream``: the controller from the command line.

Every command takes ``--sim`` (the local simulated lab at the addresses of
:data:`instruments.fanuc.settings.SIM_LAB`, see ``humrep sim lab``) or ``--host H`` (a real
controller; ``HUMREP_FANUC_HOST`` when neither is given). FTP credentials come from
``HUMREP_FANUC_FTP_USER``/``HUMREP_FANUC_FTP_PASSWORD`` and are never printed. Heavy modules are
imported inside the command functions (fast start).
"""

from __future__ import annotations

import argparse
import json
import os
import time


def _settings(args: argparse.Namespace):
    from humrep_lab.errors import InputFormatError
    from instruments.fanuc.settings import SIM_LAB, FanucSettings

    if args.sim:
        return SIM_LAB.with_env({k: v for k, v in os.environ.items()
                                 if k != "HUMREP_FANUC_HOST"})
    s = FanucSettings().with_env()
    if args.host:
        from dataclasses import replace
        return replace(s, host=args.host)
    if not os.environ.get("HUMREP_FANUC_HOST"):
        raise InputFormatError("no controller given", field="--host",
                               expected="--host H, --sim, or HUMREP_FANUC_HOST in the environment")
    return s


def _controller(args: argparse.Namespace):
    from instruments.fanuc.client import FanucController

    return FanucController(_settings(args))


def _status_doc(st) -> dict:
    return {"state": st.state.value, "program": st.program, "line": st.line,
            "error_code": st.error_code, "error_text": st.error_text,
            "controller_time_s": st.controller_time_s}


def _print_status(st, as_json: bool) -> None:
    if as_json:
        print(json.dumps(_status_doc(st)))
        return
    where = f" {st.program} line {st.line}" if st.program else ""
    err = f"; {st.error_text} ({st.error_code})" if st.error_code else ""
    print(f"{st.state.value}{where}{err}")


def _upload(args: argparse.Namespace) -> int:
    from pathlib import Path

    with _controller(args) as c:
        r = c.upload(Path(args.file))
    print(json.dumps({"name": r.name, "device": r.device, "n_bytes": r.n_bytes,
                      "verified": r.verified}))
    return 0


def _run(args: argparse.Namespace) -> int:
    from humrep_lab.errors import InputFormatError
    from instruments.fanuc.interface import ProgramState

    if not args.confirm:
        raise InputFormatError("RUN moves the robot: confirm that the cell is clear",
                               field="--confirm", expected="--confirm")
    with _controller(args) as c:
        c.run(args.name, confirm=True)
        st = c.status()
        while args.wait and st.state in (ProgramState.RUNNING, ProgramState.PAUSED):
            time.sleep(0.05)
            st = c.status()
    _print_status(st, args.json)
    return 0 if st.state in (ProgramState.RUNNING, ProgramState.IDLE) else 1


def _abort(args: argparse.Namespace) -> int:
    with _controller(args) as c:
        c.abort()
        st = c.status()
    _print_status(st, args.json)
    return 0


def _status(args: argparse.Namespace) -> int:
    with _controller(args) as c:
        st = c.status()
    _print_status(st, args.json)
    return 0


def _stream(args: argparse.Namespace) -> int:
    import numpy as np

    from humrep_lab import __version__
    from humrep_lab.motion.formats.seed import write_joint_table

    pages = []
    with _controller(args) as c, c.open_joint_stream() as stream:
        deadline = time.monotonic() + args.seconds
        while (left := deadline - time.monotonic()) > 0:
            page = stream.read(min(left, 0.5))
            if len(page):
                pages.append(page)
        settings = c.settings.record()
    if not pages:
        from instruments.fanuc.errors import ControllerError
        raise ControllerError(f"no joint sample in {args.seconds} s")
    seq = np.concatenate([p.seq for p in pages])
    t_c = np.concatenate([p.t_controller_s for p in pages])
    t_h = np.concatenate([p.t_host_s for p in pages])
    q = np.concatenate([p.q for p in pages])
    steps = np.diff(seq)
    doc = {"out": str(args.out), "samples": len(seq),
           "lost": int((steps[steps > 1] - 1).sum()), "duplicated": int((steps <= 0).sum()),
           "seconds": round(float(t_c[-1] - t_c[0]), 4), "controller": settings,
           "humrep_lab_version": __version__}
    write_joint_table(args.out, t_c - t_c[0], q,
                      extra={"t_controller": t_c, "t_host": t_h, "seq": seq},
                      metadata={"source": "humrep robot stream", **doc,
                                "joints": "rad, URDF convention (J3 converted from FANUC)"})
    print(json.dumps(doc))
    return 0


def register(robot_sub: argparse._SubParsersAction) -> None:
    """Add the controller commands to the ``robot`` group's subparsers."""
    from humrep_lab.cliargs import number

    def common(p: argparse.ArgumentParser) -> None:
        where = p.add_mutually_exclusive_group()
        where.add_argument("--sim", action="store_true",
                           help="the local simulated lab (`humrep sim lab`)")
        where.add_argument("--host", metavar="H", help="the controller's address")

    up = robot_sub.add_parser("upload", help="check, upload and read back a .LS program "
                              "(with NAME_INIT.LS beside it)")
    up.add_argument("file", metavar="FILE.LS",
                    help="the replay program (.LS, FANUC units mm/deg); its INIT beside it")
    common(up)
    up.set_defaults(func=_upload)
    run = robot_sub.add_parser("run", help="run a program on the controller (moves the robot)")
    run.add_argument("name", metavar="NAME", help="the uploaded program's name")
    run.add_argument("--confirm", action="store_true",
                     help="required: the operator confirms that the cell is clear")
    run.add_argument("--wait", action="store_true", help="wait until the program has ended")
    run.add_argument("--json", action="store_true", help="print one JSON line")
    common(run)
    run.set_defaults(func=_run)
    ab = robot_sub.add_parser("abort", help="abort the running program")
    ab.add_argument("--json", action="store_true", help="print one JSON line")
    common(ab)
    ab.set_defaults(func=_abort)
    st = robot_sub.add_parser("status", help="program state, line and error of the controller")
    st.add_argument("--json", action="store_true", help="print one JSON line")
    common(st)
    st.set_defaults(func=_status)
    sm = robot_sub.add_parser("stream", help="record the controller's joint stream to Parquet "
                              "(t, q1..q6 URDF rad, t_controller, t_host, seq)")
    sm.add_argument("--seconds", required=True,
                    type=number(float, minimum=0, inclusive=False, what="a duration > 0 s"),
                    help="how long to record, s (required)")
    sm.add_argument("--out", required=True, metavar="joints.parquet",
                    help="output Parquet file (required)")
    common(sm)
    sm.set_defaults(func=_stream)


__all__ = ["register"]
