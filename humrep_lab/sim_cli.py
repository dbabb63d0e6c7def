"""``humrep sim ...``: the simulated lab's pieces (one ``add_parser`` per subcommand).

``humrep sim plant --random SEED --out plant.toml`` draws a simulated controller's constants
(:mod:`instruments.fanuc.plant`) from their stated plausible range.
"""

from __future__ import annotations

import argparse
import json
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


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``sim`` group to the top-level parser."""
    from humrep_lab.cliargs import number

    p = sub.add_parser("sim", help="simulated lab: plants (simulated controller constants), ...")
    group = p.add_subparsers(dest="sim_command", metavar="SIM_COMMAND")
    group.required = True
    plant = group.add_parser("plant", help="draw a simulated controller's constants (TOML)")
    plant.add_argument("--random", required=True, metavar="SEED",
                       type=number(int, minimum=0, what="a seed >= 0"))
    plant.add_argument("--out", required=True, metavar="plant.toml")
    plant.add_argument("--json", action="store_true")
    plant.set_defaults(func=_plant)
