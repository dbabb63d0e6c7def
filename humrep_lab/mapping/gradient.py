"""Gradient-based refinement of a placement, with analytic derivatives.

The study used a gradient method (SNOPT) when the physical tool frame, digitized after
clamping, differed from the virtual one: starting from the previous optimum it re-converges in
a few iterations where a derivative-free search needs many more evaluations.

Derivatives: every frame is solved exactly by the IK, so the joint path q_i(x) is an implicit
function of the placement ``x = (yaw, tx, ty, tz)``. Moving the placement moves every desired
flange pose by a twist ``V_i = ∂(flange)/∂x`` (translation: a unit linear velocity; yaw: the
angular velocity e_z and the linear velocity e_z × (p_i − t) of the flange origin), so
``∂q_i/∂x = J(q_i)⁻¹ V_i`` with the world-aligned geometric Jacobian. Speeds, the cost and the
limits then differentiate through forward differences (sign of each speed for |·|).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from humrep_lab.mapping.evaluate import FlangeMotion, evaluate, flange_in_base
from humrep_lab.robot.kinematics import jacobian
from humrep_lab.robot.model import RobotModel

Array = NDArray[np.float64]
E_Z = np.array([0.0, 0.0, 1.0])


def placement_jacobian(model: RobotModel, q: Array, T_R_EE: Array, x: Array) -> Array:
    """``∂q/∂x`` (M, 6, 4) of exact-IK joint paths q (M, 6) w.r.t. the placement x (4,)."""
    J = jacobian(model, q, frame="local_world_aligned")             # (M, 6, 6)
    p = T_R_EE[:, :3, 3]
    V = np.zeros((len(q), 6, 4))
    V[:, :3, 0] = np.cross(E_Z, p - x[1:4])
    V[:, 3:, 0] = E_Z
    V[:, :3, 1:4] = np.eye(3)
    return np.linalg.solve(J, V)


@dataclass
class _State:
    x: Array
    f: float
    grad: Array
    g: Array            # inequality constraints, >= 0 when satisfied
    g_jac: Array


class GradientProblem:
    """Cost, constraints and their analytic gradients for one branch at one sampling."""

    def __init__(self, model: RobotModel, motion: FlangeMotion, branch: int, settings) -> None:
        self.model, self.motion, self.branch, self.s = model, motion, branch, settings
        self.evals = 0
        self._state: _State | None = None

    def state(self, x: Array) -> _State:
        x = np.asarray(x, dtype=float)
        if self._state is not None and np.array_equal(self._state.x, x):
            return self._state
        self.evals += 1
        s, lim = self.s, self.model.limits
        ev = evaluate(self.model, self.motion, x[None], s.cost, self.branch)
        q = ev.q[0, :, 0, :]
        T = flange_in_base(self.motion, x[None])[0]
        if not np.isfinite(q).all():
            n_c = (len(q) - 1) * 6 + 2 * len(q) * 6 + 6
            self._state = _State(x.copy(), 1e6, np.zeros(4), -np.ones(n_c), np.zeros((n_c, 4)))
            return self._state
        D = placement_jacobian(self.model, q, T, x)                  # (M, 6, 4)
        Df = D.copy()
        Df[:, 2] -= D[:, 1]                                          # FANUC J3 = θ3 - θ2
        jf = q.copy()
        jf[:, 2] -= q[:, 1]
        dt = self.motion.dt[:, None]
        dj = np.diff(jf, axis=0)
        dD = np.diff(Df, axis=0)                                     # (M-1, 6, 4)
        if lim.j3_velocity_on_urdf_too:
            dq3 = np.diff(q[:, 2])
            use_urdf = np.abs(dq3) > np.abs(dj[:, 2])
            dj[:, 2] = np.where(use_urdf, dq3, dj[:, 2])
            dD[:, 2] = np.where(use_urdf[:, None], np.diff(D[:, 2], axis=0), dD[:, 2])
        u = np.abs(dj) / dt / lim.velocity
        du = np.sign(dj)[..., None] * dD / (dt * lim.velocity)[..., None]   # (M-1, 6, 4)
        f = float(np.sum(s.cost(u)))
        grad = np.einsum("ij,ijk->k", s.cost.derivative(u), du)
        u_max = s.max_utilisation - s.utilisation_margin
        m_min = np.radians(s.position_margin_deg)
        p0 = T[0, :3, 3]
        dp0 = np.zeros((3, 4))
        dp0[:, 0] = np.cross(E_Z, p0 - x[1:4])
        dp0[:, 1:4] = np.eye(3)
        lo_box, hi_box = np.asarray(s.workspace.lower), np.asarray(s.workspace.upper)
        g = np.concatenate([(u_max - u).ravel(), (jf - lim.lower - m_min).ravel(),
                            (lim.upper - jf - m_min).ravel(), p0 - lo_box, hi_box - p0])
        g_jac = np.concatenate([-du.reshape(-1, 4), Df.reshape(-1, 4), -Df.reshape(-1, 4),
                                dp0, -dp0])
        self._state = _State(x.copy(), f, grad, g, g_jac)
        return self._state

    def solve(self, x0: Array, max_iter: int = 30, radius_m: float = 0.05,
              radius_rad: float = np.radians(10.0)) -> Array:
        """SLSQP from x0 within a box of ``radius_m``/``radius_rad`` around it (a refinement
        stays local); returns the end point if feasible and not worse, else x0 when it is
        feasible."""
        x0 = np.asarray(x0, float)
        r = np.array([radius_rad, radius_m, radius_m, radius_m])
        from scipy.optimize import minimize  # only here: 0.4 s of every `humrep map` start

        res = minimize(lambda x: self.state(x).f, x0, bounds=list(zip(x0 - r, x0 + r, strict=True)),
                       jac=lambda x: self.state(x).grad, method="SLSQP",
                       constraints=[{"type": "ineq", "fun": lambda x: self.state(x).g,
                                     "jac": lambda x: self.state(x).g_jac}],
                       options={"maxiter": max_iter, "ftol": 1e-6})
        x = np.asarray(res.x, dtype=float)
        start, end = self.state(np.asarray(x0, float)), self.state(x)
        ok_end = bool(np.all(end.g >= -1e-9)) and np.isfinite(end.f)
        ok_start = bool(np.all(start.g >= -1e-9))
        if ok_end and (not ok_start or end.f <= start.f):
            return x
        return np.asarray(x0, float) if ok_start else x
