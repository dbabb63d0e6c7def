"""The FANUC driver: :class:`FanucController` implements :class:`RobotController`.

Three HRMP connections (:mod:`instruments.fanuc.protocol`), each with its own lock, so no call
waits for another: the **command** connection (RUN, PAUSE, RESUME, STATUS; heartbeats both ways
from a background thread; reconnects on the next call after a break), the **abort** connection
(a fresh connection per ABORT to a server task that does nothing else, tried twice, so ABORT
goes through while a command call is blocked or the command link is broken), and one **stream**
connection per :meth:`open_joint_stream`. Upload is FTP (:mod:`instruments.fanuc.ftp`) after
the program passes ``program check`` (:func:`instruments.fanuc.ls.validate`, with the INIT
program beside it).

Every call has a timeout and raises :mod:`instruments.fanuc.errors` types naming the state;
after a timeout or a broken connection the caller asks :meth:`status` again (the controller's
state is never assumed). Joints leave the driver in rad, URDF convention.
"""

from __future__ import annotations

import contextlib
import itertools
import socket
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from humrep_lab.errors import InputFormatError
from humrep_lab.robot.conventions import fanuc_to_urdf
from instruments.fanuc import ftp
from instruments.fanuc import protocol as P
from instruments.fanuc.errors import (
    ConfirmationRequired,
    ControllerConnectionError,
    ControllerError,
    ControllerTimeoutError,
    ProgramInUseError,
)
from instruments.fanuc.interface import (
    ControllerStatus,
    JointSamples,
    ProgramState,
    UploadResult,
)
from instruments.fanuc.ls import ProgramValidationError, load_ls, validate
from instruments.fanuc.settings import FanucSettings

_CHECKLIST = ("check: the HRMP server tags are STARTED (SETUP > Host Comm > Servers), the "
              "KAREL tasks HRMP_CMD/HRMP_STRM/HRMP_ABRT run, and the host address and ports")


class _Link:
    """One HRMP connection: connect and HELLO, framed send and receive with deadlines."""

    def __init__(self, host: str, port: int, what: str, s: FanucSettings) -> None:
        self.what = f"{what} connection {host}:{port}"
        self._reader = P.FrameReader()
        self._queue: list[P.Message] = []
        self._ids = itertools.count(1)
        try:
            self.sock = socket.create_connection((host, port), timeout=s.connect_timeout_s)
        except OSError as exc:
            raise ControllerConnectionError(f"{self.what}: cannot connect ({exc}); "
                                            f"{_CHECKLIST}") from None
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.last_rx = time.monotonic()
        try:
            rid = self.next_id()
            self.send(P.Hello(rid))
            ack = self.reply(rid, time.monotonic() + s.call_timeout_s)
        except ControllerTimeoutError as exc:
            self.close()
            raise ControllerTimeoutError(f"{exc}; no HELLO answer: is another client holding "
                                         "this server tag (one client per tag)?") from None
        except ControllerError:
            self.close()
            raise
        if not isinstance(ack, P.HelloAck):
            self.close()
            raise ControllerError(f"{self.what}: expected HELLO_ACK, got {type(ack).__name__}")
        self.hello = ack

    def next_id(self) -> int:
        return next(self._ids)

    def send(self, m: P.Message) -> None:
        try:
            self.sock.sendall(P.encode(m))
        except OSError as exc:
            raise ControllerConnectionError(f"{self.what}: send failed ({exc})") from None

    def receive(self, deadline: float) -> P.Message | None:
        """The next message, or None at the deadline."""
        while not self._queue:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            try:
                self.sock.settimeout(left)
                data = self.sock.recv(65536)
            except TimeoutError:
                return None
            except OSError as exc:
                raise ControllerConnectionError(f"{self.what}: receive failed ({exc})") from None
            if not data:
                raise ControllerConnectionError(f"{self.what}: closed by the controller")
            self.last_rx = time.monotonic()
            try:
                self._queue += self._reader.feed(data)
            except P.ProtocolError as exc:
                raise ControllerConnectionError(f"{self.what}: garbled data ({exc})") from None
        return self._queue.pop(0)

    def reply(self, rid: int, deadline: float) -> P.Message:
        """Wait for the reply to request ``rid`` (heartbeats are skipped)."""
        while True:
            m = self.receive(deadline)
            if m is None:
                silent = time.monotonic() - self.last_rx
                raise ControllerTimeoutError(f"{self.what}: no answer (the controller has been "
                                             f"silent for {silent:.1f} s); ask its status again")
            if isinstance(m, P.Error):
                raise ControllerError(f"{self.what}: request refused: {m.text}", code=m.code,
                                      text=m.text)
            if m.request_id == rid:
                return m

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.sock.close()


