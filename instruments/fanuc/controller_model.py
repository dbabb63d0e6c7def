"""A documented, parameterized model of how a FANUC R-30iA/iB controller executes a TP program.

**This is a model, not FANUC's planner.** FANUC's motion planner is proprietary; what follows is
the simplest mechanism that reproduces the behaviour the sources report (see
``/work/shared/reference/fanuc.md`` §1.5, §3, §4, and Aliaj et al. 2020 §2.6), with every
number a named setting of :class:`ControllerSettings`. It predicts *what kind of* motion a
program produces and *how long* it takes; the absolute numbers need calibrating on the robot.

The model, in execution order
-----------------------------
1. **Targets.** Each motion line k moves from the previous point to ``P[n]``. Joint targets
   (controller convention, deg) convert with :func:`fanuc_to_urdf`. Cartesian targets
   (XYZWPR of the TCP in ``UF 0`` = FANUC world ``base``; tool ``T_flange_tcp``) are solved with
   the analytic IK on the solution closest to the previous joints (the CONFIG string is not
   used).
2. **Commanded (constant-speed) segment time** ``T_k``, "speed is a maximum" semantics (the
   reference programs' assumption, seed_pipeline.md §8):
   ``T_k = max(programmed time, joint-speed time, linear/orientation speed caps, one ITP)``.
   Programmed time: ``sec``/``msec`` as written, rounded **up** to whole ITP periods
   (``round_time_to_itp``; vendor claim, unverified); ``%`` (J only): the slowest joint at
   that fraction of its maximum speed; ``mm/sec``/``cm/min``/``inch/min`` (L): TCP path length
   / speed; ``deg/sec`` (L): TCP rotation angle / speed. Joint-speed time: every joint within its
   limit (FANUC J3 and, with ``JointLimits.j3_velocity_on_urdf_too``, URDF θ3 as well), for L
   moves along the whole Cartesian line.
3. **Line processing and look-ahead** (the dense-point slowdown): the interpreter needs
   ``min_segment_s`` to prepare a motion line and keeps at most ``lookahead`` prepared lines
   ahead of the one executing. When the next line is not ready by the time the current one
   would end, the current segment is **stretched** (the robot slows down). In a uniform stream
   of short segments every segment therefore takes ``min_segment_s``.
4. **Acceleration: a moving-average filter** of length ``τ_k = accel_time_s · 100 / ACC`` on the
   commanded (rectangular) speed of each segment, like the acc/dec-after-interpolation filters
   of CNC controllers. A segment alone (FINE) has a trapezoidal speed profile that lasts
   ``T_k + τ_k``; its peak acceleration is (commanded speed)/τ_k.
5. **Termination.** The next segment's command starts a gap ``g_k`` after this one's ends:
   ``CNTn``: ``g_k = (1 − n/100) · τ_k``, so the two filtered speed profiles overlap for
   ``n/100 · τ_k`` and are **superposed** (CNT100: the command stream is continuous and the
   motion equals the programmed polyline smoothed by a τ-long moving average, so corners are cut
   and short segments shrink; CNT0: stop-and-go, the robot just reaches each point);
   FINE: ``g_k = τ_k + fine_settle_s`` (reach the point, then settle). A ``WAIT t(sec)`` line
   turns the previous motion into a stop followed by a dwell of ``t``.
6. **Limits.** After sampling at the ITP rate, joint speeds and accelerations (ITP finite
   differences of the speed) are checked against the limits; segments active where a limit is
   exceeded are stretched and the schedule recomputed (at most ``max_limit_iterations`` times).
   Every stretch is reported.
7. **Interpolation.** J moves are linear in joint space; L moves move the TCP linearly
   (position linear, orientation slerp) and are solved with the analytic IK on the branch of the
   segment's start joints, unwrapped over the samples. Blends are superposed in joint space: the
   TCP leaves the straight line only inside blend windows.

Times start at 0 when the first command starts, the robot at rest at ``start_joints_urdf`` (or at
the first target). The run ends when the last filtered profile has ended (plus the settle time if
the last line is FINE). ``C`` (circular) moves, user frames other than 0 and register-indirect
speeds are not modelled and raise :class:`ControllerModelError`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.errors import HumrepError
from humrep_lab.geometry import exp_so3, inv, log_so3, make_pose, wrap_angle
from humrep_lab.robot.analytic_ik import ik, ik_branches
from humrep_lab.robot.conventions import fanuc_to_urdf, urdf_to_fanuc
from humrep_lab.robot.kinematics import fk, jacobian
from humrep_lab.robot.limits import velocity_utilisation, within_position_limits
from humrep_lab.robot.model import RobotModel, m20ia
from instruments.fanuc.tp import CartesianPosition, Instruction, JointPosition, Motion, TPProgram
from instruments.fanuc.units import from_xyzwpr

Array = NDArray[np.float64]

_MM_PER_S = {"mm/sec": 1.0, "cm/min": 10.0 / 60.0, "inch/min": 25.4 / 60.0}
_WAIT_SEC = re.compile(r"^\s*WAIT\s+([0-9]*\.?[0-9]+)\s*\(\s*sec\s*\)\s*$", re.IGNORECASE)
_TOL = 1e-6          # relative tolerance of the limit checks (rounding, not physics)


class ControllerModelError(HumrepError, ValueError):
    """The program cannot be executed by the model (missing or unreachable position, a motion
    type or unit it does not model, bad settings)."""


def _as_pose_tuple(T: ArrayLike | None) -> tuple[tuple[float, ...], ...] | None:
    if T is None:
        return None
    arr = np.asarray(T, dtype=float)
    if arr.shape != (4, 4) or not np.allclose(arr[3], [0, 0, 0, 1]):
        raise ControllerModelError(f"T_flange_tcp: expected a (4, 4) rigid pose, got {arr.shape}")
    return tuple(tuple(float(v) for v in row) for row in arr)


@dataclass(frozen=True)
class ControllerSettings:
    """Every parameter of the controller model, each default stated once, with its source.

    Units: s, rad, mm/s, deg/s as named. ``None`` means "take it from the robot model" where
    stated.
    """

    itp_s: float = 0.008
    """Interpolation (ITP) period, s. Source: 8 ms on R-30iA/iB/iB Plus (fanuc.md §4; readable as
    ``$SCR.$ITP_TIME``; some older controllers use 12 ms). Output samples are on this grid."""

    accel_time_s: float = 0.096
    """Acceleration filter length τ at ACC100, s: the time to go from rest to a commanded speed
    (0 → full speed in ``accel_time_s``). **Assumption**: FANUC's acceleration times are not
    public (readable on the robot via Stream Motion's threshold tables, fanuc.md §3.2); 96 ms
    (12 ITP periods) is an order-of-magnitude guess to be calibrated. It is also the default
    acceleration limit: ``a_max = v_max / accel_time_s`` per joint."""

    joint_acceleration_rad_s2: tuple[float, ...] | None = None
    """Joint acceleration limits, rad/s², FANUC convention (six values). ``None``: the robot
    model's ``JointLimits.acceleration`` if set, else ``v_max / accel_time_s``
    (**assumption**, see ``accel_time_s``). With ``JointLimits.j3_velocity_on_urdf_too`` the J3
    limit also applies to URDF θ3."""

    lookahead: int = 4
    """Motion lines the interpreter may have prepared ahead of the executing one. **Assumption**:
    FANUC reads ahead over ``P[]`` lines (ros-industrial/industrial_core#176) but no number is
    public (fanuc.md §4, §5). It only matters for bursts of short segments after long ones."""

    min_segment_s: float = 0.024
    """Time to prepare one motion line, s (the dense-point slowdown). **Assumption**, chosen to
    match the unverified "points ~24 ms apart" recommendation (Aliaj 2020 §2.6) = 3 ITP periods;
    ROS-Industrial and the study both report that dense point streams run slower than
    programmed (fanuc.md §4)."""

    round_time_to_itp: bool = True
    """Round ``sec``/``msec`` segment times up to whole ITP periods (100 ms → 104 ms).
    **Unverified vendor claim** (industrialmonitordirect.com, fanuc.md §4)."""

    fine_settle_s: float = 0.016
    """Dwell after reaching a FINE point (in-position check), s. **Assumption** (2 ITP periods);
    CNT0 has no settle. Miso's generator assumes ~0.2 s per CNT0 stop including deceleration."""

    cnt_overlap_scale: float = 1.0
    """Fraction of the CNT overlap the controller applies: ``CNTn`` overlaps consecutive filtered
    profiles by ``cnt_overlap_scale · n/100 · τ``. **Assumption** (1.0: CNT100 blends over the
    whole filter length); FANUC does not publish how CNT maps to blending."""

    max_linear_speed_mm_s: float = 2000.0
    """Cap on the TCP speed of L moves, mm/s (limits ``deg/sec`` moves with a long translation).
    **Assumption** (a typical FANUC L-speed maximum; RoboDK assumes 5000 mm/s, fanuc.md §1.7)."""

    max_orientation_speed_deg_s: float | None = None
    """Cap on the TCP rotation speed of ``mm/sec`` L moves, deg/s; ``None``: only the joint speed
    limits apply. **Assumption** (FANUC has a rotational speed limit, value not public)."""

    T_flange_tcp: tuple[tuple[float, ...], ...] | None = None
    """Tool frame: pose of the TCP in the flange frame ``tool0``, m (any (4, 4) array-like is
    accepted and stored as a tuple). ``None``: identity. Used for Cartesian targets, L-move
    interpolation and mm/sec or deg/sec speeds, whatever ``UT`` the position names."""

    max_limit_iterations: int = 30
    """Rounds of "find limit violations, stretch the segments involved, re-plan"."""

    max_warnings: int = 40
    """Individual stretch warnings listed per cause before the rest are summarised."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_flange_tcp", _as_pose_tuple(self.T_flange_tcp))
        if self.joint_acceleration_rad_s2 is not None:
            acc = tuple(float(a) for a in self.joint_acceleration_rad_s2)
            if len(acc) != 6 or min(acc) <= 0:
                raise ControllerModelError("joint_acceleration_rad_s2: expected six values > 0")
            object.__setattr__(self, "joint_acceleration_rad_s2", acc)
        for name in ("itp_s", "accel_time_s"):
            if not getattr(self, name) > 0:
                raise ControllerModelError(f"{name}: expected > 0 s, got {getattr(self, name)}")
        if not (self.min_segment_s >= 0 and self.fine_settle_s >= 0):
            raise ControllerModelError("min_segment_s and fine_settle_s: expected >= 0 s")
        if not 0.0 <= self.cnt_overlap_scale <= 1.0:
            raise ControllerModelError(f"cnt_overlap_scale: expected 0..1, got "
                                       f"{self.cnt_overlap_scale}")
        if self.lookahead < 1:
            raise ControllerModelError(f"lookahead: expected >= 1 line, got {self.lookahead}")

    @property
    def tcp(self) -> Array:
        """``T_flange_tcp`` as a (4, 4) array (identity by default)."""
        return np.eye(4) if self.T_flange_tcp is None else np.array(self.T_flange_tcp)

    def acceleration_limits(self, model: RobotModel) -> Array:
        """(6,) joint acceleration limits, rad/s², FANUC convention (see the field docs)."""
        if self.joint_acceleration_rad_s2 is not None:
            return np.array(self.joint_acceleration_rad_s2)
        if model.limits.acceleration is not None:
            return np.asarray(model.limits.acceleration, dtype=float)
        return model.limits.velocity / self.accel_time_s


@dataclass(frozen=True)
class ControllerRun:
    """What the model predicts the robot does.

    Arrays over ITP samples: ``times`` (M,) s from the first command start, ``q`` (M, 6) URDF
    rad, ``qd`` (M, 6) rad/s. Per motion line (segment) k, in program order: ``lines`` (/MN line
    numbers), ``segment_start_times`` (K,) s when its command starts, ``segment_programmed_s``
    (the time the program asks for: ``sec`` as written, distance / speed otherwise),
    ``segment_command_s`` (the constant-speed time the model planned after every stretch),
    ``segment_achieved_s`` (start of this command to the next one's; for the last, to the end),
    ``segment_limited_by`` (what set or stretched each command time), ``targets_urdf`` (K, 6) the
    joints at each segment's end point. ``warnings`` explains every stretch and anything the
    model could not honour.
    """

    times: Array
    q: Array
    qd: Array
    lines: tuple[int, ...]
    segment_start_times: Array
    segment_programmed_s: Array
    segment_command_s: Array
    segment_achieved_s: Array
    segment_limited_by: tuple[tuple[str, ...], ...]
    targets_urdf: Array
    start_joints_urdf: Array
    programmed_duration_s: float
    achieved_duration_s: float
    warnings: tuple[str, ...]
    settings: ControllerSettings

    @property
    def slowdown(self) -> float:
        """achieved / programmed duration (1.0 = on time; NaN if nothing was programmed)."""
        if self.programmed_duration_s <= 0:
            return float("nan")
        return self.achieved_duration_s / self.programmed_duration_s

    @property
    def programmed_point_times(self) -> Array:
        """(K + 1,) s: when the program intends to be at the start and at each target."""
        return np.concatenate([[0.0], np.cumsum(self.segment_programmed_s)])

    def peak_velocity_utilisation(self, model: RobotModel | None = None) -> Array:
        """(6,) max |joint speed| / limit over the run (FANUC convention, J3 rule of the model)."""
        return np.max(velocity_utilisation(self.qd, (model or m20ia()).limits), axis=0)


# ---------------------------------------------------------------------------------------------
# Segment description and the filtered speed profile


@dataclass
class _Segment:
    """One motion line being planned (mutable while planning, internal)."""

    index: int               # 0-based motion index
    line: int
    kind: str
    q_start: Array           # (6,) URDF rad
    q_end: Array             # (6,) URDF rad
    T_start: Array | None    # (4, 4) TCP poses in base for L moves
    T_end: Array | None
    programmed_s: float
    command_s: float         # T_k before look-ahead and limit stretches
    tau: float
    gap: float               # command end -> next command start (without processing waits)
    stop: bool               # FINE or WAIT: the next line waits instead of stretching this one
    limited_by: list[str] = field(default_factory=list)


def _ramp_integral(s: Array, T: float) -> Array:
    """∫ clip(x/T, 0, 1) dx from -inf to s."""
    return np.where(s <= 0.0, 0.0, np.where(s <= T, s * s / (2.0 * T), s - 0.5 * T))


def filtered_progress(t_rel: ArrayLike, T: ArrayLike, tau: ArrayLike) -> tuple[Array, Array]:
    """Progress s ∈ [0, 1] and ds/dt (1/s) of a rectangular command of length T filtered by a
    moving average of length tau, at times t_rel after the command start (arrays broadcast:
    e.g. frames (M, 1) against segments (K,); also the refinement's learning operator,
    ``humrep_lab/program/ilc.py``)."""
    t_rel, T, tau = (np.asarray(x, dtype=float) for x in (t_rel, T, tau))
    s = (_ramp_integral(t_rel, T) - _ramp_integral(t_rel - tau, T)) / tau
    r1 = np.clip(t_rel / T, 0.0, 1.0)
    r0 = np.clip((t_rel - tau) / T, 0.0, 1.0)
    return np.clip(s, 0.0, 1.0), (r1 - r0) / tau


# ---------------------------------------------------------------------------------------------
# Targets and programmed times


def _where(m: Motion, k: int) -> str:
    return f"segment {k + 1}" + (f" (/MN line {m.line})" if m.line else "")


def _tcp_pose(model: RobotModel, q: Array, tcp: Array) -> Array:
    return fk(model, q) @ tcp


def _cartesian_target(model: RobotModel, pos: CartesianPosition, tcp: Array, q_prev: Array,
                      where: str) -> tuple[Array, Array]:
    """(URDF joints closest to q_prev, TCP pose) of a Cartesian position."""
    if pos.uframe != 0:
        raise ControllerModelError(f"{where}: P[{pos.index}] uses UF {pos.uframe}; only UF 0 "
                                   "(FANUC world) is modelled")
    T_tcp = from_xyzwpr(pos.xyzwpr)
    sol = ik(model, T_tcp @ inv(tcp))
    ok = sol.valid[0]
    if not ok.any():
        raise ControllerModelError(
            f"{where}: P[{pos.index}] {tuple(round(v, 3) for v in pos.xyzwpr)} (mm, deg) is "
            "unreachable (no IK solution inside the joint limits away from singularities)")
    cand = sol.q[0][ok]
    k = int(np.argmin(np.linalg.norm(cand - q_prev, axis=1)))
    return cand[k], T_tcp


def _joint_target(model: RobotModel, pos: JointPosition, where: str) -> Array:
    q = fanuc_to_urdf(np.radians(np.asarray(pos.joints_deg, dtype=float)))
    if not bool(within_position_limits(q, model.limits)):
        raise ControllerModelError(f"{where}: P[{pos.index}] {pos.joints_deg} deg is outside the "
                                   "joint position limits")
    return q


def _line_samples(model: RobotModel, T0: Array, T1: Array, s: Array, q_start: Array,
                  tcp: Array, where: str, derivative: bool = True) -> tuple[Array, Array]:
    """Joints (n, 6) and dq/ds (n, 6) along the straight TCP line T0 → T1 at progress s (n,),
    on the IK branch of ``q_start``, unwrapped continuously from it."""
    omega = log_so3(T1[:3, :3] @ T0[:3, :3].T)
    dp = T1[:3, 3] - T0[:3, 3]
    ss = np.concatenate([[0.0], np.asarray(s, dtype=float)])
    R = exp_so3(ss[:, None] * omega) @ T0[:3, :3]
    T = make_pose(R, T0[:3, 3] + ss[:, None] * dp)
    br = ik_branches(model, T @ inv(tcp))
    d0 = np.max(np.abs(wrap_angle(br.q[0] - q_start)), axis=1)         # (8,) branch distance at s=0
    d0 = np.where(np.isnan(d0), np.inf, d0)
    b = int(np.argmin(d0))
    if not np.isfinite(d0[b]):
        raise ControllerModelError(f"{where}: the L move's start pose is unreachable")
    path = br.q[:, b, :]
    bad = np.isnan(path).any(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise ControllerModelError(f"{where}: the straight TCP line leaves the reachable "
                                   f"workspace at {ss[k]:.0%} of the segment")
    path = np.unwrap(np.vstack([q_start, path]), axis=0)[1:]
    # start exactly at q_start (removes the IK round-off and any turn offset at s = 0)
    path = path - (path[0] - q_start)
    q = path[1:]
    if not derivative:
        return q, np.zeros_like(q)
    J = jacobian(model, q, "local_world_aligned", T_tool0_tip=tcp)
    twist = np.concatenate([dp, omega])
    try:
        dq = np.linalg.solve(J, np.broadcast_to(twist, (len(q), 6))[..., None])[..., 0]
    except np.linalg.LinAlgError:
        dq = (np.linalg.pinv(J) @ twist[:, None])[..., 0]
    return q, dq


def _programmed_time(m: Motion, dq: Array, T0: Array | None, T1: Array | None,
                     model: RobotModel, where: str) -> float:
    """The time the program asks for, s (speed-based: distance / programmed speed)."""
    if not (np.isfinite(m.speed) and m.speed > 0):
        raise ControllerModelError(f"{where}: speed {m.speed!r} {m.unit}: expected > 0")
    if m.unit == "sec":
        return float(m.speed)
    if m.unit == "msec":
        return float(m.speed) / 1000.0
    if m.kind == "J":
        if m.unit != "%":
            raise ControllerModelError(f"{where}: J move with speed unit {m.unit!r} (expected %, "
                                       "sec or msec)")
        if m.speed > 100:
            raise ControllerModelError(f"{where}: J speed {m.speed}% exceeds 100%")
        return float(np.max(velocity_utilisation(dq, model.limits))) / (m.speed / 100.0)
    assert T0 is not None and T1 is not None
    if m.unit in _MM_PER_S:
        return float(np.linalg.norm(T1[:3, 3] - T0[:3, 3]) * 1000.0) / (m.speed * _MM_PER_S[m.unit])
    if m.unit == "deg/sec":
        ang = float(np.degrees(np.linalg.norm(log_so3(T1[:3, :3] @ T0[:3, :3].T))))
        return ang / m.speed
    raise ControllerModelError(f"{where}: L move with speed unit {m.unit!r} (expected mm/sec, "
                               "cm/min, inch/min, deg/sec, sec or msec)")


def _plan_segments(program: TPProgram, q0: Array | None, s: ControllerSettings,
                   model: RobotModel) -> tuple[list[_Segment], Array, list[str]]:
    """Resolve targets and the commanded time of every motion line (steps 1-2 and 4-5)."""
    tcp = s.tcp
    itp = s.itp_s
    segs: list[_Segment] = []
    notes: list[str] = []
    motions: list[tuple[Motion, float]] = []      # (motion, dwell requested after it)
    for item in program.body:
        if isinstance(item, Motion):
            motions.append((item, 0.0))
        elif isinstance(item, Instruction):
            w = _WAIT_SEC.match(item.text)
            if w and motions:
                motions[-1] = (motions[-1][0], motions[-1][1] + float(w.group(1)))
    if not motions:
        raise ControllerModelError(f"program {program.name!r} has no motion lines")

    q_prev = None if q0 is None else np.asarray(q0, dtype=float)
    rounded: list[tuple[int, float]] = []
    for k, (m, dwell) in enumerate(motions):
        where = _where(m, k)
        if m.kind == "C":
            raise ControllerModelError(f"{where}: circular (C) moves are not modelled")
        if m.kind not in ("J", "L"):
            raise ControllerModelError(f"{where}: unknown motion type {m.kind!r}")
        pos = program.positions.get(m.position)
        if pos is None:
            raise ControllerModelError(f"{where}: P[{m.position}] is not defined in /POS")
        if isinstance(pos, JointPosition):
            q_t = _joint_target(model, pos, where)
            T_t = _tcp_pose(model, q_t, tcp) if m.kind == "L" else None
        else:
            if q_prev is None:
                raise ControllerModelError(
                    f"{where}: the first target P[{pos.index}] is Cartesian; pass "
                    "start_joints_urdf (the CONFIG string is not used to pick an IK branch)")
            q_t, T_t = _cartesian_target(model, pos, tcp, q_prev, where)
        if q_prev is None:
            q_prev = q_t.copy()
            if not bool(within_position_limits(q_prev, model.limits)):
                raise ControllerModelError("start joints outside the joint position limits")
        q_start = q_prev
        T_s = _tcp_pose(model, q_start, tcp) if m.kind == "L" else None
        limited: list[str] = []
        dqds = None
        if m.kind == "L":
            assert T_s is not None and T_t is not None
            # a dense grid, so that the unwrapping follows joints turning more than pi
            qs_grid, dqds = _line_samples(model, T_s, T_t, np.linspace(0.0, 1.0, 65), q_start,
                                          tcp, where)
            q_end = qs_grid[-1]
            if np.max(np.abs(q_end - q_t)) > 1e-6 and isinstance(pos, JointPosition):
                notes.append(f"{where}: the L move ends on a different IK branch or turn than "
                             f"the programmed joints of P[{pos.index}] (max difference "
                             f"{np.degrees(np.max(np.abs(q_end - q_t))):.1f} deg)")
        else:
            q_end = q_t
        dq = q_end - q_start
        prog = _programmed_time(m, dq, T_s, T_t, model, where)
        cmd = prog
        if m.unit in ("sec", "msec") and s.round_time_to_itp:
            cmd = np.ceil(prog / itp - 1e-9) * itp
            if cmd > prog + 1e-12:
                rounded.append((k, cmd))
                limited.append("itp_rounding")
        # joint speed limits ("speed is a maximum")
        if m.kind == "J":
            t_vel = float(np.max(velocity_utilisation(dq, model.limits)))
        else:
            assert T_s is not None and T_t is not None and dqds is not None
            t_vel = float(np.max(velocity_utilisation(dqds, model.limits)))
            lin = float(np.linalg.norm(T_t[:3, 3] - T_s[:3, 3])) * 1000.0
            if lin / s.max_linear_speed_mm_s > cmd * (1 + _TOL):
                cmd = lin / s.max_linear_speed_mm_s
                limited.append("linear_speed_cap")
            if s.max_orientation_speed_deg_s is not None and m.unit in _MM_PER_S:
                ang = float(np.degrees(np.linalg.norm(log_so3(T_t[:3, :3] @ T_s[:3, :3].T))))
                if ang / s.max_orientation_speed_deg_s > cmd * (1 + _TOL):
                    cmd = ang / s.max_orientation_speed_deg_s
                    limited.append("orientation_speed_cap")
        if t_vel > cmd * (1 + _TOL):
            cmd = t_vel
            limited.append("joint_velocity")
        if cmd < itp:
            cmd = itp
            limited.append("one_itp_minimum")
        acc = 100 if m.acc is None else m.acc
        if acc <= 0:
            raise ControllerModelError(f"{where}: ACC{acc}: expected > 0")
        tau = s.accel_time_s * 100.0 / acc
        if m.cnt is None:
            gap, stop = tau + s.fine_settle_s, True
        else:
            if not 0 <= m.cnt <= 100:
                raise ControllerModelError(f"{where}: CNT{m.cnt}: expected 0..100")
            gap, stop = (1.0 - s.cnt_overlap_scale * m.cnt / 100.0) * tau, False
        if dwell > 0:
            gap, stop = max(gap, tau) + dwell, True
        segs.append(_Segment(index=k, line=m.line, kind=m.kind, q_start=q_start, q_end=q_end,
                             T_start=T_s, T_end=T_t, programmed_s=prog, command_s=cmd, tau=tau,
                             gap=gap, stop=stop, limited_by=limited))
        q_prev = q_end
    if rounded:
        ex, ex_cmd = segs[rounded[0][0]], rounded[0][1]
        notes.append(f"{len(rounded)} time-based segment(s) rounded up to whole ITP periods of "
                     f"{itp * 1000:g} ms (e.g. segment {ex.index + 1}: "
                     f"{ex.programmed_s * 1000:g} ms -> {ex_cmd * 1000:g} ms; unverified "
                     "vendor rule, setting round_time_to_itp)")
    start = segs[0].q_start
    return segs, start, notes


# ---------------------------------------------------------------------------------------------
# Scheduling, sampling and limit enforcement


def _schedule(segs: Sequence[_Segment], T_base: Array, s: ControllerSettings
              ) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Command start times c (K,) and command lengths T (K,) after the line-processing
    stretches (step 3), and which segments were stretched by it."""
    K = len(segs)
    c = np.zeros(K)
    T = T_base.copy()
    stretched = np.zeros(K, dtype=bool)
    ready_prev = 0.0
    for k in range(1, K):
        slot = c[k - s.lookahead] if k - s.lookahead >= 0 else -np.inf
        ready = max(ready_prev, slot) + s.min_segment_s
        earliest = c[k - 1] + T[k - 1] + segs[k - 1].gap
        if ready > earliest + 1e-12:
            if not segs[k - 1].stop:
                T[k - 1] += ready - earliest
                stretched[k - 1] = True
            earliest = ready
        c[k] = earliest
        ready_prev = ready
    return c, T, stretched


def _end_time(segs: Sequence[_Segment], c: Array, T: Array, s: ControllerSettings) -> float:
    ends = c + T + np.array([g.tau for g in segs])
    end = float(np.max(ends))
    if segs[-1].stop:
        end = max(end, float(c[-1] + T[-1]) + segs[-1].gap)
    return end


def _sample(segs: Sequence[_Segment], c: Array, T: Array, q0: Array, end: float,
            s: ControllerSettings, model: RobotModel) -> tuple[Array, Array, Array]:
    """ITP samples (times, q, qd) of the superposed filtered segments (step 7)."""
    itp = s.itp_s
    n = int(np.ceil(end / itp - 1e-9)) + 1
    times = np.arange(n) * itp
    q = np.zeros((n, 6))
    qd = np.zeros((n, 6))
    steps = np.zeros((n + 1, 6))
    tcp = s.tcp
    for k, g in enumerate(segs):
        t_end = c[k] + T[k] + g.tau
        i0 = int(np.searchsorted(times, c[k], side="right"))
        i1 = int(np.searchsorted(times, t_end, side="left"))
        delta = g.q_end - g.q_start
        steps[i1] += delta
        if i1 <= i0:
            continue
        sp, sd = filtered_progress(times[i0:i1] - c[k], T[k], g.tau)
        if g.kind == "J":
            q[i0:i1] += sp[:, None] * delta
            qd[i0:i1] += sd[:, None] * delta
        else:
            assert g.T_start is not None and g.T_end is not None
            qs, dqds = _line_samples(model, g.T_start, g.T_end, sp, g.q_start, tcp,
                                     f"segment {g.index + 1}")
            q[i0:i1] += qs - g.q_start
            qd[i0:i1] += dqds * sd[:, None]
    q += q0 + np.cumsum(steps[:-1], axis=0)
    return times, q, qd


def _utilisation(qd: Array, itp: float, a_lim: Array, model: RobotModel
                 ) -> tuple[Array, Array]:
    """Speed utilisation (M, 6) and acceleration utilisation (M - 1, 6) (between ticks)."""
    uv = velocity_utilisation(qd, model.limits)
    qdd = np.diff(qd, axis=0) / itp
    ua = np.abs(urdf_to_fanuc(qdd)) / a_lim
    if model.limits.j3_velocity_on_urdf_too:
        ua[:, 2] = np.maximum(ua[:, 2], np.abs(qdd[:, 2]) / a_lim[2])
    return uv, ua


def _summarise(kind: str, items: list[str], limit: int) -> list[str]:
    if len(items) <= limit:
        return items
    return [*items[:limit], f"... and {len(items) - limit} more segment(s) stretched by {kind}"]


def simulate(program: TPProgram, *, start_joints_urdf: ArrayLike | None = None,
             settings: ControllerSettings | None = None,
             model: RobotModel | None = None) -> ControllerRun:
    """Predict the execution of ``program`` (see the module docstring for the model).

    ``start_joints_urdf`` (6,) URDF rad: where the robot rests when the program starts; ``None``:
    at the first motion's target (which must then be a joint position; that first line is still
    executed with its own timing, as a move of length zero). Raises
    :class:`ControllerModelError` for positions that are missing, unreachable or outside the
    joint limits and for motion types, units or frames the model does not cover.
    """
    s = settings or ControllerSettings()
    model = model or m20ia()
    q0 = None
    if start_joints_urdf is not None:
        q0 = np.asarray(start_joints_urdf, dtype=float)
        if q0.shape != (6,) or not np.isfinite(q0).all():
            raise ControllerModelError(f"start_joints_urdf: expected six finite values in rad, "
                                       f"got shape {q0.shape}")
        if not bool(within_position_limits(q0, model.limits)):
            raise ControllerModelError("start_joints_urdf is outside the joint position limits")
    segs, q_start, notes = _plan_segments(program, q0, s, model)
    K = len(segs)
    a_lim = s.acceleration_limits(model)
    T_plan = np.array([g.command_s for g in segs])
    T_base = T_plan.copy()
    limit_hits = np.zeros(K, dtype=bool)
    limit_cause: dict[int, str] = {}
    unresolved = ""
    taus = np.array([g.tau for g in segs])
    for it in range(s.max_limit_iterations + 1):
        c, T, by_processing = _schedule(segs, T_base, s)
        end = _end_time(segs, c, T, s)
        times, q, qd = _sample(segs, c, T, q_start, end, s, model)
        uv, ua = _utilisation(qd, s.itp_s, a_lim, model)
        uv_max = uv.max(axis=1)
        ua_max = ua.max(axis=1)
        bad_v = np.flatnonzero(uv_max > 1 + _TOL)
        bad_a = np.flatnonzero(ua_max > 1 + _TOL)
        if not len(bad_v) and not len(bad_a):
            unresolved = ""
            break
        if it == s.max_limit_iterations:
            unresolved = (f"joint limits still exceeded after {it} re-planning rounds: peak speed "
                          f"{uv_max.max():.0%} and acceleration {ua_max.max():.0%} of the limits")
            break
        factor = np.ones(K)
        lo = c
        hi = c + T + taus
        for idx, util, cause, t_lo, t_hi in (
                (bad_v, uv_max, "the joint velocity limit", times, times),
                (bad_a, ua_max, "the joint acceleration limit", times[:-1], times[1:])):
            for i in idx:
                active = (lo < t_hi[i] + 1e-12) & (hi > t_lo[i] - 1e-12)
                f = min(float(util[i]), 2.0) * (1 + 10 * _TOL)
                factor[active] = np.maximum(factor[active], f)
                for k in np.flatnonzero(active):
                    limit_cause.setdefault(int(k), cause)
        limit_hits |= factor > 1
        T_base = T_base * factor

    # Final bookkeeping
    warn: list[str] = list(notes)
    by_proc_msgs, by_limit_msgs = [], []
    limited_by: list[tuple[str, ...]] = []
    for k, g in enumerate(segs):
        tags = list(g.limited_by)
        where = f"segment {k + 1}" + (f" (/MN line {g.line})" if g.line else "")
        if "joint_velocity" in tags:
            warn.append(f"{where}: commanded time raised from {g.programmed_s * 1000:.1f} ms to "
                        f"{g.command_s * 1000:.1f} ms by the joint speed limits")
        if limit_hits[k]:
            tags.append("acceleration" if "acceleration" in limit_cause.get(k, "")
                        else "joint_velocity_samples")
            by_limit_msgs.append(f"{where} stretched from {T_plan[k] * 1000:.1f} ms to "
                                 f"{T_base[k] * 1000:.1f} ms by {limit_cause.get(k, 'a limit')}")
        if by_processing[k]:
            tags.append("min_segment")
            by_proc_msgs.append(f"{where} stretched from {g.programmed_s * 1000:.1f} ms "
                                f"(programmed) to {T[k] * 1000:.1f} ms by the minimum segment "
                                f"(line processing) time of {s.min_segment_s * 1000:g} ms")
        limited_by.append(tuple(tags))
    warn += _summarise("the joint limits", by_limit_msgs, s.max_warnings)
    warn += _summarise("the minimum segment time", by_proc_msgs, s.max_warnings)
    if unresolved:
        warn.append(unresolved)
    outside = ~within_position_limits(q, model.limits)
    if outside.any():
        warn.append(f"{int(outside.sum())} sample(s) outside the joint position limits (first at "
                    f"t = {times[int(np.argmax(outside))]:.3f} s)")
    achieved_seg = np.append(np.diff(c), end - c[-1])
    programmed = np.array([g.programmed_s for g in segs])
    return ControllerRun(
        times=times, q=q, qd=qd, lines=tuple(g.line for g in segs), segment_start_times=c,
        segment_programmed_s=programmed, segment_command_s=T, segment_achieved_s=achieved_seg,
        segment_limited_by=tuple(limited_by), targets_urdf=np.stack([g.q_end for g in segs]),
        start_joints_urdf=q_start.copy(), programmed_duration_s=float(programmed.sum()),
        achieved_duration_s=float(end), warnings=tuple(warn), settings=s)


__all__ = ["ControllerModelError", "ControllerRun", "ControllerSettings", "filtered_progress",
           "simulate"]
