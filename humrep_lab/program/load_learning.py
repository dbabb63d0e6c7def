"""The loads' rows of the norm-optimal update: how the interface loads that verification
computes change with each waypoint of the program.

The refinement's norm-optimal update (``program/ilc.py``) learns from joint errors. The study's
load goals are different: the interface loads (axial force, bending and torsional moments) are
Newton-Euler of the humerus, dominated by its accelerations, and a joint-space weighting does
not know which combination of joint accelerations makes a load's peak (the torsional moment's
is a rotation about the humerus' own axis, several joints at once). With
``RefineSettings.ilc_load_weight`` > 0 the update also minimises the loads' error on every
compared frame, each load over its goal (10 %) times its span, so that the rows weigh as the
goal does.

The loads are not linear in the joints, but for the small change one iteration makes they are
close to it: the operator ``∂ loads(frame r) / ∂ waypoint(k, j)`` is taken by forward
differences through the verification's own computation of a run's loads
(:class:`LoadPipeline`: joints → humerus poses in the lab → the low-pass on the run's uniform
clock → loads on that clock → taken at the compared frames), applied to the run plus
``h · φ_k`` (the planner model's waypoint basis, ``ilc.waypoint_basis``): the same
linearisation the joint rows make, carried through the loads. A waypoint moves the motion only
near its segment, so each column is computed on a window of the run around it.

Where it is used: in the virtual iterations (``RefineSettings.virtual_load_weight``), where
the run is the identified model's and the joints' operator (the planner's basis with the
filter length fitted to the runs) is close to it; after robot runs, where the operator is
further from the plant, it did worse (README, refinement).

The loads are computed on the uniform grid the update works on (the ITP period; a model's
runs are on it, a robot's joint stream is resampled onto it), verification on the run's own
samples: the same when the run is uniform on that period. Like the joints' rows, the rows
compare at the verification's offset and ignore a clock-drift rate it may fit (≤ 0.05 %,
≤ 2.5 ms over a 5 s trial).

Units: s, URDF rad; loads in N and N·m. Nothing here reads a plant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from humrep_lab.verify.kinetics import Loads, ProsthesisModel

Array = NDArray[np.float64]

LOAD_NAMES = ("axial_force", "bending_moment", "torsional_moment")
"""The loads with goals, in the order of the rows' last axis."""


@dataclass(frozen=True, eq=False)
class LoadPipeline:
    """What verification does to an achieved joint record to get its loads: the mapping's
    ``T_R_MC`` (lab in the robot base) and tool frame ``T_EE_H`` (humerus in the flange), the
    verification's low-pass (``cutoff_hz`` None: none; ``order``), the prosthesis model and
    the robot model (None: ``m20ia()``)."""

    T_R_MC: Array
    T_EE_H: Array
    prosthesis: ProsthesisModel
    cutoff_hz: float | None
    order: int
    robot: object | None = None

    def loads(self, t: Array, q: Array, tau: Array) -> Array:
        """Loads (R, 3) [axial N, bending N·m, torsion N·m] at the run-clock times ``tau`` (R,)
        of the joints ``q`` (M, 6) URDF rad on the uniform run clock ``t`` (M,): computed on
        that clock, then interpolated (as ``verify_kinetics.verification_loads`` does)."""
        return self.loads_batch(t, q[None], tau)[0]

    def loads_batch(self, t: Array, Q: Array, tau: Array, reference: Array | None = None
                    ) -> Array:
        """:meth:`loads` (V, R, 3) of V joint records ``Q`` (V, M, 6) on one clock, in one
        forward-kinematics and one filter call. ``reference`` (4, 4): the pose the low-pass
        takes its signals relative to (None: each record's first, as verification does); a
        window of a run keeps the run's chart with the run's first pose."""
        from humrep_lab.motion.smoothing import butterworth_poses
        from humrep_lab.verify.kinetics import interface_loads
        from humrep_lab.verify.signals import achieved_from_joints

        V, M = Q.shape[:2]
        T = achieved_from_joints(Q.reshape(V * M, 6), self.T_R_MC, self.T_EE_H,
                                 self.robot).reshape(V, M, 4, 4)
        if self.cutoff_hz is not None:
            T = butterworth_poses(T, 1.0 / float(np.median(np.diff(t))), self.cutoff_hz,
                                  self.order, reference)
        return np.stack([_stack(interface_loads(t, Tv, self.prosthesis).at(tau)) for Tv in T])

    def pose(self, q: Array) -> Array:
        """The humerus pose (4, 4) in the lab at the joints ``q`` (6,)."""
        from humrep_lab.verify.signals import achieved_from_joints

        return achieved_from_joints(np.asarray(q, dtype=float)[None], self.T_R_MC,
                                    self.T_EE_H, self.robot)[0]


