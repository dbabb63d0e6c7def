"""Subsampling a humerus trajectory into robot waypoints (seed_pipeline.md §7, Aliaj 2020 S5).

A controller slows down on dense waypoints, so only a fraction ``keep`` of the frames (20 % by
default: about 25 ms spacing at 200 Hz, the study's choice) is programmed. Three signals are
derived from the humerus poses ``T_R_H`` (N, 4, 4), in any fixed frame (lab or robot base: every
error below is invariant to a fixed rigid change of frame):

* proximal: the origin (glenohumeral centre) relative to the first frame, ``p_i - p_0`` (m);
* distal:   ``proximal_i - L * z_i`` with ``z_i`` the shaft axis and ``L`` the humerus length (m);
* orientation: ``R_i R_0^T`` (active difference to the first frame), kept as unit quaternions.

Shape errors of a segment between kept frames s < e (§7.2), for every frame k with s < k < e:

* position: perpendicular distance of the point from the **infinite line** through the chord ends;
* orientation: ``err = 1 - (q . q_p)^2 = |r - (r.u) u|^2``, where ``q = (w, r)`` is the quaternion
  of ``R_k R_s^T`` and ``u`` the axis of ``R_e R_s^T``: the rotation left over after the best
  rotation about the chord's axis, reported as the angle ``2 asin(sqrt(err))`` in deg (the
  reference's ``acosd(1 - 2 err)`` without its round-off and complex values near 0).

:func:`subsample_nonuniform` repeats the reference's greedy step: remove the interior frame whose
removal gives the smallest **maximum of the three tied ranks** of the candidates' errors (each
candidate's error is the maximum over the frames its removal would merge), ties to the first
index, until ``floor((1 - keep) N)`` frames are gone. It returns the reference's selection exactly
(``benchmarks/reference_subsample.py`` re-implements the O(N^2) loop and the tests compare them),
but in near-linear time (a removal costs O(log N) rank queries; measured time exponent 1.1-1.3 on
this machine, memory effects included, against the reference's 2.0):

* a removal changes only its two neighbours' candidate errors; they alone are recomputed;
* each metric keeps its candidates' errors in a blocked sorted list, so a value's doubled tied
  rank ``#less + #less-or-equal + 1`` costs two bisections (four for a tied value);
* branch and bound over three lazy heaps, one per metric, keyed by the candidates' errors (not
  their ranks, which drift with every removal). A candidate waits in the heap of the metric of
  its largest rank, so a heap's top gives a lower bound of the scores in that heap (exact for
  most); popping the smallest bound while it can still beat the best exact score found gives
  the exact argmin, ties to the smallest index, after about 1.3 pops per removal (see
  ``_greedy``).

Zero-length chords (the robot standing still, e.g. padded ends) make the reference's position
error NaN (``u = 0 / 0``). By default (``zero_chord="point"``) the chord degenerates to its point:
the error is the distance from that point, and for an identity chord rotation the whole rotation
``R_k R_s^T`` counts. ``zero_chord="reference"`` keeps the reference's behaviour for comparison:
NaN errors are left out of their metric's ranking (Matlab ``tiedrank`` keeps NaN as NaN), the
score is the maximum of the remaining ranks (Matlab ``max`` ignores NaN), and an identity chord
rotation takes the axis ``[0, 0, 1]`` (``rotm2axang``'s singular branch).

:func:`subsample_uniform` is the reference's ``SubSampleUniform`` index pattern (§7.4).
:func:`shape_errors` gives every frame's shape error w.r.t. its segment (§7.5; kept frames 0);
:func:`path_errors` the time-parameterized error of the interpolated path (linear position, slerp
rotation between kept waypoints, at the original times). :func:`quantize_durations` rounds
segment durations to whole controller interpolation periods (ITP, 8 ms) by error diffusion.
"""

from __future__ import annotations

import heapq
import math
from bisect import bisect_left, bisect_right, insort
from dataclasses import dataclass, field
from itertools import accumulate
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from humrep_lab.geometry import check_poses, interpolate_poses, log_so3

Array = NDArray[np.float64]
Indices = NDArray[np.intp]
ZeroChord = Literal["point", "reference"]
Method = Literal["nonuniform", "uniform"]

DEFAULT_KEEP = 0.2
"""Kept fraction of frames (the study's 20 %: ~25 ms spacing at 200 Hz)."""
ITP_S = 0.008
"""FANUC controller interpolation period (s)."""

_ERROR_NAMES = ("proximal", "distal", "orientation")
_BLOCK = 1024  # sorted-list block length: insert/delete cost ~ O(block + log N)


