"""ctypes binding of NDI's Optotrak API (OAPI): the only module of humrep_lab that touches ctypes.

The lab supplies NDI's library (``liboapi.so`` / ``oapi64.dll``; never vendored, never loaded in
tests) and :func:`load_library` opens it from the path in the settings. :class:`Oapi` wraps a
*function table* — the loaded library, or any object whose attributes are ctypes function
pointers with the prototypes of :data:`PROTOTYPES` (``tests/fakes/oapi.py`` builds one from Python
callables, so tests run this module's argument marshalling unchanged).

Every call runs on one worker thread (the OAPI is not thread-safe, so calls are serialized) and
is waited for with a timeout: a camera file that does not match the system makes the real OAPI
block silently. After a timeout the worker is still stuck inside the library, so the binding
refuses further calls (:class:`OapiTimeout` naming the stuck call). A non-zero return code raises
:class:`OapiError` with the OAPI's own text (``OptotrakGetErrorString``).

Values here are the OAPI's own (mm, OAPI flags, 1-based start markers); the driver converts.
Struct layouts use the platform's C types: ``OptotrakRigid`` starts with two C ``long`` fields,
4 bytes on Windows and 8 on LP64 Linux (64 vs 72 bytes per record).
"""

from __future__ import annotations

import ctypes as C
import queue
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from instruments.optotrak.errors import OapiError, OapiTimeout

# --- constants (public OAPI values, see ../shared/reference/optotrak.md §1.3-1.11) --------------
BAD_FLOAT = np.float32(-3.697314e28)   # every coordinate of a missing marker
MAX_NEGATIVE = -3.0e28                 # x < MAX_NEGATIVE means missing
MAX_ERROR_STRING_LENGTH = 2047

OPTO_LOG_ERRORS_FLAG = 0x1
OPTO_LIB_POLL_REAL_DATA = 0x1
OPTO_CONVERT_ON_HOST = 0x2
OPTO_RIGID_ON_HOST = 0x4
OPTO_USE_INTERNAL_NIF = 0x8

OPTOTRAK_NO_FIRE_MARKERS_FLAG = 0x40
OPTOTRAK_BUFFER_RAW_FLAG = 0x20
OPTOTRAK_EXTERNAL_TRIGGER_FLAG = 0x800   # collection starts when SCU DB9 pin 7 is pulled low
OPTOTRAK_GET_NEXT_FRAME_FLAG = 0x2000
OPTOTRAK_SWITCH_AND_CONFIG_FLAG = 0x4000

# per-frame status flags (``*puFlags`` of the data calls)
OPTO_BUFFER_OVERRUN_FLAG = 0x1
OPTO_FRAME_OVERRUN_FLAG = 0x2
OPTO_NO_PRE_FRAMES_FLAG = 0x4
OPTO_SWITCH_DATA_CHANGED_FLAG = 0x8
OPTO_TOOL_CONFIG_CHANGED_FLAG = 0x10
OPTO_FRAME_DATA_MISSED_FLAG = 0x20

# rigid-body flags
OPTOTRAK_UNDETERMINED_FLAG = 0x1
OPTOTRAK_QUATERN_RIGID_FLAG = 0x40
OPTOTRAK_RETURN_QUATERN_FLAG = 0x1000

OPTOTRAK_3020_FLAG = 0x80000000
OPTOTRAK_CERTUS_FLAG = 0x40000000


# --- structs ------------------------------------------------------------------------------------
class Position3d(C.Structure):
    _fields_ = [("x", C.c_float), ("y", C.c_float), ("z", C.c_float)]


class QuatRotation(C.Structure):
    _fields_ = [("q0", C.c_float), ("qx", C.c_float), ("qy", C.c_float), ("qz", C.c_float)]


class QuatTransformation(C.Structure):
    _fields_ = [("rotation", QuatRotation), ("translation", Position3d)]


