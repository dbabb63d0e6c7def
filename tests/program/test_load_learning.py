"""The loads' rows of the norm-optimal update: the coupled solve against a dense least-squares
reference, the load pipeline against the verification it stands for, the windowed operator
against differences of the whole run, and a step with load rows against one without."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.motion.trajectory import Trajectory
from humrep_lab.program.ilc import norm_optimal_step, schedule_of_run, waypoint_basis
from humrep_lab.program.load_learning import LOAD_NAMES, LoadTarget, load_operator
from humrep_lab.program.motion_program import build_program, to_tp
from humrep_lab.program.refine import Desired, verify_run
from humrep_lab.robot import fk, m20ia
from instruments.fanuc.controller_model import simulate
from tests.program.test_motion_program import T_EE_H, mapped

MODEL = m20ia()


def _dense_reference(blocks, free, lam, mu, C, r, w):
    """Δ by least squares on the stacked, square-root-weighted system (no normal equations)."""
    f = np.flatnonzero(free)
    K, J, n = len(free), C.shape[2], len(f)
    H = sum(G.T @ (wb[:, None] * G) for G, _, wb in blocks)
    s = float(np.mean(np.diag(H[np.ix_(f, f)])))
    rows, rhs = [], []
    for G, E, wb in blocks:
        for j in range(J):
            A = np.zeros((len(wb), n * J))
            A[:, j * n:(j + 1) * n] = np.sqrt(wb)[:, None] * G[:, f]
            rows.append(A)
            rhs.append(np.sqrt(wb) * E[:, j])
    D = np.diff(np.eye(n), axis=0)
    for j in range(J):
        for M, g in ((np.eye(n), lam), (D, mu)):
            A = np.zeros((len(M), n * J))
            A[:, j * n:(j + 1) * n] = np.sqrt(g * s) * M
            rows.append(A)
            rhs.append(np.zeros(len(M)))
    A = np.zeros((len(r), n * J))                  # unknown j·n + i is Δ[f[i], j]
    for p in range(len(r)):
        for j in range(J):
            for i, k in enumerate(f):
                A[p, j * n + i] = np.sqrt(w[p]) * C[p, k, j]
    rows.append(A)
    rhs.append(np.sqrt(w) * r)
    x = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    out = np.zeros((K, J))
    out[f] = x.reshape(J, n).T
    return out


def test_coupled_rows_solve_the_stated_least_squares_problem():
    rng = np.random.default_rng(3)
    K, J, P = 9, 6, 40
    blocks = [(rng.normal(size=(30, K)), rng.normal(size=(30, J)), rng.uniform(0.5, 2, 30)),
              (rng.normal(size=(30, K)), rng.normal(size=(30, J)), rng.uniform(0.5, 2, 30))]
    free = np.ones(K, dtype=bool)
    free[[0, -1]] = False
    C, r, w = rng.normal(size=(P, K, J)), rng.normal(size=P), rng.uniform(0.1, 5, P)
    got = norm_optimal_step(blocks, free, 0.3, 0.2, (C, r, w))
    want = _dense_reference(blocks, free, 0.3, 0.2, C, r, w)
    # both are exact solutions of a well-conditioned problem: rounding only
    np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-10)
    assert np.all(got[[0, -1]] == 0.0)
    # rows of zero weight change nothing: the joints' own system
    np.testing.assert_allclose(norm_optimal_step(blocks, free, 0.3, 0.2, (C, r, 0 * w)),
                               norm_optimal_step(blocks, free, 0.3, 0.2), rtol=1e-9,
                               atol=1e-12)


def test_coupled_rows_must_match_the_waypoints_and_joints():
    from humrep_lab.errors import HumrepError

    blocks = [(np.ones((4, 5)), np.ones((4, 6)), np.ones(4))]
    with pytest.raises(HumrepError, match="coupled rows"):
        norm_optimal_step(blocks, np.ones(5, dtype=bool), 0.1, 0.0,
                          (np.ones((3, 4, 6)), np.ones(3), np.ones(3)))


@pytest.fixture(scope="module")
def run():
    """A synthetic jumping-jack-like trial, its program and the planner model's run of it."""
    t, q = mapped(500)
    L = 0.3
    trial = Trajectory(times=t, T_lab_humerus=fk(MODEL, q, T_EE_H), activity="JJ",
                       source="synthetic", humerus_length=L)
    desired = Desired(times=t, q=q, T_EE_H=T_EE_H, humerus_length=L)
    mp = build_program(t, q, T_EE_H, L, "LOADS_TEST")
    r = simulate(to_tp(mp)[0])
    v = verify_run(trial, np.eye(4), desired, r.times, r.q)
    target = LoadTarget.from_verification(v.result, v.prosthesis, v.desired_loads,
                                          v.load_errors, np.eye(4), T_EE_H)
    return trial, desired, mp, r, v, target


def test_the_pipeline_computes_a_runs_loads_as_verification_does(run):
    _trial, _desired, _mp, r, v, target = run
    np.testing.assert_array_equal(target.times, v.desired_loads.times)
    got = target.pipeline.loads(r.times, r.q, v.result.achieved_times)
    for i, name in enumerate(LOAD_NAMES):
        want = v.achieved_loads.scalar(name)
        # the same computation on the same samples: rounding only
        np.testing.assert_allclose(got[:, i], want, rtol=1e-9,
                                   atol=1e-9 * np.abs(want).max())
        np.testing.assert_allclose(target.loads[:, i], v.desired_loads.scalar(name))
        assert target.spans[i] == pytest.approx(v.load_errors[name]["span"])


