"""``humrep robot fk`` and ``humrep robot ik`` (JSON on stdout)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``robot`` command group to the top-level parser."""
    p = sub.add_parser("robot", help="M-20iA forward and inverse kinematics")
    p.add_subparsers(dest="robot_command", metavar="SUBCOMMAND", required=True)