class EulerRotation(C.Structure):
    _fields_ = [("roll", C.c_float), ("pitch", C.c_float), ("yaw", C.c_float)]


class EulerTransformation(C.Structure):
    _fields_ = [("rotation", EulerRotation), ("translation", Position3d)]


class RotationTransformation(C.Structure):
    _fields_ = [("matrix", (C.c_float * 3) * 3), ("translation", Position3d)]


class TransformationUnion(C.Union):
    _fields_ = [("rotation", RotationTransformation), ("euler", EulerTransformation),
                ("quaternion", QuatTransformation)]


class OptotrakRigid(C.Structure):
    _fields_ = [("RigidId", C.c_long), ("flags", C.c_long), ("QuaternionError", C.c_float),
                ("IterativeError", C.c_float), ("transformation", TransformationUnion)]


def _rigid_dtype() -> np.dtype:
    """numpy view of an ``OptotrakRigid`` array (quaternion form), offsets taken from ctypes."""
    long_t = np.dtype(f"i{C.sizeof(C.c_long)}")
    base = OptotrakRigid.transformation.offset
    return np.dtype({
        "names": ["RigidId", "flags", "QuaternionError", "IterativeError", "q", "t"],
        "formats": [long_t, long_t, np.float32, np.float32, (np.float32, 4), (np.float32, 3)],
        "offsets": [OptotrakRigid.RigidId.offset, OptotrakRigid.flags.offset,
                    OptotrakRigid.QuaternionError.offset, OptotrakRigid.IterativeError.offset,
                    base + QuatTransformation.rotation.offset,
                    base + QuatTransformation.translation.offset],
        "itemsize": C.sizeof(OptotrakRigid),
    })


RIGID_DTYPE = _rigid_dtype()

_pint = C.POINTER(C.c_int)
_puint = C.POINTER(C.c_uint)
_pfloat = C.POINTER(C.c_float)

#: name -> (restype, argtypes) of every OAPI function the driver uses.
PROTOTYPES: dict[str, tuple[Any, tuple[Any, ...]]] = {
    "TransputerDetermineSystemCfg": (C.c_int, (C.c_char_p,)),
    "TransputerLoadSystem": (C.c_int, (C.c_char_p,)),
    "TransputerInitializeSystem": (C.c_int, (C.c_uint,)),
    "TransputerShutdownSystem": (C.c_int, ()),
    "OptotrakSetProcessingFlags": (C.c_int, (C.c_uint,)),
    "OptotrakLoadCameraParameters": (C.c_int, (C.c_char_p,)),
    "OptotrakSetStroberPortTable": (C.c_int, (C.c_int, C.c_int, C.c_int, C.c_int)),
    "OptotrakSetupCollection": (C.c_int, (C.c_int, C.c_float, C.c_float, C.c_int, C.c_int,
                                          C.c_int, C.c_float, C.c_float, C.c_float, C.c_float,
                                          C.c_int)),
    "RigidBodyAdd": (C.c_int, (C.c_int, C.c_int, C.c_int, _pfloat, _pfloat, C.c_int)),
    "RigidBodyAddFromFile": (C.c_int, (C.c_int, C.c_int, C.c_char_p, C.c_int)),
    "RigidBodyChangeSettings": (C.c_int, (C.c_int, C.c_int, C.c_int, C.c_float, C.c_float,
                                          C.c_float, C.c_float, C.c_int)),
    "OptotrakActivateMarkers": (C.c_int, ()),
    "OptotrakDeActivateMarkers": (C.c_int, ()),
    "OptotrakStopCollection": (C.c_int, ()),
    "OptotrakGetStatus": (C.c_int, (_pint, _pint, _pint, _pint, _pfloat, _pfloat, _pint, _pint,
                                    _pint, _pfloat, _pfloat, _pfloat, _pfloat, _pint)),
    "DataGetLatest3D": (C.c_int, (_puint, _puint, _puint, C.POINTER(Position3d))),
    "DataGetLatestTransforms2": (C.c_int, (_puint, _puint, _puint, C.POINTER(OptotrakRigid),
                                           C.POINTER(Position3d))),
    # the "Next" family waits for the frame after the last one delivered (no duplicates)
    "DataGetNext3D": (C.c_int, (_puint, _puint, _puint, C.POINTER(Position3d))),
    "DataGetNextTransforms2": (C.c_int, (_puint, _puint, _puint, C.POINTER(OptotrakRigid),
                                         C.POINTER(Position3d))),
    "OptotrakGetErrorString": (C.c_int, (C.POINTER(C.c_char), C.c_int)),  # a writable buffer
}


