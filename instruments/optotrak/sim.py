"""A simulated Optotrak that watches the simulated robot through the calibration chain.

:class:`SimulatedTracker` implements ``Tracker``. It reads the robot's true joints from a
``RobotStateSource`` at lab time (``SimClock``), runs the FK, and places the markers of

* the hemisphere body on the flange: ``T_OT_HS = inv(T_R_OT) · T_R_EE(q) · T_EE_HS``,
* the digitizing probe, when a probe path (``T_OT_probe`` over lab time) is given, or held by
  the simulated operator (:class:`SimOperator`) on a true humerus (:class:`SimHumerus`) clamped
  to the flange, stroking its head or touching an epicondyle when prompted,

in the tracker frame ``OT`` (camera at the origin, looking along −z: markers in front have
z < 0, as in NDI's emulator). Per frame: isotropic 3D noise (``noise_rms_m``, default 0.1 mm
RMS, the Certus specification order), markers hidden when their LED normal turns beyond the
visibility cone from the camera direction, random dropouts, and blackouts on request. Frames are
numbered on the tracker's own clock, ``t_device = offset + (1 + drift) · t_lab``. Rigid-body
poses are fitted to the *noisy visible* markers from the configured definitions (as the OAPI's
rigid-on-host does), so estimators see only what a real tracker would give them.

Ground truth (``truth``: the scene, the clock's offset and drift, true poses per frame) is for
tests and benchmarks only; estimation code never reads it.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from humrep_lab.geometry.fits import kabsch
from humrep_lab.geometry.se3 import inv, make_pose
from humrep_lab.geometry.so3 import exp_so3
from humrep_lab.robot import RobotModel, fk, m20ia
from instruments.optotrak.errors import TrackerStateError
from instruments.optotrak.interface import (
    MARKER_MISSING,
    RigidBodyDefinition,
    RigidBodyPose,
    TrackerFrame,
    TrackerSettings,
)
from instruments.optotrak.limits import check_settings
from instruments.simclock import RobotStateSource, SimClock

ProbePath = Callable[[np.ndarray], np.ndarray]   # lab times (N,) -> T_OT_probe (N, 4, 4)


@dataclass(frozen=True, eq=False)
class MarkerBody:
    """A physical marker set: positions (K, 3) m and unit LED normals (K, 3), body frame."""

    name: str
    markers_m: np.ndarray
    normals: np.ndarray

    def definition(self, first_marker: int) -> RigidBodyDefinition:
        """Its rigid-body definition (what a ``.rig`` of it would say)."""
        return RigidBodyDefinition(self.name, self.markers_m.copy(), first_marker,
                                   self.normals.copy())


def hemisphere_body(radius_m: float = 0.05, n_ring: int = 6, elevation_deg: float = 55.0,
                    ) -> MarkerBody:
    """Markers on a dome: one at the pole (+z) and a ring of ``n_ring``; normals radial."""
    el = math.radians(elevation_deg)
    az = np.arange(n_ring) * 2 * np.pi / n_ring
    ring = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az),
                            np.full(n_ring, np.sin(el))])
    dirs = np.vstack([[0.0, 0.0, 1.0], ring])
    return MarkerBody("hemisphere", radius_m * dirs, dirs)


def probe_body() -> tuple[MarkerBody, np.ndarray]:
    """A 4-marker digitizing probe (markers facing +z) and its tip in the probe frame (m)."""
    m = np.array([[0.0, 0.0, 0.0], [0.045, 0.0, 0.0], [0.0, 0.060, 0.0], [0.030, 0.040, 0.005]])
    n = np.tile([0.0, 0.0, 1.0], (4, 1))
    return MarkerBody("probe", m, n), np.array([0.010, -0.140, -0.020])


def look_at(camera_R: np.ndarray, target_R: np.ndarray, up_R=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``T_R_OT`` of a camera at ``camera_R`` looking at ``target_R`` (OT: −z toward the scene,
    x up, as the Certus)."""
    z = np.asarray(camera_R, float) - np.asarray(target_R, float)
    z /= np.linalg.norm(z)
    x = np.asarray(up_R, float) - z * np.dot(up_R, z)
    x /= np.linalg.norm(x)
    return make_pose(np.column_stack([x, np.cross(z, x), z]), camera_R)


