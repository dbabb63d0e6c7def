"""The refinement's learning operator (``program/ilc.py``) against the controller model it
linearises, and the norm-optimal update's convergence on a linear-filter plant at the rate the
theory gives."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from humrep_lab.errors import HumrepError
from humrep_lab.program.ilc import (
    FILTER_GRID_S,
    fit_filter_length,
    learning_matrix,
    norm_optimal_step,
    schedule_at,
    schedule_of_run,
    waypoint_basis,
)
from humrep_lab.program.motion_program import build_program, to_tp
from instruments.fanuc.controller_model import ControllerSettings, simulate
from tests.program.test_motion_program import T_EE_H, mapped

# the .LS file keeps joints to 1e-6 deg (FANUC convention); URDF θ3 = J3 + J2 sums two such
# roundings: a programmed waypoint is within 1e-6 deg of the intended one in every joint
ROUND_RAD = np.radians(1e-6)


@pytest.fixture(scope="module")
def program():
    t, q = mapped(500)
    return build_program(t, q, T_EE_H, 0.3, "ILC_TEST")


def _with(mp, q):
    return dataclasses.replace(mp, q=q)


def test_basis_is_the_controller_model(program):
    run = simulate(to_tp(program)[0])
    assert not run.warnings                      # no limit stretched a segment: linear regime
    a, b, tau = schedule_of_run(run)
    phi = waypoint_basis(run.times, a, b, tau)
    np.testing.assert_allclose(phi.sum(axis=1), 1.0, atol=1e-12)
    assert phi.min() >= -1e-12                   # later segments never lead earlier ones
    # the model sums K steps of joint differences: float rounding only
    bound = 64 * len(program.q) * np.finfo(float).eps * np.abs(run.targets_urdf).max()
    assert np.abs(phi @ run.targets_urdf - run.q).max() <= bound


def test_operator_predicts_the_response_to_a_waypoint_change(program):
    run = simulate(to_tp(program)[0])
    rng = np.random.default_rng(3)
    d = np.zeros_like(program.q)
    d[1:-1] = rng.normal(0.0, np.radians(0.1), (len(d) - 2, 6))
    run2 = simulate(to_tp(_with(program, program.q + d))[0])
    np.testing.assert_array_equal(run2.segment_command_s, run.segment_command_s)
    a, b, tau = schedule_of_run(run)
    predicted = waypoint_basis(run.times, a, b, tau) @ d
    # rows of the basis are >= 0 and sum to 1: each program's rounding moves the joints by
    # at most ROUND_RAD; two programs
    assert np.abs((run2.q - run.q) - predicted).max() <= 2 * ROUND_RAD + 1e-12
    assert np.abs(predicted).max() > 1e3 * ROUND_RAD       # the check is not vacuous


def test_schedule_at_places_the_filtered_corner_at_the_centres():
    # one corner: the filtered motion through waypoint 1 is symmetric about its centre
    centres = np.array([0.0, 0.2, 0.4])
    tau, gap = 0.096, 0.01
    a, b = schedule_at(centres, tau, gap)
    assert a[1] - b[0] == pytest.approx(gap)
    t = np.linspace(0.2 - 0.1, 0.2 + 0.1, 201)
    phi = waypoint_basis(t, a, b, tau)
    np.testing.assert_allclose(phi[:, 1], phi[::-1, 1], atol=1e-12)


def test_norm_optimal_update_converges_on_a_linear_filter_plant_at_the_theorys_rate(program):
    """Plant: the controller model with an 80 ms filter; learning operator: the planner's 96 ms
    filter on the plant run's schedule (what the refinement measures). Theory (module
    docstring of ilc.py): w_{k+1} = w_k + γ L (y − Φ_p w_k) exactly while nothing stretches,
    so the waypoint error contracts by M = I − γ L Φ_p per iteration."""
    plant = ControllerSettings(accel_time_s=0.080)
    run = simulate(to_tp(program)[0], settings=plant)
    a, b, _ = schedule_of_run(run)
    phi_p = waypoint_basis(run.times, a, b, plant.accel_time_s)
    phi_m = waypoint_basis(run.times, a, b, ControllerSettings().accel_time_s)
    K = len(program.q)
    free = np.ones(K, dtype=bool)
    free[[0, -1]] = False
    rng = np.random.default_rng(5)
    w_star = program.q.copy()      # a reachable target: the plant's response to other waypoints
    w_star[1:-1] += np.radians(0.5) * rng.standard_normal((K - 2, 6))
    y = phi_p @ w_star
    gamma, lam = 0.8, 0.05
    w_wt = np.ones(len(run.times))
    L = learning_matrix([(phi_m, w_wt)], free, lam)
    M = np.eye(K) - gamma * L @ phi_p
    rho = float(np.max(np.abs(np.linalg.eigvals(M[np.ix_(free, free)]))))
    assert rho < 1.0
    w = program.q.copy()
    w_theory = w.copy()
    errors, drift_bound = [], 0.0
    Mk = np.eye(K)
    for _k in range(6):
        r = simulate(to_tp(_with(program, w))[0], settings=plant)
        np.testing.assert_array_equal(r.segment_command_s, run.segment_command_s)
        e = y - r.q
        errors.append(np.linalg.norm(w - w_star))
        w = w + gamma * norm_optimal_step([(phi_m, e, w_wt)], free, lam)
        w_theory = w_theory + gamma * (L @ (y - phi_p @ w_theory))
        # each run's rounding (<= ROUND_RAD per joint of the output) enters once and then
        # contracts with M: bound by the infinity norms of the powers of M applied so far
        drift_bound += np.abs(gamma * L).sum(axis=1).max() * ROUND_RAD * np.abs(Mk).sum(
            axis=1).max()
        Mk = M @ Mk
        assert np.abs(w - w_theory).max() <= drift_bound + 1e-12
    # geometric: the error after 6 iterations as the theory's powers of M predict
    e0 = program.q - w_star
    predicted = np.linalg.norm(np.linalg.matrix_power(M, 5) @ e0)
    assert errors[-1] == pytest.approx(predicted, rel=1e-3, abs=1e-7)
    assert errors[-1] < 0.5 * errors[0]
    assert all(x1 < x0 for x0, x1 in itertools.pairwise(errors))


# -- the operator's filter length, fitted to a run (fit_filter_length) -----------------------
def _basis_run(tau: float, gap: float = 0.006):
    """A run that *is* the waypoint basis with filter ``tau``: hats at uneven centres."""
    rng = np.random.default_rng(11)
    centres = np.cumsum(np.r_[0.0, rng.uniform(0.03, 0.07, 40)])
    w = np.cumsum(rng.normal(0.0, 0.05, (len(centres), 6)), axis=0)
    t = np.arange(centres[0] - 0.2, centres[-1] + 0.3, 0.008)
    a, b = schedule_at(centres, tau, gap)
    return t, waypoint_basis(t, a, b, tau) @ w, w, centres


@pytest.mark.parametrize("tau", [0.0702, 0.0961, 0.1187])
def test_fit_filter_length_recovers_the_filter_of_a_basis_run(tau):
    t, q, w, centres = _basis_run(tau)
    est, res = fit_filter_length(t, q, w, centres, 0.006, np.ones(6))
    # the residual is V-shaped in tau (0 at the truth, linear in |Δτ| near it); the vertex of
    # the parabola through the grid's best three points is then within a quarter grid step
    # (h = 4 ms) of the V's apex: d - h d / (2 (h - |d|)) <= h / 4 for |d| <= h / 2
    h = float(FILTER_GRID_S[1] - FILTER_GRID_S[0])
    assert abs(est - tau) <= h / 4
    assert res < 1e-3 * np.abs(q - q.mean(axis=0)).max()     # the grid's best is near exact


def test_the_fitted_filter_ranks_simulated_plants_and_lands_near_their_constant():
    """On the controller model (corner cutting, ITP sampling, measured pass times smoothed by
    ``refine.schedule_centres``) the fit ranks plants by their filter and lands within 15 % of
    each constant (measured 0.97-0.98 at CNT overlap 1.0 and 1.06-1.09 at 0.85 here, 0.95-1.04
    on bench_refine's plants); the raw crossing times pulled it 8-20 % short."""
    from humrep_lab.program.refine import Desired, fit_operator_filter, measure

    dense = build_program(*mapped(500), T_EE_H, 0.3, "ILC_TEST")
    desired = Desired(*mapped(500), T_EE_H, 0.3)
    for scale in (1.0, 0.85):
        fitted = []
        for tau in (0.064, 0.096, 0.128):
            run = simulate(to_tp(dense)[0], settings=ControllerSettings(
                accel_time_s=tau, cnt_overlap_scale=scale))
            est = fit_operator_filter(dense, measure(desired, dense, run.times, run.q))
            fitted.append(est)
            assert 0.85 * tau <= est <= 1.15 * tau, (scale, tau, est)
        assert fitted[0] < fitted[1] < fitted[2]


def test_fit_filter_length_refuses_a_bad_grid():
    t, q, w, centres = _basis_run(0.096)
    with pytest.raises(HumrepError, match="grid"):
        fit_filter_length(t, q, w, centres, 0.0, np.ones(6), grid=[0.1, 0.05, 0.2])
