"""Automatic motion plan for the frame calibration: stations chosen for identifiability.

The robot visits S stations (joint configurations) and rests at each for a dwell while the
tracker captures. Candidates are a grid of wrist orientations (J4, J5, J6) and arm positions
(J1, J2/J3) around a home pose whose flange faces the tracker; a candidate is kept if it is
inside the joint limits with a margin, its hemisphere faces the (approximately known) tracker
within the visibility cone, and — when a clearance function is given (the cell's,
:func:`cell_clearance`) — the robot keeps the required clearance there and on the
way from the previous station. Stations are then chosen greedily for D-optimality: each step
adds the candidate that most increases ``log det(JᵀJ)`` of the identification's Jacobian at the
nominal frames (matrix determinant lemma), ordered by nearest neighbour in joint time, and
written as FANUC programs (``NAME_INIT`` to the first station; ``NAME``: ``J P[k] v% FINE``
then ``WAIT d(sec)`` per station). The plan is refused (:class:`DegenerateMotionError`) when the
motion cannot determine the frames or its predicted uncertainty at the nominal noise exceeds the
identification's thresholds, and (:class:`PlanError`) when it does not fit the time budget.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.calibration.frames import (
    CalibrationError,
    DegenerateMotionError,
    FrameSettings,
    _jacobian,
    _predict,
    check_motion,
    virtual_points,
)
from humrep_lab.geometry import make_pose
from humrep_lab.robot import fk, m20ia, urdf_to_fanuc
from humrep_lab.robot.model import RobotModel

Array = NDArray[np.float64]

Clearance = Callable[[Array], Array]
"""``clearance(q (N, 6) rad URDF) -> (N,)`` smallest distance (m) between the robot (with its
tool) and the cell; negative in collision (:func:`cell_clearance`)."""


def cell_clearance(cell=None, specimen=None, T_EE_H=None) -> Clearance:
    """The cell's clearance function for :func:`make_plan` (engineer 10's
    :func:`humrep_lab.cell.clearance.trajectory_clearance`; default cell, the robot alone
    unless a specimen and its tool frame are given)."""
    from humrep_lab.cell.clearance import build_scene, trajectory_clearance

    scene = build_scene(cell, specimen, T_EE_H)

    def clearance(q: Array) -> Array:
        return trajectory_clearance(scene, q).per_frame
    return clearance


class PlanError(CalibrationError):
    """A calibration plan cannot be made within the limits asked for."""


@dataclass(frozen=True)
class PlanSettings:
    """Settings of the automatic calibration plan (each default stated once, here)."""

    home_deg: tuple[float, ...] = (0.0, 10.0, -20.0, 0.0, 30.0, 0.0)   # URDF, deg
    j1_deg: tuple[float, ...] = (-20.0, 0.0, 20.0)
    j23_deg: tuple[tuple[float, float], ...] = ((0.0, 0.0), (15.0, 10.0), (-10.0, -15.0))
    j4_deg: tuple[float, ...] = (-40.0, 0.0, 40.0)
    j5_deg: tuple[float, ...] = (-35.0, 0.0, 35.0)
    j6_deg: tuple[float, ...] = (-120.0, -40.0, 40.0, 120.0)
    n_stations: int = 16
    speed_percent: int = 30
    init_speed_percent: int = 10
    dwell_s: float = 1.0
    max_duration_s: float = 120.0
    limit_margin_deg: float = 5.0
    tracker_position_R: tuple[float, float, float] = (2.8, 0.0, 0.9)   # approximate, m
    view_cone_deg: float = 50.0          # hemisphere axis within this of the tracker direction
    T_EE_HS_nominal: tuple[float, ...] = (0.0, 0.0, 0.12)   # nominal hemisphere offset, m
    nominal_noise_m: float = 1e-4        # marker noise for the predicted uncertainty
    frames_per_station: int = 50         # tracker frames expected per dwell (100 Hz · 0.5 s)
    min_clearance_m: float = 0.05
    utool: int = 1
    uframe: int = 0
    name: str = "HUMREP_CAL"

    def __post_init__(self) -> None:
        if len(self.home_deg) != 6:
            raise PlanError("PlanSettings.home_deg: expected six joints")
        if not 6 <= self.n_stations <= 60:
            raise PlanError(f"PlanSettings.n_stations: expected 6..60, got {self.n_stations}")
        if not 1 <= self.speed_percent <= 100 or not 1 <= self.init_speed_percent <= 100:
            raise PlanError("PlanSettings: speed percentages must be 1..100")
        if not self.dwell_s > 0 or not self.max_duration_s > 0:
            raise PlanError("PlanSettings: dwell_s and max_duration_s must be > 0")


@dataclass(frozen=True, eq=False)
class CalibrationPlan:
    """Stations (S, 6) rad URDF in visiting order, the predicted one-sigma uncertainties
    (12,) at the nominal noise (order of :data:`frames.PARAMETER_NAMES`), the Jacobian's
    condition number, the predicted motion time (s) and the settings."""

    q: Array
    predicted_sigma: Array
    condition: float
    duration_s: float
    settings: PlanSettings = field(default_factory=PlanSettings)

    def to_dict(self) -> dict:
        s = self.predicted_sigma
        return {"stations_urdf_rad": self.q, "n_stations": len(self.q),
                "predicted_sigma": s, "condition": self.condition,
                "predicted_sigma_mm_deg": {
                    "T_R_OT_mm": float(np.linalg.norm(s[3:6]) * 1e3),
                    "T_R_OT_deg": float(np.degrees(np.linalg.norm(s[0:3]))),
                    "T_EE_HS_mm": float(np.linalg.norm(s[9:12]) * 1e3),
                    "T_EE_HS_deg": float(np.degrees(np.linalg.norm(s[6:9])))},
                "duration_s": self.duration_s, "settings": asdict(self.settings)}


def nominal_T_R_OT(tracker_position_R: ArrayLike, target_R: ArrayLike) -> Array:
    """A tracker pose at ``tracker_position_R`` with its z axis toward ``target_R`` (m)."""
    p = np.asarray(tracker_position_R, dtype=float)
    z = np.asarray(target_R, dtype=float) - p
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 1.0, 0.0], z)
    if np.linalg.norm(x) < 1e-6:
        x = np.cross([1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    return make_pose(np.column_stack([x, np.cross(z, x), z]), p)


def _candidates(s: PlanSettings) -> Array:
    h = np.radians(np.asarray(s.home_deg, dtype=float))
    grids = np.meshgrid(np.radians(s.j1_deg), np.arange(len(s.j23_deg)), np.radians(s.j4_deg),
                        np.radians(s.j5_deg), np.radians(s.j6_deg), indexing="ij")
    j1, k23, j4, j5, j6 = (g.ravel() for g in grids)
    j23 = np.radians(np.asarray(s.j23_deg, dtype=float))[k23.astype(int)]
    q = np.tile(h, (len(j1), 1))
    q[:, 0] += j1
    q[:, 1] += j23[:, 0]
    q[:, 2] += j23[:, 1]
    q[:, 3] += j4
    q[:, 4] += j5 + j23[:, 0] - j23[:, 1]     # keep the flange facing forward as J2/J3 move
    q[:, 5] += j6
    return q


def station_jacobians(q: Array, T_R_OT: Array, T_EE_HS: Array, model: RobotModel,
                      radius_m: float) -> Array:
    """(S, 21, 12) Jacobians of the 7 virtual body points per station at the given frames."""
    A = fk(model, q)
    P = virtual_points(radius_m)
    p0 = np.concatenate([np.zeros(3), T_R_OT[:3, 3], np.zeros(3), T_EE_HS[:3, 3]])
    RZ0, RX0 = T_R_OT[:3, :3], T_EE_HS[:3, :3]
    _, RZ, RX, d, _, RA = _predict(p0, RZ0, RX0, A, P)
    return _jacobian(p0, RZ0, RX0, A, P, RZ, RX, d, RA).reshape(len(q), -1, 12)


def _greedy_d_optimal(Js: Array, n: int, start: int) -> list[int]:
    """Indices of n stations chosen greedily for the largest log det of Σ JᵀJ."""
    chosen = [start]
    M = Js[start].T @ Js[start] + 1e-12 * np.eye(12)
    for _ in range(n - 1):
        Minv = np.linalg.inv(M)
        G = np.einsum("sri,ij,sqj->srq", Js, Minv, Js)
        gain = np.linalg.slogdet(np.eye(G.shape[1]) + G)[1]
        gain[chosen] = -np.inf
        k = int(np.argmax(gain))
        chosen.append(k)
        M = M + Js[k].T @ Js[k]
    return chosen


def _order(q: Array, vmax: Array, start: int) -> list[int]:
    """Nearest-neighbour order by joint move time (max over joints of |Δq|/v)."""
    left = list(range(len(q)))
    order = [left.pop(start)]
    while left:
        t = np.max(np.abs(q[left] - q[order[-1]]) / vmax, axis=1)
        order.append(left.pop(int(np.argmin(t))))
    return order


def make_plan(settings: PlanSettings | None = None, *, clearance: Clearance | None = None,
              frame_settings: FrameSettings | None = None,
              model: RobotModel | None = None) -> CalibrationPlan:
    """Choose the stations (see the module docstring) and check the plan before any motion."""
    s = settings or PlanSettings()
    fs = frame_settings or FrameSettings()
    model = model or m20ia()
    lim = model.limits
    q = _candidates(s)
    margin = np.radians(s.limit_margin_deg)
    fan = urdf_to_fanuc(q)
    ok = np.all((fan > lim.lower + margin) & (fan < lim.upper - margin), axis=1)
    T_EE_HS = make_pose(np.eye(3), s.T_EE_HS_nominal)
    T_R_HS = fk(model, q) @ T_EE_HS
    to_trk = np.asarray(s.tracker_position_R) - T_R_HS[:, :3, 3]
    to_trk /= np.linalg.norm(to_trk, axis=1, keepdims=True)
    facing = np.sum(T_R_HS[:, :3, 2] * to_trk, axis=1)
    ok &= facing > np.cos(np.radians(s.view_cone_deg))
    if clearance is not None:
        ok &= np.asarray(clearance(q), dtype=float) >= s.min_clearance_m
    q = q[ok]
    if len(q) < s.n_stations:
        raise PlanError(f"only {len(q)} candidate stations are inside the joint limits, facing "
                        f"the tracker and clear of the cell ({s.n_stations} wanted); widen the "
                        "candidate grid or move the tracker")
    home = np.radians(np.asarray(s.home_deg, dtype=float))
    T_R_OT = nominal_T_R_OT(s.tracker_position_R, fk(model, home)[:3, 3])
    Js = station_jacobians(q, T_R_OT, T_EE_HS, model, fs.virtual_point_radius_m)
    start = int(np.argmin(np.max(np.abs(q - home), axis=1)))
    picked = _greedy_d_optimal(Js, s.n_stations, start)
    qs = q[picked]
    order = _order(qs, lim.velocity, 0)
    qs = qs[order]
    if clearance is not None:
        path = np.concatenate([np.linspace(a, b, 20, endpoint=False)
                               for a, b in itertools.pairwise(qs)] + [qs[-1:]])
        c = np.asarray(clearance(path), dtype=float)
        if np.any(c < s.min_clearance_m):
            k = int(np.argmin(c)) // 20
            raise PlanError(f"the joint path from station {k} to {k + 1} comes within "
                            f"{c.min() * 1e3:.0f} mm of the cell (at least "
                            f"{s.min_clearance_m * 1e3:.0f} mm required)")
    check_motion(fk(model, qs), fs)
    J = station_jacobians(qs, T_R_OT, T_EE_HS, model, fs.virtual_point_radius_m)
    J = J.reshape(-1, 12)
    sv = np.linalg.svd(J, compute_uv=False)
    info = J.T @ J * s.frames_per_station / s.nominal_noise_m**2
    sigma = np.sqrt(np.diag(np.linalg.inv(info)))
    plan = CalibrationPlan(q=qs, predicted_sigma=sigma, condition=float(sv[0] / sv[-1]),
                           duration_s=float("nan"), settings=s)
    duration = predict_duration(plan, model)
    plan = CalibrationPlan(q=qs, predicted_sigma=sigma, condition=plan.condition,
                           duration_s=duration, settings=s)
    check_plan(plan, fs)
    return plan


def check_plan(plan: CalibrationPlan, frame_settings: FrameSettings | None = None) -> None:
    """Refuse a plan that is too long or cannot reach the identification's thresholds."""
    fs = frame_settings or FrameSettings()
    s = plan.settings
    if not plan.duration_s <= s.max_duration_s:
        raise PlanError(f"the plan takes {plan.duration_s:.1f} s of robot motion (at most "
                        f"{s.max_duration_s:g} s); use fewer stations or a higher speed")
    sig = plan.predicted_sigma
    for name, k in (("T_R_OT", 0), ("T_EE_HS", 6)):
        st, sr = np.linalg.norm(sig[k + 3:k + 6]), np.degrees(np.linalg.norm(sig[k:k + 3]))
        if st > fs.max_sigma_translation_m or sr > fs.max_sigma_rotation_deg:
            raise DegenerateMotionError(
                f"the plan would identify {name} only to {st * 1e3:.3f} mm / {sr:.4f} deg "
                f"(1 sigma at {s.nominal_noise_m * 1e3:g} mm marker noise; thresholds "
                f"{fs.max_sigma_translation_m * 1e3:g} mm / {fs.max_sigma_rotation_deg:g} deg)")