def default_T_R_OT() -> np.ndarray:
    """The camera 2.5 m in front of and above the robot's working region."""
    return look_at([3.3, 0.8, 1.7], [1.1, 0.0, 1.0])


def default_T_EE_HS() -> np.ndarray:
    """The hemisphere 80 mm out along the flange axis, its pole along the flange z."""
    return make_pose(exp_so3([0.0, 0.0, 0.3]), [0.0, 0.01, 0.08])


def pivoting_probe(pivot_OT_m, tip_probe_m, amplitude_deg: float = 25.0,
                   period_s: float = 6.0, R0=None) -> ProbePath:
    """The probe swivelling about its tip held in a divot at ``pivot_OT_m`` (two axes)."""
    pivot = np.asarray(pivot_OT_m, float)
    tip = np.asarray(tip_probe_m, float)
    R0 = np.eye(3) if R0 is None else np.asarray(R0, float)
    a = math.radians(amplitude_deg)

    def path(t: np.ndarray) -> np.ndarray:
        w = 2 * np.pi * np.asarray(t, float) / period_s
        rv = np.column_stack([a * np.sin(w), a * np.sin(1.7 * w + 0.4), 0.3 * a * np.sin(0.6 * w)])
        R = R0 @ exp_so3(rv)
        return make_pose(R, pivot - R @ tip)
    return path


def tracing_probe(center_OT_m, radius_m: float, tip_probe_m, period_s: float = 4.0,
                  R0=None) -> ProbePath:
    """The probe's tip tracing a circle of ``radius_m`` in the OT x-y plane, orientation fixed."""
    c = np.asarray(center_OT_m, float)
    tip = np.asarray(tip_probe_m, float)
    R0 = np.eye(3) if R0 is None else np.asarray(R0, float)

    def path(t: np.ndarray) -> np.ndarray:
        w = 2 * np.pi * np.asarray(t, float) / period_s
        p = c + radius_m * np.column_stack([np.cos(w), np.sin(w), np.zeros_like(w)])
        R = np.broadcast_to(R0, (len(w), 3, 3))
        return make_pose(R, p - R @ tip)
    return path


@dataclass(frozen=True)
class SwayingRobot:
    """A tiny ``RobotStateSource``: joints ``q0 + A · sin(2π t / period + phase)`` (rad)."""

    q0: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    amplitude: tuple[float, ...] = (0.1, 0.08, 0.08, 0.2, 0.2, 0.3)
    period_s: float = 8.0

    def true_joints_at(self, t_s: float) -> np.ndarray:
        ph = np.arange(6) * 0.7
        return (np.asarray(self.q0) + np.asarray(self.amplitude)
                * np.sin(2 * np.pi * t_s / self.period_s + ph))


@dataclass(frozen=True, eq=False)
class SimHumerus:
    """A true humerus clamped to the flange, in the hemisphere frame HS (m, ground truth).

    ``T_HS_H``: the ISB humerus frame (origin at the head centre, z proximal, y anterior);
    ``EM_H``/``EL_H``: the medial and lateral epicondyles in H (right arm: medial is −x)."""

    T_HS_H: np.ndarray
    head_radius_m: float = 0.024
    EM_H: np.ndarray = field(default_factory=lambda: np.array([-0.031, 0.0, -0.30]))
    EL_H: np.ndarray = field(default_factory=lambda: np.array([0.031, 0.0, -0.30]))

    def landmark_HS(self, name: str) -> np.ndarray:
        """``head`` (its centre), ``medial`` or ``lateral`` in HS (m)."""
        p = {"head": np.zeros(3), "medial": self.EM_H, "lateral": self.EL_H}[name]
        return self.T_HS_H[:3, :3] @ p + self.T_HS_H[:3, 3]


