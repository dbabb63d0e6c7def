"""A simulated FANUC controller: real FTP (pyftpdlib) and the HRMP KAREL protocol on loopback.

What it models (the driver under test cannot tell it from the controller, as far as the
protocols go):

* **Program store** ``MD:`` behind a real FTP server. ``STOR NAME.LS`` (ASCII) is *loaded*:
  parsed with :func:`instruments.fanuc.ls.parse_ls` (the ASCII Program Loader's job); the
  program then lists as ``NAME.TP`` and reads back as ``NAME.LS`` — the controller's own
  re-export (:func:`~instruments.fanuc.ls.write_ls`), not the bytes sent. Refusals, as FTP
  replies: name rules (553), program in use = selected/running/paused (550 "in use"), write
  protected (550), device full (552), load errors (553 "error during load"). A transfer that
  breaks off leaves nothing behind (the partial file never becomes a program).
* **Execution in real time.** RUN precomputes the program with
  :func:`instruments.fanuc.controller_model.simulate` from the robot's current joints, with the
  *plant's* :class:`ControllerSettings` (its own constants, not the planner's), and plays it out
  on the :class:`~instruments.simclock.SimClock`: STATUS reports the /MN line executing,
  PAUSE freezes the program clock, ABORT stops. Alarms (state ALARM with code and text): a joint
  outside its position limits (MOTN-017), a joint over its speed limit, a cell-clearance hook
  (``clearance``: (M, 6) URDF joints → (M,) bool "in collision", for engineer 10's cell), and an
  injected alarm (:class:`SimFaults`). Simplifications: pause and abort stop the robot at the
  current ITP sample (a real HOLD decelerates over the acceleration time); the next RUN clears
  an alarm (the real controller wants a RESET from the pendant or UOP first); an ABORT that
  arrives while a RUN is being prepared cancels it.
* **Joint stream** at ``stream_period_s`` (8 ms = 1/ITP by default; 12 ms gives 83 Hz) with the
  controller's own clock (``clock_offset_s`` + (1 + ``clock_drift``) · lab time, in ms).
* **Heartbeats** both ways; a host silent for ``LINK_TIMEOUT_S``, or whose connection ends
  without BYE, is lost: it is dropped, and with ``abort_on_host_loss`` a running program is
  aborted (HRMP-020). The server survives every
  disconnect and accepts the next client, one client per connection (like a KAREL server tag).

Ground truth (plant constants, clock offset/drift, :meth:`SimController.true_joints_at`) is for
tests, benchmarks and the simulated tracker only.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import shutil
import socket
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from humrep_lab.errors import HumrepError
from humrep_lab.robot.conventions import urdf_to_fanuc
from humrep_lab.robot.limits import within_position_limits
from humrep_lab.robot.model import m20ia
from instruments.fanuc import protocol as P
from instruments.fanuc.controller_model import (
    ControllerModelError,
    ControllerRun,
    ControllerSettings,
    simulate,
)
from instruments.fanuc.interface import ProgramState
from instruments.fanuc.ls import check_program_name, parse_ls, write_ls
from instruments.fanuc.tp import TPProgram
from instruments.simclock import SimClock

log = logging.getLogger(__name__)

DEVICE = "MD:"
HOME_URDF = (0.0, 0.0, 0.0, 0.0, -math.pi / 2, 0.0)
"""Where the simulated robot rests at start-up (URDF rad): J5 −90°, the flange facing down."""

ERR_RUN_FAILED = 3105      # INTP-105 Run request failed
ERR_PAUSE_FAILED = 3106    # INTP-106 Continue/pause request failed (our use for PAUSE/RESUME)
ERR_LIMIT = 15017          # MOTN-017 Limit error
ERR_SPEED = 90031          # HRMP-031 joint speed over its limit (simulator's plant check)
ERR_CLEARANCE = 90032      # HRMP-032 cell clearance violated (simulator's clearance hook)


@dataclass(frozen=True)
class SimControllerSettings:
    """The simulated controller's set-up (ground truth where marked)."""

    host: str = "127.0.0.1"
    ftp_port: int = 0                 # 0: any free port (read the bound one from .address)
    command_port: int = 0
    stream_port: int = 0
    abort_port: int = 0
    ftp_user: str = "anonymous"       # "anonymous" accepts any password, as the controller does
    ftp_password: str = field(default="", repr=False)
    stream_period_s: float = 0.008    # joint sample period (1/ITP; 0.012 s gives 83 Hz)
    device_capacity_bytes: int = 4_000_000
    abort_on_host_loss: bool = True
    heartbeat_s: float = P.HEARTBEAT_S
    link_timeout_s: float = P.LINK_TIMEOUT_S
    clock_offset_s: float = 3600.0    # ground truth: controller clock at lab time 0
    clock_drift: float = 0.0          # ground truth: relative rate error of the controller clock
    start_joints_urdf: tuple[float, ...] = HOME_URDF
    controller_id: str = "humrep simulated R-30iB M-20iA"


