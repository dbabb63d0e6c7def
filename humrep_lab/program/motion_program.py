"""Motion programs: from a mapped joint trajectory to timed waypoints and FANUC TP programs.

The mapped trajectory (one joint vector per recorded frame, e.g. 200 Hz) is far too dense for
the controller (dense point streams slow it down), so it is subsampled to waypoints (the
reference's non-uniform algorithm by default, 20 %: ≈25 ms spacing), each segment is given its
recorded duration (optionally rounded to whole 8 ms interpolation periods without drift), and
two programs are written: ``NAME_INIT`` moves slowly to the start pose (joint move, FINE), and
``NAME`` replays the waypoints.

Timing modes:

- ``"sec"`` (default): every segment carries its duration, ``J P[k] 0.024sec CNT100``; the
  controller needs no speed multiplier.
- ``"speed"``: the reference's ``L`` moves with a speed computed from each segment's size,
  ``max(round(multiplier · Δ / Δt), 1)``: in ``deg/sec`` with Δ the humerus rotation between
  waypoints (``writeTPProgram.m``) or in ``mm/sec`` with Δ the humerus-origin travel
  (``writeTPProgramLinear.m``), for compatibility with the study's programs; the multiplier
  was tuned on the robot because the controller treats a programmed speed as a maximum.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from humrep_lab.errors import HumrepError
from humrep_lab.geometry import log_so3
from humrep_lab.program.subsample import (
    SubsampleErrors,
    SubsampleResult,
    path_errors,
    pose_errors,
    quantize_durations,
    shape_errors,
    subsample,
)
from humrep_lab.robot.conventions import urdf_to_fanuc
from humrep_lab.robot.kinematics import fk
from humrep_lab.robot.limits import velocity_utilisation
from humrep_lab.robot.model import RobotModel, m20ia
from instruments.fanuc.ls import check_program_name
from instruments.fanuc.tp import Instruction, JointPosition, Motion, TPProgram

Array = NDArray[np.float64]
Timing = Literal["sec", "speed"]


@dataclass(frozen=True)
class ProgramSettings:
    """How a mapped trajectory becomes a program (each default stated once, here)."""

    keep: float = 0.2                  # fraction of frames kept as waypoints
    uniform: bool = False              # uniform instead of the reference's non-uniform choice
    cnt: int = 100                     # CNT of every waypoint but the last (FINE)
    timing: Timing = "sec"
    move: Literal["J", "L"] = "J"      # motion type for "sec" timing ("speed" uses L)
    speed_multiplier: float = 1.0      # "speed" timing only
    speed_unit: Literal["deg/sec", "mm/sec"] = "deg/sec"   # "speed" timing only
    utool: int = 1
    uframe: int = 0
    itp_quantize: bool = True          # segment durations in whole ITP periods
    itp_s: float = 0.008
    init_speed_percent: int = 10       # joint speed of the INIT move to the start pose
    min_segment_s: float | None = None
    """Drop waypoints closer than this (s) to the previous one, and never time a segment
    shorter; ``None``: the planner's controller-model line time (``ControllerSettings.
    min_segment_s``, 24 ms), so that the default program asks for no segment the controller
    cannot process; 0 keeps the subsampling's choice."""

    def __post_init__(self) -> None:
        if not 0.0 < self.keep <= 1.0:
            raise HumrepError(f"keep: expected a fraction in (0, 1], got {self.keep}")
        if not 0 <= self.cnt <= 100:
            raise HumrepError(f"cnt: expected 0..100, got {self.cnt}")
        if self.timing not in ("sec", "speed"):
            raise HumrepError(f"timing: expected 'sec' or 'speed', got {self.timing!r}")
        if self.move not in ("J", "L"):
            raise HumrepError(f"move: expected 'J' or 'L', got {self.move!r}")
        if self.speed_unit not in ("deg/sec", "mm/sec"):
            raise HumrepError(f"speed_unit: expected 'deg/sec' or 'mm/sec', got "
                              f"{self.speed_unit!r}")
        if not self.speed_multiplier > 0:
            raise HumrepError(f"speed_multiplier: expected > 0, got {self.speed_multiplier}")
        if self.min_segment_s is not None and not 0.0 <= self.min_segment_s < 1.0:
            raise HumrepError(f"min_segment_s: expected 0 <= s < 1, got {self.min_segment_s}")
        if not 1 <= self.init_speed_percent <= 100:
            raise HumrepError("init_speed_percent: expected 1..100")
        for name in ("utool", "uframe"):
            if not 0 <= getattr(self, name) <= 10:
                raise HumrepError(f"{name}: expected 0..10, got {getattr(self, name)}")

    @property
    def min_segment(self) -> float:
        """The minimum segment time in effect, s (``min_segment_s`` or the planner's)."""
        if self.min_segment_s is not None:
            return self.min_segment_s
        from instruments.fanuc.controller_model import ControllerSettings

        return ControllerSettings().min_segment_s