# --------------------------------------------------------------------------------------------
# signals and per-frame error arithmetic
# --------------------------------------------------------------------------------------------
def humerus_signals(T_R_H: ArrayLike, humerus_length: float) -> tuple[Array, Array, Array]:
    """The reference's three subsampling signals (``extractComponents``, seed_pipeline.md §7.1).

    Returns ``proximal`` (N, 3) m, ``p_i - p_0``; ``distal`` (N, 3) m, ``proximal_i - L z_i``;
    and ``quat`` (N, 4), the unit quaternions ``[w, x, y, z]`` (w >= 0) of ``R_i R_0^T``.
    ``T_R_H`` is the humerus pose in any fixed frame; ``humerus_length`` L in m.
    """
    T = check_poses(T_R_H, "T_R_H", stack=True)
    if not np.isfinite(T).all():
        raise ValueError("T_R_H: expected finite poses (fill or drop missing frames first)")
    if not (math.isfinite(humerus_length) and humerus_length > 0):
        raise ValueError(f"humerus_length: expected a finite length > 0 m, got {humerus_length!r}")
    if len(T) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 4))
    proximal = T[:, :3, 3] - T[0, :3, 3]
    distal = proximal - humerus_length * T[:, :3, 2]
    R_rel = T[:, :3, :3] @ T[0, :3, :3].T
    quat = Rotation.from_matrix(R_rel).as_quat(scalar_first=True)
    quat *= np.where(quat[:, :1] < 0, -1.0, 1.0)
    return proximal, distal, quat


def _signal_table(T_R_H: ArrayLike, humerus_length: float) -> Array:
    """(N, 10) rows ``[proximal xyz, distal xyz, quat wxyz]`` (see :func:`humerus_signals`)."""
    return np.concatenate(humerus_signals(T_R_H, humerus_length), axis=1)


def _unit_chords(d: Array, fallback: Array) -> Array:
    """Rows of ``d`` (M, 3) divided by their norm; zero rows become ``fallback`` (3,)."""
    dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
    n2 = dx * dx + dy * dy + dz * dz
    zero = n2 == 0.0
    n = np.sqrt(np.where(zero, 1.0, n2))
    u = d / n[:, None]
    u[zero] = fallback
    return u


def _perp_sq(v: Array, u: Array) -> Array:
    """Squared distance of points ``v`` (M, 3) from the lines through 0 along unit ``u`` (M, 3).

    Written component by component (no reductions) so that the scalar kernel
    :func:`_chord_max_py` reproduces it bit for bit.
    """
    vx, vy, vz = v[:, 0], v[:, 1], v[:, 2]
    ux, uy, uz = u[:, 0], u[:, 1], u[:, 2]
    t = vx * ux + vy * uy + vz * uz
    ex, ey, ez = vx - t * ux, vy - t * uy, vz - t * uz
    return ex * ex + ey * ey + ez * ez


def _rel_vec(qk: Array, qs: Array) -> Array:
    """Vector part of ``q_k * conj(q_s)`` (quaternion of ``R_k R_s^T``), (M, 4) -> (M, 3)."""
    ws, xs, ys, zs = qs[:, 0], qs[:, 1], qs[:, 2], qs[:, 3]
    wk, xk, yk, zk = qk[:, 0], qk[:, 1], qk[:, 2], qk[:, 3]
    return np.stack([ws * xk - wk * xs - (yk * zs - zk * ys),
                     ws * yk - wk * ys - (zk * xs - xk * zs),
                     ws * zk - wk * zs - (xk * ys - yk * xs)], axis=1)


def _fallbacks(zero_chord: ZeroChord) -> tuple[Array, Array]:
    """Unit vectors used for a zero position chord and an identity chord rotation."""
    if zero_chord == "point":
        return np.zeros(3), np.zeros(3)          # distance to the point; the whole rotation
    if zero_chord == "reference":
        return np.full(3, np.nan), np.array([0.0, 0.0, 1.0])
    raise ValueError(f"zero_chord: expected 'point' or 'reference', got {zero_chord!r}")


