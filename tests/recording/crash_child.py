"""A recording process for the kill -9 test: records tracker frames in real time until killed.

Usage: ``python crash_child.py OUT.mcap STATE_FILE RATE_HZ``. Each flush prints
``flushed <written records>`` on stdout (the parent waits for these lines, not for time);
after each record handed to the recorder, the producer stores (records produced, host time of
the last one) in STATE_FILE (an mmap), which the parent reads after the kill.
"""

from __future__ import annotations

import mmap
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from humrep_lab.recording.writer import Recorder
from instruments.optotrak.interface import RigidBodyPose, TrackerFrame


def main() -> None:
    out, state_path, rate = sys.argv[1], sys.argv[2], float(sys.argv[3])
    with open(state_path, "r+b") as f:
        state = mmap.mmap(f.fileno(), 16)

    def on_flush(c) -> None:
        print(f"flushed {c.written_records}", flush=True)

    rec = Recorder(out, on_flush=on_flush, session={"test": "crash"})
    rec.start()
    rec.attach("MAIN.LS", b"/PROG MAIN\r\n/END\r\n", "text/plain")
    markers = np.arange(30.0).reshape(10, 3) * 1e-3
    flags = np.zeros(10, np.uint8)
    pose = RigidBodyPose(np.eye(4), 1e-4, 6)
    t0 = time.monotonic()
    k = 0
    while True:
        now = time.monotonic()
        due = int((now - t0) * rate) + 1
        while k < due:
            t = time.monotonic()
            rec.record(TrackerFrame(k, k / rate, t, markers, flags, {"HS": pose}))
            k += 1
            state[:16] = struct.pack("<qd", k, t)
        time.sleep(0.5 / rate)


def kill_run(tmp: Path, run: int, target: int, phase_s: float = 0.0, rate_hz: float = 500.0
             ) -> tuple[int, float, int, Path]:
    """Start this script as a child, wait until it reports >= ``target`` records flushed (its
    own events: the synchronization), then SIGKILL it ``phase_s`` later (a random phase
    within the flush cycle, so that the kill does not always land just after a flush).
    Returns (records produced, host time of the last one, the last flushed report, the
    ``.part`` it left)."""
    from humrep_lab.recording.writer import part_path

    out = tmp / f"crash{run}.mcap"
    state = tmp / f"state{run}"
    state.write_bytes(bytes(16))
    repo = Path(__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(repo))
    proc = subprocess.Popen([sys.executable, str(Path(__file__)), str(out), str(state),
                             str(rate_hz)], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, env=env, text=True)
    flushed = 0
    try:
        for line in proc.stdout:
            flushed = int(line.split()[1])
            if flushed >= target:
                break
        time.sleep(phase_s)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(30)
        proc.stdout.close()
    with open(state, "rb") as f:
        n, t_last = struct.unpack("<qd", mmap.mmap(f.fileno(), 16, access=mmap.ACCESS_READ)[:16])
    return n, t_last, flushed, part_path(out)


if __name__ == "__main__":
    main()
