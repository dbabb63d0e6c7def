"""Argument types for the command line: a number with a bound, refused with one clear line."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def number(kind: type[int] | type[float] = float, *, minimum: float | None = None,
           inclusive: bool = True, maximum: float | None = None,
           what: str = "a number") -> Callable[[str], float]:
    """An argparse ``type=`` that parses ``kind``, requires a finite value (and ``>= minimum``
    or ``> minimum``, and ``<= maximum``) and otherwise says ``'<text>' is not <what>``.

    >>> number(float, minimum=0, inclusive=False, what="a rate > 0 Hz")("200")
    200.0
    """

    def parse(text: str) -> float:
        try:
            value = kind(text)
        except ValueError:
            value = math.nan
        ok = math.isfinite(value) and (
            minimum is None or (value >= minimum if inclusive else value > minimum)) and (
            maximum is None or value <= maximum)
        if not ok:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}")
        return value

    return parse
