"""The package's own exception types.

Every error a user can cause (bad file, bad argument, unreachable pose, instrument in the wrong
state) is raised as a :class:`HumrepError` subclass whose message names what was wrong and where.
The CLI prints ``str(error)`` on one line and exits non-zero, without a traceback.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path


class HumrepError(Exception):
    """Base class of every error humrep_lab raises on purpose."""


class InputFormatError(HumrepError, ValueError):
    """A file or argument does not have the expected format.

    The message reads ``FILE:LINE: field FIELD: problem (expected ...)``; parts that are not
    known are left out.
    """

    def __init__(
        self,
        problem: str,
        *,
        path: str | Path | None = None,
        line: int | None = None,
        field: str | None = None,
        expected: str | None = None,
    ) -> None:
        self.problem = problem
        self.path = None if path is None else str(path)
        self.line = line
        self.field = field
        self.expected = expected
        where = ""
        if self.path is not None:
            where = self.path + (f":{line}" if line is not None else "") + ": "
        elif line is not None:
            where = f"line {line}: "
        what = f"field {field}: " if field is not None else ""
        tail = f" (expected {expected})" if expected is not None else ""
        super().__init__(f"{where}{what}{problem}{tail}")


def check_known_keys(values: Iterable[str], known: Iterable[str], field: str,
                     expected: str) -> None:
    """Refuse a settings table with keys outside ``known``: :class:`InputFormatError`
    "unknown key(s) a, b" naming ``field`` (e.g. ``settings.refine``) and ``expected``."""
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise InputFormatError(f"unknown key(s) {', '.join(unknown)}", field=field,
                               expected=expected)


class KinematicsError(HumrepError, ValueError):
    """A kinematic request cannot be met (unreachable pose, joints outside limits, ...)."""


class OutputError(HumrepError):
    """A result cannot be written where it was asked for (read-only folder, a path under a
    file, a full disk, a folder where a file was expected, ...). Exit code 2, like bad input."""
