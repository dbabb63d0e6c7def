"""The FANUC driver against the simulated controller over loopback: joint stream quality and
upload-to-running latency.

Run: ``.venv/bin/python benchmarks/bench_fanuc_stream.py [--seconds 60]``. Simulator and driver
share this process (as in the tests), so the CPU share counts both sides. One JSON line per case:

- ``stream``: samples received in ``--seconds`` at the nominal rate (8 ms = 125 Hz, and 12 ms =
  83 Hz), lost (gaps in ``seq``) and duplicated samples (goal 0), jitter of the controller
  timestamps and of the host receive times (std and max deviation from the period, ms), and
  the process CPU share (CPU s / wall s);
- ``upload_to_running``: from ``upload()`` (validate, FTP STOR of INIT and main, read back and
  compare) to the first STATUS that says RUNNING after ``run()``, for programs of 10 and 200
  motion lines, median and max of 5.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(__file__))
sys.path.insert(0, os.path.dirname(os.path.dirname(__file__)))

import numpy as np
from _common import emit, machine

from instruments.fanuc.client import FanucController
from instruments.fanuc.interface import ProgramState
from instruments.fanuc.settings import FanucSettings
from instruments.fanuc.sim import SimControllerServer, SimControllerSettings
from tests.instruments.conftest import write_programs


def driver_settings(sim: SimControllerServer) -> FanucSettings:
    a = sim.addresses()
    return FanucSettings(host=a["ftp"][0], ftp_port=a["ftp"][1], command_port=a["command"][1],
                         stream_port=a["stream"][1], abort_port=a["abort"][1])


def bench_stream(seconds: float, period_s: float) -> None:
    with SimControllerServer(SimControllerSettings(stream_period_s=period_s)) as sim, \
            FanucController(driver_settings(sim)) as c, c.open_joint_stream() as stream:
        stream.read(2.0)                                   # connected, first samples in
        pages = []
        wall0, cpu0 = time.perf_counter(), time.process_time()
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            pages.append(stream.read(0.5))
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    seq = np.concatenate([p.seq for p in pages])
    t_c = np.concatenate([p.t_controller_s for p in pages])
    t_h = np.concatenate([p.t_host_s for p in pages])
    steps = np.diff(seq)
    dc = (np.diff(t_c) - period_s) * 1e3
    dh = (np.diff(t_h) - period_s) * 1e3
    emit("stream", len(seq), wall, rate_hz=round(1 / period_s, 2),
         expected=round(wall / period_s),
         lost=int((steps[steps > 1] - 1).sum()), duplicated=int((steps <= 0).sum()),
         controller_jitter_ms={"std": round(float(dc.std()), 4),
                               "max": round(float(np.abs(dc).max()), 4)},
         host_jitter_ms={"std": round(float(dh.std()), 3),
                         "max": round(float(np.abs(dh).max()), 3)},
         cpu_share=round(cpu / wall, 4), machine=machine())


def bench_upload_to_running(lines: int, repeat: int = 5) -> None:
    rng = np.random.default_rng(5)
    home = np.array([0.0, 0.0, 0.0, 0.0, -90.0, 0.0])
    targets = [tuple(home + np.array([10, 5, 5, 10, 10, 10]) * np.sin(k / 7 + rng.uniform(0, 1)))
               for k in range(lines - 1)]
    times = []
    with tempfile.TemporaryDirectory() as d, SimControllerServer() as sim, \
            FanucController(driver_settings(sim)) as c:
        for i in range(repeat):
            path = write_programs(Path(d), name=f"B{i}", targets=targets, segment_s=0.1)
            t0 = time.perf_counter()
            c.upload(path)
            c.run(f"B{i}", confirm=True)
            while c.status().state != ProgramState.RUNNING:
                pass
            times.append(time.perf_counter() - t0)
            c.abort()
            size = path.stat().st_size
    emit("upload_to_running", lines, float(np.median(times)), max_s=round(max(times), 4),
         bytes=size, machine=machine())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    bench_upload_to_running(10)
    bench_upload_to_running(200)
    bench_stream(args.seconds, 0.008)
    bench_stream(min(args.seconds, 20.0), 0.012)


if __name__ == "__main__":
    main()
