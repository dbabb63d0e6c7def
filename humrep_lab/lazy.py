"""Lazy attributes of a package ``__init__`` (PEP 562), so that importing a subpackage for its
command-line registration (``humrep_lab.robot.cli``) does not import numpy, numba and the
package's every module: a name is imported from its module on first access.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(package: str, names: Mapping[str, str]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``; ``names`` maps an exported name to the
    submodule (relative to ``package``) that defines it.

    >>> getattr_, _ = lazy_exports("humrep_lab", {"InputFormatError": "errors"})
    >>> getattr_("InputFormatError").__name__
    'InputFormatError'
    """

    def __getattr__(name: str) -> Any:
        try:
            module = names[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    def __dir__() -> list[str]:
        return sorted(names)

    return __getattr__, __dir__