def default_humerus() -> SimHumerus:
    """The bone along the flange axis beyond the hemisphere (epicondyles ~0.1 m, head centre
    0.4 m out), turned a little."""
    return SimHumerus(T_HS_H=make_pose(exp_so3([0.1, -0.2, 0.3]), [0.01, -0.02, 0.40]))


HEAD_POLE_H = np.array([-0.5, 0.0, math.sqrt(0.75)])
"""The head's articular pole in H (up and medial, right arm): the centre of what is stroked."""


#: Where the simulated operator's pivot divot is, in OT (m): a block 2.3 m in front of the camera.
DIVOT_OT_M = (0.05, -0.1, -2.3)


class SimOperator:
    """The simulated operator's probe, over lab time, doing what it is prompted to.

    :meth:`go` (``pivot``, ``head``, ``medial``, ``lateral``; anything else puts the probe
    down) starts a task at the lab time of the call. ``pivot``: the tip rests in the divot at
    ``divot_OT_m`` while the probe swivels about two axes (:func:`pivoting_probe`, ±``pivot_deg``
    over ``pivot_period_s``, markers toward the camera). ``head``: the tip strokes the
    articular cap about :data:`HEAD_POLE_H` (polar angle swinging 0..``cap_deg`` every
    ``sweep_s``, azimuth a turn every ``turn_s``: about 50 mm/s at the rim). An epicondyle:
    touch for ``touch_s`` (each touch a little off the landmark, ``touch_sigma_m`` per
    coordinate), lift ``lift_m`` away and back in ``lift_s``, repeat. Before the first prompt
    the probe is out of view (NaN)."""

    def __init__(self, bone: SimHumerus, *, cap_deg: float = 60.0, sweep_s: float = 2.0,
                 turn_s: float = 2.7, touch_s: float = 0.6, lift_s: float = 0.4,
                 lift_m: float = 0.015, touch_sigma_m: float = 2e-4, seed: int = 7,
                 divot_OT_m=DIVOT_OT_M, pivot_deg: float = 25.0,
                 pivot_period_s: float = 6.0) -> None:
        self.bone = bone
        self.cap, self.sweep_s, self.turn_s = math.radians(cap_deg), sweep_s, turn_s
        self.touch_s, self.lift_s, self.lift_m = touch_s, lift_s, lift_m
        self.divot_OT_m = np.asarray(divot_OT_m, float)
        self.pivot_deg, self.pivot_period_s = pivot_deg, pivot_period_s
        self._offsets = np.random.default_rng(seed).normal(0.0, touch_sigma_m, (512, 3))
        self.clock: SimClock | None = None      # bound by the tracker that sees it
        self._tasks: list[tuple[float, str]] = []
        self._lock = threading.Lock()

    def go(self, task: str) -> None:
        """Start ``task`` now (lab time of the bound clock)."""
        if self.clock is None:
            raise TrackerStateError("the simulated operator is not in a running simulated lab")
        with self._lock:
            self._tasks.append((self.clock.now(), task))

    def _task_index(self, t: np.ndarray) -> tuple[list[tuple[float, str]], np.ndarray]:
        """The tasks so far and, per lab time, the index of the one under way (−1: none)."""
        with self._lock:
            tasks = list(self._tasks)
        if not tasks:
            return tasks, np.full(len(t), -1)
        return tasks, np.searchsorted(np.array([a for a, _ in tasks]), t, side="right") - 1

    def tip_HS(self, t_lab: np.ndarray) -> np.ndarray:
        """Tip positions (N, 3) in HS (m) at lab times (NaN where the probe is put down or
        in the divot)."""
        t = np.asarray(t_lab, float).reshape(-1)
        out = np.full((len(t), 3), np.nan)
        tasks, k = self._task_index(t)
        for j, (t0, task) in enumerate(tasks):
            sel = k == j
            if sel.any():
                out[sel] = self._task(task, t[sel] - t0)
        return out

    def probe_poses(self, t_lab: np.ndarray, T_OT_HS: np.ndarray,
                    tip_probe_m: np.ndarray) -> np.ndarray:
        """The probe's true poses ``T_OT_probe`` (N, 4, 4) at lab times: swivelling in the
        divot (``pivot``), else facing the camera with the tip on the bone (:meth:`tip_HS`
        carried into OT by the hemisphere's poses ``T_OT_HS`` (N, 4, 4)); NaN when put down."""
        t = np.asarray(t_lab, float).reshape(-1)
        tip = np.einsum("nij,nj->ni", T_OT_HS[:, :3, :3], self.tip_HS(t)) + T_OT_HS[:, :3, 3]
        T = facing_probe(tip, tip_probe_m)
        tasks, k = self._task_index(t)
        for j, (t0, task) in enumerate(tasks):
            sel = k == j
            if task == "pivot" and sel.any():
                R0 = facing_probe(self.divot_OT_m[None], tip_probe_m)[0, :3, :3]
                path = pivoting_probe(self.divot_OT_m, tip_probe_m, self.pivot_deg,
                                      self.pivot_period_s, R0)
                T[sel] = path(t[sel] - t0)
        return T

    def _task(self, task: str, tau: np.ndarray) -> np.ndarray:
        b = self.bone
        R, o = b.T_HS_H[:3, :3], b.T_HS_H[:3, 3]
        if task == "head":
            pole = HEAD_POLE_H
            e1 = np.cross(pole, [0.0, 1.0, 0.0])
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(pole, e1)
            th = 0.5 * self.cap * (1.0 - np.cos(2 * np.pi * tau / self.sweep_s))
            ph = 2 * np.pi * tau / self.turn_s
            d = (np.cos(th)[:, None] * pole + (np.sin(th) * np.cos(ph))[:, None] * e1
                 + (np.sin(th) * np.sin(ph))[:, None] * e2)
            return (b.head_radius_m * d) @ R.T + o
        if task in ("medial", "lateral"):
            p = b.EM_H if task == "medial" else b.EL_H
            away = np.sign(p[0]) * np.array([1.0, 0.0, 0.0])     # outward from the bone
            cycle = self.touch_s + self.lift_s
            n = np.floor(tau / cycle).astype(int)
            u = tau - n * cycle
            lift = np.where(u < self.touch_s, 0.0,
                            np.sin(np.pi * (u - self.touch_s) / self.lift_s) * self.lift_m)
            pts = p + self._offsets[n % len(self._offsets)] + lift[:, None] * away
            return pts @ R.T + o
        return np.full((len(tau), 3), np.nan)