def function_type(name: str) -> Any:
    """The ctypes function-pointer type of OAPI function ``name`` (used by fakes)."""
    restype, argtypes = PROTOTYPES[name]
    factory = C.WINFUNCTYPE if _stdcall() else C.CFUNCTYPE  # type: ignore[attr-defined]
    return factory(restype, *argtypes)


def _stdcall() -> bool:
    """32-bit Windows OAPI uses __stdcall; every other platform has one convention."""
    return sys.platform == "win32" and C.sizeof(C.c_void_p) == 4


def load_library(path: str | Path) -> Any:
    """Open NDI's OAPI shared library at ``path`` and declare every prototype on it."""
    path = Path(path)
    if not path.is_file():
        raise OapiError(f"OAPI library {path}: no such file (set [optotrak] library in the lab "
                        "settings to NDI's liboapi.so / oapi64.dll)")
    try:
        lib = C.WinDLL(str(path)) if _stdcall() else C.CDLL(str(path))  # type: ignore[attr-defined]
    except OSError as exc:
        raise OapiError(f"OAPI library {path}: cannot be loaded ({exc})") from exc
    return declare_prototypes(lib, where=str(path))


def declare_prototypes(lib: Any, where: str = "library") -> Any:
    """Set argtypes/restype of every function in :data:`PROTOTYPES` on ``lib``; names missing
    functions (an old OAPI, or not the OAPI at all)."""
    missing = [n for n in PROTOTYPES if not hasattr(lib, n)]
    if missing:
        raise OapiError(f"{where}: not an OAPI library of the expected version, missing "
                        + ", ".join(missing))
    for name, (restype, argtypes) in PROTOTYPES.items():
        fn = getattr(lib, name)
        fn.restype = restype
        fn.argtypes = list(argtypes)
    return lib


@dataclass(frozen=True)
class Frame3D:
    """One ``DataGetLatest3D``/``Transforms2`` result in OAPI units (mm, raw flags)."""

    frame_number: int
    n_elements: int
    flags: int
    positions_mm: np.ndarray        # (M, 3) float32, BAD_FLOAT where missing
    rigid: np.ndarray | None = None  # (K,) of RIGID_DTYPE, or None for 3D only


_STOP = object()