@dataclass(frozen=True, eq=False)
class LoadTarget:
    """The desired loads a run is compared with and how a run's loads are computed:
    ``times`` (R,) s on the desired's recorded clock (the frames verification compares),
    ``loads`` (R, 3) there, ``spans`` (3,) the spans verification normalises the errors by."""

    pipeline: LoadPipeline
    times: Array
    loads: Array
    spans: Array

    @classmethod
    def from_verification(cls, result, prosthesis: ProsthesisModel, desired: Loads,
                          errors: dict, T_R_MC: Array, T_EE_H: Array,
                          robot: object | None = None) -> LoadTarget:
        """From one verification of a run (``verify_kinetics.verification_loads``' model,
        desired loads and errors): the same frames, loads, spans and low-pass."""
        s = result.settings
        pipe = LoadPipeline(T_R_MC=np.asarray(T_R_MC, dtype=float),
                            T_EE_H=np.asarray(T_EE_H, dtype=float), prosthesis=prosthesis,
                            cutoff_hz=s.cutoff_hz, order=s.order, robot=robot)
        spans = np.array([max(float(errors[n]["span"]), 1e-9) for n in LOAD_NAMES])
        return cls(pipeline=pipe, times=np.asarray(desired.times, dtype=float),
                   loads=_stack(desired), spans=spans)


def _stack(loads: Loads) -> Array:
    return np.stack([loads.scalar(n) for n in LOAD_NAMES], axis=1)


def load_operator(pipe: LoadPipeline, t: Array, q: Array, phi: Array, tau: Array,
                  free: NDArray[np.bool_], margin_s: float = 0.5, edge_s: float = 0.15,
                  h: float = 1e-4) -> Array:
    """``C`` (R, 3, K, 6): the change of the loads at ``tau`` (R,) (run clock) per rad of
    waypoint k's joint j, for the run ``q`` (M, 6) on the uniform clock ``t`` (M,) and the
    waypoint basis ``phi`` (M, K) on that clock; zero for fixed waypoints (``~free``).

    Each column is a forward difference of step ``h`` (rad), computed on the run's window
    ``margin_s`` around the waypoint's support (in the run's chart: the low-pass relative to
    the run's first pose, as on the whole run) for the frames at least ``edge_s`` inside the
    window (where the window's own filter edges have decayed; up to the run's ends where the
    window reaches them); beyond them the column is 0.
    On a synthetic run, 0.5 s and 0.15 s keep every column within 2 % of the whole run's
    difference (``tests/program/test_load_learning.py``); the response of an 8 Hz low-pass
    and the three-point derivatives to a waypoint reach about 0.3 s past its support."""
    K = phi.shape[1]
    C = np.zeros((len(tau), 3, K, 6))
    support = np.abs(phi) > 1e-9
    reference = pipe.pose(q[0])
    steps = np.concatenate([np.zeros((1, 6)), h * np.eye(6)])          # base, then each joint
    for k in np.flatnonzero(free):
        on = np.flatnonzero(support[:, k])
        if len(on) == 0:
            continue
        lo, hi = t[on[0]] - margin_s, t[on[-1]] + margin_s
        win = (t >= lo) & (t <= hi)
        # the window's own edges are artefacts; where it ends with the run, it is the run's
        first = lo + edge_s if lo > t[0] else t[0]
        last = hi - edge_s if hi < t[-1] else t[-1]
        rows = np.flatnonzero((tau >= first) & (tau <= last))
        if len(rows) == 0 or win.sum() < 20:
            continue
        Q = q[win][None] + steps[:, None, :] * phi[win, k][None, :, None]    # (7, Mw, 6)
        L = pipe.loads_batch(t[win], Q, tau[rows], reference)
        C[rows, :, k, :] = ((L[1:] - L[0]) / h).transpose(1, 2, 0)
    return C


def load_rows(target: LoadTarget, t: Array, q: Array, phi: Array, run_shift_s: float,
              free: NDArray[np.bool_], frame_weight: Array, weight: float, goal_percent: float,
              edge_s: float = 0.1) -> tuple[Array, Array, Array]:
    """The coupled rows (``ilc.norm_optimal_step``'s ``coupled``) of the loads' error:
    sensitivities (P, K, 6), residuals ``desired − achieved`` (P,) and weights (P,), P = 3 ×
    the target's frames that fall on the run ``q`` (M, 6) at uniform times ``t`` (M,) at
    least ``edge_s`` inside it. ``run_shift_s`` maps the target's recorded time to the run's
    clock (run = recorded + shift, the verification's alignment); ``frame_weight`` (R,) the
    per-frame weight (the peaks' bumps); each load's row weighs ``weight`` over
    (``goal_percent`` % of its span)²."""
    tf = target.times + run_shift_s
    inside = (tf >= t[0] + edge_s) & (tf <= t[-1] - edge_s)
    tf = tf[inside]
    C = load_operator(target.pipeline, t, q, phi, tf, free)
    resid = target.loads[inside] - target.pipeline.loads(t, q, tf)
    w = weight * np.asarray(frame_weight, dtype=float)[inside][:, None] \
        / (goal_percent / 100.0 * target.spans[None, :]) ** 2
    return C.reshape(-1, *C.shape[2:]), resid.reshape(-1), w.reshape(-1)


__all__ = ["LOAD_NAMES", "LoadPipeline", "LoadTarget", "load_operator", "load_rows"]