def facing_probe(tip_OT: np.ndarray, tip_probe_m: np.ndarray) -> np.ndarray:
    """Probe poses (N, 4, 4) with the tip at ``tip_OT`` (N, 3) and the markers (+z) facing the
    camera, as an operator holds it; NaN where the tip is NaN."""
    p = np.asarray(tip_OT, float).reshape(-1, 3)
    ok = np.isfinite(p).all(axis=1)
    T = np.full((len(p), 4, 4), np.nan)
    z = -p[ok] / np.linalg.norm(p[ok], axis=1, keepdims=True)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    R = np.stack([x, np.cross(z, x), z], axis=-1)
    T[ok] = make_pose(R, p[ok] - R @ np.asarray(tip_probe_m, float))
    return T


@dataclass(frozen=True, eq=False)
class SimScene:
    """The simulated cell as the tracker sees it (ground truth)."""

    T_R_OT: np.ndarray = field(default_factory=default_T_R_OT)
    T_EE_HS: np.ndarray = field(default_factory=default_T_EE_HS)
    hemisphere: MarkerBody = field(default_factory=hemisphere_body)
    probe: MarkerBody | None = None
    tip_probe_m: np.ndarray | None = None
    probe_path: ProbePath | None = None
    humerus: SimHumerus | None = None        # the true bone on the flange (digitizing)
    operator: SimOperator | None = None      # moves the probe over the bone when prompted

    @property
    def bodies(self) -> tuple[MarkerBody, ...]:
        return (self.hemisphere,) + ((self.probe,) if self.probe is not None else ())

    def definitions(self) -> tuple[RigidBodyDefinition, ...]:
        """The bodies' true definitions in strober order (hemisphere first, then the probe)."""
        out, first = [], 0
        for b in self.bodies:
            out.append(b.definition(first))
            first += len(b.markers_m)
        return tuple(out)

    @property
    def n_markers(self) -> int:
        return sum(len(b.markers_m) for b in self.bodies)


