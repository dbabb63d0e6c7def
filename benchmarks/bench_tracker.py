"""Tracker capture benchmark: the study's marker set (hemisphere 7 + probe 4 = 11 markers) at the
Certus' maximum rate, 4600 / (11 + 2) = 353.8 Hz, and at 10× that for headroom, for 60 s.

Cases: the real driver (``OptotrakTracker``: binding worker thread, reader thread, duplicate
dropping, conversion) on the fake OAPI table running in real time (its frame counter follows
the wall clock; it solves the two rigid bodies by Kabsch on every poll, as rigid-on-host would);
and the simulated tracker (FK of the robot, visibility, noise, fits). A consumer calls
``get_frames`` in a loop, as the recorder will. Per case: frames lost (skipped frame numbers,
goal 0), latency from the moment a frame exists to the consumer holding it (p50/p99/max, ms),
and CPU (process CPU seconds per wall second: 1.0 = one core; includes the fake's own work).

The driver reads with ``DataGetNext…`` (frames in order from the device buffer, ~6 MB) unless
the ``latest`` cases are asked for (polling ``DataGetLatest…``).

Run: ``.venv/bin/python benchmarks/bench_tracker.py [--seconds 60] [--cases driver,sim,latest]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(__file__))
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np
from _common import emit, machine

from instruments.optotrak import oapi
from instruments.optotrak.driver import OptotrakDriverSettings, OptotrakTracker
from instruments.optotrak.interface import TrackerSettings
from instruments.optotrak.limits import max_frame_rate_hz
from instruments.optotrak.sim import SimulatedTracker, SwayingRobot, digitizing_scene
from instruments.simclock import SimClock
from tests.fakes.oapi import FakeOapi


def consume(tracker, seconds: float, frame_time) -> dict:
    """Run the consumer loop; latency of every frame from ``frame_time(frame) -> monotonic``."""
    numbers, lat = [], []
    c0, w0 = time.process_time(), time.monotonic()
    while time.monotonic() - w0 < seconds:
        frames = tracker.get_frames(0.1)
        now = time.monotonic()
        for f in frames:
            numbers.append(f.frame_number)
            lat.append(now - frame_time(f.frame_number))
    cpu_s = time.process_time() - c0
    cpu = cpu_s / (time.monotonic() - w0)
    numbers = np.array(numbers)
    lat = np.array(lat) * 1e3
    expected = int(numbers[-1] - numbers[0] + 1) if len(numbers) else 0
    return {"frames": len(numbers), "frames_expected": expected,
            "frames_lost": expected - len(np.unique(numbers)),
            "latency_ms_p50": float(np.percentile(lat, 50)) if len(lat) else None,
            "latency_ms_p99": float(np.percentile(lat, 99)) if len(lat) else None,
            "latency_ms_max": float(lat.max()) if len(lat) else None,
            "cpu_cores": round(cpu, 3),
            "cpu_ms_per_frame": round(1e3 * cpu_s / max(len(numbers), 1), 4)}


def scene_settings(rate: float) -> tuple[TrackerSettings, np.ndarray]:
    scene = digitizing_scene()
    defs = scene.definitions()
    T_hs = np.eye(4)
    T_hs[:3, 3] = [0.0, 0.1, -2.4]
    T_pr = np.eye(4)
    T_pr[:3, 3] = [0.1, -0.1, -2.3]
    mm = np.vstack([(defs[0].markers_body_m + T_hs[:3, 3]) * 1e3,
                    (defs[1].markers_body_m + T_pr[:3, 3]) * 1e3])
    return TrackerSettings(n_markers=scene.n_markers, frame_rate_hz=rate, marker_rate_hz=4600.0,
                           rigid_bodies=defs), mm


def bench_driver(rate: float, seconds: float, name: str, mode: str = "next") -> None:
    settings, mm = scene_settings(rate)
    fake = FakeOapi(mm, realtime=True)
    # the SCU's ~6 MB buffer at MOTOM's 3 sensors × 8 B per marker and frame
    fake.buffer_frames = int(6e6 // (settings.n_markers * 3 * 8))
    drv = OptotrakTracker(oapi.Oapi(fake.table, timeout_s=5.0),
                          OptotrakDriverSettings(settle_s=0.0, check_rate_limit=False,
                                                 read_mode=mode))
    try:
        drv.configure(settings)
        drv.start()
        res = consume(drv, seconds, fake.frame_time)
        res["frames_produced"] = fake._current_frame() + 1
        res["backlog_frames_at_end"] = res["frames_produced"] - res["frames"] \
            - drv.stats.frames_missed
        stats = drv.stats
        drv.stop()
    finally:
        drv.close()
        fake.release()
    emit(name, settings.n_markers, seconds, rate_hz=round(rate, 1), read_mode=mode,
         buffer_frames=fake.buffer_frames, **res, driver_frames_missed=stats.frames_missed,
         buffer_overruns=stats.buffer_overruns, duplicates_dropped=stats.duplicates_dropped,
         polls=stats.polls, consumer_dropped=stats.consumer_dropped, machine=machine())


def bench_sim(rate: float, seconds: float, name: str) -> None:
    settings, _ = scene_settings(rate)
    clock = SimClock()
    sim = SimulatedTracker(SwayingRobot(), clock, scene=digitizing_scene(),
                           rng=np.random.default_rng(0), rate_limit=False)
    sim.configure(settings)
    sim.start()

    def frame_time(n: int) -> float:
        return clock.start + float(sim.truth.lab_time(np.array([n]), rate)[0])

    res = consume(sim, seconds, frame_time)
    sim.close()
    emit(name, settings.n_markers, seconds, rate_hz=round(rate, 1), **res, machine=machine())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--cases", default="driver,sim")
    args = ap.parse_args()
    top = max_frame_rate_hz(11)
    cases = args.cases.split(",")
    if "driver" in cases:
        bench_driver(top, args.seconds, "tracker_driver_fake_oapi_max_rate")
        bench_driver(10 * top, args.seconds, "tracker_driver_fake_oapi_10x")
    if "latest" in cases:
        bench_driver(top, args.seconds, "tracker_driver_latest_max_rate", mode="latest")
        bench_driver(10 * top, args.seconds, "tracker_driver_latest_10x", mode="latest")
    if "sim" in cases:
        bench_sim(top, args.seconds, "tracker_sim_max_rate")
        bench_sim(10 * top, args.seconds, "tracker_sim_10x")


if __name__ == "__main__":
    main()
