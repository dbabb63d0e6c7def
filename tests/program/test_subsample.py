"""Subsampling: exact agreement with the reference O(N^2) loop, zero chords, uniform pattern,
closed-form error reports, ITP quantization."""

from __future__ import annotations

import itertools
import math
import sys
from pathlib import Path

import numpy as np
import pytest

import humrep_lab.program.subsample as subsample_module
from humrep_lab.geometry import exp_so3, make_pose, rot_x, rot_z
from humrep_lab.program.subsample import (
    _chord_max,
    _chord_max_py,
    _RankedValues,
    _signal_table,
    error_summary,
    humerus_signals,
    path_errors,
    quantize_durations,
    removal_count,
    shape_errors,
    subsample,
    subsample_nonuniform,
    subsample_uniform,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from reference_subsample import candidate_errors, reference_subsample

L = 0.3


def reference(T: np.ndarray, keep: float = 0.2) -> np.ndarray:
    return reference_subsample(*humerus_signals(T, L), keep)


def smooth_motion(n: int, rng: np.random.Generator, noise: float = 0.0) -> np.ndarray:
    t = np.arange(n) / 200.0
    w = np.stack([1 - np.cos(5 * t), 0.2 * np.sin(3 * t), 0.1 * np.sin(7 * t)], 1)
    p = np.stack([0.15 * np.sin(5 * t), 0.05 * np.sin(9 * t), 0.1 * np.cos(5 * t)], 1)
    w += np.radians(noise) * rng.normal(size=w.shape)
    p += 1e-3 * noise * rng.normal(size=p.shape)
    return make_pose(exp_so3(w), p)


def polyline(corners: list[list[float]], steps: int, R: np.ndarray | None = None) -> np.ndarray:
    """Straight pieces through exactly representable points (many errors are exactly 0)."""
    pts = [np.asarray(corners[0], float)]
    for a, b in itertools.pairwise(corners):
        a, b = np.asarray(a, float), np.asarray(b, float)
        pts += [a + (b - a) * (k / steps) for k in range(1, steps + 1)]
    p = np.array(pts)
    return make_pose(np.broadcast_to(np.eye(3) if R is None else R, (len(p), 3, 3)), p)


# --- exact agreement with the reference -------------------------------------------------------
@pytest.mark.parametrize("keep", [0.2, 0.1, 0.35, 0.5])
def test_matches_reference_on_noisy_motion(rng, keep):
    T = smooth_motion(240, rng, noise=0.1)
    np.testing.assert_array_equal(subsample_nonuniform(T, L, keep), reference(T, keep))


def test_matches_reference_on_ties():
    """Piecewise-linear path with constant orientation: most candidate errors are exactly 0."""
    T = polyline([[0, 0, 0], [1, 0, 0], [1, 0.5, 0], [1, 0.5, 0.25], [0, 0.5, 0.25]], 16)
    E = candidate_errors(*humerus_signals(T, L), list(range(len(T))))
    assert np.sum(E[1:-1] == 0.0) > len(T)                     # many exact ties
    for keep in (0.2, 0.3):
        np.testing.assert_array_equal(subsample_nonuniform(T, L, keep), reference(T, keep))
    # rotating at a constant rate about a fixed axis, with the same straight pieces
    R = rot_z(np.linspace(0.0, 1.0, len(T)))
    T2 = T.copy()
    T2[:, :3, :3] = R
    np.testing.assert_array_equal(subsample_nonuniform(T2, L), reference(T2))


def test_matches_reference_on_real_data(cmu_jj):
    from humrep_lab.motion.io import read_trajectory
    from humrep_lab.motion.kinematics import resample

    tr = resample(read_trajectory(cmu_jj / "14_14.amc", side="right"),
                  200.0)
    T = tr.T_lab_humerus[tr.times - tr.times[0] <= 3.8 + 1e-9]
    np.testing.assert_array_equal(subsample_nonuniform(T, tr.humerus_length),
                                  reference_subsample(*humerus_signals(T, tr.humerus_length),
                                                      0.2))


def test_reference_mode_reproduces_nan_semantics(rng):
    """Standing still at both ends: the reference's NaN position errors, ranked as Matlab does."""
    T = smooth_motion(220, rng, noise=0.05)
    T[:50] = T[50]
    T[-40:] = T[-40]
    E = candidate_errors(*humerus_signals(T, L), list(range(len(T))))
    assert np.isnan(E[1:-1, 0]).sum() > 40 and not np.isnan(E[1:-1, 2]).any()
    np.testing.assert_array_equal(subsample_nonuniform(T, L, zero_chord="reference"),
                                  reference(T))


@pytest.mark.parametrize("block", [1, 2, 5])
def test_matches_reference_with_many_sorted_list_blocks(rng, monkeypatch, block):
    """Tiny blocks: the rank lists' splits, emptied blocks and cross-block moves all happen."""
    monkeypatch.setattr(subsample_module, "_BLOCK", block)
    T = smooth_motion(260, rng, noise=0.1)
    T[:40] = T[40]                                     # zero chords: NaN errors in "reference"
    T[:, :3, 3] = np.round(T[:, :3, 3] / 2e-3) * 2e-3  # coarse positions: many tied errors
    for keep in (0.2, 0.35):
        np.testing.assert_array_equal(subsample_nonuniform(T, L, keep, zero_chord="reference"),
                                      reference(T, keep))


def test_matches_reference_when_a_chord_closes_a_loop():
    """Back at the start point: a merged chord becomes zero-length (NaN in "reference" mode) for
    a candidate ranked by a position metric, which must then wait on its orientation rank."""
    T = polyline([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 0, 0], [1, 0, 0]], 8)
    T2 = T.copy()
    T2[:, :3, :3] = rot_z(np.linspace(0.0, 1.0, len(T)))
    for P in (T, T2):
        for keep in (0.1, 0.2):
            np.testing.assert_array_equal(subsample_nonuniform(P, L, keep, zero_chord="reference"),
                                          reference(P, keep))


