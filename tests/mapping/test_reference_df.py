"""The COBYLA baseline (benchmarks/reference_df.py) on a short synthetic humerus motion."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from humrep_lab.geometry import exp_so3, inv, log_so3, make_pose, rot_x
from humrep_lab.mapping.cost import ExponentialCost
from humrep_lab.robot import fk, m20ia, velocity_utilisation

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "reference_df.py"
DT = 0.005                      # 200 Hz
T_EE_H = make_pose(np.eye(3), [0.0, 0.0, 0.25])     # humerus head 0.25 m along tool0 z
WORKSPACE = ([0.6, -0.8, -0.5], [1.6, 0.8, 1.2])    # start flange box in base, m


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("reference_df", BENCH)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("reference_df", mod)
    spec.loader.exec_module(mod)
    return mod


rdf = _load()


def _humerus_motion(n: int = 40) -> np.ndarray:
    """A smooth 0.2 s humerus motion (N, 4, 4) in a z-up lab: 10° about a fixed oblique axis and
    a 4 cm translation, cosine-ramped; the shaft starts 8° from pointing straight down, so the
    robot home seed (flange down) is close but not feasible (it violates the no-tilt equality)."""
    t = np.arange(n) * DT
    s = 0.5 * (1.0 - np.cos(np.pi * t / t[-1]))
    axis = np.array([0.3, 1.0, 0.2]) / np.linalg.norm([0.3, 1.0, 0.2])
    R = rot_x(np.pi + np.radians(8.0)) @ exp_so3(np.radians(10.0) * s[:, None] * axis)
    p = np.array([0.3, 0.2, 1.1]) + s[:, None] * np.array([0.03, -0.02, 0.01])
    return make_pose(R, p)


@pytest.fixture(scope="module")
def solved() -> tuple[np.ndarray, object]:
    F = _humerus_motion()
    return F, rdf.solve_reference_df(F, DT, T_EE_H, rdf.default_seeds(), workspace=WORKSPACE)


def test_converges_and_tracks(solved) -> None:
    F, r = solved
    assert r.converged and r.feasible and r.within_tolerances and not r.champion_is_seed
    assert r.nlopt_result == 4                                  # XTOL_REACHED
    assert r.joints.shape == (len(F), 6)
    assert r.max_pos_err_mm < 0.01 and r.max_rot_err_deg < 1e-3
    assert r.tracking_error_s < 1e-3
    assert r.n_violations == 0 and r.n_evals > 0 and r.seconds > 0


def test_no_tilt_and_tracking_recomputed(solved) -> None:
    F, r = solved
    model = m20ia()
    X = fk(model, r.joints)
    S = F @ inv(T_EE_H)
    w = log_so3(S[0, :3, :3] @ X[0, :3, :3].T)                  # the reference's equalities 1, 2
    assert np.all(np.abs(w[:2]) <= 1e-3)
    np.testing.assert_allclose(r.no_tilt_residual, w[:2], atol=1e-12)
    T_base_lab = X[0] @ inv(S[0])                               # implied map: yaw + translation
    assert abs(T_base_lab[2, 2] - 1.0) < 1e-6
    H = X @ T_EE_H                                              # humerus relative motion
    D, A = inv(F[0]) @ F, inv(H[0]) @ H
    pos = np.linalg.norm(A[:, :3, 3] - D[:, :3, 3], axis=1).max() * 1e3
    assert pos == pytest.approx(r.max_pos_err_mm, rel=1e-9, abs=1e-12)


def test_reported_utilisation_and_cost(solved) -> None:
    _, r = solved
    model = m20ia()
    qd = np.diff(r.joints, axis=0) / DT
    np.testing.assert_allclose(r.max_vel_utilisation,
                               velocity_utilisation(qd, model.limits).max(axis=0), rtol=1e-12)
    u = np.abs(qd) / model.chain.velocity
    np.testing.assert_allclose(r.max_vel_utilisation_urdf, u.max(axis=0), rtol=1e-12)
    assert r.cost == pytest.approx(float(ExponentialCost()(u).sum()), rel=1e-12)
    assert np.all(r.joints >= model.chain.lower - 1e-3)
    assert np.all(r.joints <= model.chain.upper + 1e-3)


def test_problem_structure_and_backends_agree() -> None:
    F = _humerus_motion(12)
    model = m20ia()
    q0 = rdf.default_seeds()[0] + 0.05
    kw = dict(workspace=WORKSPACE, tol=1e-3, rot_tol=1e-3)
    pin_p = rdf._Problem(model, F, DT, T_EE_H, backend="pinocchio", **kw)
    np_p = rdf._Problem(model, F, DT, T_EE_H, backend="numpy", **kw)
    q_pin, obj, eq, ineq = pin_p.evaluate(q0)
    q_np = np_p.evaluate(q0)[0]
    np.testing.assert_allclose(q_pin, q_np, atol=1e-10)
    n = len(F)
    assert eq.shape == (3,) and ineq.shape == (6 * (n - 1) + 12 * n + 6,)   # m_nic of §4.4
    assert pin_p.evaluate(q0)[1] == obj and pin_p.n_derivations == 1        # cached
    # one resolved-rate step per frame, fed back to the absolute desired pose: the error is
    # second order in the per-frame motion (here ~1.4°/frame) and does not accumulate
    X = fk(model, q_pin)
    Xd = X[0] @ inv(F[0] @ inv(T_EE_H)) @ (F @ inv(T_EE_H))
    assert np.abs(X[:, :3, 3] - Xd[:, :3, 3]).max() < 1e-4


def test_seed_choice_is_best_initial_fitness() -> None:
    F = _humerus_motion(12)
    seeds = rdf.default_seeds()
    prob = rdf._Problem(m20ia(), F, DT, T_EE_H, WORKSPACE, 1e-3, 1e-3, "pinocchio")
    keys = [prob.rank_key(s) for s in seeds]
    r = rdf.solve_reference_df(F, DT, T_EE_H, seeds, workspace=WORKSPACE, max_eval=1)
    assert keys[r.seed_index] == min(keys)          # pagmo: start from the best-ranked seed
    assert r.n_evals <= 1


def test_rejects_bad_input() -> None:
    F = _humerus_motion(5)
    with pytest.raises(ValueError, match="seeds"):
        rdf.solve_reference_df(F, DT, T_EE_H, np.full((1, 6), 10.0))
    with pytest.raises(ValueError, match="dt"):
        rdf.solve_reference_df(F, 0.0, T_EE_H)
    with pytest.raises(ValueError, match="at least 2"):
        rdf.solve_reference_df(F[:1], DT, T_EE_H)