def operator_scene(**kw) -> SimScene:
    """The default scene plus the probe in the simulated operator's hand and the true humerus
    (:func:`default_humerus`) on the flange: the operator pivots the probe in the divot and
    digitizes when prompted (``scene.operator.go("pivot" | landmark)``). ``tip_probe_m``: the
    probe's true tip (default :func:`probe_body`'s; another one is a bent probe)."""
    probe, tip = probe_body()
    tip = np.asarray(kw.pop("tip_probe_m", tip), float)
    bone = kw.pop("humerus", None) or default_humerus()
    return SimScene(probe=probe, tip_probe_m=tip, humerus=bone, operator=SimOperator(bone), **kw)


def digitizing_scene(**kw) -> SimScene:
    """The default scene plus the probe swivelling in a divot 2.3 m in front of the camera."""
    probe, tip = probe_body()
    path = kw.pop("probe_path", None) or pivoting_probe([0.05, -0.1, -2.3], tip)
    return SimScene(probe=probe, tip_probe_m=tip, probe_path=path, **kw)


@dataclass(frozen=True)
class SimTrackerKnobs:
    """Imperfections of the simulated tracker."""

    noise_rms_m: float = 1e-4         # 3D RMS of the per-marker noise (0.1 mm, Certus order)
    visibility_cone_deg: float = 60.0  # half-angle between LED normal and camera direction
    dropout_prob: float = 0.0         # per marker and frame
    clock_offset_s: float = 3.7       # tracker clock at lab time 0
    clock_drift: float = 40e-6        # tracker clock rate − 1 (40 ppm fast)


class SimTruth:
    """Ground truth of a simulated tracker (tests and benchmarks only)."""

    def __init__(self, tracker: SimulatedTracker) -> None:
        self._t = tracker
        self.scene = tracker.scene
        self.knobs = tracker.knobs

    def lab_time(self, frame_numbers: np.ndarray, rate_hz: float) -> np.ndarray:
        """Lab time (SimClock seconds) of tracker frames."""
        k = self.knobs
        return (np.asarray(frame_numbers) / rate_hz - k.clock_offset_s) / (1.0 + k.clock_drift)

    def T_OT_HS(self, t_lab: np.ndarray) -> np.ndarray:
        return self._t._T_OT_HS(np.atleast_1d(t_lab))

    def T_OT_probe(self, t_lab: np.ndarray) -> np.ndarray:
        return self._t._T_OT_probe(np.atleast_1d(t_lab))