class FanucJointStream:
    """A joint stream (:class:`~instruments.fanuc.interface.JointStream`): a reader thread
    collects samples; :meth:`read` hands out what arrived, in URDF rad."""

    def __init__(self, link: _Link, silence_s: float) -> None:
        self._link = link
        self._silence_s = silence_s
        self._cond = threading.Condition()
        self._seq: list[int] = []
        self._t: list[int] = []
        self._host: list[float] = []
        self._deg: list[tuple[float, ...]] = []
        self._error: ControllerError | None = None
        self._closed = False
        self.period_s = link.hello.stream_period_us * 1e-6
        self._thread = threading.Thread(target=self._run, name="fanuc-stream", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while not self._closed:
                m = self._link.receive(time.monotonic() + self._silence_s)
                if m is None:
                    raise ControllerTimeoutError(f"{self._link.what}: no joint sample for "
                                                 f"{self._silence_s:g} s")
                if isinstance(m, P.Joints):
                    now = time.monotonic()
                    with self._cond:
                        self._seq.append(m.seq)
                        self._t.append(m.time_ms)
                        self._host.append(now)
                        self._deg.append(m.deg)
                        self._cond.notify_all()
        except ControllerError as exc:
            if not self._closed:
                with self._cond:
                    self._error = exc
                    self._cond.notify_all()

    def read(self, timeout_s: float) -> JointSamples:
        """The samples received since the last read (possibly none within ``timeout_s``).
        Raises the stream's error once everything before it has been read."""
        with self._cond:
            self._cond.wait_for(lambda: self._seq or self._error or self._closed, timeout_s)
            if not self._seq:
                if self._error is not None:
                    raise self._error
                return JointSamples()
            seq, t, host, deg = self._seq, self._t, self._host, self._deg
            self._seq, self._t, self._host, self._deg = [], [], [], []
        q = fanuc_to_urdf(np.radians(np.asarray(deg, dtype=np.float64)))
        return JointSamples(seq=np.asarray(seq, np.int64),
                            t_controller_s=np.asarray(t, np.float64) / 1000.0,
                            t_host_s=np.asarray(host, np.float64), q=q)

    def close(self) -> None:
        self._closed = True
        with contextlib.suppress(OSError):
            self._link.sock.shutdown(socket.SHUT_RDWR)     # wakes the reader thread
        self._thread.join(timeout=5)
        self._link.close()
        with self._cond:
            self._cond.notify_all()

    def __enter__(self) -> FanucJointStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _status(m: P.StatusReply) -> ControllerStatus:
    return ControllerStatus(state=m.state, program=m.program, line=m.line,
                            error_code=m.error_code, error_text=m.error_text,
                            controller_time_s=m.time_ms / 1000.0)


class FanucController:
    """The driver (a :class:`~instruments.fanuc.interface.RobotController`)."""

    def __init__(self, settings: FanucSettings | None = None) -> None:
        self.settings = settings or FanucSettings()
        self._cmd: _Link | None = None
        self._cmd_lock = threading.Lock()
        self._streams: list[FanucJointStream] = []
        self._closed = threading.Event()
        self.link_note = ""          # why the command link was last dropped (for messages)
        self._hb = threading.Thread(target=self._heartbeats, name="fanuc-heartbeat",
                                    daemon=True)
        self._hb.start()

    # --- command connection ----------------------------------------------------------------
    def _drop(self, why: str, bye: bool = False) -> None:
        if self._cmd is not None:
            if bye:
                with contextlib.suppress(ControllerError):
                    self._cmd.send(P.Bye())
            self._cmd.close()
            self._cmd = None
            self.link_note = why

    def _request(self, m: P.Message, action: str) -> P.Message:
        if self._closed.is_set():
            raise ControllerError(f"{action}: the driver is closed")
        s = self.settings
        with self._cmd_lock:
            try:
                if self._cmd is None:
                    self._cmd = _Link(s.host, s.command_port, "command", s)
                link = self._cmd
                rid = link.next_id()
                link.send(replace(m, request_id=rid))
                return link.reply(rid, time.monotonic() + s.call_timeout_s)
            except ControllerConnectionError as exc:
                self._drop(str(exc))
                raise ControllerConnectionError(f"{action}: {exc}") from None
            except ControllerTimeoutError as exc:
                # a late reply must not answer the next request: a new connection; BYE, so a
                # merely slow link does not count as a lost host (the program carries on)
                self._drop(str(exc), bye=True)
                raise ControllerTimeoutError(f"{action}: {exc}") from None

    def _heartbeats(self) -> None:
        s = self.settings
        while not self._closed.wait(s.heartbeat_s):
            if not self._cmd_lock.acquire(blocking=False):
                continue                  # a request is in flight: that is traffic enough
            try:
                link = self._cmd
                if link is None:
                    continue
                try:
                    link.send(P.Heartbeat(0, int(time.monotonic() * 1000) % 2 ** 31))
                    while (m := link.receive(time.monotonic() + 0.001)) is not None:
                        if not isinstance(m, P.Heartbeat):
                            continue      # a stale reply: dropped
                except ControllerError as exc:
                    self._drop(str(exc))
                    continue
                if time.monotonic() - link.last_rx > s.link_timeout_s:
                    self._drop(f"{link.what}: no heartbeat from the controller for "
                               f"{s.link_timeout_s:g} s", bye=True)
            finally:
                self._cmd_lock.release()

    def _ack(self, m: P.Message, action: str) -> None:
        reply = self._request(m, action)
        if not isinstance(reply, P.Ack):
            raise ControllerError(f"{action}: unexpected {type(reply).__name__}")
        if reply.code:
            raise ControllerError(f"{action} refused by the controller: {reply.text} "
                                  f"(code {reply.code})", code=reply.code, text=reply.text)

    # --- RobotController -------------------------------------------------------------------
    def status(self) -> ControllerStatus:
        """STATUS; after a broken link, one reconnect (STATUS changes nothing)."""
        for attempt in range(2):
            try:
                reply = self._request(P.StatusRequest(), "STATUS")
                break
            except ControllerConnectionError:
                if attempt:
                    raise
        if not isinstance(reply, P.StatusReply):
            raise ControllerError(f"STATUS: unexpected {type(reply).__name__}")
        return _status(reply)

    def run(self, name: str, *, confirm: bool) -> None:
        """RUN ``name`` (the operator's explicit confirmation is required; never retried)."""
        if confirm is not True:
            raise ConfirmationRequired(f"RUN {name}: the robot moves only with confirm=True "
                                       "(the operator's explicit confirmation)")
        self._ack(P.Run(0, name.upper(), True), f"RUN {name.upper()}")

    def pause(self) -> None:
        self._ack(P.Pause(), "PAUSE")

    def resume(self) -> None:
        self._ack(P.Resume(), "RESUME")

    def abort(self) -> None:
        """ABORT over its own connection (independent of any blocked call), tried twice."""
        s = self.settings
        errors = []
        for _ in range(2):
            link = None
            try:
                link = _Link(s.host, s.abort_port, "abort", s)
                rid = link.next_id()
                link.send(P.Abort(rid))
                reply = link.reply(rid, time.monotonic() + s.abort_timeout_s)
                if isinstance(reply, P.Ack) and reply.code == 0:
                    return
                errors.append(f"answer {reply}")
            except ControllerError as exc:
                errors.append(str(exc))
            finally:
                if link is not None:
                    link.close()
        raise ControllerConnectionError("ABORT could not be delivered (" + "; ".join(errors)
                                        + "): stop the robot with the pendant or E-STOP")

    def open_joint_stream(self) -> FanucJointStream:
        if self._closed.is_set():
            raise ControllerError("open_joint_stream: the driver is closed")
        s = self.settings
        stream = FanucJointStream(_Link(s.host, s.stream_port, "stream", s), s.link_timeout_s)
        self._streams.append(stream)
        return stream

    def upload(self, ls_path: Path) -> UploadResult:
        """Validate, then upload ``NAME_INIT.LS`` (when beside it) and ``NAME.LS``, each read
        back and compared. Refuses a program that is running or paused before touching it."""
        path = Path(ls_path)
        program = load_ls(path)
        if path.stem.upper() != program.name:
            raise InputFormatError(f"file name {path.name!r} does not match the program name "
                                   f"{program.name!r}", path=path, expected=f"{program.name}.LS")
        items: list[ftp.Sent] = []
        init_path = path.with_name(f"{path.stem}_INIT{path.suffix}")
        init = None
        if not path.stem.upper().endswith("_INIT") and init_path.exists():
            init = load_ls(init_path)
            report = validate(init)
            if not report.ok:
                raise ProgramValidationError(init.name, report)
            items.append(ftp.Sent(init.name, _ascii(init_path), init))
        report = validate(program, init=init)
        if not report.ok:
            raise ProgramValidationError(program.name, report)
        items.append(ftp.Sent(program.name, _ascii(path), program))
        st = self.status()
        busy = st.state in (ProgramState.RUNNING, ProgramState.PAUSED)
        if busy and st.program in {p.name for p in items}:
            raise ProgramInUseError(f"upload of {st.program}: it is {st.state.value} on the "
                                    "controller (abort it first, or upload under another name)")
        sizes = ftp.upload(self.settings, items)
        return UploadResult(name=program.name, device=self.settings.device, n_bytes=sizes[-1],
                            verified=True)

    def programs(self) -> list[str]:
        """The programs on the device (FTP listing)."""
        session = ftp.connect(self.settings)
        try:
            return ftp.programs(session)
        finally:
            session.close()

    def close(self) -> None:
        """Close every connection and stop the heartbeat thread (idempotent)."""
        self._closed.set()
        self._hb.join(timeout=5)
        for stream in self._streams:
            stream.close()
        self._streams.clear()
        with self._cmd_lock:
            self._drop("closed", bye=True)

    def __enter__(self) -> FanucController:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _ascii(path: Path) -> bytes:
    """The file as CRLF ASCII lines (what the controller's loader reads)."""
    data = path.read_bytes()
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise InputFormatError("non-ASCII byte", path=path, line=line,
                               expected="ASCII text for the controller") from None
    return "\r\n".join(text.splitlines()).encode("ascii") + b"\r\n"


__all__ = ["FanucController", "FanucJointStream"]
