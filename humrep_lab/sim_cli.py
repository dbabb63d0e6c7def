"""``humrep sim ...``: the simulated lab's pieces (one ``add_parser`` per subcommand).

``humrep sim plant --random SEED --out plant.toml`` draws a simulated controller's constants
(:mod:`instruments.fanuc.plant`) from their stated plausible range.
``humrep sim controller [--port N] [--ftp-port N]`` serves the simulated FANUC controller (FTP
and the HRMP server tags, :mod:`instruments.fanuc.sim`) on 127.0.0.1; ``humrep sim lab`` runs
the whole simulated lab (:mod:`instruments.simlab`) at the addresses ``--sim`` uses. Both run
in the foreground until Ctrl-C (or ``--seconds S``) and print their addresses as one JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def _plant(args: argparse.Namespace) -> int:
    from instruments.fanuc.plant import random_plant, save_plant

    plant = random_plant(args.random)
    save_plant(plant, Path(args.out))
    doc = {"out": str(args.out), "plant": plant.as_dict()}
    if args.json:
        print(json.dumps(doc))
    else:
        print(f"plant (seed {args.random}) written to {args.out}: " + ", ".join(
            f"{k} {v}" for k, v in plant.as_dict().items() if k != "seed"))
    return 0


def _serve(thing, seconds: float | None) -> int:
    print(json.dumps(thing.addresses()), flush=True)
    deadline = None if seconds is None else time.monotonic() + seconds
    try:
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.1 if deadline is None else max(0.0, min(0.1, deadline - time.monotonic())))
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)
    finally:
        thing.close()
    return 0


def _controller(args: argparse.Namespace) -> int:
    from instruments.fanuc.sim import SimControllerServer, SimControllerSettings

    port = args.port or 0
    settings = SimControllerSettings(ftp_port=args.ftp_port or 0, command_port=port,
                                     stream_port=port + 1 if port else 0,
                                     abort_port=port + 2 if port else 0)
    return _serve(_bound(SimControllerServer, settings), args.seconds)


def _lab(args: argparse.Namespace) -> int:
    from instruments.simlab import SimLab

    return _serve(_bound(SimLab), args.seconds)


def _bound(factory, *a):
    """Start a simulator; a port in use becomes one clear error line."""
    from humrep_lab.errors import HumrepError

    try:
        return factory(*a)
    except OSError as exc:
        raise HumrepError(f"cannot start the simulator: {exc} (is another one running?)") \
            from None


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``sim`` group to the top-level parser."""
    from humrep_lab.cliargs import number

    p = sub.add_parser("sim", help="simulated lab: plants, the controller (FTP + KAREL "
                                   "socket), the whole lab")
    group = p.add_subparsers(dest="sim_command", metavar="SIM_COMMAND")
    group.required = True
    plant = group.add_parser("plant", help="draw a simulated controller's constants (TOML)")
    plant.add_argument("--random", required=True, metavar="SEED",
                       type=number(int, minimum=0, what="a seed >= 0"),
                       help="draw the constants from the plausible range with this random "
                            "seed (required)")
    plant.add_argument("--out", required=True, metavar="plant.toml",
                       help="output plant TOML (required)")
    plant.add_argument("--json", action="store_true", help="print one JSON line")
    plant.set_defaults(func=_plant)
    seconds = {"type": number(float, minimum=0, inclusive=False, what="a duration > 0 s"),
               "default": None, "help": "stop after S seconds (default: run until Ctrl-C)"}
    ctl = group.add_parser("controller", help="serve the simulated FANUC controller on "
                           "127.0.0.1 (FTP and HRMP command/stream/abort ports)")
    ctl.add_argument("--port", type=number(int, minimum=1, what="a port number"), default=None,
                     help="HRMP command port N (stream N+1, abort N+2); default: free ports")
    ctl.add_argument("--ftp-port", type=number(int, minimum=1, what="a port number"),
                     default=None, help="FTP port (default: a free port)")
    ctl.add_argument("--seconds", metavar="S", **seconds)
    ctl.set_defaults(func=_controller)
    lab = group.add_parser("lab", help="run the simulated lab (controller; tracker to come) at "
                           "the addresses `--sim` uses")
    lab.add_argument("--seconds", metavar="S", **seconds)
    lab.set_defaults(func=_lab)
