"""The compiled kernels: the one decorator every numba kernel of the package is defined with
(:func:`kernel`) and the one place that decides how they run (their build:
:mod:`humrep_lab.kernels_build`).

The same Python functions run one of two ways:

- **ahead of time** (AOT, the default after ``make``): ``python -m humrep_lab.kernels`` compiles
  every entry point with ``numba.pycc`` into one extension module in ``humrep_lab/_aot/``
  (gitignored; ``HUMREP_KERNELS_DIR`` moves it), named by a hash of the kernel sources
  (:func:`source_hash`). A process that finds the module of the current sources loads it in
  about a millisecond and never imports numba (which costs ≈ 0.3 s to import and ≈ 0.7 s to
  load cached kernels: README). The entry points (kernels given a signature) become the
  module's functions behind an argument check (:func:`_checked`); the helpers (no signature)
  are compiled into the entry points and stay plain Python functions at run time.
- **just in time** (JIT), when the module is absent, stale or unloadable, or with
  ``HUMREP_KERNELS=jit``: ``numba.njit`` with the same options. numba compiles a kernel at its
  first call and caches the machine code on disk (next to the sources, or in numba's user
  cache when that folder is read-only), so the first command after an edit or an installation
  spends :data:`COMPILE_SECONDS` compiling; :func:`notify_if_compiling` says so in one line
  instead of appearing to hang.

``HUMREP_KERNELS=aot`` refuses the JIT fallback (tests, benchmarks); ``auto`` is the default.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.machinery
import importlib.util
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any, TextIO

MODE_ENV = "HUMREP_KERNELS"
MODES = ("auto", "aot", "jit")

KERNEL_MODULES: tuple[str, ...] = (
    "humrep_lab.robot.opw",
    "humrep_lab.mapping.paths",
    "humrep_lab.mapping.evaluate",
    "humrep_lab.mapping.optimize",
    "humrep_lab.cell.clearance",
    "humrep_lab.cell.visibility",
)
"""Every module that defines kernels (their sources are hashed into the AOT module's name)."""

KERNELS: tuple[tuple[str, str], ...] = (
    ("humrep_lab.robot.opw", "solve_arm"),
    ("humrep_lab.mapping.paths", "unwrap_path"),
    ("humrep_lab.mapping.evaluate", "_evaluate_kernel"),
    ("humrep_lab.mapping.optimize", "_fill_constraints"),
    ("humrep_lab.cell.clearance", "_trajectory_kernel"),
)
"""(module, function) of the JIT kernels every mapping calls (the first-run notice's list)."""

COMPILE_SECONDS = (10, 40)
"""What compiling every kernel once takes (s) on the 2-vCPU VM: about 8 s idle (measured
before), 37 s with other jobs on both cores (``python -m humrep_lab.kernels`` prints it)."""

DIR_ENV = "HUMREP_KERNELS_DIR"
PACKAGE_DIR = Path(__file__).resolve().parent
AOT_DIR = PACKAGE_DIR / "_aot"
"""Where ``make`` builds the AOT module (``HUMREP_KERNELS_DIR`` overrides it)."""
AOT_PREFIX = "humrep_kernels_"


class KernelModeError(RuntimeError):
    """``HUMREP_KERNELS`` asks for something this installation cannot give."""


# -- which way -----------------------------------------------------------------------------
def source_hash() -> str:
    """16 hex digits of SHA-256 over the build (:mod:`humrep_lab.kernels_build`) and every
    :data:`KERNEL_MODULES` source: the AOT module is used only when it was built from exactly
    these sources."""
    h = hashlib.sha256()
    for rel in ("kernels_build.py", *(m.removeprefix("humrep_lab.").replace(".", "/") + ".py"
                                      for m in KERNEL_MODULES)):
        h.update(rel.encode() + b"\0" + (PACKAGE_DIR / rel).read_bytes() + b"\0")
    return h.hexdigest()[:16]


def aot_dir() -> Path:
    """The folder of the AOT module: ``$HUMREP_KERNELS_DIR`` or :data:`AOT_DIR`."""
    return Path(os.environ.get(DIR_ENV) or AOT_DIR)


def aot_path() -> Path:
    """Where the AOT module of the current sources is (or would be) built."""
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    return aot_dir() / f"{AOT_PREFIX}{source_hash()}{suffix}"


def mode() -> str:
    """The ``HUMREP_KERNELS`` setting: auto (default), aot or jit."""
    value = os.environ.get(MODE_ENV, "auto").strip().lower() or "auto"
    if value not in MODES:
        raise KernelModeError(f"{MODE_ENV}={value!r}: expected one of {', '.join(MODES)}")
    return value


@functools.cache
def aot_status() -> tuple[ModuleType | None, str]:
    """(the loaded AOT module or None, why: ``"loaded"``, ``"disabled"`` (``jit``),
    ``"absent"``, ``"stale"`` (built from other sources) or ``"unloadable: ..."``), decided
    once per process."""
    how = mode()
    if how == "jit":
        return None, "disabled"
    path = aot_path()
    if path.exists():
        try:
            spec = importlib.util.spec_from_file_location(path.name.split(".")[0], path)
            assert spec is not None and spec.loader is not None
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            return module, "loaded"
        except (ImportError, OSError) as exc:
            why = f"unloadable: {exc}"
    else:
        why = "stale" if any(aot_dir().glob(AOT_PREFIX + "*")) else "absent"
    if how == "aot":
        raise KernelModeError(f"{MODE_ENV}=aot but the ahead-of-time kernels are {why} "
                              f"({path}; `python -m humrep_lab.kernels` builds them)")
    return None, why


def using_aot() -> bool:
    """Whether this process runs the AOT-compiled kernels."""
    return aot_status()[0] is not None


# -- the decorator ---------------------------------------------------------------------------
ENTRY_POINTS: dict[tuple[str, str], str] = {}
"""(module, function) → numba signature of every kernel callable from Python (filled as the
kernel modules are imported; what the AOT build exports)."""


def kernel(signature: str | None = None, **options: Any) -> Callable[[Callable], Any]:
    """Define a compiled kernel: ``numba.njit(**options)`` on the JIT path; on the AOT path the
    AOT module's function for an entry point (``signature`` given, a numba signature string
    with explicit layouts: ``"void(f8[:, ::1], i8)"``; ``[:, :]`` accepts any strides,
    ``[:, ::1]`` needs C-contiguous arrays) and the undecorated function for a helper
    (compiled into the entry points; called from Python it runs as plain Python)."""

    def decorate(fn: Callable) -> Any:
        if signature is not None:
            ENTRY_POINTS[(fn.__module__, fn.__name__)] = signature
        module = aot_status()[0]
        if module is None:
            from numba import njit

            return njit(**options)(fn)
        if signature is None:
            return fn
        compiled = getattr(module, symbol(fn.__module__, fn.__name__), None)
        if compiled is None:                 # a module missing from KERNEL_MODULES
            raise KernelModeError(f"{fn.__module__}.{fn.__name__} is not in the ahead-of-time "
                                  f"module: list {fn.__module__} in humrep_lab.kernels."
                                  "KERNEL_MODULES and rebuild (`python -m humrep_lab.kernels`)")
        return _checked(compiled, fn, signature)

    return decorate


def symbol(module: str, name: str) -> str:
    """The AOT module's name of the kernel ``module.name``."""
    return f"{module.replace('.', '_')}__{name}"


_DTYPES = {"f8": "float64", "float64": "float64", "i8": "int64", "int64": "int64",
           "b1": "bool", "boolean": "bool"}


def array_arguments(signature: str) -> list[tuple[int, str, int, bool]]:
    """(position, dtype name, ndim, C-contiguous required) of each array argument of a numba
    signature string (``ret(arg, ...)``, arrays ``f8[:, ::1]``); scalars are left out.

    >>> array_arguments("void(f8[:, ::1], i8, b1[:])")
    [(0, 'float64', 2, True), (2, 'bool', 1, False)]
    """
    depth, start = 0, -1
    for k in range(len(signature) - 1, -1, -1):      # the arguments: the last (...) group
        depth += {")": 1, "(": -1}.get(signature[k], 0)
        if depth == 0:
            start = k
            break
    args, depth, cur = [], 0, ""
    for c in signature[start + 1:-1]:
        depth += {"[": 1, "(": 1, "]": -1, ")": -1}.get(c, 0)
        if c == "," and depth == 0:
            args.append(cur.strip())
            cur = ""
        else:
            cur += c
    if cur.strip():
        args.append(cur.strip())
    out = []
    for i, arg in enumerate(args):
        m = re.fullmatch(r"(\w+)(?:\[(.*)\])?", arg)
        if m is None or m.group(1) not in _DTYPES:
            raise ValueError(f"kernel signature {signature!r}: argument {arg!r} is not one of "
                             f"{sorted(_DTYPES)} (a scalar or an array of it)")
        if m.group(2) is None:
            continue
        dims = [d.replace(" ", "") for d in m.group(2).split(",")]
        if any(d != ":" for d in dims[:-1]) or dims[-1] not in (":", "::1"):
            raise ValueError(f"kernel signature {signature!r}: {arg!r}: only [:, ..., :] "
                             "(any strides) and [:, ..., ::1] (C-contiguous) are supported")
        out.append((i, _DTYPES[m.group(1)], len(dims), dims[-1] == "::1"))
    return out


def _checked(compiled: Callable, fn: Callable, signature: str) -> Callable:
    """``compiled`` behind a check of its array arguments: an AOT function reads memory as its
    signature says (numba's unboxing checks only the item size), so a wrong dtype, ndim or a
    strided array where C order is compiled in would give wrong numbers, not an error. The JIT
    dispatcher would compile another version instead; here it is a TypeError naming what."""
    import numpy as np

    specs = [(i, np.dtype(dt), nd, c) for i, dt, nd, c in array_arguments(signature)]
    n_args = fn.__code__.co_argcount
    ndarray = np.ndarray

    def call(*args: Any) -> Any:
        if len(args) != n_args:
            raise TypeError(f"{fn.__qualname__}: {n_args} arguments expected, got {len(args)}")
        for i, dtype, ndim, contiguous in specs:
            a = args[i]
            if (type(a) is not ndarray or a.dtype != dtype or a.ndim != ndim
                    or (contiguous and not a.flags.c_contiguous)):
                raise TypeError(f"{fn.__qualname__}: argument {i} "
                                f"({fn.__code__.co_varnames[i]}) must be a "
                                f"{'C-contiguous ' if contiguous else ''}{ndim}-d {dtype} "
                                f"array (signature {signature}), got {_describe(a)}")
        return compiled(*args)

    functools.update_wrapper(call, fn)
    call.compiled = compiled          # type: ignore[attr-defined]
    return call


def _describe(a: Any) -> str:
    if hasattr(a, "dtype") and hasattr(a, "ndim"):
        order = "C-contiguous" if a.flags.c_contiguous else "strided"
        return f"a {order} {a.ndim}-d {a.dtype} {type(a).__name__}"
    return type(a).__name__


# -- the first-run notice ---------------------------------------------------------------------
def uncached_kernels(kernels: tuple[tuple[str, str], ...] = KERNELS) -> list[str]:
    """The ``module.function`` names among ``kernels`` whose on-disk JIT cache holds no compiled
    version for the current sources (missing, or stale after an edit); none on the AOT path.
    Imports the modules.

    Reads numba's cache index through its (private) cache object; if a numba release moves it,
    nothing is reported rather than a false notice.
    """
    missing = []
    for module, name in kernels:
        dispatcher = getattr(importlib.import_module(module), name)
        try:
            index = dispatcher._cache._cache_file._load_index()
        except AttributeError:
            return []
        except Exception:           # an unreadable index: numba recompiles, so do we say
            index = {}
        if not index:
            missing.append(f"{module}.{name}")
    return missing


IK_KERNELS: tuple[tuple[str, str], ...] = (("humrep_lab.robot.opw", "solve_branches"),)
"""The compiled entry point of the inverse kinematics alone (``humrep robot ik``)."""


def notify_if_compiling(stream: TextIO | None = None,
                        kernels: tuple[tuple[str, str], ...] | None = None) -> bool:
    """Print one line on ``stream`` (stderr) when the kernels a command is about to call
    (``kernels``; default :data:`KERNELS`, every mapping's) are not cached yet (never on the
    AOT path); returns whether it did."""
    if using_aot():
        missing = []
    else:
        missing = uncached_kernels() if kernels is None else uncached_kernels(kernels)
    if missing:
        lo, hi = COMPILE_SECONDS
        why = aot_status()[1]
        hint = ("" if why == "disabled" else
                f"; the ahead-of-time build is {why.split(':')[0]}: `make` or `python -m "
                "humrep_lab.kernels` rebuilds it")
        print(f"compiling the numba kernels once ({len(missing)} to build, about {lo}-{hi} s; "
              f"later runs load them from the cache{hint})", file=stream or sys.stderr,
              flush=True)
    return bool(missing)


if __name__ == "__main__":
    from humrep_lab.kernels_build import main

    main(sys.argv[1:])