@dataclass(frozen=True)
class MotionProgram:
    """Timed waypoints of a mapped trajectory, ready to be written for the controller.

    ``q`` (K, 6) URDF rad at the kept frames ``indices`` (K,) of the mapped trajectory;
    ``durations_s`` (K−1,) programmed segment times; ``speeds`` (K−1,) for ``"speed"`` timing
    in ``settings.speed_unit`` (else None); ``timing_error_s`` the largest waypoint time error
    from ITP rounding.
    """

    name: str
    times: Array
    q: Array
    indices: NDArray[np.int_]
    durations_s: Array
    speeds: Array | None
    timing_error_s: float
    subsample: SubsampleResult
    T_EE_H: Array
    humerus_length: float
    settings: ProgramSettings = field(default_factory=ProgramSettings)


def build_program(times: Array, q: Array, T_EE_H: Array, humerus_length: float, name: str,
                  settings: ProgramSettings | None = None,
                  model: RobotModel | None = None) -> MotionProgram:
    """Subsample and time a mapped joint trajectory ``q`` (N, 6) at ``times`` (N,)."""
    s = settings or ProgramSettings()
    model = model or m20ia()
    check_program_name(name)
    check_program_name(init_name(name))
    times = np.asarray(times, dtype=float)
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 6 or len(q) != len(times) or len(q) < 2:
        raise HumrepError(f"joints: expected (N >= 2, 6) matching {len(times)} times, "
                          f"got {q.shape}")
    if not np.isfinite(q).all():
        raise HumrepError("joints: NaN/inf in the joint trajectory")
    T_R_H = fk(model, q, T_EE_H)
    sub = subsample(times, T_R_H, humerus_length, keep=s.keep,
                    method="uniform" if s.uniform else "nonuniform")
    idx = sub.indices
    min_seg = s.min_segment
    if min_seg > 0:
        idx = spaced(times, idx, min_seg)
    return time_program(times, q, T_R_H, idx, T_EE_H, humerus_length, name, sub, s, model)


def time_program(times: Array, q: Array, T_R_H: Array, idx: NDArray[np.int_], T_EE_H: Array,
                 humerus_length: float, name: str, sub: SubsampleResult, s: ProgramSettings,
                 model: RobotModel, requested: Array | None = None,
                 q_points: Array | None = None) -> MotionProgram:
    """Time the waypoints ``idx`` of a mapped trajectory (``q`` (N, 6) at ``times``, humerus
    poses ``T_R_H``): each segment gets ``requested`` (default: its recorded duration), never
    less than the minimum segment time nor than its joint motion needs at the speed limits,
    rounded to whole ITP periods without drift. ``q_points`` (K, 6) overrides the programmed
    joints (refinement); the errors are always those of the recorded frames ``idx``."""
    min_seg = s.min_segment
    qk = q[idx] if q_points is None else np.asarray(q_points, dtype=float)
    if requested is None:
        requested = np.diff(times[idx])
    # time each segment needs at the joint speed limits (controller convention, J3 rule)
    needed = np.max(velocity_utilisation(np.diff(qk, axis=0), model.limits), axis=1)
    needed = np.maximum(needed, min_seg)
    if s.itp_quantize:
        qd = quantize_durations(requested, s.itp_s, min_durations_s=needed)
        durations, timing_error = qd.durations_s, qd.max_time_error_s
    else:
        durations = np.maximum(requested, needed)
        timing_error = float(np.max(np.abs(np.cumsum(durations) - np.cumsum(requested))))
    speeds = None
    if s.timing == "speed":
        if s.speed_unit == "deg/sec":
            R = T_R_H[idx, :3, :3]
            size = np.degrees(np.linalg.norm(
                log_so3(R[1:] @ np.swapaxes(R[:-1], 1, 2)), axis=1))
        else:
            size = 1000.0 * np.linalg.norm(np.diff(T_R_H[idx, :3, 3], axis=0), axis=1)
        speeds = np.maximum(np.round(s.speed_multiplier * size / requested), 1.0)
    # errors of the waypoints actually programmed; J moves interpolate in joint space
    if s.timing == "sec" and s.move == "J":
        path = joint_path_errors(times, q, T_EE_H, humerus_length, idx, model)
    else:
        path = path_errors(times, T_R_H, humerus_length, idx)
    sub = dataclasses.replace(sub, indices=idx, keep_fraction=len(idx) / len(times),
                              errors=SubsampleErrors(
                                  shape=shape_errors(T_R_H, humerus_length, idx),
                                  path=path, indices=idx))
    return MotionProgram(name=name, times=times[idx], q=qk, indices=idx,
                         durations_s=durations, speeds=speeds,
                         timing_error_s=float(timing_error), subsample=sub,
                         T_EE_H=np.asarray(T_EE_H, dtype=float),
                         humerus_length=float(humerus_length), settings=s)