@dataclass
class SimFaults:
    """Knobs for fault injection, changed by tests while the simulator runs."""

    refuse_login: bool = False                 # FTP answers 530 to every login
    drop_upload_after_bytes: int | None = None  # FTP data + control dropped mid-STOR
    corrupt_readback: bool = False             # one byte in /POS of every RETR NAME.LS flipped
    stall: bool = False                        # the command task stops reading and answering
    alarm_at_s: float | None = None            # program time of an injected alarm
    alarm_code: int = 11050
    alarm_text: str = "SRVO-050 Collision Detection Alarm (G:1 A:3)"


@dataclass
class _Stored:
    program: TPProgram
    export: bytes            # what RETR NAME.LS returns (the controller's re-export)
    n_bytes: int             # size charged against the device
    protected: bool = False


class SimController:
    """The controller's program store and execution state (thread-safe; no sockets)."""

    def __init__(self, settings: SimControllerSettings | None = None, *,
                 plant: ControllerSettings | None = None, clock: SimClock | None = None,
                 faults: SimFaults | None = None,
                 clearance: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        self.settings = settings or SimControllerSettings()
        self.plant = plant or ControllerSettings()
        self.clock = clock or SimClock()
        self.faults = faults or SimFaults()
        self.clearance = clearance
        self.model = m20ia()
        # the plant's limits, FANUC convention: positions (MOTN-017) and speeds (HRMP-031)
        self.limits = self.model.limits
        self._lock = threading.RLock()
        self._programs: dict[str, _Stored] = {}
        self.selected: str | None = None      # the pendant's selection (set by tests/operator)
        self._state = ProgramState.IDLE
        self._program = ""
        self._error = (0, "")
        self._q_rest = np.array(self.settings.start_joints_urdf, dtype=float)
        self._run: ControllerRun | None = None
        self._t_start = 0.0
        self._paused_since: float | None = None
        self._paused_total = 0.0
        self._stop_tau = 0.0                  # program time at which the run stops
        self._stop_error = (0, "")            # alarm at _stop_tau, (0, "") = normal end
        self.runs: list[tuple[str, float]] = []  # (program, lab time of RUN), for tests/benchmarks
        self._aborts = 0                      # ABORTs so far: one during a RUN's start wins

    # --- clocks ----------------------------------------------------------------------------
    def controller_ms(self, t_lab: float) -> int:
        """The controller's clock at lab time ``t_lab``, integer ms (as a KAREL timer)."""
        s = self.settings
        return round((s.clock_offset_s + (1.0 + s.clock_drift) * t_lab) * 1000.0)

    # --- program store ---------------------------------------------------------------------
    def programs(self) -> list[str]:
        with self._lock:
            return sorted(self._programs)

    def program(self, name: str) -> TPProgram | None:
        with self._lock:
            st = self._programs.get(name.upper())
            return None if st is None else st.program

    def protect(self, name: str, on: bool = True) -> None:
        with self._lock:
            self._programs[name.upper()].protected = on

    def in_use(self, name: str) -> bool:
        """Selected on the pendant, running or paused."""
        with self._lock:
            self._advance(self.clock.now())
            busy = self._state in (ProgramState.RUNNING, ProgramState.PAUSED)
            return name.upper() == self.selected or (busy and name.upper() == self._program)

    def refusal(self, name: str) -> str | None:
        """Why ``name`` may not be replaced or deleted now (an FTP reply), or None."""
        with self._lock:
            if self.in_use(name):
                return f"550 {name}: program in use (selected, running or paused)"
            st = self._programs.get(name.upper())
            if st is not None and st.protected:
                return f"550 {name}: program is write protected"
        return None

    def free_bytes(self) -> int:
        with self._lock:
            return self.settings.device_capacity_bytes - sum(
                s.n_bytes for s in self._programs.values())

    def load(self, file_name: str, data: bytes) -> tuple[str | None, bytes]:
        """Load an uploaded .LS as the ASCII Program Loader does: (FTP error reply or None,
        the export to serve on read-back)."""
        stem, _, ext = file_name.upper().rpartition(".")
        try:
            check_program_name(stem)
        except HumrepError as exc:
            return f"553 {file_name}: file name not allowed ({exc})", b""
        if ext != "LS":
            return f"553 {file_name}: only .LS programs are loaded by this controller", b""
        refused = self.refusal(stem)
        if refused:
            return refused, b""
        try:
            text = data.decode("ascii")
            program = parse_ls(text, file_name)
        except (UnicodeDecodeError, HumrepError) as exc:
            return f"553 {file_name}: error during load: {str(exc)[:200]}", b""
        if program.name != stem:
            return (f"553 {file_name}: error during load: /PROG {program.name} does not match "
                    "the file name", b"")
        export = write_ls(program).encode("ascii")
        with self._lock:
            old = self._programs.get(stem)
            room = self.free_bytes() + (old.n_bytes if old else 0)
            if len(data) > room:
                return (f"552 {file_name}: device full ({len(data)} bytes needed, {room} free "
                        f"on {DEVICE})", b"")
            self._programs[stem] = _Stored(program, export, len(data),
                                           old.protected if old else False)
        return None, export

    def delete(self, name: str) -> str | None:
        with self._lock:
            refused = self.refusal(name)
            if refused:
                return refused
            if self._programs.pop(name.upper(), None) is None:
                return f"550 {name}: no such program"
        return None

    def export(self, name: str) -> bytes | None:
        with self._lock:
            st = self._programs.get(name.upper())
            if st is None:
                return None
            data = st.export
        if self.faults.corrupt_readback:
            i = data.find(b"/POS")
            i = data.find(b".", i) - 1 if i >= 0 else len(data) // 2
            digit = data[i:i + 1]
            flip = b"7" if digit != b"7" else b"3"
            data = data[:i] + flip + data[i + 1:]
        return data

    # --- execution -------------------------------------------------------------------------
    def _tau(self, t: float) -> float:
        end = self._paused_since if self._paused_since is not None else t
        return end - self._t_start - self._paused_total

    def _q_at(self, tau: np.ndarray) -> np.ndarray:
        run = self._run
        assert run is not None
        return np.stack([np.interp(tau, run.times, run.q[:, k]) for k in range(6)], axis=-1)

    def _advance(self, t: float) -> None:
        """Apply the end of the run or its alarm if lab time ``t`` has passed it."""
        if self._state not in (ProgramState.RUNNING, ProgramState.PAUSED) or self._run is None:
            return
        if self._tau(t) >= self._stop_tau:
            self._q_rest = self._q_at(np.array(self._stop_tau))
            if self._stop_error[0]:
                self._state, self._error = ProgramState.ALARM, self._stop_error
            else:
                self._state = ProgramState.IDLE
            self._run = None

    def _first_alarm(self, run: ControllerRun) -> tuple[float, tuple[int, str]]:
        """(program time, (code, text)) of the first alarm in ``run``; (end, (0, "")) if none."""
        t, q = run.times, run.q
        candidates: list[tuple[float, tuple[int, str]]] = [(run.achieved_duration_s, (0, ""))]
        out = ~within_position_limits(q, self.limits)
        if out.any():
            i = int(np.argmax(out))
            lim = self.limits
            axis = int(np.argmax((q[i] < lim.lower) | (q[i] > lim.upper))) + 1
            candidates.append((float(t[i]), (ERR_LIMIT, f"MOTN-017 Limit error (G:1 A:{axis})")))
        vu = np.abs(urdf_to_fanuc(run.qd)) / self.limits.velocity
        over = (vu > 1 + 1e-6).any(axis=1)
        if over.any():
            i = int(np.argmax(over))
            axis = int(np.argmax(vu[i])) + 1
            candidates.append((float(t[i]), (ERR_SPEED, f"HRMP-031 J{axis} speed over its "
                                                        "limit (simulated plant)")))
        if self.clearance is not None:
            hit = np.asarray(self.clearance(q), dtype=bool)
            if hit.any():
                candidates.append((float(t[int(np.argmax(hit))]),
                                   (ERR_CLEARANCE, "HRMP-032 cell clearance violated")))
        f = self.faults
        if f.alarm_at_s is not None and f.alarm_at_s < run.achieved_duration_s:
            candidates.append((float(f.alarm_at_s), (f.alarm_code, f.alarm_text)))
        return min(candidates, key=lambda c: c[0])

    def start(self, name: str, confirmed: bool) -> tuple[int, str]:
        """RUN: (0, "") when started, else (code, text)."""
        name = name.upper()
        if not confirmed:
            return P.ERR_NOT_CONFIRMED, "HRMP-010 RUN refused: not confirmed by the operator"
        with self._lock:
            now = self.clock.now()
            self._advance(now)
            if self._state in (ProgramState.RUNNING, ProgramState.PAUSED):
                return ERR_RUN_FAILED, (f"INTP-105 Run request failed: {self._program} is "
                                        f"{self._state.value}")
            st = self._programs.get(name)
            if st is None:
                return ERR_RUN_FAILED, f"INTP-105 Run request failed: no program {name}"
            q0 = self._q_rest.copy()
            aborts = self._aborts
        try:
            run = simulate(st.program, start_joints_urdf=q0, settings=self.plant,
                           model=self.model)
        except ControllerModelError as exc:
            with self._lock:
                self._state, self._program = ProgramState.ALARM, name
                self._error = (ERR_RUN_FAILED, f"INTP-105 Run request failed: {exc}"[:200])
                return self._error
        stop_tau, err = self._first_alarm(run)
        with self._lock:
            if self._aborts != aborts:
                return ERR_RUN_FAILED, f"INTP-105 Run request failed: {name} aborted while starting"
            self._run, self._program, self._error = run, name, (0, "")
            self._state = ProgramState.RUNNING
            self._t_start = self.clock.now()
            self._paused_since, self._paused_total = None, 0.0
            self._stop_tau, self._stop_error = stop_tau, err
            self.runs.append((name, self._t_start))
        return 0, ""

    def pause(self) -> tuple[int, str]:
        with self._lock:
            now = self.clock.now()
            self._advance(now)
            if self._state != ProgramState.RUNNING:
                return ERR_PAUSE_FAILED, f"INTP-106 Pause request failed: {self._state.value}"
            self._paused_since, self._state = now, ProgramState.PAUSED
            return 0, ""

    def resume(self) -> tuple[int, str]:
        with self._lock:
            now = self.clock.now()
            if self._state != ProgramState.PAUSED or self._paused_since is None:
                return ERR_PAUSE_FAILED, f"INTP-106 Continue request failed: {self._state.value}"
            self._paused_total += now - self._paused_since
            self._paused_since, self._state = None, ProgramState.RUNNING
            return 0, ""

    def abort(self, code: int = 0, text: str = "") -> tuple[int, str]:
        """ABORT (always accepted; a no-op when nothing runs)."""
        with self._lock:
            self._aborts += 1
            now = self.clock.now()
            self._advance(now)
            if self._state in (ProgramState.RUNNING, ProgramState.PAUSED):
                self._q_rest = self._q_at(np.array(self._tau(now)))
                self._run, self._state = None, ProgramState.ABORTED
                self._error = (code, text)
            return 0, ""

    def status(self) -> P.StatusReply:
        with self._lock:
            now = self.clock.now()
            self._advance(now)
            line = 0
            if self._run is not None:
                k = int(np.searchsorted(self._run.segment_start_times, self._tau(now),
                                        side="right")) - 1
                line = int(self._run.lines[max(k, 0)])
            return P.StatusReply(state=self._state, line=line, error_code=self._error[0],
                                 time_ms=self.controller_ms(now), program=self._program,
                                 error_text=self._error[1])

    def joints_at(self, t_lab: np.ndarray) -> np.ndarray:
        """(N, 6) URDF rad at lab times ``t_lab`` (N,) — ground truth (non-decreasing times
        near now: the state is advanced to the last one)."""
        t_lab = np.asarray(t_lab, dtype=float).reshape(-1)
        with self._lock:
            if len(t_lab):
                self._advance(float(t_lab.max()))
            if self._run is None:
                return np.broadcast_to(self._q_rest, (len(t_lab), 6)).copy()
            if self._paused_since is not None:
                tau = np.full(len(t_lab), self._tau(self._paused_since))
            else:
                tau = t_lab - self._t_start - self._paused_total
            return self._q_at(np.clip(tau, 0.0, self._stop_tau))

    def true_joints_at(self, t_s: float) -> np.ndarray:
        """:class:`~instruments.simclock.RobotStateSource`: the joints (6,) at lab time ``t_s``."""
        return self.joints_at(np.array([t_s]))[0]


# --- FTP ------------------------------------------------------------------------------------


def _ftp_classes(ctrl: SimController, staging: Path):
    from pyftpdlib.authorizers import AuthenticationFailed, DummyAuthorizer
    from pyftpdlib.filesystems import AbstractedFS
    from pyftpdlib.handlers import DTPHandler, FTPHandler

    class Authorizer(DummyAuthorizer):
        def validate_authentication(self, username, password, handler):
            s = ctrl.settings
            if ctrl.faults.refuse_login:
                raise AuthenticationFailed("Login incorrect (refused by the controller)")
            if username == "anonymous" and s.ftp_user == "anonymous":
                return
            if username != s.ftp_user or password != s.ftp_password:
                raise AuthenticationFailed("Login incorrect")

        def get_home_dir(self, username):
            return self._root

        def has_perm(self, username, perm, path=None):
            return True

        def get_msg_login(self, username):
            return "Login successful"

        def get_msg_quit(self, username):
            return "Goodbye"

    class DeviceFS(AbstractedFS):
        """Device and file names are case-insensitive on the controller: upper-case them."""

        def ftp2fs(self, ftppath):
            return super().ftp2fs(ftppath.upper())

    class DTP(DTPHandler):
        _dropped = False

        def handle_read(self):
            limit = ctrl.faults.drop_upload_after_bytes
            if limit is None or not self.receive:
                return super().handle_read()
            self.ac_in_buffer_size = max(1, limit - self.tot_bytes_received)
            super().handle_read()
            if self.tot_bytes_received >= limit:
                self._dropped = True
                self.cmd_channel.close()      # the connection drops: control and data go
            return None

        handle_read_event = handle_read

        def close(self):
            fobj = self.file_obj
            if (not self._closed and self.receive and fobj is not None
                    and not self._dropped and self.transfer_finished
                    and self._resp and self._resp[0].startswith("226")):
                fobj.close()
                data = Path(fobj.name).read_bytes()
                err, export = ctrl.load(self.cmd_channel._upload_name, data)
                if err:
                    self._resp = (err, log.debug)
                else:
                    target = Path(self.cmd_channel._upload_dir)
                    stem = self.cmd_channel._upload_name.rsplit(".", 1)[0]
                    (target / f"{stem}.LS").write_bytes(export)
                    (target / f"{stem}.TP").write_bytes(b"HRSIMTP\n" + export)
            super().close()
            if fobj is not None and Path(fobj.name).parent == staging:
                with contextlib.suppress(OSError):
                    Path(fobj.name).unlink()

    class Handler(FTPHandler):
        banner = "humrep simulated FANUC FTP server ready"
        dtp_handler = DTP
        abstracted_fs = DeviceFS
        use_sendfile = False

        def ftp_STOR(self, file, mode="w"):
            path = Path(file)
            if path.parent.name != DEVICE.rstrip("/"):
                self.respond(f"553 {path.name}: upload programs to {DEVICE}")
                return None
            stem = path.name.rsplit(".", 1)[0]
            refused = ctrl.refusal(stem)
            if refused:
                self.respond(refused)
                return None
            self._upload_name, self._upload_dir = path.name, str(path.parent)
            fd, tmp = tempfile.mkstemp(dir=staging, suffix=".part")
            os.close(fd)
            return super().ftp_STOR(tmp, mode)

        def ftp_RETR(self, file):
            path = Path(file)
            if path.parent.name == DEVICE and path.suffix == ".LS":
                data = ctrl.export(path.stem)
                if data is None:
                    self.respond(f"550 {path.name}: no such program")
                    return None
                fd, tmp = tempfile.mkstemp(dir=staging, suffix=".ls")
                with os.fdopen(fd, "wb") as f:
                    f.write(data)
                return super().ftp_RETR(tmp)
            return super().ftp_RETR(file)

        def ftp_DELE(self, path):
            p = Path(path)
            if p.parent.name == DEVICE and p.suffix in (".TP", ".LS"):
                err = ctrl.delete(p.stem)
                if err:
                    self.respond(err)
                    return None
                for ext in (".TP", ".LS"):
                    with contextlib.suppress(OSError):
                        p.with_suffix(ext).unlink()
                self.respond(f"250 {p.name} deleted")
                return path
            return super().ftp_DELE(path)

    return Authorizer, Handler


# --- HRMP servers ---------------------------------------------------------------------------


class _Server(threading.Thread):
    """One listening socket served one client at a time (as a KAREL server tag)."""

    def __init__(self, name: str, host: str, port: int, serve: Callable[[socket.socket], None],
                 stop: threading.Event) -> None:
        super().__init__(name=name, daemon=True)
        self.sock = socket.create_server((host, port))
        self.sock.settimeout(0.05)
        self.address = self.sock.getsockname()[:2]
        self._serve, self._halt = serve, stop

    def run(self) -> None:
        try:
            while not self._halt.is_set():
                try:
                    conn, _ = self.sock.accept()
                except TimeoutError:
                    continue
                except OSError:
                    return
                with conn, contextlib.suppress(OSError):   # client gone: wait for the next
                    self._serve(conn)
        finally:
            self.sock.close()


def _hello(conn: socket.socket, reader: P.FrameReader, ctrl: SimController,
           stop: threading.Event, timeout_s: float) -> list[P.Message] | None:
    """Wait for HELLO and answer it; the messages after it, or None (connection to be closed)."""
    deadline = time.monotonic() + timeout_s
    while not stop.is_set() and time.monotonic() < deadline:
        try:
            data = conn.recv(4096)
        except TimeoutError:
            continue
        if not data:
            return None
        try:
            msgs = reader.feed(data)
        except P.ProtocolError as exc:
            conn.sendall(P.encode(P.Error(0, P.ERR_PROTOCOL, f"HRMP-001 {exc}"[:P.MAX_STRING])))
            return None
        if not msgs:
            continue
        first = msgs[0]
        if not isinstance(first, P.Hello):
            conn.sendall(P.encode(P.Error(first.request_id, P.ERR_PROTOCOL,
                                          "HRMP-001 expected HELLO first")))
            return None
        if first.version != P.VERSION:
            conn.sendall(P.encode(P.Error(first.request_id, P.ERR_VERSION,
                                          f"HRMP-002 version {first.version} not supported, "
                                          f"this server speaks {P.VERSION}")))
            return None
        s = ctrl.settings
        conn.sendall(P.encode(P.HelloAck(first.request_id, P.VERSION,
                                         round(ctrl.plant.itp_s * 1e6),
                                         round(s.stream_period_s * 1e6), s.controller_id)))
        return msgs[1:]
    return None


def _answer(ctrl: SimController, m: P.Message) -> P.Message:
    rid = m.request_id
    if isinstance(m, P.Run):
        return P.Ack(rid, *ctrl.start(m.name, m.confirmed))
    if isinstance(m, P.Pause):
        return P.Ack(rid, *ctrl.pause())
    if isinstance(m, P.Resume):
        return P.Ack(rid, *ctrl.resume())
    if isinstance(m, P.Abort):
        return P.Ack(rid, *ctrl.abort())
    if isinstance(m, P.StatusRequest):
        return replace(ctrl.status(), request_id=rid)
    return P.Error(rid, P.ERR_UNKNOWN, f"HRMP-003 {type(m).__name__} not expected here")


def _command_session(ctrl: SimController, stop: threading.Event, abort_only: bool,
                     conn: socket.socket) -> None:
    conn.settimeout(0.02)
    reader = P.FrameReader()
    pending = _hello(conn, reader, ctrl, stop, ctrl.settings.link_timeout_s)
    if pending is None:
        return
    last_rx = last_tx = time.monotonic()
    lost = False
    while not stop.is_set():
        now = time.monotonic()
        if ctrl.faults.stall and not abort_only:   # a hung command task: silent, deaf
            time.sleep(0.02)
            last_rx = time.monotonic()
            continue
        if not abort_only and now - last_tx >= ctrl.settings.heartbeat_s:
            conn.sendall(P.encode(P.Heartbeat(0, ctrl.controller_ms(ctrl.clock.now()))))
            last_tx = now
        msgs, pending = pending, []
        try:
            data = conn.recv(4096)
        except TimeoutError:
            data = None
        if data == b"":
            lost = True
            break
        if data:
            last_rx = now
            try:
                msgs += reader.feed(data)
            except P.ProtocolError as exc:
                conn.sendall(P.encode(P.Error(0, P.ERR_PROTOCOL,
                                              f"HRMP-001 {exc}"[:P.MAX_STRING])))
                lost = True
                break
        if ctrl.faults.stall and not abort_only:   # stalled while receiving: hold them
            pending = msgs
            continue
        if any(isinstance(m, P.Bye) for m in msgs):
            break                        # closed on purpose: the program carries on
        for m in msgs:
            if isinstance(m, P.Heartbeat):
                continue
            if isinstance(m, P.Bye):
                continue
            if abort_only and not isinstance(m, P.Abort):
                reply: P.Message = P.Error(m.request_id, P.ERR_UNKNOWN,
                                           "HRMP-003 the abort connection takes ABORT only")
            else:
                reply = _answer(ctrl, m)
            conn.sendall(P.encode(reply))
            last_tx = time.monotonic()
        if not abort_only and now - last_rx > ctrl.settings.link_timeout_s:
            lost = True
            break
    if lost and not abort_only and ctrl.settings.abort_on_host_loss:
        st = ctrl.status()
        if st.state in (ProgramState.RUNNING, ProgramState.PAUSED):
            ctrl.abort(P.ERR_HOST_LOST, "HRMP-020 host connection lost: program aborted")


def _stream_session(ctrl: SimController, stop: threading.Event, conn: socket.socket) -> None:
    conn.settimeout(0.02)
    reader = P.FrameReader()
    if _hello(conn, reader, ctrl, stop, ctrl.settings.link_timeout_s) is None:
        return
    conn.setblocking(False)
    period = ctrl.settings.stream_period_s
    t0 = ctrl.clock.now()
    seq = 0
    while not stop.is_set():
        now = ctrl.clock.now()
        n = int((now - t0) / period) + 1 - seq        # ticks due
        if n > 0:
            ticks = t0 + period * np.arange(seq, seq + n)
            deg = np.degrees(urdf_to_fanuc(ctrl.joints_at(ticks))).astype(np.float32)
            frames = b"".join(
                P.encode(P.Joints(0, seq + i, ctrl.controller_ms(float(ticks[i])),
                                  tuple(float(v) for v in deg[i])))  # type: ignore[arg-type]
                for i in range(n))
            conn.setblocking(True)
            conn.settimeout(1.0)
            conn.sendall(frames)
            conn.setblocking(False)
            seq += n
        try:
            if conn.recv(4096) == b"":
                return
        except (BlockingIOError, TimeoutError):
            pass
        wait = t0 + period * seq - ctrl.clock.now()
        if wait > 0:
            stop.wait(wait)


class SimControllerServer:
    """The simulated controller with its FTP and HRMP servers running in threads.

    Use as a context manager or call :meth:`close`; ports 0 in the settings bind free ports
    (``ftp_address``, ``command_address``, ``stream_address``, ``abort_address``).
    """

    def __init__(self, settings: SimControllerSettings | None = None, *,
                 plant: ControllerSettings | None = None, clock: SimClock | None = None,
                 faults: SimFaults | None = None,
                 clearance: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        from pyftpdlib.ioloop import IOLoop
        from pyftpdlib.servers import FTPServer

        ftplog = logging.getLogger("pyftpdlib")     # it logs every command at INFO, and
        ftplog.setLevel(logging.WARNING)            # installs a stderr handler unless one is set
        if not ftplog.handlers:
            ftplog.addHandler(logging.NullHandler())
        self.controller = SimController(settings, plant=plant, clock=clock, faults=faults,
                                        clearance=clearance)
        s = self.controller.settings
        self._dir = Path(tempfile.mkdtemp(prefix="humrep-simctl-"))
        root, staging = self._dir / "root", self._dir / "staging"
        (root / DEVICE).mkdir(parents=True)
        staging.mkdir()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        try:
            authorizer_cls, handler = _ftp_classes(self.controller, staging)
            handler.authorizer = authorizer_cls()
            handler.authorizer._root = str(root)
            handler.timeout = 60
            handler.auth_failed_timeout = 0.05
            handler.passive_ports = None
            self._ioloop = IOLoop()
            self._ftp = FTPServer((s.host, s.ftp_port), handler, ioloop=self._ioloop)
            self.ftp_address = self._ftp.address[:2]
            self._servers = [
                _Server("sim-command", s.host, s.command_port,
                        lambda c: _command_session(self.controller, self._stop, False, c),
                        self._stop),
                _Server("sim-stream", s.host, s.stream_port,
                        lambda c: _stream_session(self.controller, self._stop, c), self._stop),
                _Server("sim-abort", s.host, s.abort_port,
                        lambda c: _command_session(self.controller, self._stop, True, c),
                        self._stop),
            ]
        except BaseException:
            self._stop.set()
            shutil.rmtree(self._dir, ignore_errors=True)
            raise
        self.command_address, self.stream_address, self.abort_address = (
            srv.address for srv in self._servers)
        ftp_thread = threading.Thread(target=self._serve_ftp, name="sim-ftp", daemon=True)
        self._threads = [ftp_thread, *self._servers]
        for t in self._threads:
            t.start()

    @property
    def faults(self) -> SimFaults:
        return self.controller.faults

    def _serve_ftp(self) -> None:
        try:
            while not self._stop.is_set():
                self._ioloop.loop(0.05, blocking=False)
        finally:
            self._ftp.close_all()

    def addresses(self) -> dict[str, tuple[str, int]]:
        return {"ftp": self.ftp_address, "command": self.command_address,
                "stream": self.stream_address, "abort": self.abort_address}

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=5)
        shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self) -> SimControllerServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["DEVICE", "HOME_URDF", "SimController", "SimControllerServer", "SimControllerSettings",
           "SimFaults"]