def _segment_samples(S: Array, starts: Indices, ends: Indices,
                     zero_chord: ZeroChord) -> tuple[Indices, Indices, Array]:
    """Per-frame shape errors of frames strictly inside segments ``(starts[j], ends[j])``.

    Returns the frame indices k, their segment numbers j and (M, 3) errors ``[proximal
    distance^2 (m^2), distal distance^2 (m^2), orientation err (1 - (q.q_p)^2)]``.
    """
    starts = np.asarray(starts, dtype=np.intp)
    ends = np.asarray(ends, dtype=np.intp)
    counts = np.maximum(ends - starts - 1, 0)
    seg = np.repeat(np.arange(len(starts)), counts)
    first = np.cumsum(counts) - counts
    k = starts[seg] + 1 + (np.arange(len(seg)) - first[seg])
    pos_fb, rot_fb = _fallbacks(zero_chord)
    A, B, K = S[starts], S[ends], S[k]
    out = np.empty((len(k), 3))
    for m, c in enumerate((0, 3)):
        u = _unit_chords(B[:, c:c + 3] - A[:, c:c + 3], pos_fb)
        out[:, m] = _perp_sq(K[:, c:c + 3] - A[seg, c:c + 3], u[seg])
    u = _unit_chords(_rel_vec(B[:, 6:10], A[:, 6:10]), rot_fb)
    out[:, 2] = _perp_sq(_rel_vec(K[:, 6:10], A[seg, 6:10]), u[seg])
    return k, seg, out


def _chord_max(S: Array, starts: Indices, ends: Indices, zero_chord: ZeroChord) -> Array:
    """Candidate errors (M, 3): per segment the max over its inner frames of ``[proximal m,
    distal m, orientation err]`` (positions as distances; each segment needs an inner frame)."""
    counts = np.asarray(ends) - np.asarray(starts) - 1
    if len(counts) == 0:
        return np.zeros((0, 3))
    if np.any(counts < 1):
        raise ValueError("segments: every candidate segment needs an inner frame")
    _, _, e = _segment_samples(S, starts, ends, zero_chord)
    out = np.maximum.reduceat(e, np.cumsum(counts) - counts, axis=0)
    out[:, :2] = np.sqrt(out[:, :2])
    return out


def _chord_max_py(rows: list[list[float]], s: int, e: int,
                  ref: bool) -> tuple[float, float, float]:
    """Scalar twin of :func:`_chord_max` for one segment (same operations in the same order).

    One pass over the inner frames ``rows[s + 1:e]`` (rows of :func:`_signal_table`) for the
    three metrics.
    """
    sqrt = math.sqrt
    pxs, pys, pzs, dxs, dys, dzs, ws, xs, ys, zs = rows[s]
    B = rows[e]
    ax, ay, az = B[0] - pxs, B[1] - pys, B[2] - pzs
    n2 = ax * ax + ay * ay + az * az
    p_nan = ref and n2 == 0.0
    if n2 == 0.0:
        pux = puy = puz = 0.0
    else:
        n = sqrt(n2)
        pux, puy, puz = ax / n, ay / n, az / n
    ax, ay, az = B[3] - dxs, B[4] - dys, B[5] - dzs
    n2 = ax * ax + ay * ay + az * az
    d_nan = ref and n2 == 0.0
    if n2 == 0.0:
        dux = duy = duz = 0.0
    else:
        n = sqrt(n2)
        dux, duy, duz = ax / n, ay / n, az / n
    we, xe, ye, ze = B[6], B[7], B[8], B[9]
    ax = ws * xe - we * xs - (ye * zs - ze * ys)
    ay = ws * ye - we * ys - (ze * xs - xe * zs)
    az = ws * ze - we * zs - (xe * ys - ye * xs)
    n2 = ax * ax + ay * ay + az * az
    if n2 == 0.0:
        rux, ruy, ruz = (0.0, 0.0, 1.0) if ref else (0.0, 0.0, 0.0)
    else:
        n = sqrt(n2)
        rux, ruy, ruz = ax / n, ay / n, az / n
    bp = bd = br = 0.0
    for px, py, pz, dx, dy, dz, wk, xk, yk, zk in rows[s + 1:e]:
        vx, vy, vz = px - pxs, py - pys, pz - pzs
        t = vx * pux + vy * puy + vz * puz
        ex, ey, ez = vx - t * pux, vy - t * puy, vz - t * puz
        d2 = ex * ex + ey * ey + ez * ez
        if d2 > bp:
            bp = d2
        vx, vy, vz = dx - dxs, dy - dys, dz - dzs
        t = vx * dux + vy * duy + vz * duz
        ex, ey, ez = vx - t * dux, vy - t * duy, vz - t * duz
        d2 = ex * ex + ey * ey + ez * ez
        if d2 > bd:
            bd = d2
        vx = ws * xk - wk * xs - (yk * zs - zk * ys)
        vy = ws * yk - wk * ys - (zk * xs - xk * zs)
        vz = ws * zk - wk * zs - (xk * ys - yk * xs)
        t = vx * rux + vy * ruy + vz * ruz
        ex, ey, ez = vx - t * rux, vy - t * ruy, vz - t * ruz
        d2 = ex * ex + ey * ey + ez * ez
        if d2 > br:
            br = d2
    return (math.nan if p_nan else sqrt(bp)), (math.nan if d_nan else sqrt(bd)), br


