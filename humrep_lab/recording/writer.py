"""The capture recorder: producers hand records to one writer thread through a bounded queue.

Acquisition threads call :meth:`Recorder.record`, which never blocks on the disk: it puts the
item in a bounded queue (``put_nowait``) and returns; when the queue is full the item is dropped,
counted per kind, reported (``on_overflow`` callback, a log warning) and recorded in the file as a
``humrep.Overflow`` message on ``/recorder/overflow`` and in the final ``recorder_statistics``
metadata — never silently. One writer thread encodes (:mod:`humrep_lab.recording.schemas`) and
writes the MCAP.

Crash safety. The file is written as ``NAME.mcap.part``; :meth:`Recorder.close` finishes it and
turns it into ``NAME.mcap`` (rewritten chunked + zstd, see ``compact``, or renamed). Records
are written unchunked (each message goes straight to the file buffer; the Python writer keeps
an open chunk in memory until it is full, which a kill loses whole — mcap-python.md §3) and the
buffer is flushed to the OS at least every ``flush_interval_s`` (50 ms): a kill -9 loses at
most what was queued or buffered since the last flush. ``humrep record recover`` turns a
``.part`` into a complete MCAP.

Usage (the session engine's view)::

    with Recorder(path, session={"operator": "A"}, settings_doc={...}) as rec:
        rec.attach("MAIN.LS", ls_bytes, "text/plain")
        rec.add_metadata("calibration", {...})
        rec.record(frame)            # TrackerFrame, JointSamples, TriggerEdge, SyncEdge, ...
        rec.counters()               # RecorderCounters snapshot, any thread
    # closed: NAME.mcap complete, rec.final_path
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import logging
import math
import os
import queue
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from humrep_lab.recording.schemas import (
    CHANNELS,
    ENCODERS,
    SCHEMA_VERSION,
    Overflow,
    RecordingError,
    body_topic,
    encode,
    encode_metadata,
    encode_overflow,
    kind_of,
    schema_bytes,
    schema_encoding,
)
from instruments.optotrak.interface import TrackerFrame

log = logging.getLogger(__name__)

PROFILE = "humrep"


@dataclass(frozen=True)
class RecorderSettings:
    """``queue_items``: capacity of the bounded queue (records, a JointSamples page is one;
    32768 ≈ 85 s of Certus frames at its maximum rate, 8.5 s at 10× — a disk stall's
    reserve: records still queued are lost in a crash, so the crash bound holds while the
    writer keeps up, which ``queue_high_water`` shows);
    ``flush_interval_s``: longest time written data stay in the process's buffer (the crash loss
    bound, with the queue's latency); ``fsync``: also fsync at each flush (power-loss safety,
    costs disk latency); ``buffer_bytes``: the file buffer; ``compact``: at close, rewrite the
    unchunked ``.part`` as the final file chunked and zstd-compressed with chunk indexes
    (smaller, seekable, and readable by rerun's MCAP importer, which ignores messages outside
    chunks); False renames the ``.part`` as it is."""

    queue_items: int = 32768
    flush_interval_s: float = 0.05
    fsync: bool = False
    buffer_bytes: int = 1 << 20
    compact: bool = True

    def __post_init__(self) -> None:
        if self.queue_items < 1:
            raise RecordingError(f"queue_items = {self.queue_items}: expected >= 1")
        if not 0 < self.flush_interval_s <= 1.0:
            raise RecordingError(f"flush_interval_s = {self.flush_interval_s}: expected "
                                 "0 < value <= 1 s")


@dataclass(frozen=True)
class RecorderCounters:
    """A snapshot of the recorder's counters (records = items handed to :meth:`record`)."""

    received: int = 0
    written_records: int = 0
    written_messages: int = 0
    dropped: int = 0
    dropped_by_kind: Mapping[str, int] = field(default_factory=dict)
    bytes_flushed: int = 0
    flushes: int = 0
    last_flush_host_s: float = math.nan
    queue_high_water: int = 0
    invalid: int = 0               # records that could not be encoded (logged, not written)
    error: str = ""


def part_path(path: str | Path) -> Path:
    """``NAME.mcap`` → ``NAME.mcap.part`` (the file while it is being written)."""
    p = Path(path)
    return p.with_name(p.name + ".part")


_STOP = object()