def test_the_windowed_operator_is_the_whole_runs_difference(run):
    _trial, _desired, _mp, r, v, target = run
    pipe = target.pipeline
    t, q = r.times, r.q
    tau = v.result.achieved_times
    inner = (tau > t[0] + 0.2) & (tau < t[-1] - 0.2)
    tau = tau[inner]
    # the planner model's basis at its own schedule
    phi = waypoint_basis(t, *schedule_of_run(r))
    K = phi.shape[1]
    free = np.zeros(K, dtype=bool)
    picks = [K // 4, K // 2, 3 * K // 4]
    free[picks] = True
    C = load_operator(pipe, t, q, phi, tau, free)
    assert np.all(C[:, :, ~free, :] == 0.0)
    h = 1e-4
    base = pipe.loads(t, q, tau)
    for k in picks:
        for j in (0, 2, 4):
            qp = q.copy()
            qp[:, j] += h * phi[:, k]
            full = (pipe.loads(t, qp, tau) - base) / h
            col = C[:, :, k, j]
            # the window drops only the low-pass's tail beyond ±0.15 s of the waypoint's
            # support and re-references the filter at the window's first pose
            scale = np.abs(full).max(axis=0)
            assert np.all(np.abs(col - full).max(axis=0) <= 0.02 * scale + 1e-9)


def test_a_step_with_load_rows_lowers_every_loads_error_the_joint_rows_leave(run):
    """On the planner model itself (the operator exact for the joints, as on an identified
    model in the virtual iterations), one norm-optimal step from the same run with load rows
    leaves every load's nMAE lower than the step with joint rows alone."""
    import dataclasses

    from humrep_lab.program.refine import RefineSettings, RefineState, assess_run, norm_optimal_path
    from instruments.fanuc.controller_model import ControllerSettings

    trial, desired, mp, r, _v, _target = run
    planner = ControllerSettings()
    s = RefineSettings(ilc_load_weight=3.0, virtual_iterations=0)
    state = RefineState(min_segment_s=planner.min_segment_s)
    _, m = assess_run(trial, np.eye(4), desired, mp, r.times, r.q, state, s)
    assert state.load_target is not None
    nmae = {}
    for w in (0.0, 3.0):
        step = norm_optimal_path(desired, mp, m, dataclasses.replace(s, ilc_load_weight=w),
                                 planner=planner, peak_times_s=state.peak_times_s,
                                 load_target=state.load_target)
        p = dataclasses.replace(mp, q=mp.q + step)
        r2 = simulate(to_tp(p)[0], settings=planner)
        v2 = verify_run(trial, np.eye(4), desired, r2.times, r2.q)
        nmae[w] = np.array([v2.load_errors[n]["mae_pct"] for n in LOAD_NAMES])
    # measured 0.65-0.76 of the joints-only step's: the rows act on what they weigh
    assert np.all(nmae[3.0] < 0.9 * nmae[0.0]), nmae


def test_the_rows_compare_the_frames_verification_compares_on_a_shifted_clock(run):
    """The residuals the update starts from are verification's own load errors, frame by
    frame, also when the trial's clock does not start at 0 (the shift between recorded and
    run time)."""
    from humrep_lab.program.ilc import schedule_at
    from humrep_lab.program.load_learning import load_rows
    from humrep_lab.program.refine import RefineSettings, RefineState, assess_run

    trial, desired, mp, r, _v, _target = run
    shift = 1.7
    trial = trial.replace(times=trial.times + shift)
    desired = Desired(times=desired.times + shift, q=desired.q, T_EE_H=T_EE_H,
                      humerus_length=desired.humerus_length)
    mp = build_program(desired.times, desired.q, T_EE_H, desired.humerus_length, "LOADS_TEST")
    assert mp.times[0] == pytest.approx(shift)
    s = RefineSettings(ilc_load_weight=1.0, virtual_iterations=0)
    state = RefineState(min_segment_s=0.024)
    _, m = assess_run(trial, np.eye(4), desired, mp, r.times, r.q, state, s)
    target = state.load_target
    v = verify_run(trial, np.eye(4), desired, r.times, r.q)
    # as norm_optimal_path passes them: the run on its uniform grid, the verification's delay
    a, b = schedule_at(mp.times - mp.times[0] + m.compared_offset_s, 0.096)
    phi = waypoint_basis(r.times, a, b, 0.096)
    free = np.zeros(len(mp.q), dtype=bool)
    _, resid, _ = load_rows(target, r.times, r.q, phi, m.compared_offset_s - mp.times[0],
                            free, np.ones(len(target.times)), 1.0, 10.0)
    t_run = target.times + m.compared_offset_s - mp.times[0]
    inside = (t_run >= r.times[0] + 0.1) & (t_run <= r.times[-1] - 0.1)
    want = np.stack([v.desired_loads.scalar(n) - v.achieved_loads.scalar(n)
                     for n in LOAD_NAMES], axis=1)[inside]
    # the verification's offset is recorded to 1 µs: a load changes by less than 1e-4 of its
    # span in that time
    np.testing.assert_allclose(resid.reshape(-1, 3), want, rtol=0,
                               atol=1e-4 * target.spans.max())