# --------------------------------------------------------------------------------------------
# the greedy removal
# --------------------------------------------------------------------------------------------
def removal_count(n: int, keep: float) -> int:
    """Frames the reference removes from ``n``: ``floor((1 - keep) * n)`` in double precision.

    This is the trip count of Matlab's ``for i = 1:framesToRemove`` (for an integer start and
    unit step the colon operator floors the end value, without tolerance), e.g. 8 for n = 10,
    keep = 0.2 and 0 (not 1) for n = 10, keep = 0.9, since 1 - 0.9 < 0.1 in binary.
    """
    if not (0.0 < keep <= 1.0):
        raise ValueError(f"keep: expected a kept fraction in (0, 1], got {keep!r}")
    return max(0, math.floor((1.0 - keep) * n))


class _RankedValues:
    """A sorted multiset of floats in blocks (a minimal sorted list) with tied ranks.

    ``twice_rank(v)`` is ``2 * tiedrank`` of a value v present in the multiset:
    ``#(< v) + #(<= v) + 1``, an integer (Matlab ``tiedrank``: ties share their mean rank).
    """

    __slots__ = ("_blocks", "_maxes", "_offsets", "_total")

    def __init__(self, values: list[float]) -> None:
        values = sorted(values)
        self._blocks = [values[i:i + _BLOCK] for i in range(0, len(values), _BLOCK)]
        self._maxes = [b[-1] for b in self._blocks]
        self._offsets = list(accumulate(map(len, self._blocks), initial=0))
        self._total = len(values)

    def twice_rank(self, v: float) -> int:
        maxes = self._maxes
        j = bisect_left(maxes, v)
        if j == len(maxes):
            return 2 * self._total + 1
        blocks = self._blocks
        blk = blocks[j]
        p = bisect_left(blk, v)
        offsets = self._offsets
        if offsets is None:
            offsets = self._offsets = list(accumulate(map(len, blocks), initial=0))
        lt = offsets[j] + p
        if blk[p] == v:                       # v present and (the usual case) not tied
            q = p + 1
            if q < len(blk):
                if blk[q] != v:
                    return 2 * lt + 2
            elif j + 1 == len(maxes) or blocks[j + 1][0] != v:
                return 2 * lt + 2
        j = bisect_right(maxes, v, j)
        le = self._total if j == len(maxes) else offsets[j] + bisect_right(blocks[j], v)
        return lt + le + 1

    def add(self, v: float) -> None:
        blocks, maxes = self._blocks, self._maxes
        if not blocks:
            blocks.append([v])
            maxes.append(v)
        else:
            j = min(bisect_left(maxes, v), len(maxes) - 1)
            blk = blocks[j]
            insort(blk, v)
            maxes[j] = blk[-1]
            if len(blk) > 2 * _BLOCK:
                blocks[j:j + 1] = [blk[:_BLOCK], blk[_BLOCK:]]
                maxes[j:j + 1] = [blk[_BLOCK - 1], blk[-1]]
        self._total += 1
        self._offsets = None

    def remove(self, v: float) -> None:
        j = bisect_left(self._maxes, v)
        blk = self._blocks[j]
        del blk[bisect_left(blk, v)]
        if blk:
            self._maxes[j] = blk[-1]
        else:
            del self._blocks[j], self._maxes[j]
        self._total -= 1
        self._offsets = None

    def replace(self, old: float, new: float) -> None:
        """Remove ``old`` (present; NaN: nothing) and add ``new`` (NaN: nothing)."""
        if old == old:
            blocks, maxes = self._blocks, self._maxes
            j = bisect_left(maxes, old)
            blk = blocks[j]
            if (new == new and (j == 0 or maxes[j - 1] < new)
                    and (new <= maxes[j] or j + 1 == len(maxes))):
                del blk[bisect_left(blk, old)]  # new stays in old's block: offsets unchanged
                insort(blk, new)
                maxes[j] = blk[-1]
                return
            del blk[bisect_left(blk, old)]
            if blk:
                maxes[j] = blk[-1]
            else:
                del blocks[j], maxes[j]
            self._total -= 1
            self._offsets = None
        if new == new:
            self.add(new)