def test_ranked_values_match_a_sorted_list(rng, monkeypatch):
    monkeypatch.setattr(subsample_module, "_BLOCK", 3)
    pool = [0.0, 0.0, 0.5, 1.0, 1.0, 1.0, 2.0, *rng.integers(0, 6, 30).tolist()]
    vals = [float(v) for v in pool]
    st = _RankedValues(vals)
    for _ in range(400):
        op = rng.integers(0, 3)
        if op == 0 or not vals:
            v = float(rng.integers(0, 8))
            st.add(v)
            vals.append(v)
        elif op == 1:
            v = vals.pop(int(rng.integers(len(vals))))
            st.remove(v)
        else:
            old = vals.pop(int(rng.integers(len(vals))))
            new = math.nan if rng.random() < 0.2 else float(rng.integers(0, 8))
            st.replace(old, new)
            if new == new:
                vals.append(new)
        s = sorted(vals)
        for v in set(vals):
            lt = sum(x < v for x in s)
            assert st.twice_rank(v) == lt + lt + s.count(v) + 1
    st.replace(math.nan, 3.0)                          # NaN old: only an insertion
    vals.append(3.0)
    assert st.twice_rank(3.0) == 2 * sum(x < 3.0 for x in vals) + vals.count(3.0) + 1


def test_kernels_are_bit_identical(rng):
    S = _signal_table(smooth_motion(120, rng, noise=0.2), L)
    s = rng.integers(0, 100, 40)
    e = s + rng.integers(2, 20, 40)
    vec = _chord_max(S, s, e, "reference")
    for j in range(len(s)):
        assert _chord_max_py(S.tolist(), int(s[j]), int(e[j]), True) == tuple(vec[j])
    P, D, Q = humerus_signals(smooth_motion(120, rng, noise=0.2), L)
    kept = sorted({0, 119, *rng.choice(np.arange(1, 119), 50, replace=False).tolist()})
    S = np.concatenate([P, D, Q], axis=1)
    ref = candidate_errors(P, D, Q, kept)
    ks = np.asarray(kept)
    np.testing.assert_array_equal(ref[1:-1], _chord_max(S, ks[:-2], ks[2:], "reference"))


# --- counts, ends, zero-length chords --------------------------------------------------------
@pytest.mark.parametrize("n", [12, 37, 100, 151])
def test_first_last_kept_and_count(rng, n):
    idx = subsample_nonuniform(smooth_motion(n, rng, 0.1), L)
    assert idx[0] == 0 and idx[-1] == n - 1 and np.all(np.diff(idx) > 0)
    assert len(idx) == n - math.floor(0.8 * n)


def test_removal_count_is_matlab_colon():
    assert removal_count(10, 0.2) == 8
    assert removal_count(10, 0.9) == 0        # 1 - 0.9 < 0.1 in binary: 1:0.9999999999999998
    assert removal_count(1000, 1.0) == 0
    with pytest.raises(ValueError, match="keep"):
        removal_count(10, 0.0)