class Oapi:
    """OAPI calls with timeouts and error text, on one worker thread.

    ``table`` is the loaded library (:func:`load_library`) or a fake function table;
    ``timeout_s`` bounds every call unless a call passes its own (system loading takes longer).
    """

    def __init__(self, table: Any, *, timeout_s: float = 5.0) -> None:
        self._table = table
        self.timeout_s = float(timeout_s)
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._stuck: str | None = None
        self._inline: tuple[str, str, float, float] | None = None
        self._bufs: tuple | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._work, name="oapi-calls", daemon=True)
        self._thread.start()

    # --- the worker ---
    def _work(self) -> None:
        while True:
            job = self._jobs.get()
            if job is _STOP:
                return
            fn, args, fut = job
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                fut.set_result(fn(*args))
            except BaseException as exc:
                fut.set_exception(exc)

    def _run(self, name: str, args: tuple, attempting: str, timeout_s: float | None) -> int:
        if self._closed:
            raise OapiError(f"{attempting}: the OAPI binding is closed", function=name)
        if self._stuck is not None:
            raise OapiTimeout(f"{attempting}: the OAPI is still blocked in {self._stuck}() from "
                              "an earlier call; restart the program and power-cycle the SCU",
                              function=name)
        fn: Callable[..., int] = getattr(self._table, name)
        limit = self.timeout_s if timeout_s is None else timeout_s
        if threading.current_thread() is self._thread:
            # inside a job on the worker (the driver's read loop): call directly, and let
            # :meth:`check_watchdog` time the call from another thread
            self._inline = (name, attempting, time.monotonic(), limit)
            try:
                return int(fn(*args))
            finally:
                self._inline = None
        fut: Future = Future()
        self._jobs.put((fn, args, fut))
        try:
            return int(fut.result(timeout=limit))
        except TimeoutError:
            self._stuck = name
            raise self._timeout(name, attempting, limit) from None

    @staticmethod
    def _timeout(name: str, attempting: str, limit: float) -> OapiTimeout:
        return OapiTimeout(
            f"{attempting}: {name}() did not return within {limit:g} s (a camera file that "
            "does not match the system hangs the OAPI silently: check the camera file, the "
            "link cable and that the SCU finished booting)", function=name)

    def run_job(self, job: Callable[[], Any]) -> Future:
        """Run ``job()`` on the worker thread (a loop of OAPI calls without a thread switch per
        call: its calls run inline, timed by :meth:`check_watchdog`)."""
        if self._closed:
            raise OapiError("the OAPI binding is closed")
        fut: Future = Future()
        self._jobs.put((job, (), fut))
        return fut

    def check_watchdog(self) -> None:
        """Raise :class:`OapiTimeout` if an inline call has run past its limit (and mark the
        library as stuck); call it from a thread other than the worker."""
        cur = self._inline
        if cur is not None and time.monotonic() - cur[2] > cur[3]:
            self._stuck = cur[0]
            raise self._timeout(cur[0], cur[1], cur[3])

    def call(self, name: str, *args: Any, attempting: str, timeout_s: float | None = None) -> None:
        """Call ``name``; raise :class:`OapiError` with the OAPI's text unless it returns 0."""
        rc = self._run(name, args, attempting, timeout_s)
        if rc != 0:
            text = self.error_string()
            raise OapiError(f"{attempting}: {name}() returned {rc}: {text or 'no error text'}",
                            function=name, code=rc, oapi_text=text)

    def error_string(self) -> str:
        """The OAPI's text for the last error ('' if it has none or cannot say)."""
        buf = C.create_string_buffer(MAX_ERROR_STRING_LENGTH + 1)
        try:
            rc = self._run("OptotrakGetErrorString", (buf, MAX_ERROR_STRING_LENGTH + 1),
                           "reading the OAPI error text", min(self.timeout_s, 2.0))
        except OapiError:
            return ""
        return buf.value.decode("latin-1").strip() if rc == 0 else ""

    @property
    def stuck_in(self) -> str | None:
        """Name of the call the library is blocked in after a timeout, else None."""
        return self._stuck

    def close(self, join_timeout_s: float = 1.0) -> None:
        """Stop the worker thread (it stays behind, as a daemon, only if a call is stuck)."""
        if self._closed:
            return
        self._closed = True
        self._jobs.put(_STOP)
        self._thread.join(join_timeout_s)

    # --- the functions, in OAPI units ---
    def determine_system_cfg(self, log_file: str | None, timeout_s: float | None = None) -> None:
        arg = None if log_file is None else log_file.encode()
        self.call("TransputerDetermineSystemCfg", arg, timeout_s=timeout_s,
                  attempting="discovering the Optotrak system (TransputerDetermineSystemCfg)")

    def load_system(self, name: str, timeout_s: float | None = None) -> None:
        self.call("TransputerLoadSystem", name.encode(), timeout_s=timeout_s,
                  attempting=f"loading the system file {name!r}")

    def initialize_system(self, flags: int, timeout_s: float | None = None) -> None:
        self.call("TransputerInitializeSystem", flags, timeout_s=timeout_s,
                  attempting="initializing the Optotrak system")

    def shutdown_system(self) -> None:
        self.call("TransputerShutdownSystem", attempting="shutting the Optotrak system down")

    def set_processing_flags(self, flags: int) -> None:
        self.call("OptotrakSetProcessingFlags", flags,
                  attempting=f"setting processing flags 0x{flags:x}")

    def load_camera_parameters(self, name: str) -> None:
        self.call("OptotrakLoadCameraParameters", name.encode(),
                  attempting=f"loading camera parameters {name!r}")

    def set_strober_port_table(self, ports: tuple[int, int, int, int]) -> None:
        self.call("OptotrakSetStroberPortTable", *(int(p) for p in ports),
                  attempting=f"setting the strober port table {tuple(ports)}")

    def setup_collection(self, n_markers: int, frame_hz: float, marker_hz: float,
                         threshold: int, min_gain: int, stream_data: int, duty_cycle: float,
                         voltage: float, collection_time_s: float, pretrigger_s: float,
                         flags: int) -> None:
        self.call("OptotrakSetupCollection", int(n_markers), float(frame_hz), float(marker_hz),
                  int(threshold), int(min_gain), int(stream_data), float(duty_cycle),
                  float(voltage), float(collection_time_s), float(pretrigger_s), int(flags),
                  attempting=f"setting up the collection ({n_markers} markers at {frame_hz:g} Hz)")

    def rigid_body_add(self, rigid_id: int, start_marker: int, coords_mm: np.ndarray,
                       normals: np.ndarray | None, flags: int) -> None:
        """``start_marker`` is 1-based (OAPI); ``coords_mm`` (K, 3) in the body frame."""
        xyz = np.ascontiguousarray(coords_mm, dtype=np.float32).reshape(-1, 3)
        k = xyz.shape[0]
        pxyz = (C.c_float * (3 * k))(*xyz.ravel())
        pn = None
        if normals is not None:
            nn = np.ascontiguousarray(normals, dtype=np.float32).reshape(k, 3)
            pn = (C.c_float * (3 * k))(*nn.ravel())
        self.call("RigidBodyAdd", int(rigid_id), int(start_marker), k,
                  C.cast(pxyz, _pfloat), None if pn is None else C.cast(pn, _pfloat), int(flags),
                  attempting=f"adding rigid body {rigid_id} ({k} markers from marker "
                             f"{start_marker})")

    def rigid_body_add_from_file(self, rigid_id: int, start_marker: int, name: str,
                                 flags: int) -> None:
        self.call("RigidBodyAddFromFile", int(rigid_id), int(start_marker), name.encode(),
                  int(flags), attempting=f"adding rigid body {rigid_id} from {name!r}")

    def rigid_body_change_settings(self, rigid_id: int, min_markers: int, max_angle_deg: int,
                                   max_3d_error_mm: float, max_sensor_error: float,
                                   max_3d_rms_mm: float, max_sensor_rms: float,
                                   flags: int) -> None:
        self.call("RigidBodyChangeSettings", int(rigid_id), int(min_markers), int(max_angle_deg),
                  float(max_3d_error_mm), float(max_sensor_error), float(max_3d_rms_mm),
                  float(max_sensor_rms), int(flags),
                  attempting=f"changing the settings of rigid body {rigid_id}")

    def activate_markers(self) -> None:
        self.call("OptotrakActivateMarkers", attempting="activating the markers")

    def deactivate_markers(self) -> None:
        self.call("OptotrakDeActivateMarkers", attempting="deactivating the markers")

    def stop_collection(self) -> None:
        self.call("OptotrakStopCollection", attempting="stopping the collection")

    def get_status(self) -> dict[str, float | int]:
        """``OptotrakGetStatus`` as a dict (sensors, odaus, rigid bodies, markers, rates, ...)."""
        ints = {n: C.c_int() for n in ("sensors", "odaus", "rigid_bodies", "markers",
                                        "threshold", "min_gain", "stream_data", "flags")}
        fl = {n: C.c_float() for n in ("frame_hz", "marker_hz", "duty_cycle", "voltage",
                                       "collection_time_s", "pretrigger_s")}
        order = [ints["sensors"], ints["odaus"], ints["rigid_bodies"], ints["markers"],
                 fl["frame_hz"], fl["marker_hz"], ints["threshold"], ints["min_gain"],
                 ints["stream_data"], fl["duty_cycle"], fl["voltage"], fl["collection_time_s"],
                 fl["pretrigger_s"], ints["flags"]]
        self.call("OptotrakGetStatus", *(C.byref(v) for v in order),
                  attempting="reading the Optotrak status")
        out: dict[str, float | int] = {k: v.value for k, v in ints.items()}
        out.update({k: float(v.value) for k, v in fl.items()})
        out["flags"] = int(ints["flags"].value) & 0xFFFFFFFF
        return out

    def _buffers(self, n_bodies: int, n_markers: int) -> tuple:
        """Reused output buffers of the data calls (one set per shape)."""
        key = (n_bodies, n_markers)
        if self._bufs is None or self._bufs[0] != key:
            self._bufs = (key, C.c_uint(), C.c_uint(), C.c_uint(),
                          (OptotrakRigid * max(n_bodies, 1))(),
                          (Position3d * max(n_markers, 1))())
        return self._bufs[1:]

    def data_get_latest_3d(self, n_markers: int, timeout_s: float | None = None,
                           unless_frame: int | None = None) -> Frame3D:
        """The latest frame; when it is ``unless_frame`` (a duplicate), its data are not
        copied out (``positions_mm`` is empty)."""
        return self._data("DataGetLatest3D", 0, n_markers, timeout_s, unless_frame)

    def data_get_latest_transforms2(self, n_bodies: int, n_markers: int,
                                    timeout_s: float | None = None,
                                    unless_frame: int | None = None) -> Frame3D:
        """The latest 6D and 3D frame (see :meth:`data_get_latest_3d` for ``unless_frame``)."""
        return self._data("DataGetLatestTransforms2", n_bodies, n_markers, timeout_s,
                          unless_frame)

    def data_get_next_3d(self, n_markers: int, timeout_s: float | None = None,
                         unless_frame: int | None = None) -> Frame3D:
        """The frame after the last one delivered (waits for it)."""
        return self._data("DataGetNext3D", 0, n_markers, timeout_s, unless_frame)

    def data_get_next_transforms2(self, n_bodies: int, n_markers: int,
                                  timeout_s: float | None = None,
                                  unless_frame: int | None = None) -> Frame3D:
        """The 6D and 3D frame after the last one delivered (waits for it)."""
        return self._data("DataGetNextTransforms2", n_bodies, n_markers, timeout_s,
                          unless_frame)

    def _data(self, name: str, n_bodies: int, n_markers: int, timeout_s: float | None,
              unless_frame: int | None) -> Frame3D:
        six_d = name.endswith("Transforms2")
        frame, elems, flags, rigid, pos = self._buffers(n_bodies if six_d else 0, n_markers)
        args = (C.byref(frame), C.byref(elems), C.byref(flags)) + ((rigid,) if six_d else ()) \
            + (pos,)
        self.call(name, *args, timeout_s=timeout_s,
                  attempting=f"reading a frame ({name})")
        if frame.value == unless_frame:
            return Frame3D(frame.value, elems.value, flags.value, np.empty((0, 3), np.float32))
        xyz = np.frombuffer(pos, dtype=np.float32).reshape(-1, 3)[:n_markers].copy()
        rec = np.frombuffer(rigid, dtype=RIGID_DTYPE)[:n_bodies].copy() if six_d else None
        return Frame3D(frame.value, elems.value, flags.value, xyz, rec)