class Recorder:
    """One capture file. Thread-safe :meth:`record`; everything else from one controlling
    thread (the session). See the module docstring."""

    def __init__(self, path: str | Path, settings: RecorderSettings | None = None, *,
                 session: Mapping[str, Any] | None = None,
                 settings_doc: Mapping[str, Any] | None = None,
                 on_flush: Callable[[RecorderCounters], None] | None = None,
                 on_overflow: Callable[[RecorderCounters], None] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.final_path = Path(path)
        if self.final_path.suffix != ".mcap":
            raise RecordingError(f"{path}: a capture file name must end in .mcap")
        self.path = part_path(self.final_path)
        self.settings = settings or RecorderSettings()
        self._session = dict(session or {})
        self._settings_doc = dict(settings_doc or {})
        self._on_flush = on_flush
        self._on_overflow = on_overflow
        self._clock = clock
        self._queue: queue.Queue = queue.Queue(self.settings.queue_items)
        self._control: collections.deque = collections.deque()
        self._lock = threading.Lock()
        self._c = {"received": 0, "written_records": 0, "written_messages": 0, "dropped": 0,
                   "bytes_flushed": 0, "flushes": 0, "queue_high_water": 0, "invalid": 0}
        self._dropped_by_kind: collections.Counter = collections.Counter()
        self._last_flush = math.nan
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None
        self._closed = False
        self._start_host_s = math.nan
        self._stop_doc: dict[str, str] = {}
        self._last_warning = -math.inf

    # -- lifecycle --------------------------------------------------------------------------
    def start(self) -> Recorder:
        """Create ``NAME.mcap.part``, write the header and start record, start the writer."""
        from mcap.writer import CompressionType, Writer

        from humrep_lab import __version__

        if self._thread is not None:
            raise RecordingError(f"{self.path}: recorder already started")
        if self.final_path.exists():
            raise RecordingError(f"{self.final_path}: exists (a capture is never overwritten)")
        self.final_path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._file = open(self.path, "xb", buffering=self.settings.buffer_bytes)  # noqa: SIM115
        except FileExistsError:
            raise RecordingError(f"{self.path}: exists (a crashed capture? `humrep record "
                                 "recover` it first)") from None
        self._writer = Writer(self._file, use_chunking=False, compression=CompressionType.NONE)
        self._writer.start(profile=PROFILE, library=f"humrep_lab {__version__}")
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._start_host_s = self._clock()
        self._writer.add_metadata("recording", encode_metadata({
            "humrep_lab_version": __version__, "schema_version": SCHEMA_VERSION,
            "started_host_s": self._start_host_s,
            "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "session": self._session, "settings": self._settings_doc,
            "recorder_settings": dataclasses.asdict(self.settings)}))
        self._flush()
        self._thread = threading.Thread(target=self._run, name=f"recorder:{self.path.name}",
                                        daemon=True)
        self._thread.start()
        return self

    def __enter__(self) -> Recorder:
        return self.start() if self._thread is None else self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc is None:
            self.close()
        else:
            self.close(exit_status="fail", reason=f"{exc_type.__name__}: {exc}")

    def close(self, exit_status: str = "success", reason: str = "") -> Path:
        """Drain the queue, write the stop record and statistics, finish the MCAP (summary,
        footer) and turn it into ``NAME.mcap`` (compacted or renamed); returns that path. Raises
        :class:`RecordingError` if the writer failed (the ``.part`` is then left for
        recovery)."""
        if self._closed:
            return self.final_path
        self._closed = True
        if self._thread is None:
            raise RecordingError(f"{self.path}: recorder was never started")
        self._stop_doc = {"exit_status": exit_status, "reason": reason}
        self._queue.put(_STOP)                      # blocks only until the writer drains
        self._thread.join()
        if self._error is not None:
            with contextlib.suppress(OSError):
                self._file.close()
            raise RecordingError(f"{self.path}: writer failed ({self._error}); the partial "
                                 f"file is kept for `humrep record recover`") from self._error
        if self.settings.compact:
            from humrep_lab.recording.records import scan
            from humrep_lab.recording.recover import rewrite

            rewrite(scan(self.path), self.final_path)
            os.unlink(self.path)
        else:
            os.replace(self.path, self.final_path)
        return self.final_path

    # -- producers --------------------------------------------------------------------------
    def record(self, item: object) -> bool:
        """Queue one record without blocking; False (and counted) when it was dropped.
        Raises :class:`RecordingError` for a type that cannot be recorded."""
        if type(item) not in ENCODERS:
            raise RecordingError(f"cannot record a {type(item).__name__}: expected one of "
                                 f"{', '.join(t.__name__ for t in ENCODERS)}")
        with self._lock:
            self._c["received"] += 1
        if self._error is not None or self._closed:
            self._drop(item)
            return False
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self._drop(item)
            return False
        return True

    def _drop(self, item: object) -> None:
        with self._lock:
            self._c["dropped"] += 1
            self._dropped_by_kind[kind_of(item)] += 1

    def attach(self, name: str, data: bytes, media_type: str = "application/octet-stream"
               ) -> None:
        """Attach a file (a .LS program, the calibration, the mapping report, the trial)."""
        self._control.append(("attach", (name, bytes(data), media_type)))

    def add_metadata(self, name: str, doc: Mapping[str, Any]) -> None:
        """A named metadata record; each value is stored JSON-encoded."""
        self._control.append(("metadata", (name, encode_metadata(doc))))

    def counters(self) -> RecorderCounters:
        with self._lock:
            return RecorderCounters(**self._c, dropped_by_kind=dict(self._dropped_by_kind),
                                    last_flush_host_s=self._last_flush,
                                    error="" if self._error is None else str(self._error))

    # -- the writer thread ------------------------------------------------------------------
    def _channel(self, key: str, topic: str) -> int:
        cid = self._channel_ids.get(topic)
        if cid is None:
            cdef = CHANNELS[key]
            sid = self._schema_ids.get(cdef.schema)
            if sid is None:
                sid = self._writer.register_schema(cdef.schema, schema_encoding(cdef.schema),
                                                   schema_bytes(cdef.schema))
                self._schema_ids[cdef.schema] = sid
            meta = cdef.metadata()
            if "{name}" in cdef.description:
                meta["description"] = cdef.description.format(name=topic.rsplit("/", 1)[-1])
            cid = self._writer.register_channel(topic, cdef.message_encoding, sid, meta)
            self._channel_ids[topic] = cid
        return cid

    def _write(self, item: object) -> None:
        try:
            msgs = encode(item)
        except (RecordingError, ValueError, TypeError, KeyError) as exc:
            with self._lock:
                self._c["invalid"] += 1
            log.error("%s: record %s not written: %s", self.path.name, kind_of(item), exc)
            return
        if isinstance(item, TrackerFrame):       # every body gets its channel, even one never
            for name in item.bodies:              # determined (the reader then shows NaN)
                self._channel("body", body_topic(name))
        for m in msgs:
            self._writer.add_message(self._channel(m.key, m.topic), m.log_time, m.data,
                                     m.publish_time, m.sequence)
        with self._lock:
            self._c["written_records"] += 1
            self._c["written_messages"] += len(msgs)

    def _flush(self) -> None:
        self._file.flush()
        if self.settings.fsync:
            os.fsync(self._file.fileno())
        now = self._clock()
        with self._lock:
            self._c["flushes"] += 1
            self._c["bytes_flushed"] = self._file.tell()
            self._last_flush = now
        if self._on_flush is not None:
            self._on_flush(self.counters())

    def _control_items(self) -> None:
        """Write pending attachments and metadata records."""
        while self._control:
            what, arg = self._control.popleft()
            if what == "attach":
                name, data, media = arg
                t = time.time_ns()
                self._writer.add_attachment(t, t, name, media, data)
            else:
                self._writer.add_metadata(*arg)

    def _stop_records(self) -> None:
        """The statistics and stop metadata, last records before the summary."""
        c = self.counters()
        self._writer.add_metadata("recorder_statistics", encode_metadata({
            **{k: v for k, v in dataclasses.asdict(c).items() if k != "last_flush_host_s"},
            "queue_capacity": self.settings.queue_items,
            "duration_host_s": self._clock() - self._start_host_s}))
        self._writer.add_metadata("stop", encode_metadata(self._stop_doc))

    def _check_overflow(self, reported: int) -> int:
        with self._lock:
            dropped = self._c["dropped"]
            by_kind = dict(self._dropped_by_kind)
        if dropped > reported:
            ov = Overflow(self._clock(), dropped, by_kind, self.settings.queue_items)
            for m in encode_overflow(ov):
                self._writer.add_message(self._channel(m.key, m.topic), m.log_time, m.data,
                                         m.publish_time, m.sequence)
            now = self._clock()
            if now - self._last_warning >= 1.0:          # the log at most once a second
                self._last_warning = now
                log.warning("%s: recorder queue full, %d records dropped so far (%s)",
                            self.path.name, dropped, by_kind)
            if self._on_overflow is not None:
                self._on_overflow(self.counters())
        return dropped

    def _run(self) -> None:
        interval = self.settings.flush_interval_s
        next_flush = self._clock() + interval
        reported = 0
        stop = False
        try:
            while not stop:
                timeout = max(0.0, next_flush - self._clock())
                try:
                    item = self._queue.get(timeout=timeout)
                except queue.Empty:
                    item = None
                while item is not None:
                    if item is _STOP:
                        stop = True
                        break
                    self._write(item)
                    if self._clock() >= next_flush:
                        break
                    try:
                        item = self._queue.get_nowait()
                    except queue.Empty:
                        item = None
                with self._lock:
                    self._c["queue_high_water"] = max(self._c["queue_high_water"],
                                                      self._queue.qsize())
                reported = self._check_overflow(reported)
                self._control_items()
                if stop:
                    self._stop_records()
                if stop or self._clock() >= next_flush:
                    self._flush()
                    next_flush = self._clock() + interval
            self._writer.finish()
            self._file.close()
        except BaseException as exc:             # disk full, encoding error: keep the .part
            self._error = exc
            log.error("%s: recorder writer failed: %s", self.path.name, exc)
            with contextlib.suppress(Exception):
                self._file.flush()
            # keep consuming so that producers never block and drops are counted
            while True:
                try:
                    if self._queue.get(timeout=0.1) is _STOP:
                        break
                except queue.Empty:
                    if self._closed:
                        break