def _initial_ranks(err: list[list[float]], live: list[int]) -> NDArray[np.int64]:
    """Exact doubled tied ranks (3, M) of the candidates ``live`` per metric, 0 for NaN."""
    out = np.zeros((3, len(live)), dtype=np.int64)
    for m, col in enumerate(err):
        v = np.asarray(col)[live]
        nan = np.isnan(v)
        sv = np.sort(v[~nan])
        r2 = np.searchsorted(sv, v, "left") + np.searchsorted(sv, v, "right") + 1
        out[m] = np.where(nan, 0, r2)
    return out


_OTHERS = ((1, 2), (2, 0), (0, 1))


def _greedy(S: Array, n_remove: int, zero_chord: ZeroChord) -> Indices:
    """Kept indices after ``n_remove`` greedy removals (requires n_remove <= N - 2).

    Scores are ``2 * max tied rank`` (integers), exactly the reference's order, found by branch
    and bound over three lazy heaps, one per metric, keyed by the candidates' **errors** (fixed
    until a neighbour is removed) rather than their ranks (which drift with every removal). Each
    candidate waits in the heap of the metric that gave its largest rank when it was last
    ranked. A doubled rank increases with the error, so the top of a heap has the smallest
    current rank in that metric: a lower bound of the score (the max of the ranks) of every
    candidate in it, and exact for those still maxed by that metric. Popping the smallest
    ``(bound, index)`` of the three tops while it can still beat the best ``(score, index)``
    found gives the exact argmin (smallest score, then smallest index). A popped candidate is
    ranked in its other metrics only while it can still win, and goes back to the heap of its
    largest known rank (about 1.3 candidates popped per removal on the benchmark motion).
    """
    n = len(S)
    if n_remove == 0:
        return np.arange(n, dtype=np.intp)
    ref = zero_chord == "reference"
    inner = np.arange(1, n - 1)
    E = _chord_max(S, inner - 1, inner + 1, zero_chord)
    err: list[list[float]] = [[math.nan] * n for _ in range(3)]   # candidate errors per metric
    for m in range(3):
        err[m][1:n - 1] = E[:, m].tolist()
    sets = [_RankedValues([v for v in col[1:n - 1] if v == v]) for col in err]
    ranks = [st.twice_rank for st in sets]
    M = n + 1
    where = [-1] * n                  # the heap holding each candidate (-1: popped or removed)
    ids = list(range(1, n - 1))
    heaps: list[list[tuple[float, int]]] = [[], [], []]
    for i, g in zip(ids, _initial_ranks(err, ids).argmax(axis=0).tolist(), strict=True):
        where[i] = g
        heaps[g].append((err[g][i], i))
    for h in heaps:
        heapq.heapify(h)
    prev = list(range(-1, n - 1))
    nxt = list(range(1, n + 1))
    last = n - 1
    rows = S.tolist()
    pop, push = heapq.heappop, heapq.heappush
    never = (1 << 62) * M
    empty = 2 * never                  # the code of an empty heap's top: never popped
    err0, err1, err2 = err
    rank0, rank1, rank2 = ranks
    h0, h1, h2 = heaps
    st0, st1, st2 = sets
    for _ in range(n_remove):
        # the heaps' tops as ``bound * M + index`` (stale entries: moved, re-valued or removed)
        c0 = c1 = c2 = empty
        while h0:
            v, i = h0[0]
            if where[i] == 0 and err0[i] == v:
                c0 = rank0(v) * M + i
                break
            pop(h0)
        while h1:
            v, i = h1[0]
            if where[i] == 1 and err1[i] == v:
                c1 = rank1(v) * M + i
                break
            pop(h1)
        while h2:
            v, i = h2[0]
            if where[i] == 2 and err2[i] == v:
                c2 = rank2(v) * M + i
                break
            pop(h2)
        bk, best = never, n                # best score * M + best index
        seen: list[tuple[int, int]] = []   # popped candidates and the heap to put them back in
        while True:
            if c0 <= c1 and c0 <= c2:
                g, c = 0, c0
            elif c1 <= c2:
                g, c = 1, c1
            else:
                g, c = 2, c2
            if c > bk:
                break
            h = heaps[g]
            i = pop(h)[1]
            where[i] = -1
            sc, arg = c // M, g
            for m in _OTHERS[g]:
                x = err[m][i]
                if x == x:
                    r = ranks[m](x)
                    if r > sc:
                        sc, arg = r, m
                        if sc * M + i > bk:
                            break
            if sc * M + i < bk:
                bk, best = sc * M + i, i
            seen.append((i, arg))
            e, c = err[g], empty
            while h:
                v, j = h[0]
                if where[j] == g and e[j] == v:
                    c = ranks[g](v) * M + j
                    break
                pop(h)
            if g == 0:
                c0 = c
            elif g == 1:
                c1 = c
            else:
                c2 = c
        for i, m in seen:
            if i != best:
                where[i] = m
                push(heaps[m], (err[m][i], i))
        w = best
        a, b = prev[w], nxt[w]
        nxt[a], prev[b] = b, a
        x = err0[w]
        if x == x:
            st0.remove(x)
        x = err1[w]
        if x == x:
            st1.remove(x)
        st2.remove(err2[w])                # orientation errors are never NaN
        for c, s, e in ((a, prev[a], b), (b, a, nxt[b])):
            if c == 0 or c == last:
                continue
            new = n0, n1, n2 = _chord_max_py(rows, s, e, ref)
            st0.replace(err0[c], n0)
            st1.replace(err1[c], n1)
            st2.replace(err2[c], n2)
            err0[c], err1[c], err2[c] = new
            g = where[c]
            x = new[g]
            if x != x:
                g, x = 2, n2
            where[c] = g
            push(heaps[g], (x, c))
    kept = [0]
    while kept[-1] != last:
        kept.append(nxt[kept[-1]])
    return np.asarray(kept, dtype=np.intp)


