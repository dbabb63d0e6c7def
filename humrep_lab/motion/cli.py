"""``humrep motion ...`` subcommands (info, convert, plot)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``motion`` command group to the top-level parser."""
    p = sub.add_parser("motion", help="inspect, convert and plot recorded motion trials")
    p.add_subparsers(dest="motion_command", metavar="SUBCOMMAND", required=True)
