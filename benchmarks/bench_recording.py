"""Benchmark of the capture recorder, recovery and replay. One JSON line per case.

Cases:
- ``record_certus_max``: real-time producers for ``--seconds`` (60): the tracker at the Certus'
  maximum rate for the hemisphere (6 markers) and probe (4) markers, 4600 / (10 + 2) = 383 Hz,
  two rigid bodies per frame, and the joint stream at the controller's 8 ms interpolation rate
  (125 Hz, pages of 4 samples), each on its own thread; ``record_certus_10x``: 10× both rates.
  Quality: records lost (dropped by the queue + produced but not in the file; goal 0), the
  writer thread's CPU time as a share of one core, bytes per second written while recording
  (the unchunked ``.part``), the compacted file's size and the time ``close()`` took to compact
  it, the queue's high water.
- ``codec_tracker_frame``: encode one tracker frame of the record cases (the markers message and
  two poses) and decode its messages back, best of 7 over 5,000 frames: µs of CPU time per
  frame (the writer thread's encoding share of a record, the reader's share of a replay; CPU
  time, not wall time: the VM is shared).
- ``recover``: recovery of the ``record_certus_max`` file with its summary cut off (what a crash
  leaves), seconds and messages.
- ``kill9_loss``: the crash child killed with SIGKILL at 8 random moments: the largest data
  time lost (goal ≤ 100 ms).
- ``replay_60s``: ``humrep replay`` of a 60 s synthetic capture (tests/fakes/capture_lab):
  read, synchronize, verify, kinetics, report.
"""

from __future__ import annotations

import argparse
import struct
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from _common import emit, machine

from humrep_lab.recording import schemas as S
from humrep_lab.recording.reader import read_capture
from humrep_lab.recording.recover import recover
from humrep_lab.recording.replay import replay
from humrep_lab.recording.writer import Recorder
from instruments.fanuc.interface import JointSamples
from instruments.optotrak.interface import RigidBodyPose, TrackerFrame
from tests.fakes.capture_lab import LabTruth, attachments, make_items

CERTUS_HZ = 4600.0 / (10 + 2)
CONTROLLER_HZ = 125.0


def _paced(rate_hz: float, seconds: float, make, rec: Recorder, out: list,
           poll_s: float = 0.005) -> None:
    """Hand ``make(k, t_host)`` to the recorder at ``rate_hz``: every ``poll_s`` the frames
    that became due, as an acquisition thread polling the device's buffer does."""
    t0 = time.monotonic()
    k = 0
    n_total = int(seconds * rate_hz)
    while k < n_total:
        due = min(n_total, int((time.monotonic() - t0) * rate_hz) + 1)
        while k < due:
            rec.record(make(k, time.monotonic()))
            k += 1
        time.sleep(poll_s)
    out.append(k)


def _frame_content(rng: np.random.Generator):
    """10 markers, flags and two rigid bodies (a general rotation), as the record cases send."""
    from scipy.spatial.transform import Rotation

    markers = rng.normal(0, 0.3, (10, 3))
    flags = np.zeros(10, np.uint8)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.3, -0.2, 0.1]).as_matrix()
    T[:3, 3] = [1.0, 0.2, 0.3]
    return markers, flags, {"HS": RigidBodyPose(T, 5e-5, 6), "PROBE": RigidBodyPose(T, 4e-5, 4)}


def _best_cpu(fn, repeat: int = 7):
    """Minimum CPU time (s) of ``repeat`` calls, and the last result."""
    best, result = float("inf"), None
    for _ in range(repeat):
        t0 = time.process_time()
        result = fn()
        best = min(best, time.process_time() - t0)
    return best, result


def codec_case(n: int = 5000) -> dict:
    markers, flags, bodies = _frame_content(np.random.default_rng(1))
    frames = [TrackerFrame(k, k / CERTUS_HZ, 100.0 + k / CERTUS_HZ, markers, flags, bodies)
              for k in range(n)]
    t_enc, enc = _best_cpu(lambda: [S.encode_tracker_frame(f) for f in frames])
    msgs = [(S.CHANNELS[m.key].schema, m.data) for ms in enc for m in ms]
    t_dec, _ = _best_cpu(lambda: [S.decode_message(s, d) for s, d in msgs])
    return {"encode_us_per_frame": t_enc / n * 1e6, "decode_us_per_frame": t_dec / n * 1e6,
            "bytes_per_frame": sum(len(d) for _, d in msgs) / n}


