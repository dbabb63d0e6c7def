"""Identification of the tracker in the robot frame (``T_R_OT``) and the hemisphere on the
flange (``T_EE_HS``), together, from robot poses and tracker observations.

Model, for every observation i (robot at rest at joints q_i) and hemisphere marker k::

    y_ik = T_OT_R · T_R_EE(q_i) · T_EE_HS · p_k          (T_OT_R = inv(T_R_OT))

with ``p_k`` the marker positions in the hemisphere body frame HS and ``y_ik`` the tracked
marker in OT (m). When only 6D hemisphere poses are available, ``p_k`` are virtual points on the
body (its origin and ±r along each axis), which weights rotation and translation as markers at
radius r would.

Steps: (1) the motion must determine the frames (rotations well spread and not all about one
axis, else :class:`DegenerateMotionError` with the reason); (2) the closed form
(:func:`humrep_lab.geometry.fits.fit_robot_world_hand_eye`, ``A X = Z B``) from the 6D poses;
(3) nonlinear least squares over every marker of every observation
(``scipy.optimize.least_squares``, robust loss, analytic Jacobian on the SO(3) × R³ manifold:
``R = R₀ exp(ω)``); (4) residuals, parameter covariance ``s²(JᵀJ)⁻¹``, singular values of the
Jacobian (identifiability), determinant/orthogonality checks and accept/reject against
:class:`FrameSettings`. The estimator never sees a simulator's truth; errors against truth are
computed by the caller (tests, benchmarks, ``humrep calibrate frames --sim``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from humrep_lab.errors import HumrepError
from humrep_lab.geometry import check_poses, exp_so3, inv, log_so3, make_pose, skew
from humrep_lab.geometry.fits import (
    DegenerateFitError,
    HandEyeResult,
    fit_robot_world_hand_eye,
    kabsch,
    rotation_spread,
)

Array = NDArray[np.float64]

PARAMETER_NAMES = (
    "T_R_OT.rx", "T_R_OT.ry", "T_R_OT.rz", "T_R_OT.x", "T_R_OT.y", "T_R_OT.z",
    "T_EE_HS.rx", "T_EE_HS.ry", "T_EE_HS.rz", "T_EE_HS.x", "T_EE_HS.y", "T_EE_HS.z",
)
"""The 12 refined parameters: rotation perturbations (rad, about each frame's own axes) and
translations (m, in the parent frame) of T_R_OT and T_EE_HS."""


class CalibrationError(HumrepError):
    """A calibration cannot be computed from the data given."""


class DegenerateMotionError(CalibrationError):
    """The robot motion cannot determine the frames; the message says why and what to add."""


@dataclass(frozen=True)
class FrameSettings:
    """Settings of the frame identification (each default stated once, here)."""

    loss: str = "soft_l1"                 # scipy least_squares loss (robust against outliers)
    loss_scale_m: float = 0.001           # residual scale where the robust loss takes over
    virtual_point_radius_m: float = 0.05  # pose-only input: virtual body points at this radius
    min_rotation_deg: float = 15.0        # the largest rotation from the mean must exceed this
    min_axis_spread: float = 0.15         # 2nd/1st singular value of the rotation vectors
    min_observations: int = 6             # distinct robot poses
    max_rms_m: float = 0.001              # accept: marker residual RMS at most this
    max_sigma_translation_m: float = 0.0002   # accept: 1-sigma |translation| of each frame
    max_sigma_rotation_deg: float = 0.05      # accept: 1-sigma |rotation| of each frame
    rigid_tolerance: float = 1e-9         # |RᵀR − I| and |det R − 1| of the results
    max_nfev: int = 100
    max_model_ratio: float = 1.05         # residual RMS / the tracker's repeatability at rest
    joint_offsets: tuple[int, ...] = ()   # joints (2..5) whose zero offsets to identify too
    max_sigma_joint_offset_deg: float = 0.01  # fitted only if the data know them this well

    def __post_init__(self) -> None:
        for name in ("loss_scale_m", "virtual_point_radius_m", "max_rms_m",
                     "max_sigma_translation_m", "max_sigma_rotation_deg", "rigid_tolerance"):
            if not getattr(self, name) > 0:
                raise CalibrationError(f"FrameSettings.{name}: expected > 0, got "
                                       f"{getattr(self, name)}")
        if self.loss not in ("linear", "soft_l1", "huber", "cauchy", "arctan"):
            raise CalibrationError(f"FrameSettings.loss: unknown loss {self.loss!r}")
        if self.min_observations < 3:
            raise CalibrationError("FrameSettings.min_observations: expected >= 3")
        bad = [j for j in self.joint_offsets if j not in (2, 3, 4, 5)]
        if bad:
            raise CalibrationError(
                f"FrameSettings.joint_offsets: J{bad[0]} cannot be identified (J1's zero is a "
                "rotation of T_R_OT about the base z, J6's a rotation of T_EE_HS about the "
                "flange axis); expected joints among 2, 3, 4, 5")


@dataclass(frozen=True, eq=False)
class FrameIdentification:
    """The identified frames, how well they fit, how well they are known, and the verdict.

    ``sigma`` (12,) one-sigma uncertainties in the order of :data:`PARAMETER_NAMES` (rad, m);
    ``covariance`` (12, 12); ``singular_values`` of the Jacobian (rotation columns in rad,
    translation in m, so both are per metre of marker residual) and ``condition`` their ratio;
    ``weakest`` the parameter dominating the least-determined direction; ``rms_m``/``max_m``
    marker residuals; ``observation_rms_m`` (N,) per observation; ``closed_form`` the start.
    """

    T_R_OT: Array
    T_EE_HS: Array
    rms_m: float
    max_m: float
    observation_rms_m: Array
    sigma: Array
    covariance: Array
    singular_values: Array
    condition: float
    weakest: str
    closed_form: HandEyeResult
    closed_form_rms_m: float
    n_observations: int
    n_points: int
    nfev: int
    checks: dict[str, float]
    accepted: bool
    reasons: tuple[str, ...]
    settings: FrameSettings = field(default_factory=FrameSettings)
    repeatability_m: float = float("nan")   # marker scatter at rest (per point, 3D RMS)
    model_ratio: float = float("nan")       # rms_m / repeatability_m (≈ 1: only noise left)
    joint_offsets: dict[str, float] = field(default_factory=dict)        # rad, fitted
    joint_offset_sigma: dict[str, float] = field(default_factory=dict)   # rad, 1 sigma
    joint_offsets_not_identifiable: dict[str, float] = field(default_factory=dict)  # sigma rad

    def sigma_summary(self) -> dict[str, float]:
        """|translation| (mm) and |rotation| (deg) one-sigma of each frame."""
        s = self.sigma
        return {
            "T_R_OT_mm": float(np.linalg.norm(s[3:6]) * 1e3),
            "T_R_OT_deg": float(np.degrees(np.linalg.norm(s[0:3]))),
            "T_EE_HS_mm": float(np.linalg.norm(s[9:12]) * 1e3),
            "T_EE_HS_deg": float(np.degrees(np.linalg.norm(s[6:9]))),
        }

    def to_dict(self) -> dict:
        """JSON-ready summary (frames as 4×4 lists, SI units, plus mm/deg summaries)."""
        return {
            "T_R_OT": self.T_R_OT, "T_EE_HS": self.T_EE_HS,
            "T_R_OT_closed_form": self.closed_form.Z, "T_EE_HS_closed_form": self.closed_form.X,
            "rms_mm": self.rms_m * 1e3, "max_mm": self.max_m * 1e3,
            "closed_form_rms_mm": self.closed_form_rms_m * 1e3,
            "observation_rms_mm": self.observation_rms_m * 1e3,
            "parameters": list(PARAMETER_NAMES), "sigma": self.sigma,
            "sigma_summary": self.sigma_summary(), "covariance": self.covariance,
            "singular_values": self.singular_values, "condition": self.condition,
            "weakest_parameter": self.weakest,
            "closed_form_condition_rotation": self.closed_form.condition_rotation,
            "closed_form_condition_translation": self.closed_form.condition_translation,
            "n_observations": self.n_observations, "n_points": self.n_points,
            "nfev": self.nfev, "checks": self.checks, "accepted": self.accepted,
            "repeatability_mm": self.repeatability_m * 1e3, "model_ratio": self.model_ratio,
            "joint_offsets_deg": {k: float(np.degrees(v)) for k, v in self.joint_offsets.items()},
            "joint_offset_sigma_deg": {k: float(np.degrees(v))
                                       for k, v in self.joint_offset_sigma.items()},
            "joint_offsets_not_identifiable_sigma_deg": {
                k: float(np.degrees(v)) for k, v in self.joint_offsets_not_identifiable.items()},
            "reasons": list(self.reasons), "settings": asdict(self.settings),
        }


def virtual_points(radius_m: float) -> Array:
    """Body points (7, 3) for pose-only observations: the origin and ±r along x, y, z."""
    return np.vstack([np.zeros(3), radius_m * np.eye(3), -radius_m * np.eye(3)])


def right_jacobian(w: ArrayLike) -> Array:
    """SO(3) right Jacobian (..., 3, 3): ``exp(w + δ) ≈ exp(w) exp(J_r(w) δ)``."""
    w = np.asarray(w, dtype=float)
    th2 = np.einsum("...i,...i->...", w, w)
    th = np.sqrt(th2)
    small = th < 1e-5
    t = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(t)) / (t * t))
    b = np.where(small, 1.0 / 6.0 - th2 / 120.0, (t - np.sin(t)) / (t * t * t))
    K = skew(w)
    return np.eye(3) - a[..., None, None] * K + b[..., None, None] * (K @ K)


def check_motion(T_R_EE: ArrayLike, settings: FrameSettings | None = None) -> None:
    """Raise :class:`DegenerateMotionError` if the robot poses cannot determine the frames.

    The reasons: too few distinct poses; rotations too small (the largest rotation from the
    mean orientation below ``min_rotation_deg``); every rotation about one axis (the second
    singular value of the rotation vectors below ``min_axis_spread`` of the first — e.g. a J1
    sweep alone, or J4 and J6 with J5 = 0), which leaves the rotation about that axis and the
    offset along it undetermined.
    """
    s = settings or FrameSettings()
    T = check_poses(T_R_EE, "T_R_EE", stack=True)
    T = T[np.isfinite(T).all(axis=(1, 2))]
    key = np.unique(np.round(T[:, :3, :].reshape(len(T), -1), 6), axis=0)
    if len(key) < s.min_observations:
        raise DegenerateMotionError(f"only {len(key)} distinct robot poses (at least "
                                    f"{s.min_observations} needed)")
    largest, ratio, axis = rotation_spread(T[:, :3, :3])
    if np.degrees(largest) < s.min_rotation_deg:
        raise DegenerateMotionError(
            f"the flange rotates by at most {np.degrees(largest):.1f} deg from its mean "
            f"orientation (at least {s.min_rotation_deg:g} deg needed); add wrist rotations")
    if ratio < s.min_axis_spread:
        raise DegenerateMotionError(
            "all flange rotations are about one axis "
            f"({np.round(axis, 3).tolist()} in the robot frame; spread ratio {ratio:.3f} < "
            f"{s.min_axis_spread:g}): the rotation about that axis cannot be separated between "
            "T_R_OT and T_EE_HS; add rotations about a second axis (e.g. J5 as well as J4/J6)")


def _predict(params: Array, RZ0: Array, RX0: Array, A: Array, P: Array
             ) -> tuple[Array, Array, Array, Array, Array, Array]:
    """Predicted markers y (N, K, 3) and the pieces of the Jacobian."""
    wZ, tZ, wX, tX = params[0:3], params[3:6], params[6:9], params[9:12]
    RZ = RZ0 @ exp_so3(wZ)
    RX = RX0 @ exp_so3(wX)
    RA, tA = A[:, :3, :3], A[:, :3, 3]
    xb = P @ RX.T + tX                                   # (K, 3) markers in EE
    u = np.einsum("nij,kj->nki", RA, xb) + tA[:, None]   # (N, K, 3) in R
    d = u - tZ
    y = d @ RZ                                           # R_Zᵀ d, row-vector form
    return y, RZ, RX, d, xb, RA


def _jacobian(params: Array, RZ0: Array, RX0: Array, A: Array, P: Array, RZ: Array,
              RX: Array, d: Array, RA: Array) -> Array:
    """∂y/∂params (N, K, 3, 12) for ``y = R_Zᵀ (R_A (R_X p + t_X) + t_A − t_Z)``."""
    wZ, wX = params[0:3], params[6:9]
    N, K = d.shape[:2]
    J = np.empty((N, K, 3, 12))
    RZt = RZ.T
    # y = exp(-wZ) v with v = R_Z0ᵀ d  ->  dy/dwZ = C skew(v) J_r(-wZ), C = R_Zᵀ R_Z0;
    # C skew(v) = skew(C v) C and C v = y, so dy/dwZ = skew(y) (C J_r(-wZ)) = y × columns
    y = d @ RZ
    M0 = (RZt @ RZ0) @ right_jacobian(-wZ)
    J[..., 0:3] = np.swapaxes(np.cross(y[:, :, None, :], M0.T[None, None]), -1, -2)
    J[..., 3:6] = -RZt
    M = RZt @ RA                                         # (N, 3, 3) R_Zᵀ R_A
    J[..., 9:12] = M[:, None]
    # x = R_X0 exp(wX) p  ->  dx/dwX = -R_X skew(p) J_r(wX)
    dx = -(RX @ skew(P)) @ right_jacobian(wX)            # (K, 3, 3)
    J[..., 6:9] = M[:, None] @ dx[None]
    return J


def identify_frames(T_R_EE: ArrayLike, *, T_OT_HS: ArrayLike | None = None,
                    markers_OT: ArrayLike | None = None, markers_HS: ArrayLike | None = None,
                    settings: FrameSettings | None = None, q: ArrayLike | None = None,
                    model=None) -> FrameIdentification:
    """Identify ``T_R_OT`` and ``T_EE_HS`` from N observations.

    ``T_R_EE`` (N, 4, 4): robot FK at each observation (m). Either ``T_OT_HS`` (N, 4, 4), the
    tracked hemisphere poses, or ``markers_OT`` (N, K, 3) tracked markers (m, NaN where missing)
    with ``markers_HS`` (K, 3) the body definition; both may be given (markers are then the
    residuals, poses only the start). Observations may repeat a robot pose (every tracker frame
    of a station). Raises :class:`DegenerateMotionError` when the motion cannot determine the
    frames and :class:`CalibrationError` for unusable input; a fit that fails a threshold is
    returned with ``accepted=False`` and its reasons.

    With ``settings.joint_offsets`` (and the joints ``q`` (N, 6) rad URDF that gave ``T_R_EE``,
    ``model`` the robot), the zero offsets of those joints are estimated too — but only the ones
    the data determine to ``max_sigma_joint_offset_deg`` (predicted from the Jacobian at the
    frames-only solution); the others are reported as not identifiable and left at zero.
    """
    s = settings or FrameSettings()
    A = check_poses(T_R_EE, "T_R_EE", stack=True)
    n = len(A)
    if markers_OT is not None:
        if markers_HS is None:
            raise CalibrationError("markers_OT given without markers_HS (the body definition)")
        Y = np.asarray(markers_OT, dtype=float)
        P = np.asarray(markers_HS, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3 or Y.shape != (n, len(P), 3):
            raise CalibrationError(f"markers_OT: expected ({n}, {len(P)}, 3) for markers_HS "
                                   f"{P.shape}, got {Y.shape}")
        B = kabsch(P, Y).T if T_OT_HS is None else check_poses(T_OT_HS, "T_OT_HS", stack=True)
    elif T_OT_HS is not None:
        B = check_poses(T_OT_HS, "T_OT_HS", stack=True)
        P = virtual_points(s.virtual_point_radius_m)
        Y = np.einsum("nij,kj->nki", B[:, :3, :3], P) + B[:, None, :3, 3]
    else:
        raise CalibrationError("identify_frames needs T_OT_HS or markers_OT")
    if len(B) != n:
        raise CalibrationError(f"T_OT_HS: expected {n} poses (one per robot pose), got {len(B)}")
    good = np.isfinite(A).all(axis=(1, 2)) & np.isfinite(B).all(axis=(1, 2))
    check_motion(A[good], s)
    try:
        cf = fit_robot_world_hand_eye(A[good], B[good])
    except DegenerateFitError as exc:
        raise DegenerateMotionError(str(exc)) from exc

    RZ0, RX0 = cf.Z[:3, :3], cf.X[:3, :3]
    x0 = np.concatenate([np.zeros(3), cf.Z[:3, 3], np.zeros(3), cf.X[:3, 3]])
    use = np.isfinite(A).all(axis=(1, 2))
    A_u, Y_u = A[use], Y[use]
    seen = np.isfinite(Y_u).all(axis=-1)                 # (N, K)
    if seen.sum() < 12:
        raise CalibrationError(f"only {int(seen.sum())} tracked points; at least 12 needed")

    def fun(p: Array) -> Array:
        y = _predict(p, RZ0, RX0, A_u, P)[0]
        return (y - Y_u)[seen].ravel()

    def jac(p: Array) -> Array:
        _, RZ, RX, d, _, RA = _predict(p, RZ0, RX0, A_u, P)
        return _jacobian(p, RZ0, RX0, A_u, P, RZ, RX, d, RA)[seen].reshape(-1, 12)

    r0 = fun(x0)
    sol = least_squares(fun, x0, jac=jac, loss=s.loss, f_scale=s.loss_scale_m,
                        max_nfev=s.max_nfev, x_scale="jac", method="trf", tr_solver="lsmr")
    p = sol.x
    res = fun(p)
    J = jac(p)
    nfev = int(sol.nfev)
    offsets: dict[str, float] = {}
    offset_sigma: dict[str, float] = {}
    not_ident: dict[str, float] = {}
    if s.joint_offsets:
        if q is None:
            raise CalibrationError("joint offsets need the joints q (N, 6) of the robot poses")
        from humrep_lab.robot import fk, jacobian, m20ia

        model = model or m20ia()
        q_u = np.asarray(q, dtype=float)[use]
        cols = [j - 1 for j in s.joint_offsets]

        def jac_q(p: Array, dq: Array, idx: list[int]) -> Array:
            """∂y/∂(joint offsets) (M, len(idx)): R_Zᵀ (v_o,j + ω_j × u) at each point u."""
            A_q = fk(model, q_u + dq)
            _, RZ, _, d, _, _ = _predict(p[:12], RZ0, RX0, A_q, P)
            u = d + p[3:6]
            Jw = jacobian(model, q_u + dq, frame="world")            # (N, 6, 6)
            out = []
            for j in idx:
                du = Jw[:, None, :3, j] + np.cross(Jw[:, None, 3:, j], u)
                out.append((du @ RZ)[seen].ravel())
            return np.column_stack(out)

        def expand(v: Array, idx: list[int]) -> Array:
            dq = np.zeros(6)
            dq[idx] = v
            return dq

        Jfull = np.hstack([J, jac_q(p, np.zeros(6), cols)])
        s2 = float(res @ res) / max(len(res) - 12, 1)
        with np.errstate(divide="ignore"):
            pred = np.sqrt(s2) / _independent_norms(Jfull)[12:]
        keep = [c for c, sg in zip(cols, pred, strict=True)
                if np.degrees(sg) <= s.max_sigma_joint_offset_deg]
        not_ident = {f"J{c + 1}": float(sg) for c, sg in zip(cols, pred, strict=True)
                     if c not in keep}
        if keep:
            def fun_q(x: Array) -> Array:
                A_q = fk(model, q_u + expand(x[12:], keep))
                return (_predict(x[:12], RZ0, RX0, A_q, P)[0] - Y_u)[seen].ravel()

            def jac_qq(x: Array) -> Array:
                dq = expand(x[12:], keep)
                A_q = fk(model, q_u + dq)
                _, RZ, RX, d, _, RA = _predict(x[:12], RZ0, RX0, A_q, P)
                J12 = _jacobian(x[:12], RZ0, RX0, A_q, P, RZ, RX, d, RA)[seen].reshape(-1, 12)
                return np.hstack([J12, jac_q(x, dq, keep)])

            sol = least_squares(fun_q, np.concatenate([p, np.zeros(len(keep))]), jac=jac_qq,
                                loss=s.loss, f_scale=s.loss_scale_m, max_nfev=s.max_nfev,
                                x_scale="jac", method="trf", tr_solver="lsmr")
            nfev += int(sol.nfev)
            res, J = fun_q(sol.x), jac_qq(sol.x)
            p = sol.x[:12]
            offsets = {f"J{c + 1}": float(v) for c, v in zip(keep, sol.x[12:], strict=True)}
    T_R_OT = make_pose(RZ0 @ exp_so3(p[0:3]), p[3:6])
    T_EE_HS = make_pose(RX0 @ exp_so3(p[6:9]), p[9:12])
    _, sv, Vt = np.linalg.svd(J, full_matrices=False)
    names = (*PARAMETER_NAMES, *(f"{c}.offset" for c in offsets))
    weakest = names[int(np.argmax(np.abs(Vt[-1])))]
    dof = max(len(res) - J.shape[1], 1)
    cov_all = float(res @ res) / dof * np.linalg.pinv(J.T @ J)
    sig_all = np.sqrt(np.clip(np.diag(cov_all), 0.0, None))
    offset_sigma = {k: float(v) for k, v in zip(offsets, sig_all[12:], strict=True)}
    cov = cov_all[:12, :12]
    sigma = sig_all[:12]
    dist = np.linalg.norm(res.reshape(-1, 3), axis=1)
    per_obs = np.full(n, np.nan)
    d2 = np.zeros(seen.shape)
    d2[seen] = dist**2
    cnt = seen.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        per_obs[np.flatnonzero(use)] = np.sqrt(d2.sum(axis=1) / cnt)

    checks = {}
    for name, T in (("T_R_OT", T_R_OT), ("T_EE_HS", T_EE_HS)):
        R = T[:3, :3]
        checks[f"{name}.det_error"] = float(abs(np.linalg.det(R) - 1.0))
        checks[f"{name}.orthogonality_error"] = float(np.abs(R.T @ R - np.eye(3)).max())
    reasons = []
    rms = float(np.sqrt(np.mean(dist**2)))
    if rms > s.max_rms_m:
        reasons.append(f"marker residual RMS {rms * 1e3:.3f} mm > {s.max_rms_m * 1e3:g} mm")
    rep = _repeatability(A_u, Y_u, seen)
    ratio = rms / rep if rep > 0 else float("nan")
    if ratio > s.max_model_ratio:
        reasons.append(
            f"marker residuals are {ratio:.2f}x the tracker's scatter at rest "
            f"({rep * 1e3:.3f} mm): the model misses something (the robot's kinematics? "
            "identify joint offsets, FrameSettings.joint_offsets=(2, 3, 4, 5))")
    for name, k in (("T_R_OT", 0), ("T_EE_HS", 6)):
        st = float(np.linalg.norm(sigma[k + 3:k + 6]))
        sr = float(np.degrees(np.linalg.norm(sigma[k:k + 3])))
        if st > s.max_sigma_translation_m:
            reasons.append(f"{name} translation uncertainty {st * 1e3:.3f} mm > "
                           f"{s.max_sigma_translation_m * 1e3:g} mm")
        if sr > s.max_sigma_rotation_deg:
            reasons.append(f"{name} rotation uncertainty {sr:.4f} deg > "
                           f"{s.max_sigma_rotation_deg:g} deg")
    for key, val in checks.items():
        if not val <= s.rigid_tolerance:
            reasons.append(f"{key} {val:.2e} > {s.rigid_tolerance:g}")
    return FrameIdentification(
        T_R_OT=T_R_OT, T_EE_HS=T_EE_HS, rms_m=rms, max_m=float(dist.max()),
        observation_rms_m=per_obs, sigma=sigma, covariance=cov, singular_values=sv,
        condition=float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf"), weakest=weakest,
        closed_form=cf, closed_form_rms_m=float(np.sqrt(np.mean(r0**2) * 3)),
        n_observations=int(good.sum()), n_points=int(seen.sum()), nfev=nfev,
        checks=checks, accepted=not reasons, reasons=tuple(reasons), settings=s,
        repeatability_m=rep, model_ratio=ratio,
        joint_offsets=offsets, joint_offset_sigma=offset_sigma,
        joint_offsets_not_identifiable=not_ident)


def _independent_norms(J: Array) -> Array:
    """Per column, the norm of its part not explained by the other columns (least squares), so
    that ``sigma / norm`` is that parameter's standard deviation — infinite when the data
    cannot tell it from the others (a pseudo-inverse would hide that by returning 0)."""
    scale = np.linalg.norm(J, axis=0)
    Jn = J / np.where(scale > 0, scale, 1.0)
    out = np.empty(J.shape[1])
    for k in range(J.shape[1]):
        others = np.delete(Jn, k, axis=1)
        coef, *_ = np.linalg.lstsq(others, Jn[:, k], rcond=None)
        r = float(np.linalg.norm(Jn[:, k] - others @ coef))
        out[k] = r * scale[k] if r > 1e-9 else 0.0
    return out


def _repeatability(A: Array, Y: Array, seen: NDArray[np.bool_]) -> float:
    """Pooled marker scatter about each (robot pose, marker) mean, as a per-point 3D RMS with
    the degrees of freedom the means take (NaN when no pose was observed twice). This is the
    tracker's noise alone, whatever the model: the floor the model residual should reach."""
    _, g = np.unique(np.round(A[:, :3, :].reshape(len(A), -1), 9), axis=0,
                     return_inverse=True)
    g = np.asarray(g).ravel()
    G, K = int(g.max()) + 1 if len(g) else 0, Y.shape[1]
    cnt = np.zeros((G, K))
    tot = np.zeros((G, K, 3))
    Yz = np.where(seen[..., None], Y, 0.0)
    np.add.at(cnt, g, seen.astype(float))
    np.add.at(tot, g, Yz)
    mean = tot / np.maximum(cnt, 1)[..., None]
    dev = np.where(seen[..., None], Y - mean[g], 0.0)
    dof = float(seen.sum() - (cnt > 0).sum())
    if dof <= 0:
        return float("nan")
    return float(np.sqrt(np.sum(dev**2) / dof))


def frame_errors(T_est: ArrayLike, T_true: ArrayLike) -> tuple[float, float]:
    """(translation error m, rotation error rad) of an estimated pose against a reference.

    For tests, benchmarks and the ``--sim`` report only: the estimator never calls it."""
    E = inv(np.asarray(T_true, dtype=float)) @ np.asarray(T_est, dtype=float)
    return (float(np.linalg.norm(np.asarray(T_est)[:3, 3] - np.asarray(T_true)[:3, 3])),
            float(np.linalg.norm(log_so3(E[:3, :3]))))
