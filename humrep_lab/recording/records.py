"""A linear scan of an MCAP file's data section that survives a crashed writer.

The seeking reader needs the footer and summary a killed writer never wrote (it reads garbage
where the footer should be). This scan reads records from the start with the official
non-seeking ``StreamReader`` (chunks are expanded), stops at ``DataEnd`` or at the first
truncated or damaged record, and returns everything before it. The reader
(:mod:`humrep_lab.recording.reader`) and the recovery (:mod:`humrep_lab.recording.recover`) both
use it.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

from humrep_lab.recording.schemas import RecordingError


@dataclass
class Scan:
    """What a linear read found: schemas and channels by id, messages in file order,
    attachments, metadata; ``complete`` when the data section ended with ``DataEnd`` (a
    finished file); ``stop_reason`` says why the scan ended otherwise; ``bytes_read``."""

    path: Path
    header: object = None
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    messages: list = field(default_factory=list)
    attachments: list = field(default_factory=list)
    metadata: list = field(default_factory=list)
    complete: bool = False
    stop_reason: str = ""
    bytes_read: int = 0


def scan(path: str | Path) -> Scan:
    """Scan ``path`` linearly (see the module docstring)."""
    from mcap.exceptions import McapError
    from mcap.records import (
        Attachment,
        Channel,
        DataEnd,
        Footer,
        Header,
        Message,
        Metadata,
        Schema,
    )
    from mcap.stream_reader import StreamReader

    path = Path(path)
    out = Scan(path)
    try:
        f = open(path, "rb")  # noqa: SIM115
    except OSError as exc:
        raise RecordingError(f"{path}: cannot open ({exc.strerror})") from None
    with f:
        reader = StreamReader(f, skip_magic=False, emit_chunks=False, validate_crcs=True,
                              record_size_limit=1 << 31)
        records = iter(reader.records)
        while True:
            try:
                rec = next(records)
            except StopIteration:
                out.stop_reason = "end of file without DataEnd"
                break
            except (McapError, struct.error, ValueError, EOFError, MemoryError) as exc:
                out.stop_reason = f"truncated or damaged record ({type(exc).__name__}: {exc})"
                break
            if isinstance(rec, Message):
                out.messages.append(rec)
            elif isinstance(rec, Schema):
                out.schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                out.channels[rec.id] = rec
            elif isinstance(rec, Attachment):
                out.attachments.append(rec)
            elif isinstance(rec, Metadata):
                out.metadata.append(rec)
            elif isinstance(rec, Header):
                out.header = rec
            elif isinstance(rec, DataEnd | Footer):
                out.complete = True
                break
            out.bytes_read = f.tell()
    if out.header is None:
        raise RecordingError(f"{path}: not an MCAP file (no header: {out.stop_reason})")
    return out
