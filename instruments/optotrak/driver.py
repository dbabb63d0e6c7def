"""The Optotrak Certus driver: :class:`OptotrakTracker` implements ``Tracker`` over the OAPI.

Every device call goes through the binding (:class:`instruments.optotrak.oapi.Oapi`), so tests
replace only the function table (``tests/fakes/oapi.py``). The set-up follows NDI's samples
(``../shared/reference/instruments/optotrak-oapi.md`` §1): discover, load and initialize the
system, processing flags (convert and rigid on host), camera parameters, strober port table,
``OptotrakSetupCollection``, rigid bodies, activate markers. While running, one read loop (on
the binding's worker thread) reads ``DataGetNextTransforms2`` (``…3D`` without rigid bodies:
frames in order from the device buffer, so a late host falls behind instead of losing frames)
or, with ``read_mode="latest"``, polls ``DataGetLatest…``; it drops duplicate frames by frame
number, counts skipped frame numbers and the device's overrun flags, converts mm → m and
``BAD_FLOAT`` → NaN, and queues frames for :meth:`get_frames`.
:meth:`close` runs the whole shutdown (deactivate, stop collection, shut the system down) from any
state, also after an error.
"""

from __future__ import annotations

import collections
import enum
import threading
import time
import tomllib
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from instruments.optotrak import oapi as oapi_mod
from instruments.optotrak.errors import (
    OapiError,
    OapiTimeout,
    TrackerConfigError,
    TrackerError,
    TrackerStateError,
)
from instruments.optotrak.interface import (
    FRAME_BUFFER_OVERRUN,
    FRAME_DATA_MISSED,
    FRAME_GAP_BEFORE,
    FRAME_OVERRUN,
    FRAME_TOOL_CONFIG_CHANGED,
    MARKER_MISSING,
    RigidBodyPose,
    TrackerFrame,
    TrackerSettings,
)
from instruments.optotrak.limits import check_settings

MM = 1e-3


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of the OAPI's scalar-first quaternions (..., 4)
    ``(q0, qx, qy, qz)``, normalized here (the OAPI sends float32).

    >>> np.round(quat_to_matrix(np.array([np.cos(0.25), 0, 0, np.sin(0.25)])), 6)[:2, :2]
    array([[ 0.877583, -0.479426],
           [ 0.479426,  0.877583]])
    """
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z),
                               2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z),
                               2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x),
                               1 - 2 * (x * x + y * y)], -1)], -2)


@dataclass(frozen=True)
class OptotrakDriverSettings:
    """How to reach and drive the lab's Certus (TOML table ``[optotrak]``)."""

    library: str = ""                    # path of NDI's liboapi.so / oapi64.dll (lab-supplied)
    system_file: str = "system"          # TransputerLoadSystem name (ndigital/realtime/system.nif)
    camera_file: str = "standard"        # OptotrakLoadCameraParameters name (lower case on Linux)
    determine_system: bool = True        # regenerate the network info in memory (internal NIF)
    discovery_log: str = "transputer_discovery.log"
    strober_ports: tuple[int, int, int, int] | None = None  # markers per strober port, 3020 style
    external_trigger: bool = False       # wait for the trigger box's edge (SCU DB9 pin 7)
    threshold: int = 30
    min_gain: int = 160
    collection_time_s: float = 99999.0   # the OAPI's longest collection; stop() ends it earlier
    call_timeout_s: float = 5.0          # every OAPI call
    system_timeout_s: float = 60.0       # discovery, load and initialize
    settle_s: float = 1.0                # NDI's waits after loading the system / activating
    read_mode: str = "next"              # "next": DataGetNext* drains frames in order (no gaps
                                         # while the device buffer lasts); "latest": newest only
    poll_fraction: float = 0.25          # "latest": poll again after this fraction of a period
    queue_seconds: float = 60.0          # frames kept for a slow consumer before dropping oldest
    rigid_min_markers: int = 3
    rigid_max_angle_deg: int = 60
    rigid_max_3d_error_mm: float = 0.25
    rigid_max_sensor_error: float = 1.0
    rigid_max_3d_rms_mm: float = 1.0
    rigid_max_sensor_rms: float = 1.0
    check_rate_limit: bool = True        # False only for headroom benchmarks on a fake OAPI

    def __post_init__(self) -> None:
        if self.read_mode not in ("next", "latest"):
            raise TrackerConfigError(f"read_mode = {self.read_mode!r}: expected 'next' or "
                                     "'latest'")

    @classmethod
    def from_toml(cls, path: str | Path) -> OptotrakDriverSettings:
        """Read the ``[optotrak]`` table of a lab settings file; unknown keys are errors."""
        from humrep_lab.errors import InputFormatError

        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise InputFormatError(str(exc), path=path) from exc
        table = data.get("optotrak", {})
        known = {f.name: f for f in fields(cls)}
        kwargs = {}
        for key, value in table.items():
            if key not in known:
                raise InputFormatError("unknown key", path=path, field=f"optotrak.{key}",
                                       expected=", ".join(known))
            kwargs[key] = tuple(value) if key == "strober_ports" else value
        return cls(**kwargs)


