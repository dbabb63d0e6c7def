"""The HRMP protocol between the PC and our KAREL socket server: frames, messages, codecs.

Binary, length-prefixed, big-endian, built only from what KAREL writes natively in unformatted
(``ATR_UF``) files: 32-bit INTEGERs, 32-bit REALs and character strings. Pure functions, no
sockets: :mod:`instruments.fanuc.client` (PC side), :mod:`instruments.fanuc.sim` (the simulated
controller) and ``instruments/fanuc/karel/hrmp_*.kl`` (the controller side) all follow this text.

Frame
-----
``int32 length`` (bytes after this field, 8..``MAX_FRAME``) · ``int32 type`` · ``int32 request_id``
· body. A reply carries the ``request_id`` of its request; unsolicited frames (heartbeats, joint
samples) carry 0. A string is ``int32 n`` (0..``MAX_STRING``) then n ASCII bytes.

Messages (type: body)
---------------------
=====  ==============  =====================================================================
 1     HELLO           int32 magic ``0x48524D50`` ("HRMP"), int32 version. First frame of the
                       client on every connection.
 2     HELLO_ACK       int32 magic, int32 version, int32 itp_us (ITP period, µs), int32
                       stream_period_us (joint sample period, µs), string controller_id.
 3     HEARTBEAT       int32 sender clock, ms. Both ways on the command connection, every
                       ``HEARTBEAT_S``; a peer silent for ``LINK_TIMEOUT_S`` is gone.
 4     BYE             (empty) The client closes the connection on purpose. A command
                       connection that ends without BYE (host crashed, cable pulled) or goes
                       silent is a lost host: the server aborts a running program.
10     RUN             int32 confirmed (must be 1: the operator confirmed this motion; the
                       server refuses 0), string program name.
11     PAUSE           (empty)
12     RESUME          (empty)
13     ABORT           (empty) — also accepted on the abort connection, whose server task does
                       nothing else, so an abort is never queued behind another request.
14     STATUS          (empty)
20     ACK             int32 code (0 = done, else the controller's error code facility·1000 +
                       number), string text (the controller's error text, "" when done).
21     STATUS_REPLY    int32 state (``STATE_CODES``), int32 /MN line executing (0 = none),
                       int32 error code, int32 controller clock ms, string program, string
                       error text.
22     ERROR           int32 code, string text: the request was not understood (bad frame,
                       wrong version, unknown type); the sender closes the connection after it.
30     JOINTS          int32 seq (0 at stream start, +1 per sample), int32 controller clock
                       ms of the sample, 6 × float32 joint angles, deg, controller convention
                       (J3 against the horizontal). Stream connection only, one per sample.
=====  ==============  =====================================================================

On the stream connection the samples themselves are the heartbeat: a client that receives
none for ``LINK_TIMEOUT_S`` reports the stream lost. There is no checksum: TCP's protects the
bytes, and the decoder checks every length, code and string it reads. The controller clock is
an int32 of ms (it wraps after 24.8 days of uptime).

Every decoder error raises :class:`ProtocolError` (never anything else), whatever the bytes.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import ClassVar

from humrep_lab.errors import HumrepError
from instruments.fanuc.interface import ProgramState

MAGIC = 0x48524D50            # "HRMP"
VERSION = 1
MAX_FRAME = 1024              # bytes after the length field; KAREL strings are <= 254 chars
MAX_STRING = 254
HEADER = struct.Struct(">iii")   # length, type, request_id
HEARTBEAT_S = 0.5
"""Heartbeat period on the command connection, both directions, s."""
LINK_TIMEOUT_S = 3.0
"""A peer silent (no frame at all) for this long is considered gone, s (6 heartbeats)."""

STATE_CODES: dict[ProgramState, int] = {
    ProgramState.IDLE: 0, ProgramState.RUNNING: 1, ProgramState.PAUSED: 2,
    ProgramState.ABORTED: 3, ProgramState.ALARM: 4}
_STATES = {v: k for k, v in STATE_CODES.items()}

# Error codes carried in ACK/STATUS/ERROR: facility * 1000 + number, as FANUC numbers its alarms
# (facility numbers as commonly quoted: INTP 3, SRVO 11, MOTN 15; HRMP 90 is ours).
ERR_PROTOCOL = 90001          # HRMP-001 malformed frame
ERR_VERSION = 90002           # HRMP-002 protocol version not supported
ERR_UNKNOWN = 90003           # HRMP-003 unknown message type
ERR_NOT_CONFIRMED = 90010     # HRMP-010 RUN without confirmation
ERR_HOST_LOST = 90020         # HRMP-020 host connection lost during a run (program aborted)


class ProtocolError(HumrepError):
    """Bytes that are not a valid HRMP frame (message names what and where)."""


@dataclass(frozen=True)
class Message:
    """Base of every message; ``request_id`` links a reply to its request (0: unsolicited)."""

    TYPE: ClassVar[int] = 0
    request_id: int = 0


@dataclass(frozen=True)
class Hello(Message):
    TYPE: ClassVar[int] = 1
    version: int = VERSION


@dataclass(frozen=True)
class HelloAck(Message):
    TYPE: ClassVar[int] = 2
    version: int = VERSION
    itp_us: int = 8000
    stream_period_us: int = 8000
    controller_id: str = ""


@dataclass(frozen=True)
class Heartbeat(Message):
    TYPE: ClassVar[int] = 3
    time_ms: int = 0


@dataclass(frozen=True)
class Bye(Message):
    TYPE: ClassVar[int] = 4


@dataclass(frozen=True)
class Run(Message):
    TYPE: ClassVar[int] = 10
    name: str = ""
    confirmed: bool = False


@dataclass(frozen=True)
class Pause(Message):
    TYPE: ClassVar[int] = 11


@dataclass(frozen=True)
class Resume(Message):
    TYPE: ClassVar[int] = 12


@dataclass(frozen=True)
class Abort(Message):
    TYPE: ClassVar[int] = 13


@dataclass(frozen=True)
class StatusRequest(Message):
    TYPE: ClassVar[int] = 14


@dataclass(frozen=True)
class Ack(Message):
    TYPE: ClassVar[int] = 20
    code: int = 0
    text: str = ""


@dataclass(frozen=True)
class StatusReply(Message):
    TYPE: ClassVar[int] = 21
    state: ProgramState = ProgramState.IDLE
    line: int = 0
    error_code: int = 0
    time_ms: int = 0
    program: str = ""
    error_text: str = ""


@dataclass(frozen=True)
class Error(Message):
    TYPE: ClassVar[int] = 22
    code: int = 0
    text: str = ""


@dataclass(frozen=True)
class Joints(Message):
    """One joint sample: ``deg`` six float32 angles in the controller's convention."""

    TYPE: ClassVar[int] = 30
    seq: int = 0
    time_ms: int = 0
    deg: tuple[float, float, float, float, float, float] = (0.0,) * 6


