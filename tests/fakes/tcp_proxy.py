"""A TCP proxy between a client and a simulator that drops, delays, stalls or corrupts traffic.

``FaultyProxy(target)`` listens on 127.0.0.1 port 0 and forwards every accepted connection to
``target``; the knobs act on all current and later connections:

* :meth:`drop` closes every open connection (both sides) at once — a pulled cable;
* ``delay_s`` holds every chunk that long before forwarding it — a slow network;
* ``stall`` stops forwarding (bytes are held, nothing is lost) until cleared;
* ``corrupt_next`` flips one byte of the next chunk going ``"up"`` (client → server) or
  ``"down"`` (server → client);
* ``refuse`` closes new connections right after accepting them.

:meth:`close` stops the listener and every pump thread (nothing is left behind).
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time


class FaultyProxy:
    def __init__(self, target: tuple[str, int]) -> None:
        self.target = target
        self.delay_s = 0.0
        self.stall = False
        self.refuse = False
        self.corrupt_next: str | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._conns: list[tuple[socket.socket, socket.socket]] = []
        self._threads: list[threading.Thread] = []
        self._listener = socket.create_server(("127.0.0.1", 0))
        self._listener.settimeout(0.05)
        self.address = self._listener.getsockname()[:2]
        self._accept_thread = threading.Thread(target=self._accept, name="proxy-accept",
                                               daemon=True)
        self._accept_thread.start()

    @property
    def port(self) -> int:
        return self.address[1]

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                client, _ = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            if self.refuse:
                client.close()
                continue
            try:
                server = socket.create_connection(self.target, timeout=2)
            except OSError:
                client.close()
                continue
            with self._lock:
                self._conns.append((client, server))
                for src, dst, way in ((client, server, "up"), (server, client, "down")):
                    t = threading.Thread(target=self._pump, args=(src, dst, way),
                                         name=f"proxy-{way}", daemon=True)
                    self._threads.append(t)
                    t.start()

    def _pump(self, src: socket.socket, dst: socket.socket, way: str) -> None:
        src.settimeout(0.05)
        try:
            while not self._stop.is_set():
                try:
                    data = src.recv(65536)
                except TimeoutError:
                    continue
                if not data:
                    break
                if self.delay_s:
                    time.sleep(self.delay_s)
                while self.stall and not self._stop.is_set():
                    time.sleep(0.01)
                if self.corrupt_next == way:
                    self.corrupt_next = None
                    i = len(data) // 2
                    data = data[:i] + bytes([data[i] ^ 0xFF]) + data[i + 1:]
                dst.sendall(data)
        except OSError:
            pass
        finally:
            for s in (src, dst):
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)

    def drop(self) -> None:
        """Close every open connection now (the client and the server both see it break)."""
        with self._lock:
            conns, self._conns = self._conns, []
        for pair in conns:
            for s in pair:
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)
                s.close()

    def close(self) -> None:
        self._stop.set()
        self._accept_thread.join(timeout=5)
        self._listener.close()
        self.drop()
        for t in self._threads:
            t.join(timeout=5)

    def __enter__(self) -> FaultyProxy:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