class TrackerState(enum.Enum):
    IDLE = "idle"              # nothing sent to the device yet (or shut down)
    CONFIGURED = "configured"  # collection set up, markers off
    RUNNING = "running"        # markers firing, reader thread collecting
    FAULT = "fault"            # a call failed; only close() (and stop()) are allowed
    CLOSED = "closed"


@dataclass
class CaptureStats:
    """What the reader saw since start (counts of frames)."""

    frames: int = 0
    duplicates_dropped: int = 0
    frames_missed: int = 0          # skipped frame numbers
    buffer_overruns: int = 0        # frames flagged OPTO_BUFFER_OVERRUN
    frame_overruns: int = 0
    data_missed: int = 0
    tool_config_changes: int = 0
    consumer_dropped: int = 0       # oldest frames dropped because get_frames was not called
    polls: int = 0
    last_flags: int = 0
    notes: list[str] = field(default_factory=list)


class OptotrakTracker:
    """``Tracker`` over NDI's OAPI; ``binding`` is an :class:`~instruments.optotrak.oapi.Oapi`.

    A state enum guards every call; an illegal call raises :class:`TrackerStateError` naming
    the current state and the states that allow it.
    """

    def __init__(self, binding: oapi_mod.Oapi,
                 settings: OptotrakDriverSettings | None = None) -> None:
        self.oapi = binding
        self.settings = settings or OptotrakDriverSettings()
        self._state = TrackerState.IDLE
        self._system_up = False
        self._collection_up = False
        self._markers_on = False
        self._ts: TrackerSettings | None = None
        self.stats = CaptureStats()
        self._frames: collections.deque[TrackerFrame] = collections.deque()
        self._cond = threading.Condition()
        self._halt = threading.Event()
        self._reader: Future | None = None
        self._reader_error: BaseException | None = None
        self.shutdown_errors: list[str] = []

    @classmethod
    def open(cls, settings: OptotrakDriverSettings) -> OptotrakTracker:
        """Load NDI's library from ``settings.library`` (no device call yet)."""
        if not settings.library:
            raise TrackerConfigError("no OAPI library configured: set [optotrak] library = "
                                     "\"/path/to/liboapi.so\" in the lab settings")
        table = oapi_mod.load_library(settings.library)
        return cls(oapi_mod.Oapi(table, timeout_s=settings.call_timeout_s), settings)

    @property
    def state(self) -> TrackerState:
        return self._state

    def _require(self, action: str, *allowed: TrackerState) -> None:
        if self._state not in allowed:
            raise TrackerStateError(
                f"cannot {action}: the tracker is {self._state.value} (expected "
                + " or ".join(s.value for s in allowed) + ")")

    def _guard(self, fn, *args):
        """Run a device step; any error puts the tracker in FAULT."""
        try:
            return fn(*args)
        except OapiError:
            self._state = TrackerState.FAULT
            raise

    # --- Tracker ---
    def configure(self, settings: TrackerSettings) -> None:
        self._require("configure", TrackerState.IDLE, TrackerState.CONFIGURED)
        check_settings(settings, rate_limit=self.settings.check_rate_limit)
        if not self._system_up:
            self._guard(self._bring_up)
        self._guard(self._setup, settings)
        self._ts = settings
        self._state = TrackerState.CONFIGURED

    def _bring_up(self) -> None:
        s, o = self.settings, self.oapi
        if s.determine_system:
            o.set_processing_flags(oapi_mod.OPTO_USE_INTERNAL_NIF)
            o.determine_system_cfg(s.discovery_log, timeout_s=s.system_timeout_s)
        o.load_system(s.system_file, timeout_s=s.system_timeout_s)
        self._system_up = True
        time.sleep(s.settle_s)
        o.initialize_system(oapi_mod.OPTO_LOG_ERRORS_FLAG, timeout_s=s.system_timeout_s)
        o.set_processing_flags(oapi_mod.OPTO_LIB_POLL_REAL_DATA | oapi_mod.OPTO_CONVERT_ON_HOST
                               | oapi_mod.OPTO_RIGID_ON_HOST)
        o.load_camera_parameters(s.camera_file)
        if s.strober_ports is not None:
            o.set_strober_port_table(s.strober_ports)

    def _setup(self, ts: TrackerSettings) -> None:
        s, o = self.settings, self.oapi
        o.setup_collection(ts.n_markers, ts.frame_rate_hz, ts.marker_rate_hz, s.threshold,
                           s.min_gain, 0, ts.duty_cycle, ts.voltage, s.collection_time_s, 0.0,
                           oapi_mod.OPTOTRAK_NO_FIRE_MARKERS_FLAG
                           | (oapi_mod.OPTOTRAK_EXTERNAL_TRIGGER_FLAG if s.external_trigger
                              else 0))
        self._collection_up = True
        flags = oapi_mod.OPTOTRAK_QUATERN_RIGID_FLAG | oapi_mod.OPTOTRAK_RETURN_QUATERN_FLAG
        for rid, body in enumerate(ts.rigid_bodies):
            o.rigid_body_add(rid, body.first_marker + 1, np.asarray(body.markers_body_m) / MM,
                             body.normals_body, flags)
            o.rigid_body_change_settings(rid, s.rigid_min_markers, s.rigid_max_angle_deg,
                                         s.rigid_max_3d_error_mm, s.rigid_max_sensor_error,
                                         s.rigid_max_3d_rms_mm, s.rigid_max_sensor_rms, flags)

    def start(self) -> None:
        self._require("start", TrackerState.CONFIGURED)
        self._guard(self.oapi.activate_markers)
        self._markers_on = True
        time.sleep(self.settings.settle_s)
        self.stats = CaptureStats()
        self._frames.clear()
        self._reader_error = None
        self._halt.clear()
        self._state = TrackerState.RUNNING
        # the read loop runs on the binding's worker thread: no thread switch per OAPI call
        self._reader = self.oapi.run_job(self._read_loop)

    def stop(self) -> None:
        self._require("stop", TrackerState.RUNNING, TrackerState.FAULT)
        self._stop_reader()
        if self._markers_on:
            self._markers_on = False
            self._guard(self.oapi.deactivate_markers)
        if self._state is TrackerState.RUNNING:
            self._state = TrackerState.CONFIGURED

    def get_frames(self, timeout_s: float) -> list[TrackerFrame]:
        self._require("get frames", TrackerState.RUNNING)
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not self._frames and self._reader_error is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._cond.wait(min(left, 0.05))
                self._watchdog()
            out = list(self._frames)
            self._frames.clear()
        if not out and self._reader_error is not None:
            self._state = TrackerState.FAULT
            raise self._reader_error
        return out

    def close(self) -> None:
        """Shut everything down from any state; raises the first failure after trying all."""
        if self._state is TrackerState.CLOSED:
            return
        self._stop_reader()
        steps = []
        if self._markers_on:
            steps.append(self.oapi.deactivate_markers)
        if self._collection_up:
            steps.append(self.oapi.stop_collection)
        if self._system_up:
            steps.append(self.oapi.shutdown_system)
        first: BaseException | None = None
        for step in steps:
            try:
                step()
            except OapiError as exc:
                self.shutdown_errors.append(str(exc))
                first = first or exc
        self._markers_on = self._collection_up = self._system_up = False
        self.oapi.close()
        was_fault = self._state is TrackerState.FAULT
        self._state = TrackerState.CLOSED
        if first is not None and not was_fault:
            raise TrackerError(f"closing the tracker: {first}") from first

    # --- status ---
    def status(self) -> dict[str, object]:
        """The device's own status (``OptotrakGetStatus``) plus our state and counters."""
        self._require("read the status", TrackerState.CONFIGURED)
        st = self._guard(self.oapi.get_status)
        flags = int(st["flags"])
        certus = (flags & (oapi_mod.OPTOTRAK_3020_FLAG | oapi_mod.OPTOTRAK_CERTUS_FLAG)) \
            == oapi_mod.OPTOTRAK_CERTUS_FLAG
        return {"state": self._state.value, "certus": certus, **st,
                "stats": {k: v for k, v in vars(self.stats).items() if k != "notes"}}

    # --- the reader ---
    def _watchdog(self) -> None:
        """Turn a data call stuck past its timeout into the reader's error."""
        try:
            self.oapi.check_watchdog()
        except OapiTimeout as exc:
            if self._reader_error is None:
                self._reader_error = OapiTimeout(
                    f"no frame from the Optotrak: {exc} (camera file "
                    f"{self.settings.camera_file!r})", function=exc.function)

    def _stop_reader(self) -> None:
        self._halt.set()
        if self._reader is not None:
            try:
                self._reader.result(self.settings.call_timeout_s + 1.0)
            except FutureTimeout:
                self._watchdog()         # stuck in a call: mark the library as stuck
            except BaseException:        # the loop's own errors are in _reader_error
                pass
            self._reader = None

    def _read_loop(self) -> None:
        assert self._ts is not None
        ts = self._ts
        period = 1.0 / ts.frame_rate_hz
        pause = period * self.settings.poll_fraction
        bodies = ts.rigid_bodies
        maxlen = max(1000, int(ts.frame_rate_hz * self.settings.queue_seconds))
        if self.settings.read_mode == "next":
            read6, read3 = self.oapi.data_get_next_transforms2, self.oapi.data_get_next_3d
        else:
            read6, read3 = self.oapi.data_get_latest_transforms2, self.oapi.data_get_latest_3d
        last: int | None = None
        try:
            while not self._halt.is_set():
                if bodies:
                    f = read6(len(bodies), ts.n_markers, unless_frame=last)
                else:
                    f = read3(ts.n_markers, unless_frame=last)
                t_host = time.monotonic()
                self.stats.polls += 1
                if last is not None and f.frame_number == last:
                    self.stats.duplicates_dropped += 1
                    self._halt.wait(pause)
                    continue
                flags = int(f.flags) & 0xFF
                if last is not None and f.frame_number > last + 1:
                    self.stats.frames_missed += f.frame_number - last - 1
                    flags |= FRAME_GAP_BEFORE
                elif last is not None and f.frame_number < last:
                    self.stats.notes.append(f"frame counter went back from {last} to "
                                            f"{f.frame_number}")
                self._count_flags(flags)
                frame = self._convert(f, t_host, ts, flags)
                with self._cond:
                    if len(self._frames) >= maxlen:
                        self._frames.popleft()
                        self.stats.consumer_dropped += 1
                    self._frames.append(frame)
                    self._cond.notify_all()
                self.stats.frames += 1
                last = f.frame_number
        except OapiTimeout as exc:
            self._fail(OapiTimeout(
                f"no frame from the Optotrak: {exc} (camera file "
                f"{self.settings.camera_file!r})", function=exc.function))
        except BaseException as exc:
            self._fail(exc)

    def _fail(self, exc: BaseException) -> None:
        with self._cond:
            self._reader_error = exc
            self._cond.notify_all()

    def _count_flags(self, flags: int) -> None:
        st = self.stats
        st.last_flags = flags
        st.buffer_overruns += bool(flags & FRAME_BUFFER_OVERRUN)
        st.frame_overruns += bool(flags & FRAME_OVERRUN)
        st.data_missed += bool(flags & FRAME_DATA_MISSED)
        st.tool_config_changes += bool(flags & FRAME_TOOL_CONFIG_CHANGED)

    @staticmethod
    def _convert(f: oapi_mod.Frame3D, t_host: float, ts: TrackerSettings,
                 flags: int) -> TrackerFrame:
        """OAPI frame → TrackerFrame: mm → m, BAD_FLOAT → NaN, quaternions → 4×4 poses."""
        xyz = f.positions_mm.astype(np.float64)
        missing = (xyz < oapi_mod.MAX_NEGATIVE).any(axis=1)
        markers = np.where(missing[:, None], np.nan, xyz * MM)
        mflags = np.where(missing, MARKER_MISSING, 0).astype(np.uint8)
        poses: dict[str, RigidBodyPose] = {}
        if f.rigid is not None and len(ts.rigid_bodies):
            rec = f.rigid
            q = rec["q"].astype(np.float64)
            t = rec["t"].astype(np.float64)
            bad = ((rec["flags"] & oapi_mod.OPTOTRAK_UNDETERMINED_FLAG) != 0) \
                | (q < oapi_mod.MAX_NEGATIVE).any(1) | (t < oapi_mod.MAX_NEGATIVE).any(1)
            T = np.zeros((len(rec), 4, 4))
            T[:, :3, :3] = quat_to_matrix(np.where(bad[:, None], 1.0, q))
            T[:, :3, 3] = t * MM
            T[:, 3, 3] = 1.0
            T[bad] = np.nan
            err = rec["QuaternionError"].astype(np.float64)
            rms = np.where(bad | (err < oapi_mod.MAX_NEGATIVE), np.nan, err * MM)
            for i, body in enumerate(ts.rigid_bodies[: len(rec)]):
                k = len(body.markers_body_m)
                used = int(k - missing[body.first_marker: body.first_marker + k].sum())
                poses[body.name] = RigidBodyPose(T[i], float(rms[i]), used)
        return TrackerFrame(frame_number=int(f.frame_number),
                            t_device_s=f.frame_number / ts.frame_rate_hz, t_host_s=t_host,
                            markers_m=markers, marker_flags=mflags, bodies=poses,
                            frame_flags=flags)
