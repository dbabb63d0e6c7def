"""A fake OAPI function table: Python callables behind the binding's own ctypes prototypes.

:class:`FakeOapi` models the device's state (system loaded, initialized, collection set up,
markers active), marker positions (mm) as a function of the frame number, a frame counter that
advances by hand (:meth:`advance`) or in real time (``rate_hz`` on :meth:`run_realtime`), and
faults on a schedule the test sets: missing markers (``BAD_FLOAT``), frame status flags (buffer /
frame overruns), error codes with their text, and calls that hang until :meth:`release`. A wrong
camera file makes every data call hang, as on the real system. Every call is recorded in
``calls`` (name and decoded arguments) for transcript tests. Rigid bodies added through
``RigidBodyAdd`` are solved on the "host" (Kabsch of the received coordinates onto the current
markers), so the 6D output depends on what the binding actually marshalled.
"""

from __future__ import annotations

import ctypes as C
import threading
import time
from collections.abc import Callable
from types import SimpleNamespace

import numpy as np
from scipy.spatial.transform import Rotation

from instruments.optotrak import oapi

ERR_STATE = 1001


class FakeOapi:
    """Device state behind a fake OAPI function table (``fake.table``)."""

    def __init__(self, positions_mm: Callable[[int], np.ndarray] | np.ndarray,
                 *, camera_file: str = "standard", system_flags: int = oapi.OPTOTRAK_CERTUS_FLAG,
                 n_sensors: int = 3, realtime: bool = False) -> None:
        self._positions = positions_mm
        self.camera_file = camera_file
        self.system_flags = system_flags
        self.n_sensors = n_sensors
        self.realtime = realtime      # frames advance at the collection's rate once activated
        self.calls: list[tuple[str, tuple]] = []
        self.state = "off"            # off, loaded, initialized, setup, active
        self.camera_loaded: str | None = None
        self.collection: dict[str, float] = {}
        self.rigid: dict[int, tuple[int, np.ndarray]] = {}   # id -> (start marker 1-based, xyz)
        self.frame = 0
        self.missing: dict[int, set[int]] = {}     # frame -> marker indices (0-based) missing
        self.missing_always: set[int] = set()
        self.frame_flags: dict[int, int] = {}      # frame -> status flags of that frame
        self.fail: dict[str, tuple[int, str]] = {}  # function -> (code, text), each used once
        self.hang: set[str] = set()
        self.frame_times: dict[int, float] = {}    # frame -> time.monotonic() it became latest
        self._error_text = ""
        self.delay_once: dict[str, float] = {}   # function -> seconds its next call stalls
        self.buffer_frames = 100_000              # device buffer of the "Next" family
        self._delivered: int | None = None
        self._cache3d: tuple | None = None
        self._cache6d: tuple | None = None
        self._lock = threading.Lock()
        self._release = threading.Event()
        self._rt: tuple[float, float] | None = None  # (t0 monotonic, rate) in real-time mode
        self.table = self._build_table()

    # --- knobs for tests ---
    def advance(self, n: int = 1) -> None:
        """Make frame ``frame + n`` the latest (manual clock)."""
        with self._lock:
            self.frame += n
            self.frame_times[self.frame] = time.monotonic()

    def run_realtime(self, rate_hz: float) -> None:
        """From now on the latest frame is ``floor((now - t0) * rate_hz)``."""
        self._rt = (time.monotonic(), float(rate_hz))

    def frame_time(self, frame: int) -> float:
        """``time.monotonic()`` at which ``frame`` became the latest."""
        if self._rt is not None:
            return self._rt[0] + frame / self._rt[1]
        return self.frame_times.get(frame, float("nan"))

    def release(self) -> None:
        """Let every hanging call return (a test's teardown)."""
        self._release.set()

    def names(self) -> list[str]:
        return [n for n, _ in self.calls]

    # --- helpers ---
    def _current_frame(self) -> int:
        if self._rt is not None:
            t0, rate = self._rt
            return int((time.monotonic() - t0) * rate)
        return self.frame

    def _markers(self, frame: int) -> np.ndarray:
        n = int(self.collection.get("n_markers", 0))
        P = self._positions(frame) if callable(self._positions) else self._positions
        xyz = np.full((n, 3), np.nan)
        P = np.asarray(P, dtype=float)[:n]
        xyz[: len(P)] = P
        miss = set(self.missing.get(frame, set())) | self.missing_always
        for i in miss:
            if i < n:
                xyz[i] = np.nan
        return xyz

    def _enter(self, name: str, args: tuple) -> int | None:
        """Record the call; hang or fail it as scheduled. Returns an error code or None."""
        self.calls.append((name, args))
        if name in self.hang:
            self._release.wait()
            return 1
        if name in self.fail:
            code, text = self.fail.pop(name)
            self._error_text = text
            return code
        return None

    def _state_error(self, text: str) -> int:
        self._error_text = text
        return ERR_STATE

    # --- the functions ---
    def _build_table(self) -> SimpleNamespace:
        impl: dict[str, Callable[..., int]] = {
            "TransputerDetermineSystemCfg": self._determine,
            "TransputerLoadSystem": self._load,
            "TransputerInitializeSystem": self._init,
            "TransputerShutdownSystem": self._shutdown,
            "OptotrakSetProcessingFlags": self._simple("OptotrakSetProcessingFlags", False),
            "OptotrakLoadCameraParameters": self._camera,
            "OptotrakSetStroberPortTable": self._simple("OptotrakSetStroberPortTable"),
            "OptotrakSetupCollection": self._setup,
            "RigidBodyAdd": self._rigid_add,
            "RigidBodyAddFromFile": self._simple("RigidBodyAddFromFile"),
            "RigidBodyChangeSettings": self._simple("RigidBodyChangeSettings"),
            "OptotrakActivateMarkers": self._activate,
            "OptotrakDeActivateMarkers": self._deactivate,
            "OptotrakStopCollection": self._stop,
            "OptotrakGetStatus": self._status,
            "DataGetLatest3D": self._latest3d,
            "DataGetLatestTransforms2": self._latest6d,
            "DataGetNext3D": self._next3d,
            "DataGetNextTransforms2": self._next6d,
            "OptotrakGetErrorString": self._error_string,
        }
        assert set(impl) == set(oapi.PROTOTYPES)
        # keep the ctypes callback objects alive as long as the table
        return SimpleNamespace(**{n: oapi.function_type(n)(f) for n, f in impl.items()})

    def _simple(self, name: str, needs_system: bool = True) -> Callable[..., int]:
        def fn(*args: object) -> int:
            rc = self._enter(name, tuple(_decode(a) for a in args))
            if rc is not None:
                return rc
            if needs_system and self.state == "off":
                return self._state_error(f"{name}: system not loaded")
            return 0
        return fn

    def _determine(self, log: bytes | None) -> int:
        rc = self._enter("TransputerDetermineSystemCfg", (_decode(log),))
        return 0 if rc is None else rc

    def _load(self, name: bytes) -> int:
        rc = self._enter("TransputerLoadSystem", (name.decode(),))
        if rc is not None:
            return rc
        self.state = "loaded"
        return 0

    def _init(self, flags: int) -> int:
        rc = self._enter("TransputerInitializeSystem", (flags,))
        if rc is not None:
            return rc
        if self.state != "loaded":
            return self._state_error("TransputerInitializeSystem: system not loaded")
        self.state = "initialized"
        return 0

    def _shutdown(self) -> int:
        rc = self._enter("TransputerShutdownSystem", ())
        if rc is not None:
            return rc
        self.state = "off"
        return 0

    def _camera(self, name: bytes) -> int:
        rc = self._enter("OptotrakLoadCameraParameters", (name.decode(),))
        if rc is not None:
            return rc
        if self.state == "off":
            return self._state_error("OptotrakLoadCameraParameters: system not loaded")
        self.camera_loaded = name.decode()
        return 0

    def _setup(self, n, frame_hz, marker_hz, thr, gain, stream, duty, volt, coll, pre, flags):
        args = (n, frame_hz, marker_hz, thr, gain, stream, duty, volt, coll, pre, flags)
        rc = self._enter("OptotrakSetupCollection", args)
        if rc is not None:
            return rc
        if self.state not in ("initialized", "setup"):
            return self._state_error("OptotrakSetupCollection: system not initialized")
        self.collection = dict(n_markers=n, frame_hz=frame_hz, marker_hz=marker_hz,
                               threshold=thr, min_gain=gain, stream_data=stream, duty_cycle=duty,
                               voltage=volt, collection_time_s=coll, pretrigger_s=pre, flags=flags)
        self.state = "setup"
        return 0

    def _rigid_add(self, rid, start, k, pxyz, pnorm, flags) -> int:
        xyz = np.ctypeslib.as_array(pxyz, shape=(3 * k,)).reshape(k, 3).astype(float).copy()
        normals = None
        if pnorm:
            normals = np.ctypeslib.as_array(pnorm, shape=(3 * k,)).reshape(k, 3).copy()
        rc = self._enter("RigidBodyAdd", (rid, start, k, xyz.round(4).tolist(),
                                          None if normals is None else normals.tolist(), flags))
        if rc is not None:
            return rc
        if self.state != "setup":
            return self._state_error("RigidBodyAdd: collection not set up")
        self.rigid[rid] = (start, xyz)
        return 0

    def _activate(self) -> int:
        rc = self._enter("OptotrakActivateMarkers", ())
        if rc is not None:
            return rc
        if self.state != "setup":
            return self._state_error("OptotrakActivateMarkers: collection not set up")
        self.state = "active"
        self._delivered = None
        if self.realtime:
            self.run_realtime(self.collection["frame_hz"])
        return 0

    def _deactivate(self) -> int:
        rc = self._enter("OptotrakDeActivateMarkers", ())
        if rc is not None:
            return rc
        if self.state == "active":
            self.state = "setup"
        return 0

    def _stop(self) -> int:
        rc = self._enter("OptotrakStopCollection", ())
        if rc is not None:
            return rc
        if self.state in ("setup", "active"):
            self.state = "initialized"
        return 0

    def _status(self, *ptrs) -> int:
        rc = self._enter("OptotrakGetStatus", ())
        if rc is not None:
            return rc
        if self.state == "off":
            return self._state_error("OptotrakGetStatus: system not loaded")
        c = self.collection
        values = [self.n_sensors, 0, len(self.rigid), c.get("n_markers", 0),
                  c.get("frame_hz", 0.0), c.get("marker_hz", 0.0), c.get("threshold", 0),
                  c.get("min_gain", 0), c.get("stream_data", 0), c.get("duty_cycle", 0.0),
                  c.get("voltage", 0.0), c.get("collection_time_s", 0.0),
                  c.get("pretrigger_s", 0.0), 0]
        flags = self.system_flags | (0x04000000 if self.state == "active" else 0)
        values[-1] = flags - 2**32 if flags >= 2**31 else flags   # a C int
        for p, v in zip(ptrs, values, strict=True):
            if p:
                p[0] = v
        return 0

    def _data_common(self, name: str) -> tuple[int | None, int]:
        rc = self._enter(name, ())
        if rc is not None:
            return rc, 0
        if self.state != "active":
            return self._state_error(f"{name}: markers not activated"), 0
        if self.camera_loaded != self.camera_file:
            self._release.wait()   # the real system hangs without an error
            return 1, 0
        delay = self.delay_once.pop(name, 0.0)
        if delay:
            time.sleep(delay)
        return None, self._current_frame()

    def _next_frame(self, current: int) -> tuple[int, int]:
        """The "Next" family: the frame after the last delivered one, from the device buffer
        of ``buffer_frames`` (waits for it in real time; a manual clock never waits). Returns
        (frame, extra flags): OPTO_BUFFER_OVERRUN when older frames had to be dropped."""
        target = current if self._delivered is None else self._delivered + 1
        extra = 0
        if current - target >= self.buffer_frames:
            target = current - self.buffer_frames + 1
            extra = oapi.OPTO_BUFFER_OVERRUN_FLAG
        if target > current:
            if self._rt is None:
                target = current          # nothing new yet: the latest again
            else:
                wait = self.frame_time(target) - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
        self._delivered = target
        return target, extra

    def _next3d(self, pframe, pelems, pflags, pos) -> int:
        rc, frame = self._data_common("DataGetNext3D")
        if rc is not None:
            return rc
        frame, extra = self._next_frame(frame)
        self._write_3d(frame, pos)
        pframe[0], pelems[0] = frame, int(self.collection["n_markers"])
        pflags[0] = self.frame_flags.get(frame, 0) | extra
        return 0

    def _next6d(self, pframe, pelems, pflags, prigid, pos) -> int:
        rc, frame = self._data_common("DataGetNextTransforms2")
        if rc is not None:
            return rc
        frame, extra = self._next_frame(frame)
        self._fill_6d(frame, pframe, pelems, pflags, prigid, pos)
        pflags[0] |= extra
        return 0

    def _write_3d(self, frame: int, pos) -> np.ndarray:
        xyz, out = self._frame_3d(frame)
        if len(out):
            C.memmove(pos, out.ctypes.data, out.nbytes)
        return xyz

    def _frame_3d(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """A frame's markers (mm, NaN) and their OAPI form, computed once per frame (a device
        answers repeated polls of one frame with the same data)."""
        key = self._key(frame)
        if self._cache3d is None or self._cache3d[0] != key:
            xyz = self._markers(frame)
            out = np.where(np.isfinite(xyz), xyz, oapi.BAD_FLOAT).astype(np.float32)
            self._cache3d = (key, xyz, out)
        return self._cache3d[1], self._cache3d[2]

    def _key(self, frame: int) -> tuple:
        """Frames with the same content share one cache entry (static markers, no schedule)."""
        static = not callable(self._positions) and frame not in self.missing
        return ("static" if static else frame, frozenset(self.missing_always),
                tuple(sorted(self.rigid)))

    def _latest3d(self, pframe, pelems, pflags, pos) -> int:
        rc, frame = self._data_common("DataGetLatest3D")
        if rc is not None:
            return rc
        self._write_3d(frame, pos)
        pframe[0], pelems[0] = frame, int(self.collection["n_markers"])
        pflags[0] = self.frame_flags.get(frame, 0)
        return 0

    def _latest6d(self, pframe, pelems, pflags, prigid, pos) -> int:
        rc, frame = self._data_common("DataGetLatestTransforms2")
        if rc is not None:
            return rc
        return self._fill_6d(frame, pframe, pelems, pflags, prigid, pos)

    def _fill_6d(self, frame, pframe, pelems, pflags, prigid, pos) -> int:
        xyz = self._write_3d(frame, pos)
        if self._cache6d is None or self._cache6d[0] != self._key(frame):
            self._cache6d = (self._key(frame), self._solve_rigid(xyz))
        recs = self._cache6d[1]
        if len(recs):
            C.memmove(prigid, recs.ctypes.data, recs.nbytes)
        pframe[0], pelems[0] = frame, len(self.rigid)
        pflags[0] = self.frame_flags.get(frame, 0)
        return 0

    def _solve_rigid(self, xyz: np.ndarray) -> np.ndarray:
        """Rigid-on-host: each added body's coordinates fitted onto the frame's markers."""
        recs = np.zeros(len(self.rigid), dtype=oapi.RIGID_DTYPE)
        for i, rid in enumerate(sorted(self.rigid)):
            start, body_mm = self.rigid[rid]
            Q = xyz[start - 1: start - 1 + len(body_mm)]
            recs[i]["RigidId"] = rid
            fit = _fit(body_mm, Q) if len(Q) == len(body_mm) else None
            if fit is None:
                recs[i]["flags"] = oapi.OPTOTRAK_UNDETERMINED_FLAG
                recs[i]["q"] = oapi.BAD_FLOAT
                recs[i]["t"] = oapi.BAD_FLOAT
                recs[i]["QuaternionError"] = oapi.BAD_FLOAT
                continue
            R, t, rms = fit
            x, y, z, w = Rotation.from_matrix(R).as_quat()
            recs[i]["q"] = (w, x, y, z)
            recs[i]["t"] = t
            recs[i]["QuaternionError"] = rms
            recs[i]["flags"] = oapi.OPTOTRAK_QUATERN_RIGID_FLAG
        return recs

    def _error_string(self, buf, size) -> int:
        self.calls.append(("OptotrakGetErrorString", ()))
        if not self._error_text:
            return 1
        data = self._error_text.encode()[: size - 1] + b"\0"
        C.memmove(buf, data, len(data))
        return 0


def _fit(P: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Least-squares rigid fit Q ≈ R P + t over the rows finite in Q (None if < 3)."""
    ok = np.isfinite(Q).all(axis=1)
    if ok.sum() < 3:
        return None
    P, Q = P[ok], Q[ok]
    pc, qc = P.mean(0), Q.mean(0)
    U, _, Vt = np.linalg.svd((Q - qc).T @ (P - pc))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    t = qc - R @ pc
    rms = float(np.sqrt(np.mean(np.sum((P @ R.T + t - Q) ** 2, axis=1))))
    return R, t, rms


def _decode(a: object) -> object:
    return a.decode() if isinstance(a, bytes) else a


def static_markers_mm(n: int, rng: np.random.Generator | None = None) -> np.ndarray:
    """``n`` markers spread over a 200 mm box 2.5 m in front of the camera (mm)."""
    rng = rng or np.random.default_rng(0)
    return rng.uniform(-100, 100, (n, 3)) + np.array([0.0, 0.0, -2500.0])