def joint_path_errors(times: Array, q: Array, T_EE_H: Array, humerus_length: float,
                      indices: NDArray[np.int_], model: RobotModel | None = None) -> Array:
    """Time-parameterized errors (N, 3) ``[proximal m, distal m, rotation deg]`` of J moves:
    the joints are interpolated linearly between the kept frames at the recorded ``times`` (as
    the controller interpolates a J move), and the humerus follows by FK; compared with the
    humerus of every recorded frame ``q`` (N, 6)."""
    model = model or m20ia()
    idx = np.asarray(indices, dtype=np.intp)
    t = np.asarray(times, dtype=float)
    q_hat = np.stack([np.interp(t, t[idx], q[idx, j]) for j in range(6)], axis=1)
    q_hat[idx] = q[idx]
    return pose_errors(fk(model, q_hat, T_EE_H), fk(model, q, T_EE_H), humerus_length)


def spaced(times: Array, indices: NDArray[np.int_], min_segment_s: float) -> NDArray[np.int_]:
    """Kept indices without the waypoints that follow their predecessor by less than
    ``min_segment_s`` (the controller needs time to process each motion line, so shorter
    segments are stretched anyway); the first and last waypoints always stay."""
    keep = [int(indices[0])]
    last = int(indices[-1])
    for i in indices[1:-1]:
        if times[i] - times[keep[-1]] >= min_segment_s - 1e-12 and \
                times[last] - times[i] >= min_segment_s - 1e-12:
            keep.append(int(i))
    keep.append(last)
    return np.asarray(keep, dtype=np.intp)


def init_name(name: str) -> str:
    """Name of the program that moves to the start pose."""
    return f"{name}_INIT"


def _position(index: int, q_urdf: Array, s: ProgramSettings) -> JointPosition:
    j = np.degrees(urdf_to_fanuc(q_urdf))
    return JointPosition(index=index, joints_deg=tuple(float(v) for v in np.round(j, 6)),
                         uframe=s.uframe, utool=s.utool)


def to_tp(mp: MotionProgram) -> tuple[TPProgram, TPProgram]:
    """(main, init) TP programs. Both select UTOOL/UFRAME first; the main program starts with a
    FINE move onto the INIT pose (where the robot already is), then one motion per segment,
    CNT on all but the last waypoint, which ends FINE (the replay ends at rest)."""
    s = mp.settings
    frames = (Instruction(f"UTOOL_NUM={s.utool}"), Instruction(f"UFRAME_NUM={s.uframe}"))
    init = TPProgram(
        name=init_name(mp.name), comment="move to start",
        body=(*frames, Motion("J", 1, float(s.init_speed_percent), "%", None)),
        positions={1: _position(1, mp.q[0], s)})
    body: list[Motion | Instruction] = [*frames, Motion("J", 1, float(s.init_speed_percent),
                                                        "%", None)]
    positions = {1: _position(1, mp.q[0], s)}
    K = len(mp.q)
    for k in range(1, K):
        cnt = None if k == K - 1 else s.cnt
        positions[k + 1] = _position(k + 1, mp.q[k], s)
        if s.timing == "sec":
            body.append(Motion(s.move, k + 1, round(float(mp.durations_s[k - 1]), 6), "sec", cnt))
        else:
            assert mp.speeds is not None
            body.append(Motion("L", k + 1, float(mp.speeds[k - 1]), s.speed_unit, cnt))
    main = TPProgram(name=mp.name, comment="humerus replay", body=tuple(body),
                     positions=positions)
    return main, init