class SimulatedTracker:
    """``Tracker`` simulated from the robot's true state; ``rng`` drives noise and dropouts."""

    def __init__(self, robot: RobotStateSource, clock: SimClock, *,
                 scene: SimScene | None = None, knobs: SimTrackerKnobs | None = None,
                 rng: np.random.Generator | None = None, model: RobotModel | None = None,
                 sleep: Callable[[float], None] = time.sleep, rate_limit: bool = True) -> None:
        self.robot = robot
        self.clock = clock
        self.scene = scene or SimScene()
        self.knobs = knobs or SimTrackerKnobs()
        self.rng = rng if rng is not None else np.random.default_rng()
        self.model = model or m20ia()
        self._sleep = sleep
        self._rate_limit = rate_limit   # False only for headroom benchmarks
        self._state = "idle"
        self._ts: TrackerSettings | None = None
        self._next: int = 0
        self._blackouts: list[tuple[float, float]] = []
        self._lock = threading.Lock()
        self.truth = SimTruth(self)
        if self.scene.operator is not None:
            self.scene.operator.clock = clock

    # --- knobs at run time ---
    def blackout(self, duration_s: float, start_s: float | None = None) -> None:
        """Hide every marker for ``duration_s`` of lab time from ``start_s`` (default: now)."""
        t0 = self.clock.now() if start_s is None else start_s
        with self._lock:
            self._blackouts.append((t0, t0 + duration_s))

    # --- Tracker ---
    @property
    def state(self) -> str:
        return self._state

    def _require(self, action: str, *allowed: str) -> None:
        if self._state not in allowed:
            raise TrackerStateError(f"cannot {action}: the simulated tracker is {self._state} "
                                    f"(expected {' or '.join(allowed)})")

    def configure(self, settings: TrackerSettings) -> None:
        self._require("configure", "idle", "configured")
        check_settings(settings, rate_limit=self._rate_limit)
        self._ts = settings
        self._state = "configured"

    def start(self) -> None:
        self._require("start", "configured")
        self._next = math.ceil(self._device_time(self.clock.now()) * self._ts.frame_rate_hz)
        self._state = "running"

    def stop(self) -> None:
        self._require("stop", "running")
        self._state = "configured"

    def close(self) -> None:
        self._state = "closed"

    def get_frames(self, timeout_s: float) -> list[TrackerFrame]:
        self._require("get frames", "running")
        rate = self._ts.frame_rate_hz
        deadline = time.monotonic() + timeout_s
        while True:
            now_frame = math.floor(self._device_time(self.clock.now()) * rate)
            if now_frame >= self._next:
                break
            left = deadline - time.monotonic()
            if left <= 0:
                return []
            wait = (self._next / rate - self._device_time(self.clock.now())) \
                / (1.0 + self.knobs.clock_drift)
            self._sleep(max(0.0, min(left, wait)))
        numbers = np.arange(self._next, now_frame + 1)
        self._next = now_frame + 1
        return self._frames(numbers)

    # --- the physics ---
    def _device_time(self, t_lab: float) -> float:
        return self.knobs.clock_offset_s + (1.0 + self.knobs.clock_drift) * t_lab

    def _T_OT_HS(self, t_lab: np.ndarray) -> np.ndarray:
        q = np.array([self.robot.true_joints_at(float(t)) for t in t_lab]).reshape(-1, 6)
        return inv(self.scene.T_R_OT) @ fk(self.model, q) @ self.scene.T_EE_HS

    def _T_OT_probe(self, t_lab: np.ndarray, T_OT_HS: np.ndarray | None = None) -> np.ndarray:
        sc = self.scene
        if sc.operator is not None:         # in the divot, or on the bone (moves with the robot)
            T = self._T_OT_HS(t_lab) if T_OT_HS is None else T_OT_HS
            return sc.operator.probe_poses(t_lab, T, sc.tip_probe_m)
        if sc.probe_path is None:
            return np.full((len(t_lab), 4, 4), np.nan)
        return np.asarray(sc.probe_path(t_lab), float).reshape(-1, 4, 4)

    def _frames(self, numbers: np.ndarray) -> list[TrackerFrame]:
        ts, k = self._ts, self.knobs
        t_lab = self.truth.lab_time(numbers, ts.frame_rate_hz)
        poses = [self._T_OT_HS(t_lab)]
        if self.scene.probe is not None:
            poses.append(self._T_OT_probe(t_lab, poses[0]))
        with self._lock:
            dark = np.zeros(len(t_lab), dtype=bool)
            for a, b in self._blackouts:
                dark |= (t_lab >= a) & (t_lab < b)
        Xp = observe_markers(poses, self.scene.bodies, k, self.rng, dark=dark)
        n, m_phys = Xp.shape[:2]
        m = ts.n_markers
        X = np.full((n, m, 3), np.nan)
        cut = min(m, m_phys)
        X[:, :cut] = Xp[:, :cut]
        missing = ~np.isfinite(X).all(-1)
        flags = np.where(missing, MARKER_MISSING, 0).astype(np.uint8)
        bodies = fit_bodies(X, ts.rigid_bodies)
        t_host = time.monotonic()
        frames = []
        for i, num in enumerate(numbers):
            bp = {name: RigidBodyPose(T[i], float(r[i]), int(c[i]))
                  for name, (T, r, c) in bodies.items()}
            frames.append(TrackerFrame(int(num), float(num) / ts.frame_rate_hz, t_host, X[i],
                                       flags[i], bp, 0))
        return frames

