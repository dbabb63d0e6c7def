"""Start-up cost of the ``humrep`` process (the fast-start targets of issue 12).

Run: ``.venv/bin/python benchmarks/bench_cli_startup.py``. One JSON line per case, best of 7
fresh processes (``sys.executable -m humrep_lab.cli``, the console script's code path):

- ``python_bare``: an empty interpreter (the floor every command pays).
- ``version`` / ``help``: ``humrep --version``, ``humrep --help`` (target < 0.2 s).
- ``map_overhead``: ``humrep map`` of the bundled CMU 14_14 jumping jacks (0-3.8 s, 200 Hz,
  smoothed) against 36 virtual tool frames, process wall time minus the mapping time it reports
  (reading, imports, loading the cached kernels, writing outputs; target < 0.5 s), with both.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))

from _common import emit, machine

HUMREP = [sys.executable, "-m", "humrep_lab.cli"]


def _wall(cmd: list[str], repeat: int = 7) -> tuple[float, str]:
    best, out = float("inf"), ""
    for _ in range(repeat):
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        best = min(best, time.perf_counter() - t0)
        out = proc.stdout
    return best, out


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
    t, _ = _wall([sys.executable, "-c", "pass"])
    emit("python_bare", 0, t)
    for name, argv in (("version", ["--version"]), ("help", ["--help"])):
        t, _ = _wall([*HUMREP, *argv])
        emit(name, 0, t, target_s=0.2, meets_target=t < 0.2)
    with tempfile.TemporaryDirectory() as tmp:
        trial = _trial(Path(tmp))
        cmd = [*HUMREP, "map", str(trial), "--toolframes", "36", "--out", str(Path(tmp) / "m"),
               "--json"]
        subprocess.run(cmd, capture_output=True)          # compiles the kernels if needed
        best = None
        for _ in range(3):
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - t0
            mapping = json.loads(proc.stdout.strip().splitlines()[-1])["seconds"]
            if best is None or wall - mapping < best[0] - best[1]:
                best = (wall, mapping)
        wall, mapping = best
        emit("map_overhead", 36, wall - mapping, process_s=round(wall, 3),
             mapping_s=mapping, target_s=0.5, meets_target=wall - mapping < 0.5)


if __name__ == "__main__":
    main()