def subsample_nonuniform(T_R_H: ArrayLike, humerus_length: float, keep: float = DEFAULT_KEEP,
                         *, zero_chord: ZeroChord = "point") -> Indices:
    """0-based kept frame indices of the reference's non-uniform subsampling (§7.3).

    ``T_R_H`` (N, 4, 4) humerus poses in any fixed frame, ``humerus_length`` in m, ``keep`` the
    kept fraction in (0, 1]. ``N - removal_count(N, keep)`` frames are kept, the first and the
    last always (the count is capped at ``N - 2``; the reference would then drop end frames).
    ``zero_chord`` chooses how zero-length chords are measured (module docstring).
    """
    S = _signal_table(T_R_H, humerus_length)
    _fallbacks(zero_chord)
    n_remove = min(removal_count(len(S), keep), max(len(S) - 2, 0))
    return _greedy(S, n_remove, zero_chord)


def subsample_uniform(n: int, every: int) -> Indices:
    """0-based indices of the reference's uniform pattern ``SubSampleUniform(n, every)`` (§7.4).

    Every ``every``-th frame, the first and last frames kept, and the remainder split between
    the first and the last step (left gets the larger half)::

        >>> np.diff(subsample_uniform(100, 5))[[0, 1, -2, -1]].tolist()
        [7, 5, 5, 7]
        >>> set(np.diff(subsample_uniform(101, 5)).tolist())
        {5}

    Where that pattern would not increase (n < 2 every + 2), the indices
    ``0, every, 2 every, ..., n - 1`` are returned instead.
    """
    if every < 1:
        raise ValueError(f"every: expected an integer >= 1, got {every!r}")
    if n < 1:
        raise ValueError(f"n: expected at least one frame, got {n!r}")
    if n <= 2:
        return np.arange(n, dtype=np.intp)
    rem = (n - 2 - (every - 1)) % every       # Python % = Matlab mod for every > 0
    left, right = (rem // 2, rem // 2) if rem % 2 == 0 else ((rem - 1) // 2 + 1, (rem - 1) // 2)
    second_last = n - every - right           # 1-based, as in the reference
    idx = [1, 1 + left + every]
    while idx[-1] < second_last - every:
        idx.append(idx[-1] + every)
    idx += [second_last, n]
    out = np.asarray(idx, dtype=np.intp) - 1
    if np.any(np.diff(out) <= 0) or out[0] != 0:
        out = np.unique(np.r_[np.arange(0, n, every), n - 1]).astype(np.intp)
    return out


# --------------------------------------------------------------------------------------------
# error report
# --------------------------------------------------------------------------------------------
def _check_indices(indices: ArrayLike, n: int) -> Indices:
    idx = np.asarray(indices)
    if idx.ndim != 1 or len(idx) < 1 or not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"indices: expected a 1-D array of integer frame indices, got "
                         f"{idx.dtype} {idx.shape}")
    if idx[0] != 0 or idx[-1] != n - 1 or np.any(np.diff(idx) <= 0):
        raise ValueError(f"indices: expected strictly increasing indices from 0 to {n - 1}")
    return idx.astype(np.intp)


def _twist_deg(err: Array) -> Array:
    return np.degrees(2.0 * np.arcsin(np.sqrt(np.clip(err, 0.0, 1.0))))


