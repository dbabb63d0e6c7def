"""The ``humrep`` command line.

Each stage registers its own subcommands (``register(subparsers)`` in ``<stage>/cli.py``); this
module only wires them together and turns the package's errors into one line on stderr:
exit code 2 for bad arguments, bad input or a place that cannot be written, 1 for a result that
is valid but negative (e.g. an infeasible mapping, an invalid program), 3 for an internal error
(a bug), 0 otherwise.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import NoReturn

from humrep_lab import __version__
from humrep_lab.errors import HumrepError


class UsageError(HumrepError):
    """Bad command-line arguments (exit code 2)."""


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are a single line, raised instead of printed with usage."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message}")


# Every stage's command-line module and the top-level commands it registers, in the order of
# `humrep --help` (tests/test_cli_startup.py holds this to what each register() adds).
# instruments.fanuc.cli adds the controller commands to `humrep robot`.
STAGES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("humrep_lab.robot.cli", ("robot",)),
    ("humrep_lab.sim_cli", ("sim",)),
    ("humrep_lab.motion.cli", ("motion",)),
    ("humrep_lab.mapping.cli", ("map", "library")),
    ("humrep_lab.program.cli", ("program", "simulate")),
    ("humrep_lab.verify.cli", ("verify",)),
    ("humrep_lab.verify.report_cli", ("report",)),
    ("humrep_lab.recording.cli", ("record", "replay")),
    ("humrep_lab.demo", ("demo",)),
    ("humrep_lab.session.cli", ("run", "protocol", "session")),
    ("humrep_lab.tui.cli", ("tui",)),
    ("humrep_lab.calibration.cli", ("calibrate",)),
    ("instruments.optotrak.cli", ("tracker",)),
)
COMMANDS = frozenset(c for _, commands in STAGES for c in commands)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser with every stage's subcommands, or with ``command``'s stage only (a known
    top-level command: what ``main`` parses a command line with, so that ``humrep map``
    imports no other stage's command-line module)."""
    import importlib

    parser = _Parser(prog="humrep", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"humrep_lab {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for module, commands in STAGES:
        if command in COMMANDS and command not in commands:
            continue
        registered = importlib.import_module(module).register(sub)
        if module == "humrep_lab.robot.cli":     # controller commands join `humrep robot`
            importlib.import_module("instruments.fanuc.cli").register(registered)
    return parser


def _attach_negative_values(argv: list[str]) -> list[str]:
    """Join ``--opt -1,2,3`` into ``--opt=-1,2,3`` so that values starting with a minus sign
    (joint lists, poses) are not mistaken for options by argparse."""
    out: list[str] = []
    for tok in argv:
        if (out and out[-1].startswith("--") and "=" not in out[-1]
                and len(tok) > 1 and tok[0] == "-" and (tok[1].isdigit() or tok[1] == ".")):
            out[-1] = f"{out[-1]}={tok}"
        else:
            out.append(tok)
    return out


EXIT_INTERNAL = 3
TRACEBACK_ENV = "HUMREP_TRACEBACK"


def _os_error_line(exc: OSError) -> str:
    """``PATH: reason`` for an operating-system error (read-only folder, a path under a file,
    a full disk ...), without the Python exception's decoration."""
    import os

    reason = exc.strerror or exc.__class__.__name__
    where = exc.filename if exc.filename is not None else ""
    if exc.filename2 is not None:
        where = f"{where} -> {exc.filename2}"
    if not where:
        return reason if exc.strerror else str(exc) or reason
    return f"{os.fsdecode(where)}: {reason}"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code: 0 done, 1 a valid
    negative result, 2 bad input or a place that cannot be written, 3 an internal error (a bug:
    one line, and the traceback with ``--traceback`` or ``HUMREP_TRACEBACK=1``), 130 interrupted."""
    import os

    argv = list(sys.argv[1:] if argv is None else argv)
    show_traceback = "--traceback" in argv or os.environ.get(TRACEBACK_ENV, "") not in ("", "0")
    argv = [a for a in argv if a != "--traceback"]
    try:
        command = argv[0] if argv and argv[0] in COMMANDS else None
        args = build_parser(command).parse_args(_attach_negative_values(argv))
        return int(args.func(args) or 0)
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except HumrepError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `humrep ... | head`
        return 0
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except OSError as exc:   # where the user asked us to read or write
        if show_traceback:
            raise
        print(f"error: {_os_error_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug: say so on one line, with its own exit code
        if show_traceback:
            raise
        text = " ".join(str(exc).split())[:200]
        print(f"internal error: {exc.__class__.__name__}: {text} (a bug in humrep_lab; run "
              f"again with --traceback or {TRACEBACK_ENV}=1 for the details)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