def test_tiny_inputs_keep_their_ends(rng):
    for n in (1, 2, 3, 5):
        idx = subsample_nonuniform(smooth_motion(n, rng), L)
        assert idx[0] == 0 and idx[-1] == n - 1


def test_standing_still_gives_no_nan_and_collapses(rng):
    T = smooth_motion(300, rng, noise=0.05)
    T[:120] = T[120]                                   # the robot waits 0.6 s
    idx = subsample_nonuniform(T, L)
    assert not np.any((idx > 0) & (idx < 115))         # the still part is one segment
    e = shape_errors(T, L, idx)
    assert np.isfinite(e).all() and np.all(e[:115] == 0.0)
    T[:] = T[0]                                        # nothing moves at all
    idx = subsample_nonuniform(T, L)
    assert len(idx) == 60 and np.isfinite(shape_errors(T, L, idx)).all()


def test_invariant_to_the_fixed_frame(rng):
    T = smooth_motion(200, rng, noise=0.1)
    X = make_pose(exp_so3([0.3, -1.2, 0.7]), [1.2, -0.4, 0.8])
    i1, i2 = subsample_nonuniform(T, L), subsample_nonuniform(X @ T, L)
    np.testing.assert_array_equal(i1, i2)
    np.testing.assert_allclose(shape_errors(X @ T, L, i1), shape_errors(T, L, i1), atol=1e-9)


def test_bad_input():
    T = np.broadcast_to(np.eye(4), (5, 4, 4)).copy()
    with pytest.raises(ValueError, match="humerus_length"):
        subsample_nonuniform(T, 0.0)
    with pytest.raises(ValueError, match="zero_chord"):
        subsample_nonuniform(T, L, zero_chord="skip")
    T[2, 0, 3] = np.nan
    with pytest.raises(ValueError, match="finite"):
        subsample_nonuniform(T, L)
    with pytest.raises(ValueError, match=r"expected \(N, 4, 4\)"):
        subsample_nonuniform(np.eye(4), L)
    with pytest.raises(ValueError, match="indices"):
        shape_errors(np.broadcast_to(np.eye(4), (5, 4, 4)), L, [0, 2, 3])


# --- uniform pattern -------------------------------------------------------------------------
def test_uniform_pattern_examples():
    steps = np.diff(subsample_uniform(100, 5))
    assert steps[0] == 7 and steps[-1] == 7 and np.all(steps[1:-1] == 5)
    idx = subsample_uniform(101, 5)
    assert np.all(np.diff(idx) == 5) and idx[0] == 0 and idx[-1] == 100
    np.testing.assert_array_equal(subsample_uniform(9, 1), np.arange(9))
    for n in range(1, 40):                      # small n: still increasing, ends kept
        idx = subsample_uniform(n, 5)
        assert idx[0] == 0 and idx[-1] == n - 1 and np.all(np.diff(idx) > 0)


# --- error reports ---------------------------------------------------------------------------
def test_straight_line_has_zero_shape_and_path_error():
    n = 41
    t = np.arange(n) * 0.005
    p = np.outer(t, [0.5, -0.25, 0.125])
    T = make_pose(exp_so3(np.outer(t, [0.0, 0.0, 2.0])), p)         # constant rate about z
    idx = subsample_uniform(n, 5)
    np.testing.assert_allclose(shape_errors(T, L, idx), 0.0, atol=1e-12)
    np.testing.assert_allclose(path_errors(t, T, L, idx), 0.0, atol=1e-9)


def test_known_offsets():
    h, phi, th = 0.004, 0.1, 0.2
    R = np.stack([np.eye(3), rot_z(th) @ rot_x(phi), rot_z(2 * th)])
    p = np.array([[0.0, 0, 0], [0.01, h, 0], [0.02, 0, 0]])
    T = make_pose(R, p)
    e = shape_errors(T, L, [0, 2])
    np.testing.assert_allclose(e[1, 0], h, rtol=1e-12)              # distance to the chord line
    np.testing.assert_allclose(e[1, 2], np.degrees(phi), rtol=1e-9)  # rotation off the z chord
    assert np.all(e[[0, 2]] == 0.0)
    # distal chord: the distal points p - L z of frames 0 and 2 are 0.02 m apart along x
    z1 = T[1, :3, 2]
    d1 = p[1] - L * z1
    d0, d2 = p[0] - L * np.array([0, 0, 1.0]), p[2] - L * np.array([0, 0, 1.0])
    u = (d2 - d0) / np.linalg.norm(d2 - d0)
    v = d1 - d0
    np.testing.assert_allclose(e[1, 1], np.linalg.norm(v - v @ u * u), rtol=1e-9)
    t = np.array([0.0, 0.005, 0.01])
    pe = path_errors(t, T, L, [0, 2])
    np.testing.assert_allclose(pe[1, 0], h, rtol=1e-12)              # midpoint of the chord
    np.testing.assert_allclose(pe[1, 2], np.degrees(phi), rtol=1e-9)
    s = error_summary(pe, [0, 2])
    assert s["proximal_max_mm"] == pytest.approx(1e3 * h)
    assert s["orientation_rms_deg"] == pytest.approx(np.degrees(phi))


