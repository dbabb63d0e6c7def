"""The simulated trigger box: the master side of a pseudo-terminal speaking the line protocol
of :mod:`instruments.optotrak.trigger` from a thread, so the real driver
(:class:`~instruments.optotrak.trigger.SerialTriggerBox`) opens ``port`` as it would the box.

Its microsecond counter is ``(time.monotonic() + offset_s) * 1e6`` (the offset is its ground
truth); each edge's true host time is kept in ``edges`` for tests. Knobs for faults:
``silent=True`` makes a box that reads but never answers; ``reply_delay_s`` delays every answer
(a slow USB link).
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
import time
import tty


class SimulatedTriggerBox:
    def __init__(self, *, offset_s: float = 1234.5, silent: bool = False,
                 reply_delay_s: float = 0.0, ident: str = "HUMREP-TRIGGER 1.0") -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.port = os.ttyname(self.slave)
        self.offset_s = offset_s
        self.silent = silent
        self.reply_delay_s = reply_delay_s
        self.ident = ident
        self.armed = False
        self.seq = 0
        self.edges: list[tuple[int, float]] = []   # (seq, true host time of the edge)
        self.received: list[str] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sim-trigger-box", daemon=True)
        self._thread.start()

    def _us(self) -> int:
        return round((time.monotonic() + self.offset_s) * 1e6)

    def _answer(self, line: str) -> str | None:
        cmd = line.strip()
        self.received.append(cmd)
        if self.silent:
            return None
        if cmd == "ID?":
            return f"ID {self.ident}"
        if cmd == "PING":
            return f"PONG {self._us()}"
        if cmd == "ARM":
            self.armed = True
            return "ARMED"
        if cmd == "DISARM":
            self.armed = False
            return "DISARMED"
        if cmd == "FIRE":
            if not self.armed:
                return "ERR not armed"
            t = time.monotonic()
            us = round((t + self.offset_s) * 1e6)
            self.seq += 1
            self.edges.append((self.seq, t))
            self.armed = False
            return f"FIRED {self.seq} {us}"
        return f"ERR unknown command {cmd!r}"

    def _run(self) -> None:
        buf = b""
        while not self._stop.is_set():
            ready, _, _ = select.select([self.master], [], [], 0.05)
            if not ready:
                continue
            try:
                chunk = os.read(self.master, 1024)
            except OSError:
                return
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                reply = self._answer(line.decode("ascii", "replace").replace("\r", ""))
                if reply is not None:
                    if self.reply_delay_s:
                        time.sleep(self.reply_delay_s)
                    os.write(self.master, reply.encode() + b"\r\n")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)