def observe_markers(poses, bodies, knobs: SimTrackerKnobs, rng: np.random.Generator, *,
                    dark: np.ndarray | None = None) -> np.ndarray:
    """What the camera reports of marker bodies at true poses: ``poses`` one (N, 4, 4) stack
    ``T_OT_body`` per body of ``bodies`` → markers (N, M, 3) in OT (m, bodies in order) with
    isotropic noise of 3D RMS ``knobs.noise_rms_m``, NaN where unseen: behind the camera, LED
    normal beyond ``knobs.visibility_cone_deg`` from the camera direction, a random dropout
    (``knobs.dropout_prob``), or a frame in ``dark`` (N,) bool (blackout)."""
    P, Nrm = [], []
    for body, T in zip(bodies, poses, strict=True):
        T = np.asarray(T, dtype=float)
        P.append(np.einsum("nij,kj->nki", T[:, :3, :3], body.markers_m) + T[:, None, :3, 3])
        Nrm.append(np.einsum("nij,kj->nki", T[:, :3, :3], body.normals))
    P, Nrm = np.concatenate(P, axis=1), np.concatenate(Nrm, axis=1)
    n, m = P.shape[:2]
    with np.errstate(invalid="ignore"):
        to_cam = -P / np.linalg.norm(P, axis=-1, keepdims=True)
        seen = (np.einsum("nki,nki->nk", Nrm, to_cam) >= math.cos(math.radians(
            knobs.visibility_cone_deg))) & (P[..., 2] < 0) & np.isfinite(P).all(-1)
    if knobs.dropout_prob > 0:
        seen &= rng.random((n, m)) >= knobs.dropout_prob
    if dark is not None:
        seen[np.asarray(dark, dtype=bool)] = False
    noisy = P + rng.normal(0.0, knobs.noise_rms_m / math.sqrt(3.0), P.shape)
    return np.where(seen[..., None], noisy, np.nan)


def fit_bodies(X: np.ndarray, definitions) -> dict[str, tuple[np.ndarray, np.ndarray,
                                                              np.ndarray]]:
    """Rigid-body poses from markers (N, M, 3) in OT, as the OAPI's rigid-on-host: per
    definition (name → (T_OT_body (N, 4, 4), rms (N,), markers used (N,))) a Kabsch fit of
    the seen markers; the whole pose NaN when fewer than 3 are seen."""
    out = {}
    for d in definitions:
        kk = len(d.markers_body_m)
        fit = kabsch(d.markers_body_m, X[:, d.first_marker: d.first_marker + kk])
        T = fit.T
        T[fit.n_points < 3] = np.nan        # undetermined: the whole pose is NaN
        out[d.name] = (T, fit.rms, fit.n_points)
    return out


def lab_tracker_factory(clock: SimClock, robot: RobotStateSource, *,
                        scene: SimScene | None = None, knobs: SimTrackerKnobs | None = None,
                        seed: int | None = None) -> SimulatedTracker:
    """The simulated tracker for ``SimLab(tracker_factory=...)`` (instruments/simlab.py): the
    lab's clock and the simulated controller's true joints."""
    return SimulatedTracker(robot, clock, scene=scene or digitizing_scene(), knobs=knobs,
                            rng=np.random.default_rng(seed))
