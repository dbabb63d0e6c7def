"""The compiled (numba) kernels: a one-line notice when they are about to be compiled, and a
warm-up that compiles them ahead of use (``python -m humrep_lab.kernels``, run by ``make``).

numba compiles a kernel at its first call and caches the machine code on disk (next to the
sources, or in numba's user cache when that folder is read-only). The first command after an
installation therefore spends :data:`COMPILE_SECONDS` compiling; without a word it looks hung.
"""

from __future__ import annotations

import importlib
import sys
import time
from typing import TextIO

KERNELS: tuple[tuple[str, str], ...] = (
    ("humrep_lab.robot.opw", "solve_arm"),
    ("humrep_lab.mapping.paths", "unwrap_path"),
    ("humrep_lab.mapping.evaluate", "_evaluate_kernel"),
    ("humrep_lab.mapping.optimize", "_fill_constraints"),
    ("humrep_lab.cell.clearance", "_trajectory_kernel"),
)
"""(module, function) of the compiled entry points every mapping calls."""

COMPILE_SECONDS = (10, 40)
"""What compiling every kernel once takes (s) on the 2-vCPU VM: about 8 s idle (measured
before), 37 s with other jobs on both cores (``python -m humrep_lab.kernels`` prints it)."""


def uncached_kernels(kernels: tuple[tuple[str, str], ...] = KERNELS) -> list[str]:
    """The ``module.function`` names among ``kernels`` whose on-disk cache holds no compiled
    version for the current sources (missing, or stale after an edit). Imports the modules.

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
    (``kernels``; default :data:`KERNELS`, every mapping's) are not cached yet; returns whether
    it did."""
    missing = uncached_kernels() if kernels is None else uncached_kernels(kernels)
    if missing:
        lo, hi = COMPILE_SECONDS
        print(f"compiling the numba kernels once ({len(missing)} to build, about {lo}-{hi} s; "
              "later runs load them from the cache)", file=stream or sys.stderr, flush=True)
    return bool(missing)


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


if __name__ == "__main__":
    notify_if_compiling()
    print(f"numba kernels ready ({warm():.1f} s)", file=sys.stderr)
