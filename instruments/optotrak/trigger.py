"""The serial trigger box: one edge that starts the tracker capture and signals the robot.

The box (a microcontroller on a USB serial line) drives two outputs together: the Certus SCU's
external trigger (DB9 pin 7 pulled low, with ``OPTOTRAK_EXTERNAL_TRIGGER_FLAG``) and a robot
digital input. It timestamps the edge on its own microsecond counter; the host maps that counter
to its own clock (``time.monotonic``) from a few PING round trips when arming (Cristian's method:
the best round trip bounds the error by half its length). USB serial latency (16 ms with FTDI's
default latency timer) therefore does not enter the edge's time, only the mapping's uncertainty.

Line protocol (ASCII, 115200 8N1, one command per line, ``\\n`` ends a line, ``\\r`` ignored):

==========  ========================  =================================================
host sends  box answers               meaning
==========  ========================  =================================================
``ID?``     ``ID <text>``             identification, e.g. ``ID HUMREP-TRIGGER 1.0``
``PING``    ``PONG <us>``             the box's microsecond counter now (decimal)
``ARM``     ``ARMED``                 outputs idle, ready to fire
``FIRE``    ``FIRED <seq> <us>``      edge number ``seq`` (from 1) happened at box time ``us``
``DISARM``  ``DISARMED``              back to idle
any         ``ERR <text>``            refused (e.g. ``ERR not armed``)
==========  ========================  =================================================
"""

from __future__ import annotations

import time
from typing import Any

from instruments.optotrak.errors import TriggerBoxError, TriggerTimeout
from instruments.optotrak.interface import TriggerEdge

BAUDRATE = 115200
CHECKLIST = ("check the cable, that the box is powered, the port name, and that this user may "
             "open it (Linux: the dialout group)")


class SerialTriggerBox:
    """``TriggerBox`` over a serial port (``port`` is a device path or a pyserial URL)."""

    def __init__(self, port: str, *, timeout_s: float = 1.0, n_sync: int = 5,
                 serial_port: Any | None = None) -> None:
        import serial

        self.port = port
        self.timeout_s = float(timeout_s)
        self.n_sync = int(n_sync)
        try:
            self._ser = serial_port or serial.serial_for_url(port, BAUDRATE, timeout=timeout_s,
                                                             write_timeout=timeout_s)
        except (serial.SerialException, OSError) as exc:
            raise TriggerBoxError(f"trigger box on {port}: cannot open ({exc}); {CHECKLIST}") \
                from exc
        self.offset_s: float | None = None      # box time − host time, from the sync
        self.sync_uncertainty_s: float | None = None  # half the best round trip
        self._armed = False

    # --- the line protocol ---
    def _readline(self, deadline: float, sent: str) -> str:
        buf = b""
        while not buf.endswith(b"\n"):
            left = deadline - time.monotonic()
            if left <= 0:
                raise TriggerTimeout(f"trigger box on {self.port}: no answer to {sent!r} within "
                                     f"{self.timeout_s:g} s; {CHECKLIST}")
            self._ser.timeout = left
            buf += self._ser.read_until(b"\n")
        return buf.decode("ascii", "replace").replace("\r", "").strip()

    def _transact(self, cmd: str, expect: str) -> tuple[list[str], float, float]:
        """Send ``cmd``; return the answer's words after ``expect`` and host times around it."""
        import serial

        self._ser.reset_input_buffer()
        t0 = time.monotonic()
        try:
            self._ser.write(cmd.encode("ascii") + b"\n")
            self._ser.flush()
        except (serial.SerialException, OSError) as exc:
            raise TriggerBoxError(f"trigger box on {self.port}: cannot send {cmd!r} ({exc}); "
                                  f"{CHECKLIST}") from exc
        line = self._readline(t0 + self.timeout_s, cmd)
        t1 = time.monotonic()
        words = line.split()
        if words[:1] == ["ERR"]:
            raise TriggerBoxError(f"trigger box on {self.port}: {cmd} refused: "
                                  + " ".join(words[1:]))
        if words[:1] != [expect]:
            raise TriggerBoxError(f"trigger box on {self.port}: answer {line!r} to {cmd!r} "
                                  f"(expected '{expect} ...')")
        return words[1:], t0, t1

    @staticmethod
    def _int(word: str, what: str, port: str) -> int:
        if not word.isdigit():
            raise TriggerBoxError(f"trigger box on {port}: {what} {word!r} (expected a whole "
                                  "number)")
        return int(word)

    # --- TriggerBox ---
    def identify(self) -> str:
        words, _, _ = self._transact("ID?", "ID")
        return " ".join(words)

    def sync(self) -> float:
        """Map the box clock onto ``time.monotonic`` from the best of ``n_sync`` PINGs;
        returns the uncertainty (half the best round trip, s)."""
        best: tuple[float, float] | None = None
        for _ in range(self.n_sync):
            words, t0, t1 = self._transact("PING", "PONG")
            if len(words) != 1:
                raise TriggerBoxError(f"trigger box on {self.port}: PONG {' '.join(words)!r} "
                                      "(expected one counter value)")
            box_s = self._int(words[0], "counter", self.port) * 1e-6
            rtt = t1 - t0
            if best is None or rtt < best[0]:
                best = (rtt, box_s - 0.5 * (t0 + t1))
        assert best is not None
        self.sync_uncertainty_s, self.offset_s = 0.5 * best[0], best[1]
        return self.sync_uncertainty_s

    def arm(self) -> None:
        self.sync()
        self._transact("ARM", "ARMED")
        self._armed = True

    def fire(self) -> TriggerEdge:
        if not self._armed or self.offset_s is None:
            raise TriggerBoxError(f"trigger box on {self.port}: fire() before arm()")
        words, _, _ = self._transact("FIRE", "FIRED")
        if len(words) != 2:
            raise TriggerBoxError(f"trigger box on {self.port}: FIRED {' '.join(words)!r} "
                                  "(expected '<seq> <us>')")
        seq = self._int(words[0], "edge number", self.port)
        box_s = self._int(words[1], "edge time", self.port) * 1e-6
        self._armed = False
        return TriggerEdge(seq, box_s - self.offset_s)

    def disarm(self) -> None:
        self._transact("DISARM", "DISARMED")
        self._armed = False

    def close(self) -> None:
        self._ser.close()
