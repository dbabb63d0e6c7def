"""Building the compiled kernels (what ``make`` runs: ``python -m humrep_lab.kernels``): the
ahead-of-time extension module with ``numba.pycc``, and numba's JIT cache for the fallback
(:mod:`humrep_lab.kernels` decides which one a process runs). Its source is hashed into the AOT
module's name together with the kernels' own: editing either means a rebuild.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TextIO

from humrep_lab.kernels import (
    AOT_PREFIX,
    ENTRY_POINTS,
    KERNEL_MODULES,
    MODE_ENV,
    KernelModeError,
    aot_path,
    mode,
    notify_if_compiling,
    symbol,
)


def warm() -> float:
    """Compile (or load) every kernel by mapping a short piece of the bundled trial against
    three virtual tool frames; returns the seconds it took."""
    from humrep_lab.demo import bundled_trial
    from humrep_lab.mapping.sweep import map_toolframes
    from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes
    from humrep_lab.motion.activities import window
    from humrep_lab.motion.io import read_trajectory

    t0 = time.perf_counter()
    traj = window(read_trajectory(bundled_trial(), side="right"), 0.0, 0.5)
    vt = virtual_toolframes(Fixture(humerus_length=traj.humerus_length_or_default,
                                    n_rotations=1))
    map_toolframes(traj.times, traj.T_lab_humerus, vt.T_EE_H, vt.labels)
    return time.perf_counter() - t0


def _compile_aot(name: str, out_dir: str) -> None:
    """In a JIT-mode process: compile every entry point into the extension ``name`` in
    ``out_dir`` with ``numba.pycc``. Each export is a forwarder calling the kernel's own
    dispatcher, so that the kernel keeps its options (``error_model``, ``inline``); numba's
    AOT flags apply to the forwarder only."""
    if mode() != "jit":
        raise KernelModeError(f"the AOT build runs with {MODE_ENV}=jit")
    import warnings

    with warnings.catch_warnings():        # pycc is "pending deprecation" (no successor yet)
        warnings.simplefilter("ignore")
        from numba.pycc import CC

    for module in KERNEL_MODULES:
        importlib.import_module(module)
    cc = CC(name, source_module=__name__)
    cc.output_dir = out_dir
    for (module, fn_name), signature in sorted(ENTRY_POINTS.items()):
        dispatcher = getattr(sys.modules[module], fn_name)
        args = ", ".join(f"a{i}" for i in range(dispatcher.py_func.__code__.co_argcount))
        namespace = {"_kernel": dispatcher}
        exec(f"def forward({args}):\n    return _kernel({args})\n", namespace)
        cc.export(symbol(module, fn_name), signature)(namespace["forward"])
    cc.compile()


def build_aot(force: bool = False, stream: TextIO | None = None) -> Path:
    """Build the AOT module of the current sources into :func:`aot_dir` unless it is there
    (or ``force``), in a child process (JIT mode, numba's cache in a throw-away folder so
    that every kernel is compiled from its source); remove the modules of other sources.
    Returns its path."""
    path = aot_path()
    if path.exists() and not force:
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    name = path.name.split(".")[0]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="humrep-aot-", dir=path.parent) as tmp:
        env = {**os.environ, MODE_ENV: "jit", "NUMBA_CACHE_DIR": os.path.join(tmp, "cache")}
        code = f"from humrep_lab.kernels_build import _compile_aot; _compile_aot({name!r}, {tmp!r})"
        subprocess.run([sys.executable, "-c", code], env=env, check=True)
        os.replace(os.path.join(tmp, path.name), path)
    for old in path.parent.glob(AOT_PREFIX + "*"):
        if old != path:
            old.unlink()
    print(f"ahead-of-time kernels built ({time.perf_counter() - t0:.1f} s): {path}",
          file=stream or sys.stderr)
    return path


def _warm_jit() -> None:
    """Warm numba's JIT cache (the fallback path, and what the JIT-mode tests load)."""
    if mode() != "jit":
        code = "from humrep_lab.kernels_build import _warm_jit; _warm_jit()"
        subprocess.run([sys.executable, "-c", code], env={**os.environ, MODE_ENV: "jit"},
                       check=True)
        return
    notify_if_compiling()
    print(f"numba kernels ready ({warm():.1f} s)", file=sys.stderr)


def main(argv: list[str]) -> None:
    """``python -m humrep_lab.kernels [--force] [--jit-only]`` (what ``make`` runs): build the
    AOT module if the sources changed (``--force``: anyway; a failed build is a warning, not
    an error: the JIT path remains), then warm numba's JIT cache."""
    if "--jit-only" not in argv:
        try:
            build_aot(force="--force" in argv)
        except (subprocess.CalledProcessError, OSError) as exc:
            # no C compiler, no setuptools, a numba without pycc...: every command still
            # works, on the JIT kernels (and says so when they need compiling)
            print(f"warning: the ahead-of-time kernels could not be built ({exc}); commands "
                  "use numba's JIT kernels (about 1 s more per command). Fix the build "
                  "(a C compiler, setuptools) and run `python -m humrep_lab.kernels`.",
                  file=sys.stderr)
    _warm_jit()
