"""Turn a crashed capture (``NAME.mcap.part``, no summary or footer) into a valid MCAP.

Everything that reached the disk up to the first truncated or damaged record is kept: schemas,
channels, messages (in file order), attachments and metadata, found by the linear scan of
:mod:`humrep_lab.recording.records`; the output is written by the official writer (chunked,
zstd, with summary, statistics and indexes; :func:`rewrite`, which the recorder also uses to
compact a finished capture) as a temporary file renamed into place, and gets a
``recovery`` metadata record naming the source, what was recovered and why the scan stopped.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from humrep_lab.fileio import atomic_path
from humrep_lab.recording.schemas import RecordingError, encode_metadata


@dataclass(frozen=True)
class RecoveryResult:
    """What :func:`recover` wrote: ``messages``/``attachments``/``metadata`` counts, whether
    the source was already complete, why its scan stopped, bytes read of the source's size."""

    out: Path
    messages: int
    attachments: int
    metadata: int
    source_complete: bool
    stop_reason: str
    bytes_read: int
    source_bytes: int
    seconds: float


def default_output(path: Path) -> Path:
    """``NAME.mcap.part`` → ``NAME.mcap``; anything else → ``NAME.recovered.mcap``."""
    if path.name.endswith(".mcap.part"):
        return path.with_name(path.name[: -len(".part")])
    return path.with_name(path.stem + ".recovered.mcap")


def rewrite(sc, out: Path, *, library_note: str = "",
            extra_metadata: dict[str, dict[str, str]] | None = None) -> int:
    """Write what a :func:`~humrep_lab.recording.records.scan` found as a complete MCAP at
    ``out`` (chunked, zstd, summary and indexes; temporary file renamed into place); returns
    the number of messages written."""
    from mcap.writer import CompressionType, Writer

    from humrep_lab import __version__

    with atomic_path(out) as tmp, open(tmp, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        profile = getattr(sc.header, "profile", "") or "humrep"
        w.start(profile=profile, library=f"humrep_lab {__version__}{library_note}")
        schema_ids = {sid: w.register_schema(s.name, s.encoding, s.data)
                      for sid, s in sc.schemas.items()}
        channel_ids = {}
        for cid, ch in sc.channels.items():
            sid = schema_ids.get(ch.schema_id, 0)
            channel_ids[cid] = w.register_channel(ch.topic, ch.message_encoding, sid,
                                                  dict(ch.metadata))
        n = 0
        for m in sc.messages:
            cid = channel_ids.get(m.channel_id)
            if cid is None:                  # a message whose channel record was lost
                continue
            w.add_message(cid, m.log_time, m.data, m.publish_time, m.sequence)
            n += 1
        for a in sc.attachments:
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        for md in sc.metadata:
            w.add_metadata(md.name, dict(md.metadata))
        for name, data in (extra_metadata or {}).items():
            w.add_metadata(name, data)
        w.finish()
    return n


def recover(path: str | Path, out: str | Path | None = None, *, overwrite: bool = False
            ) -> RecoveryResult:
    """Recover ``path`` into ``out`` (default :func:`default_output`)."""
    from humrep_lab import __version__
    from humrep_lab.recording.records import scan

    t0 = time.perf_counter()
    path = Path(path)
    out = default_output(path) if out is None else Path(out)
    if out.exists() and not overwrite:
        raise RecordingError(f"{out}: exists (recovery never overwrites; pass another output)")
    if out.resolve() == path.resolve():
        raise RecordingError(f"{out}: the output must differ from the input")
    sc = scan(path)
    size = path.stat().st_size
    n = sum(m.channel_id in sc.channels for m in sc.messages)
    note = encode_metadata({
        "source": path.name, "messages": n, "source_complete": sc.complete,
        "stop_reason": sc.stop_reason, "bytes_read": sc.bytes_read, "source_bytes": size,
        "recovered_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "humrep_lab_version": __version__})
    n = rewrite(sc, out, library_note=" (recovered)", extra_metadata={"recovery": note})
    return RecoveryResult(out, n, len(sc.attachments), len(sc.metadata), sc.complete,
                          sc.stop_reason, sc.bytes_read, size, time.perf_counter() - t0)