_I = struct.Struct(">i")
_JOINTS = struct.Struct(">ii6f")
_INT32 = (-(2 ** 31), 2 ** 31 - 1)


def _int(v: int, name: str) -> bytes:
    if not _INT32[0] <= int(v) <= _INT32[1]:
        raise ProtocolError(f"field {name}: {v} does not fit an int32")
    return _I.pack(int(v))


def _str(s: str, name: str) -> bytes:
    try:
        raw = s.encode("ascii")
    except UnicodeEncodeError:
        raise ProtocolError(f"field {name}: {s!r} is not ASCII") from None
    if len(raw) > MAX_STRING:
        raise ProtocolError(f"field {name}: {len(raw)} characters, more than {MAX_STRING}")
    return _I.pack(len(raw)) + raw


def _body(m: Message) -> bytes:
    if isinstance(m, Hello):
        return _int(MAGIC, "magic") + _int(m.version, "version")
    if isinstance(m, HelloAck):
        return (_int(MAGIC, "magic") + _int(m.version, "version") + _int(m.itp_us, "itp_us")
                + _int(m.stream_period_us, "stream_period_us")
                + _str(m.controller_id, "controller_id"))
    if isinstance(m, Heartbeat):
        return _int(m.time_ms, "time_ms")
    if isinstance(m, Run):
        return _int(1 if m.confirmed else 0, "confirmed") + _str(m.name, "name")
    if isinstance(m, Bye | Pause | Resume | Abort | StatusRequest):
        return b""
    if isinstance(m, Ack | Error):
        return _int(m.code, "code") + _str(m.text, "text")
    if isinstance(m, StatusReply):
        return (_int(STATE_CODES[m.state], "state") + _int(m.line, "line")
                + _int(m.error_code, "error_code") + _int(m.time_ms, "time_ms")
                + _str(m.program, "program") + _str(m.error_text, "error_text"))
    if isinstance(m, Joints):
        if len(m.deg) != 6:
            raise ProtocolError(f"field deg: {len(m.deg)} values, expected 6")
        _int(m.seq, "seq")
        _int(m.time_ms, "time_ms")
        return _JOINTS.pack(m.seq, m.time_ms, *m.deg)
    raise ProtocolError(f"cannot encode {type(m).__name__}")


def encode(m: Message) -> bytes:
    """The frame of one message (length prefix included)."""
    body = _body(m)
    _int(m.request_id, "request_id")
    return HEADER.pack(8 + len(body), m.TYPE, m.request_id) + body


class _Cursor:
    def __init__(self, data: bytes, what: str) -> None:
        self.data, self.pos, self.what = data, 0, what

    def int(self, name: str) -> int:
        if self.pos + 4 > len(self.data):
            raise ProtocolError(f"{self.what}: body ends before field {name}")
        (v,) = _I.unpack_from(self.data, self.pos)
        self.pos += 4
        return v

    def str(self, name: str) -> str:
        n = self.int(name + " length")
        if not 0 <= n <= MAX_STRING:
            raise ProtocolError(f"{self.what}: field {name}: length {n}, expected 0..{MAX_STRING}")
        if self.pos + n > len(self.data):
            raise ProtocolError(f"{self.what}: field {name}: {n} bytes announced, "
                                f"{len(self.data) - self.pos} left")
        raw = self.data[self.pos:self.pos + n]
        self.pos += n
        if not raw.isascii():
            raise ProtocolError(f"{self.what}: field {name}: not ASCII")
        return raw.decode("ascii")

    def end(self) -> None:
        if self.pos != len(self.data):
            raise ProtocolError(f"{self.what}: {len(self.data) - self.pos} bytes after the last "
                                "field")