def shape_errors(T_R_H: ArrayLike, humerus_length: float, indices: ArrayLike, *,
                 zero_chord: ZeroChord = "point") -> Array:
    """Per-frame shape errors (N, 3) ``[proximal m, distal m, orientation deg]`` (§7.5).

    Frame k inside the segment of kept frames s < k < e gets its distance from the chord line
    of each position signal and the angle of its rotation left after the best rotation about the
    chord's axis; kept frames get 0 (``computeSubSamplingError``).
    """
    S = _signal_table(T_R_H, humerus_length)
    idx = _check_indices(indices, len(S))
    out = np.zeros((len(S), 3))
    k, _, e = _segment_samples(S, idx[:-1], idx[1:], zero_chord)
    out[k, :2] = np.sqrt(e[:, :2])
    out[k, 2] = _twist_deg(e[:, 2])
    return out


def path_errors(times: ArrayLike, T_R_H: ArrayLike, humerus_length: float,
                indices: ArrayLike) -> Array:
    """Time-parameterized errors (N, 3) ``[proximal m, distal m, rotation deg]``.

    The kept waypoints are interpolated at the original ``times`` (s, strictly increasing) with
    linear position and slerp rotation (``geometry.interpolate_poses``); each frame's error is the
    distance between interpolated and original humeral head centre (proximal) and distal point
    (``p - L z``), and the angle of ``R_interp^T R``. Kept frames get 0.
    """
    T = check_poses(T_R_H, "T_R_H", stack=True)
    t = np.asarray(times, dtype=float)
    if t.shape != (len(T),):
        raise ValueError(f"times: expected ({len(T)},), got {t.shape}")
    idx = _check_indices(indices, len(T))
    That = interpolate_poses(t[idx], T[idx], t)
    That[idx] = T[idx]
    return pose_errors(That, T, humerus_length)


def pose_errors(That: Array, T: Array, humerus_length: float) -> Array:
    """Errors (N, 3) ``[proximal m, distal m, rotation deg]`` of poses ``That`` against ``T``
    (both (N, 4, 4), humerus in one fixed frame): head-centre distance, distal-point (``p - L z``)
    distance and the angle of ``R_hat^T R``."""
    dp = That[:, :3, 3] - T[:, :3, 3]
    dd = dp - humerus_length * (That[:, :3, 2] - T[:, :3, 2])
    dR = log_so3(np.swapaxes(That[:, :3, :3], 1, 2) @ T[:, :3, :3])
    return np.stack([np.linalg.norm(dp, axis=1), np.linalg.norm(dd, axis=1),
                     np.degrees(np.linalg.norm(dR, axis=1))], axis=1)


def error_summary(errors: ArrayLike, indices: ArrayLike) -> dict[str, float]:
    """Max and RMS of per-frame errors (N, 3) ``[m, m, deg]`` in mm and deg.

    RMS is over the frames that are not kept (kept frames are 0 by construction; the reference's
    ``processAllSubsamplingErrors`` drops zeros for the same reason). Keys:
    ``{proximal,distal}_{max,rms}_mm``, ``orientation_{max,rms}_deg``.
    """
    e = np.asarray(errors, dtype=float)
    if e.ndim != 2 or e.shape[1] != 3:
        raise ValueError(f"errors: expected (N, 3), got {e.shape}")
    idx = _check_indices(indices, len(e))
    inner = np.ones(len(e), dtype=bool)
    inner[idx] = False
    out: dict[str, float] = {}
    for m, name in enumerate(_ERROR_NAMES):
        scale, unit = (1.0, "deg") if m == 2 else (1e3, "mm")
        col = scale * e[:, m]
        out[f"{name}_max_{unit}"] = float(col.max()) if len(col) else 0.0
        out[f"{name}_rms_{unit}"] = (float(np.sqrt(np.mean(col[inner] ** 2)))
                                     if inner.any() else 0.0)
    return out


@dataclass(frozen=True, eq=False)
class SubsampleErrors:
    """Per-frame subsampling errors, each (N, 3) ``[proximal m, distal m, orientation deg]``.

    ``shape``: the reference's shape-only errors (:func:`shape_errors`); ``path``: errors of the
    time-parameterized interpolated path (:func:`path_errors`).
    """

    shape: Array
    path: Array
    indices: Indices = field(repr=False)

    def summary(self) -> dict[str, float]:
        """:func:`error_summary` of both, keys prefixed ``shape_`` and ``path_``."""
        out = {f"shape_{k}": v for k, v in error_summary(self.shape, self.indices).items()}
        out.update({f"path_{k}": v for k, v in error_summary(self.path, self.indices).items()})
        return out


