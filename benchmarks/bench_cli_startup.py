"""Start-up cost of the ``humrep`` process (the fast-start targets of issue 12).

Run: ``.venv/bin/python benchmarks/bench_cli_startup.py``. One JSON line per case, best of 7
fresh processes, 5 for ``map`` (``sys.executable -m humrep_lab.cli``, the console script's
code path):

- ``python_bare``: an empty interpreter (the floor every command pays).
- ``version`` / ``help``: ``humrep --version``, ``humrep --help`` (target < 0.2 s).
- ``map_overhead``: ``humrep map`` of the bundled CMU 14_14 jumping jacks (0-3.8 s, 200 Hz,
  smoothed) against 36 virtual tool frames, minus the mapping itself (reading, imports,
  loading the kernels, writing outputs; target < 0.5 s).

``seconds`` is wall time; ``cpu_s`` the CPU time (user + sys) of the child process, which a
loaded machine inflates far less (the VM is shared: compare ``python_bare`` with its idle
~0.02 s to see how loaded it was). For ``map_overhead`` the mapping's share is the CPU time of
the same ``map_toolframes`` call (the command's cell and the trial's specimen) made in this
process; ``kernels`` says which kernels the command ran (``aot``: the ahead-of-time module,
``jit``: numba's cache).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))

from _common import emit, machine

HUMREP = [sys.executable, "-m", "humrep_lab.cli"]


def _child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _run(cmd: list[str]) -> tuple[float, float, str]:
    """(wall s, CPU s, stdout) of one fresh process."""
    c0, t0 = _child_cpu(), time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    return time.perf_counter() - t0, _child_cpu() - c0, proc.stdout


def _wall(cmd: list[str], repeat: int = 7) -> tuple[float, float, str]:
    """Best wall and best CPU time of ``repeat`` runs, and the last stdout."""
    runs = [_run(cmd) for _ in range(repeat)]
    return min(r[0] for r in runs), min(r[1] for r in runs), runs[-1][2]


def _trial(folder: Path) -> Path:
    from humrep_lab.demo import bundled_trial
    from humrep_lab.motion.io import read_trajectory, write_trajectory
    from humrep_lab.motion.prepare import ConvertSettings, prepare

    traj, _ = prepare(read_trajectory(bundled_trial(), side="right"),
                      ConvertSettings(start_s=0.0, end_s=3.8, rate_hz=200.0, smooth=True,
                                      activity="JJ"))
    path = folder / "cmu_14_14_JJ.parquet"
    write_trajectory(traj, path)
    return path


def main() -> None:
    print(json.dumps({"machine": machine()}), flush=True)
    t, cpu, _ = _wall([sys.executable, "-c", "pass"])
    emit("python_bare", 0, t, cpu_s=round(cpu, 4))
    for name, argv in (("version", ["--version"]), ("help", ["--help"])):
        t, cpu, _ = _wall([*HUMREP, *argv])
        emit(name, 0, t, cpu_s=round(cpu, 4), target_s=0.2, meets_target=cpu < 0.2)
    with tempfile.TemporaryDirectory() as tmp:
        trial = _trial(Path(tmp))
        cmd = [*HUMREP, "map", str(trial), "--toolframes", "36", "--out", str(Path(tmp) / "m"),
               "--json"]
        subprocess.run(cmd, capture_output=True)          # compiles the kernels if needed
        runs = [_run(cmd) for _ in range(5)]
        wall, cpu = min(r[0] for r in runs), min(r[1] for r in runs)
        reported = min(json.loads(r[2].strip().splitlines()[-1])["seconds"] for r in runs)
        mapping_cpu = _mapping_cpu(trial)
        emit("map_overhead", 36, wall - reported, cpu_s=round(cpu - mapping_cpu, 4),
             process_s=round(wall, 3), process_cpu_s=round(cpu, 3),
             mapping_s=reported, mapping_cpu_s=round(mapping_cpu, 3), target_s=0.5,
             meets_target=cpu - mapping_cpu < 0.5, kernels=_kernels())


def _kernels() -> str:
    """Which kernels the ``humrep`` processes ran (the same environment as this one)."""
    try:
        from humrep_lab.kernels import using_aot
    except ImportError:                      # a tree from before the AOT kernels
        return "jit"
    return "aot" if using_aot() else "jit"


def _mapping_cpu(trial: Path) -> float:
    """CPU seconds of the mapping ``humrep map`` does (the same settings and specimen, from the
    command's own ``_cell_settings``), in this process (kernels loaded, best of 3)."""
    import argparse

    from humrep_lab.mapping.cli import _cell_settings
    from humrep_lab.mapping.sweep import map_toolframes
    from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes
    from humrep_lab.motion.io import read_trajectory

    traj = read_trajectory(trial)
    vt = virtual_toolframes(Fixture(humerus_length=traj.humerus_length_or_default,
                                    n_rotations=12))
    settings, specimen = _cell_settings(
        argparse.Namespace(cell=None, tracker_pose=None, hemisphere=None), traj)
    best = float("inf")
    for _ in range(3):
        c0 = time.process_time()
        map_toolframes(traj.times, traj.T_lab_humerus, vt.T_EE_H, vt.labels, settings=settings,
                       specimen=specimen)
        best = min(best, time.process_time() - c0)
    return best


if __name__ == "__main__":
    main()