def _decode_body(mtype: int, rid: int, body: bytes) -> Message:
    names = {c.TYPE: c.__name__ for c in _TYPES}
    c = _Cursor(body, f"{names.get(mtype, 'frame')} (type {mtype})")
    m: Message
    if mtype in (Hello.TYPE, HelloAck.TYPE):
        magic = c.int("magic")
        if magic != MAGIC:
            raise ProtocolError(f"{c.what}: magic {magic:#010x}, expected {MAGIC:#010x} (HRMP)")
        version = c.int("version")
        if mtype == Hello.TYPE:
            m = Hello(rid, version)
        else:
            m = HelloAck(rid, version, c.int("itp_us"), c.int("stream_period_us"),
                         c.str("controller_id"))
    elif mtype == Heartbeat.TYPE:
        m = Heartbeat(rid, c.int("time_ms"))
    elif mtype == Run.TYPE:
        confirmed = c.int("confirmed")
        if confirmed not in (0, 1):
            raise ProtocolError(f"{c.what}: field confirmed: {confirmed}, expected 0 or 1")
        m = Run(rid, c.str("name"), bool(confirmed))
    elif mtype in (Bye.TYPE, Pause.TYPE, Resume.TYPE, Abort.TYPE, StatusRequest.TYPE):
        m = {Bye.TYPE: Bye, Pause.TYPE: Pause, Resume.TYPE: Resume, Abort.TYPE: Abort,
             StatusRequest.TYPE: StatusRequest}[mtype](rid)
    elif mtype in (Ack.TYPE, Error.TYPE):
        code = c.int("code")
        m = (Ack if mtype == Ack.TYPE else Error)(rid, code, c.str("text"))
    elif mtype == StatusReply.TYPE:
        code = c.int("state")
        if code not in _STATES:
            raise ProtocolError(f"{c.what}: field state: {code}, expected 0..4")
        line, err, t = c.int("line"), c.int("error_code"), c.int("time_ms")
        m = StatusReply(rid, _STATES[code], line, err, t, c.str("program"), c.str("error_text"))
    elif mtype == Joints.TYPE:
        if len(body) != _JOINTS.size:
            raise ProtocolError(f"{c.what}: body of {len(body)} bytes, expected {_JOINTS.size}")
        seq, t, *deg = _JOINTS.unpack(body)
        return Joints(rid, seq, t, tuple(deg))  # type: ignore[arg-type]
    else:
        raise ProtocolError(f"unknown message type {mtype}")
    c.end()
    return m


_TYPES: tuple[type[Message], ...] = (Hello, HelloAck, Heartbeat, Bye, Run, Pause, Resume, Abort,
                                      StatusRequest, Ack, StatusReply, Error, Joints)


def decode(buf: bytes | bytearray | memoryview) -> tuple[Message | None, int]:
    """Decode the first frame of ``buf``: ``(message, bytes used)``, or ``(None, 0)`` when the
    frame is not complete yet. Raises :class:`ProtocolError` for anything malformed."""
    data = bytes(buf[:4 + MAX_FRAME])
    if len(data) < 4:
        return None, 0
    (length,) = _I.unpack_from(data, 0)
    if not 8 <= length <= MAX_FRAME:
        raise ProtocolError(f"frame length {length}, expected 8..{MAX_FRAME} (not an HRMP "
                            "frame, or the stream lost its alignment)")
    if len(data) < 4 + length:
        return None, 0
    _, mtype, rid = HEADER.unpack_from(data, 0)
    return _decode_body(mtype, rid, data[12:4 + length]), 4 + length


class FrameReader:
    """Accumulates received bytes and yields complete messages (one per connection)."""

    def __init__(self) -> None:
        self._buf = bytearray()

    def feed(self, data: bytes) -> list[Message]:
        """Add ``data``; return every message now complete, oldest first."""
        self._buf += data
        out: list[Message] = []
        while True:
            m, used = decode(self._buf)
            if m is None:
                return out
            del self._buf[:used]
            out.append(m)

    @property
    def pending(self) -> int:
        """Bytes received that do not form a complete frame yet."""
        return len(self._buf)


__all__ = [
    "ERR_HOST_LOST", "ERR_NOT_CONFIRMED", "ERR_PROTOCOL", "ERR_UNKNOWN", "ERR_VERSION",
    "HEARTBEAT_S", "LINK_TIMEOUT_S", "MAGIC", "MAX_FRAME", "MAX_STRING", "STATE_CODES", "VERSION",
    "Abort", "Ack", "Bye", "Error", "FrameReader", "Heartbeat", "Hello", "HelloAck", "Joints",
    "Message", "Pause", "ProtocolError", "Resume", "Run", "StatusReply", "StatusRequest",
    "decode", "encode",
]