def record_case(path: Path, scale: float, seconds: float) -> dict:
    rng = np.random.default_rng(1)
    markers, flags, bodies = _frame_content(rng)
    tr_hz = CERTUS_HZ * scale
    page = 4
    page_hz = CONTROLLER_HZ * scale / page
    q = rng.normal(0, 1, (page, 6))

    def frame(k, t):
        return TrackerFrame(k, k / tr_hz, t, markers, flags, bodies)

    def joints(k, t):
        seq = np.arange(k * page, (k + 1) * page)
        return JointSamples(seq, seq / (CONTROLLER_HZ * scale), np.full(page, t), q)

    produced: list[int] = []
    rec = Recorder(path)
    rec.start()
    cpu0 = None
    wall0 = time.perf_counter()
    threads = [threading.Thread(target=_paced, args=(tr_hz, seconds, frame, rec, produced)),
               threading.Thread(target=_paced, args=(page_hz, seconds, joints, rec, produced))]
    import psutil

    proc = psutil.Process()
    wid = rec._thread.native_id

    def writer_cpu():
        for th in proc.threads():
            if th.id == wid:
                return th.user_time + th.system_time
        return float("nan")

    cpu0 = writer_cpu()
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    cpu1 = writer_cpu()
    wall = time.perf_counter() - wall0
    t_close = time.perf_counter()
    rec.close()
    close_s = time.perf_counter() - t_close
    c = rec.counters()
    cap = read_capture(path)
    in_file = len(cap.tracker) + len(cap.joints) // page
    size = path.stat().st_size
    return {"rate_tracker_hz": round(tr_hz, 1), "rate_joints_hz": CONTROLLER_HZ * scale,
            "records_produced": sum(produced), "records_dropped": c.dropped,
            "records_lost": sum(produced) - in_file, "writer_cpu_share": (cpu1 - cpu0) / wall,
            "part_bytes_per_s": c.bytes_flushed / wall, "file_bytes": size,
            "close_compact_s": close_s,
            "queue_high_water": c.queue_high_water, "wall_s": wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    info = machine()
    t0 = time.perf_counter()
    r = codec_case()
    emit("codec_tracker_frame", 5000, time.perf_counter() - t0, **r, **info)
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for name, scale in (("record_certus_max", 1.0), ("record_certus_10x", 10.0)):
            r = record_case(d / f"{name}.mcap", scale, args.seconds)
            emit(name, r["records_produced"], r["wall_s"], **r, **info)

        src = d / "record_certus_max.mcap"
        data = src.read_bytes()
        # the footer (opcode, length, summary_start, summary_offset_start, crc) + magic
        end = struct.unpack_from("<Q", data, len(data) - 8 - 29 + 9)[0]
        crashed = d / "crashed.mcap.part"
        crashed.write_bytes(data[:end])             # the data section only: no summary/footer
        t0 = time.perf_counter()
        res = recover(crashed, d / "recovered.mcap")
        emit("recover", res.messages, time.perf_counter() - t0, source_bytes=res.source_bytes,
             **info)

        from tests.recording.crash_child import kill_run

        rng = np.random.default_rng(16)
        losses = []
        for run, (target, phase) in enumerate(zip(rng.integers(1, 2000, 8),
                                                  rng.uniform(0, 0.12, 8), strict=True)):
            _, t_last, _, part = kill_run(d, run, int(target), float(phase))
            cap = read_capture(recover(part).out)
            losses.append(t_last - cap.tracker.t_host_s[-1])
        emit("kill9_loss", len(losses), 0.0, max_lost_s=max(losses),
             mean_lost_s=float(np.mean(losses)), goal_s=0.1, **info)

        truth = LabTruth(duration_s=60.0)
        cap_path = d / "replay60.mcap"
        with Recorder(cap_path) as rec:
            for k, v in attachments(truth).items():
                rec.attach(k, v)
            for it in make_items(truth):
                rec.record(it)
        t0 = time.perf_counter()
        doc = replay(cap_path, d / "replay60")
        emit("replay_60s", doc["tracker_frames"], time.perf_counter() - t0,
             joint_samples=doc["joint_samples"], all_pass=doc["all_pass"],
             cross_check_lag_s=doc["sync"]["cross_check_lag_s"], **info)


if __name__ == "__main__":
    main()