def test_zero_chord_point_policy_closed_form():
    """Chord ends at the same point and orientation: errors are distances/angles to that pose."""
    phi = 0.3
    R = np.stack([np.eye(3), rot_x(phi), np.eye(3)])
    p = np.array([[0.0, 0, 0], [0.0, 0.002, 0.0], [0.0, 0, 0]])
    e = shape_errors(make_pose(R, p), L, [0, 2])
    np.testing.assert_allclose(e[1], [0.002, np.linalg.norm(p[1] - L * rot_x(phi)[:, 2]
                                                              + L * np.array([0, 0, 1.0])),
                                      np.degrees(phi)], rtol=1e-9)


def test_shape_errors_miss_a_reversal_path_errors_do_not():
    T = polyline([[0, 0, 0], [1, 0, 0], [0.5, 0, 0]], 20)            # out and back on a line
    t = np.arange(len(T)) * 0.005
    idx = subsample_nonuniform(T, L)
    assert np.all(shape_errors(T, L, idx) == 0.0)
    assert path_errors(t, T, L, idx)[:, 0].max() > 0.1


def test_subsample_result(rng):
    T = smooth_motion(400, rng)
    t = np.arange(400) * 0.005
    non = subsample(t, T, L)
    uni = subsample(t, T, L, method="uniform")
    assert non.method == "nonuniform" and uni.method == "uniform"
    assert non.keep_fraction == pytest.approx(0.2) and abs(uni.keep_fraction - 0.2) < 0.01
    sn, su = non.errors.summary(), uni.errors.summary()
    assert set(sn) == set(su) and "path_distal_rms_mm" in sn
    assert all(np.isfinite(v) and v >= 0 for v in (*sn.values(), *su.values()))
    np.testing.assert_array_equal(non.errors.shape,
                                  shape_errors(T, L, non.indices))


# --- ITP quantization ------------------------------------------------------------------------
def test_quantize_durations_bounds(rng):
    d = rng.uniform(0.008, 0.06, 500)
    q = quantize_durations(d)
    assert np.all(q.ticks >= 1)
    np.testing.assert_allclose(q.durations_s, q.ticks * 0.008)
    assert q.max_time_error_s <= 0.004 + 1e-12
    assert abs(q.durations_s.sum() - d.sum()) <= 0.004 + 1e-12
    q = quantize_durations(np.full(8, 0.025))          # 25 ms: 3, 3, 3, 4, ... ticks
    assert q.ticks.tolist() == [3, 3, 3, 4, 3, 3, 3, 3]
    assert q.max_time_error_s <= 0.004 + 1e-12


def test_quantize_durations_short_segments_recover():
    d = np.r_[np.full(4, 0.005), np.full(20, 0.025)]    # neighbouring 5 ms frames kept
    q = quantize_durations(d)
    assert np.all(q.ticks >= 1)
    assert q.max_time_error_s > 0.004                    # forced by the 1-tick minimum ...
    assert abs(q.time_error_s[-1]) <= 0.004 + 1e-12      # ... and recovered
    with pytest.raises(ValueError, match="durations_s"):
        quantize_durations([0.01, -0.01])


def test_quantize_durations_respects_per_segment_minimum_durations():
    from humrep_lab.program.subsample import quantize_durations

    d = np.full(10, 0.020)                 # 20 ms segments on an 8 ms grid
    free = quantize_durations(d, 0.008)
    assert free.durations_s.min() < 0.020 - 1e-12          # error diffusion shortens some
    need = np.full(10, 0.0185)
    q = quantize_durations(d, 0.008, min_durations_s=need)
    assert np.all(q.durations_s >= need - 1e-12)           # never faster than needed
    np.testing.assert_allclose(q.durations_s / 0.008, np.round(q.durations_s / 0.008), atol=1e-9)
    assert q.durations_s.sum() >= d.sum() - 1e-12
    with pytest.raises(ValueError, match="min_durations_s"):
        quantize_durations(d, 0.008, min_durations_s=np.zeros(3))