def _position(k: int, q: Array, s: PlanSettings, comment: str):
    from instruments.fanuc.tp import JointPosition

    j = np.degrees(urdf_to_fanuc(q))
    return JointPosition(index=k, joints_deg=tuple(float(v) for v in np.round(j, 6)),
                         uframe=s.uframe, utool=s.utool, comment=comment)


def move_program(q: ArrayLike, name: str, comment: str, settings: PlanSettings | None = None):
    """A TP program of one FINE joint move to ``q`` (6,) rad URDF at ``init_speed_percent``
    (the plan's INIT; also the move to the digitizing pose)."""
    from instruments.fanuc.tp import Instruction, Motion, TPProgram

    s = settings or PlanSettings()
    frames = (Instruction(f"UTOOL_NUM={s.utool}"), Instruction(f"UFRAME_NUM={s.uframe}"))
    return TPProgram(name=name, comment=comment,
                     body=(*frames, Motion("J", 1, float(s.init_speed_percent), "%", None)),
                     positions={1: _position(1, np.asarray(q, dtype=float), s, comment)})


def to_programs(plan: CalibrationPlan):  # -> tuple[TPProgram, TPProgram]
    """(main, init) TP programs: INIT moves to the first station; the main program visits every
    station with a FINE joint move at ``speed_percent`` and waits ``dwell_s`` there."""
    from instruments.fanuc.tp import Instruction, Motion, TPProgram

    s = plan.settings
    frames = (Instruction(f"UTOOL_NUM={s.utool}"), Instruction(f"UFRAME_NUM={s.uframe}"))
    init = move_program(plan.q[0], f"{s.name}_INIT", "move to calibration start", s)
    body: list = list(frames)
    positions = {}
    for k, q in enumerate(plan.q, start=1):
        positions[k] = _position(k, q, s, f"station {k - 1}")
        body.append(Motion("J", k, float(s.speed_percent), "%", None))
        body.append(Instruction(f"WAIT {s.dwell_s:.2f}(sec)"))
    main = TPProgram(name=s.name, comment="frame calibration", body=tuple(body),
                     positions=positions)
    return main, init


def predict_duration(plan: CalibrationPlan, model: RobotModel | None = None) -> float:
    """Predicted time (s) of the main program on the controller model (after INIT)."""
    from instruments.fanuc.controller_model import simulate

    main, _ = to_programs(plan)
    return float(simulate(main, start_joints_urdf=plan.q[0], model=model).achieved_duration_s)


def write_programs(plan: CalibrationPlan, out_dir: str | Path) -> tuple[Path, Path]:
    """Validate and write ``NAME.LS`` and ``NAME_INIT.LS`` into ``out_dir``; returns the paths.
    Raises :class:`instruments.fanuc.ls.ProgramValidationError` if either is invalid."""
    from instruments.fanuc.ls import save_ls

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    main, init = to_programs(plan)
    p_init = save_ls(init, out / f"{init.name}.LS")
    p_main = save_ls(main, out / f"{main.name}.LS", init=init)
    return p_main, p_init