@dataclass(frozen=True, eq=False)
class SubsampleResult:
    """Kept waypoints of a trajectory: 0-based ``indices``, how they were chosen, their errors.

    ``keep_fraction`` is the achieved fraction ``len(indices) / N``.
    """

    indices: Indices
    method: Method
    keep_fraction: float
    errors: SubsampleErrors


def subsample(times: ArrayLike, T_R_H: ArrayLike, humerus_length: float, *,
              method: Method = "nonuniform", keep: float = DEFAULT_KEEP,
              zero_chord: ZeroChord = "point") -> SubsampleResult:
    """Choose waypoints and report their errors.

    ``method="nonuniform"``: :func:`subsample_nonuniform` with ``keep``; ``"uniform"``:
    :func:`subsample_uniform` with ``every = round(1 / keep)``. ``times`` in s (N,), ``T_R_H``
    (N, 4, 4) in any fixed frame, ``humerus_length`` in m.
    """
    T = check_poses(T_R_H, "T_R_H", stack=True)
    if method == "nonuniform":
        idx = subsample_nonuniform(T, humerus_length, keep, zero_chord=zero_chord)
    elif method == "uniform":
        removal_count(len(T), keep)  # validates keep
        idx = subsample_uniform(len(T), max(1, round(1.0 / keep)))
    else:
        raise ValueError(f"method: expected 'nonuniform' or 'uniform', got {method!r}")
    errors = SubsampleErrors(shape=shape_errors(T, humerus_length, idx, zero_chord=zero_chord),
                             path=path_errors(times, T, humerus_length, idx), indices=idx)
    return SubsampleResult(indices=idx, method=method, keep_fraction=len(idx) / len(T),
                           errors=errors)


# --------------------------------------------------------------------------------------------
# segment timing on the controller's interpolation grid
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class QuantizedDurations:
    """Segment durations rounded to whole interpolation periods.

    ``ticks`` (M,) int, ``durations_s = ticks * itp_s``; ``time_error_s`` (M,) is the error of
    each waypoint's programmed time, ``cumsum(durations_s) - cumsum(requested)``.
    """

    ticks: NDArray[np.int64]
    durations_s: Array
    itp_s: float
    time_error_s: Array

    @property
    def max_time_error_s(self) -> float:
        """Largest absolute waypoint timing error (s); at most ``itp_s / 2`` unless forced."""
        return float(np.abs(self.time_error_s).max()) if len(self.time_error_s) else 0.0


def quantize_durations(durations_s: ArrayLike, itp_s: float = ITP_S, *,
                       min_ticks: int = 1,
                       min_durations_s: ArrayLike | None = None) -> QuantizedDurations:
    """Round segment durations (s) to whole ITP ticks without drift (error diffusion).

    Waypoint k is programmed at ``round(C_k / itp) * itp`` with ``C_k`` the requested cumulative
    time, so every waypoint is within half a tick of its requested time and the total duration
    is preserved to half a tick. A segment is never shorter than ``min_ticks``; where requested
    durations are shorter than that (e.g. neighbouring 5 ms frames kept), the extra time is
    recovered by the following segments and the bound can be exceeded temporarily.
    ``min_durations_s`` (M,) raises each segment's floor to whole ticks at or above it (e.g. the
    time its joint motion needs at the speed limits), so rounding never makes a segment faster
    than allowed; time lost that way is recovered by later segments where they have slack.
    """
    d = np.asarray(durations_s, dtype=float)
    if d.ndim != 1 or not np.isfinite(d).all() or np.any(d < 0):
        raise ValueError("durations_s: expected a 1-D array of finite durations >= 0 s")
    if not (math.isfinite(itp_s) and itp_s > 0):
        raise ValueError(f"itp_s: expected a period > 0 s, got {itp_s!r}")
    target = np.cumsum(d) / itp_s
    floor = np.full(len(d), int(min_ticks), dtype=np.int64)
    if min_durations_s is not None:
        m = np.asarray(min_durations_s, dtype=float)
        if m.shape != d.shape or not np.isfinite(m).all() or np.any(m < 0):
            raise ValueError(f"min_durations_s: expected {d.shape} finite values >= 0 s")
        floor = np.maximum(floor, np.ceil(m / itp_s - 1e-9).astype(np.int64))
    ticks = np.empty(len(d), dtype=np.int64)
    done = 0
    for k, c in enumerate(np.floor(target + 0.5).astype(np.int64).tolist()):
        q = max(c, done + int(floor[k]))
        ticks[k] = q - done
        done = q
    durations = ticks * itp_s
    return QuantizedDurations(ticks=ticks, durations_s=durations, itp_s=float(itp_s),
                              time_error_s=np.cumsum(durations) - np.cumsum(d))
