"""C3D marker files (read with ezc3d) to humerus and ISB thorax poses.

Markers are converted to metres (``POINT:UNITS``); the lab frame is the file's (Z up for both
supported sets). A marker is missing where ezc3d gives NaN or all three coordinates are 0.
Gaps up to ``max_gap_s`` are filled by linear interpolation; longer gaps (and gaps at the start
or end) are reported as :class:`Gap` records. Marker labels are matched after removing the
subject prefix (``Daniel:RSHO`` -> ``RSHO``). Two marker-set profiles are chosen from the labels:

``plug-in-gait`` (Vicon Plug-in-Gait-like, e.g. the HDM05 takes)
    Thorax: IJ = CLAV, PX = STRN, C7, T8 ~ T10. GH = the shoulder marker (``RSHO``/``LSHO``, on
    the acromion) moved ``gh_drop`` = 0.06 m down the thorax -Y axis (expected error 1-3 cm:
    the acromion-to-GH offset is subject- and posture-dependent). Elbow centre = the elbow marker
    (``RELB``, lateral epicondyle) moved ``elbow_half_width`` = 0.04 m medially along the
    humerus x axis. The humerus y axis comes from the forearm (wrist centre = mid(WRA, WRB));
    where the elbow is nearly straight (< 15 deg flexion) the upper-arm wand ``UPA`` gives the
    axial rotation, with a constant offset learnt from the well-conditioned frames.

``s2m-shoulder`` (the S2M / pyomeca research shoulder set, right arm)
    Thorax: IJ = STER, PX = XIPH, C7 ~ T1, T8 ~ T10. GH: functional, SCoRE (Ehrig et al. 2006)
    between the scapula cluster (ACRO_tip, SCAP_*) and the humerus cluster (DELT, ARM*, EPIC*),
    each tracked by a least-squares rigid fit (Kabsch); typical error of functional GH methods
    on skin markers is 1-2 cm. The ISB humerus frame (option 1, GH + epicondyles) is computed
    per frame, averaged in the humerus-cluster frame, and carried by the cluster, so the humerus
    is one rigid body (constant length) and survives epicondyle dropouts.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import average_rotations, inv, make_pose
from humrep_lab.geometry.fits import kabsch
from humrep_lab.motion import isb
from humrep_lab.motion.trajectory import Side, Trajectory

Array = NDArray[np.float64]
_UNIT_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "in": 0.0254}


@dataclass(frozen=True, eq=False)
class MarkerData:
    """Marker trajectories: ``points`` (N, M, 3) in m (NaN where missing), ``labels`` (M,)
    without subject prefix, ``rate`` Hz, ``times`` (N,) s from the first frame."""

    path: str
    labels: tuple[str, ...]
    raw_labels: tuple[str, ...]
    points: Array
    rate: float

    @property
    def times(self) -> Array:
        """Frame times (N,) in s, 0 at the first frame."""
        return np.arange(self.points.shape[0]) / self.rate

    def __getitem__(self, label: str) -> Array:
        """One marker's trajectory (N, 3) in m."""
        try:
            return self.points[:, self.labels.index(label)]
        except ValueError:
            raise KeyError(label) from None


@dataclass(frozen=True)
class Gap:
    """A run of missing frames of one marker: frames ``start``..``stop - 1`` (times in s)."""

    marker: str
    start: int
    stop: int
    start_s: float
    stop_s: float
    filled: bool
    note: str = ""

    @property
    def n_frames(self) -> int:
        """Length of the gap in frames."""
        return self.stop - self.start


def _strip_prefix(labels: list[str]) -> tuple[str, ...]:
    short = [lab.rsplit(":", 1)[-1].strip() for lab in labels]
    return tuple(s if short.count(s) == 1 else lab for s, lab in zip(short, labels, strict=True))


def _check_complete(p: Path) -> None:
    """Refuse a C3D file shorter than its header says (a truncated copy): ezc3d reads what is
    there and rewrites the frame count, so half a file would pass as a shorter trial.

    From the 512-byte header (words of 16 bits; byte order from the processor type in the
    parameter section: 84 Intel, 85 DEC little-endian, 86 MIPS big-endian): points and analog
    channels per frame, first/last frame, scale (< 0: 4-byte floats, else 2-byte integers),
    data start block; each frame holds 4 values per point and the analog samples."""
    import struct

    size = p.stat().st_size
    with open(p, "rb") as f:
        head = f.read(512)
        if len(head) < 512:
            raise InputFormatError(f"{size} bytes, shorter than a C3D header", path=p,
                                   expected="a complete C3D file")
        f.seek(max(0, (head[0] - 1) * 512))
        par = f.read(4)
    processor = par[3] if len(par) == 4 else 84
    order = ">" if processor == 86 else "<"
    points, analogs, first, last = struct.unpack(order + "4H", head[2:10])
    scale = struct.unpack(order + "f", head[12:16])[0]
    start_block = struct.unpack(order + "H", head[16:18])[0]
    if processor == 85 or not last >= first >= 1 or last == 0xFFFF or start_block < 2:
        return                  # DEC floats, or counts beyond the header's 16 bits: not checked
    value_bytes = 4 if scale < 0 else 2
    frame_bytes = (4 * points + analogs) * value_bytes
    n_header = last - first + 1
    if frame_bytes <= 0:
        return
    have = (size - (start_block - 1) * 512) // frame_bytes
    if have < n_header:
        raise InputFormatError(f"truncated: {max(have, 0)} of the {n_header} frames its header "
                               f"announces ({size} bytes)", path=p,
                               expected="a complete C3D file")


def read_c3d_markers(path: str | Path) -> MarkerData:
    """Read the 3-D points of a C3D file with ezc3d, in metres, NaN where missing."""
    import ezc3d

    p = Path(path)
    if not p.is_file():
        raise InputFormatError("no such file", path=p)
    _check_complete(p)
    try:
        c = ezc3d.c3d(str(p))
    except Exception as exc:  # ezc3d raises plain RuntimeError/IOError on corrupt files
        raise InputFormatError(f"ezc3d cannot read it: {exc}", path=p) from None
    par = c["parameters"]["POINT"]
    raw = [str(s) for s in par["LABELS"]["value"]]
    pts = np.asarray(c["data"]["points"], dtype=float)[:3]  # (3, M, N)
    if pts.shape[1] != len(raw):
        raw = (raw + [f"*{k}" for k in range(pts.shape[1])])[: pts.shape[1]]
    unit_vals = list(par["UNITS"]["value"]) if "UNITS" in par else []
    units = str(unit_vals[0]).strip().lower() if unit_vals else "mm"  # C3D default
    if units not in _UNIT_M:
        raise InputFormatError(f"unknown point unit {units!r}", path=p, field="POINT:UNITS",
                               expected="mm, cm, m or in")
    rates = np.asarray(par["RATE"]["value"], dtype=float).ravel() if "RATE" in par else []
    rate = float(rates[0]) if len(rates) else float("nan")
    if not rate > 0:
        raise InputFormatError(f"bad point rate {rate!r}", path=p, field="POINT:RATE",
                               expected="> 0 Hz")
    xyz = np.transpose(pts, (2, 1, 0)) * _UNIT_M[units]  # (N, M, 3)
    xyz[np.all(xyz == 0.0, axis=-1)] = np.nan
    return MarkerData(path=str(p), labels=_strip_prefix(raw), raw_labels=tuple(raw),
                      points=xyz, rate=rate)


def fill_gaps(x: Array, max_gap: int) -> tuple[Array, list[tuple[int, int, bool]]]:
    """Linearly interpolate interior NaN runs of (N, 3) of at most ``max_gap`` frames.

    Returns the filled copy and the runs ``(start, stop, filled)``; runs touching the first or
    last frame are never filled.
    """
    x = np.array(x, dtype=float)
    miss = ~np.isfinite(x).all(axis=1)
    if not miss.any():
        return x, []
    d = np.diff(np.concatenate([[0], miss.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    runs = []
    good = np.flatnonzero(~miss)
    for a, b in zip(starts, stops, strict=True):
        ok = bool(a > 0 and b < len(x) and (b - a) <= max_gap)
        runs.append((int(a), int(b), ok))
    if len(good) >= 2:
        fill_idx = np.concatenate([np.arange(a, b) for a, b, ok in runs if ok] or [[]]).astype(int)
        if len(fill_idx):
            for k in range(3):
                x[fill_idx, k] = np.interp(fill_idx, good, x[good, k])
    return x, runs


@dataclass(frozen=True, eq=False)
class C3DMotion:
    """Everything :func:`read_c3d_motion` derives: the trajectory, which profile was used, all
    gaps of the markers it used, and the joint centres (N, 3) in m."""

    trajectory: Trajectory
    profile: str
    gaps: tuple[Gap, ...]
    gh: Array
    elbow: Array
    markers: MarkerData
    info: Mapping[str, float] = field(default_factory=dict)

    @property
    def unexplained_gaps(self) -> tuple[Gap, ...]:
        """Long gaps of markers without redundancy (they leave NaN poses)."""
        return tuple(g for g in self.gaps if not g.filled and not g.note)


@dataclass(frozen=True)
class _Profile:
    name: str
    required: Callable[[Side], tuple[str, ...]]
    redundant: Callable[[Side], tuple[str, ...]]
    build: Callable[..., tuple[Array, Array, Array, Array, dict[str, float]]]


def _pig_required(side: Side) -> tuple[str, ...]:
    s = "R" if side == "right" else "L"
    return ("C7", "T10", "CLAV", "STRN", f"{s}SHO", f"{s}ELB", f"{s}WRA", f"{s}WRB")


def _pig_redundant(side: Side) -> tuple[str, ...]:
    return (("R" if side == "right" else "L") + "UPA",)


def _s2m_required(side: Side) -> tuple[str, ...]:
    return ("STER", "XIPH", "T1", "T10", "EPICl", "EPICm")


_S2M_SCAP = ("ACRO_tip", "SCAP_AA", "SCAPl", "SCAPm", "SCAP_CP", "SCAP_RS", "SCAP_SA", "SCAP_IA")
_S2M_HUM = ("DELT", "ARMl", "ARMm", "ARMp_up", "ARMp_do", "EPICl", "EPICm")


def _s2m_redundant(side: Side) -> tuple[str, ...]:
    return tuple(m for m in _S2M_SCAP + _S2M_HUM if m not in ("EPICl", "EPICm"))


def _build_pig(m: Mapping[str, Array], side: Side, *, gh_drop: float = 0.06,
               elbow_half_width: float = 0.04, straight_deg: float = 15.0):
    s = "R" if side == "right" else "L"
    T_t = isb.thorax_frame(m["CLAV"], m["STRN"], m["C7"], m["T10"])
    gh = m[f"{s}SHO"] - gh_drop * T_t[:, :3, 1]
    wc = 0.5 * (m[f"{s}WRA"] + m[f"{s}WRB"])
    elb = m[f"{s}ELB"]
    lateral = 1.0 if side == "right" else -1.0  # humerus x points right: lateral for a right arm
    ec = elb
    for _ in range(3):  # the elbow centre depends on the frame, which depends on the centre
        T_h = isb.humerus_frame_forearm(gh, ec, wc)
        ec = elb - lateral * elbow_half_width * T_h[:, :3, 0]
    T_h = isb.humerus_frame_forearm(gh, ec, wc)
    flex = isb.elbow_flexion(gh, ec, wc)
    weak = ~(flex > np.radians(straight_deg))
    info = {"straight_elbow_frames": float(weak.sum())}
    upa = m.get(f"{s}UPA")
    if weak.any() and upa is not None:
        T_u = isb.frame_from_zy(gh, gh - ec, upa - ec)  # y toward the wand, rotated about z
        R_rel = np.einsum("nji,njk->nik", T_u[:, :3, :3], T_h[:, :3, :3])
        good = ~weak & np.isfinite(R_rel).all((1, 2))
        if good.any():
            ang = np.arctan2(R_rel[good, 0, 1], R_rel[good, 0, 0])
            off = float(np.angle(np.mean(np.exp(1j * ang))))
            c, sn = np.cos(off), np.sin(off)
            Rz = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
            T_h[weak, :3, :3] = T_u[weak, :3, :3] @ Rz.T
            info["upa_twist_offset_deg"] = float(np.degrees(off))
    return T_h, T_t, gh, ec, info


def _cluster_poses(pts: Array) -> tuple[Array, Array]:
    """Rigid poses (N, 4, 4) of a marker cluster (N, K, 3) relative to its mean shape (K, 3)."""
    full = np.flatnonzero(np.isfinite(pts).all((1, 2)))
    ref = pts[full[0]] if len(full) else np.nanmean(pts, axis=0)
    for _ in range(2):  # refine the reference to the mean shape in the cluster frame
        fit = kabsch(ref, pts)
        local = np.einsum("nji,nkj->nki", fit.R, pts - fit.t[:, None, :])
        ref = np.nanmean(local, axis=0)
    fit = kabsch(ref, pts)
    return fit.T, ref


def _build_s2m(m: Mapping[str, Array], side: Side):
    if side != "right":
        raise InputFormatError("the S2M shoulder marker set is on the right arm only",
                               field="side", expected="side='right'")
    T_t = isb.thorax_frame(m["STER"], m["XIPH"], m["T1"], m["T10"])
    scap = np.stack([m[k] for k in _S2M_SCAP if k in m], axis=1)
    hum = np.stack([m[k] for k in _S2M_HUM if k in m], axis=1)
    T_s, _ = _cluster_poses(scap)
    T_c, _ = _cluster_poses(hum)
    res = isb.score_centre(T_s, T_c)
    gh = isb.point_in_frame(T_c, res.c_b)
    T_a = isb.humerus_frame_epicondyles(gh, m["EPICl"], m["EPICm"], side)
    T_ca = inv(T_c) @ T_a
    ok = np.isfinite(T_ca).all((1, 2))
    R_mean = average_rotations(T_ca[ok, :3, :3])
    T_c_anat = make_pose(R_mean, np.mean(T_ca[ok, :3, 3], axis=0))
    T_h = T_c @ T_c_anat
    ec_local = np.nanmean(np.einsum("nji,nj->ni", T_c[:, :3, :3],
                                    0.5 * (m["EPICl"] + m["EPICm"]) - T_c[:, :3, 3]), axis=0)
    ec = isb.point_in_frame(T_c, ec_local)
    acro = m.get("ACRO_tip")
    info = {"score_rms_m": res.rms}
    if acro is not None:
        info["gh_to_acromion_m"] = float(np.nanmedian(np.linalg.norm(gh - acro, axis=1)))
    return T_h, T_t, gh, ec, info


_PROFILES = (
    _Profile("plug-in-gait", _pig_required, _pig_redundant, _build_pig),
    _Profile("s2m-shoulder", _s2m_required, _s2m_redundant, _build_s2m),
)


def detect_profile(labels: tuple[str, ...], side: Side, *, path: str | None = None) -> str:
    """Name of the first marker-set profile whose required markers are all present."""
    have = set(labels)
    lacks = []
    for prof in _PROFILES:
        miss = [k for k in prof.required(side) if k not in have]
        if not miss:
            return prof.name
        lacks.append(f"{prof.name} lacks {', '.join(miss)}")
    raise InputFormatError("no supported marker set: " + "; ".join(lacks), path=path,
                           field="POINT:LABELS", expected="a Plug-in-Gait or S2M shoulder set")


def read_c3d_motion(path: str | Path, *, side: Side = "right", max_gap_s: float = 0.1,
                    profile: str | None = None) -> C3DMotion:
    """Humerus and thorax poses from a C3D file, with the gap report (see module docstring)."""
    if side not in ("right", "left"):
        raise ValueError(f"side: expected 'right' or 'left', got {side!r}")
    if not max_gap_s >= 0:
        raise ValueError(f"max_gap_s: expected >= 0 s, got {max_gap_s!r}")
    md = read_c3d_markers(path)
    name = profile or detect_profile(md.labels, side, path=md.path)
    prof = next((p for p in _PROFILES if p.name == name), None)
    if prof is None:
        raise ValueError(f"profile: expected one of {[p.name for p in _PROFILES]}, got {name!r}")
    required, redundant = prof.required(side), prof.redundant(side)
    miss = [k for k in required if k not in md.labels]
    if miss:
        raise InputFormatError(f"profile {name} lacks markers {', '.join(miss)}", path=md.path,
                               field="POINT:LABELS")
    max_gap = int(np.floor(max_gap_s * md.rate + 1e-9))
    filled: dict[str, Array] = {}
    gaps: list[Gap] = []
    for k in required + tuple(r for r in redundant if r in md.labels):
        x, runs = fill_gaps(md[k], max_gap)
        filled[k] = x
        for a, b, ok in runs:
            note = "" if ok or k in required else "redundant cluster marker, not needed"
            gaps.append(Gap(k, a, b, a / md.rate, b / md.rate, ok, note))
    try:
        T_h, T_t, gh, ec, info = prof.build(filled, side)
    except InputFormatError as exc:
        raise InputFormatError(exc.problem, path=md.path, field=exc.field,
                               expected=exc.expected) from None
    except ValueError as exc:
        raise InputFormatError(str(exc), path=md.path, field=name) from None
    length = float(np.nanmedian(np.linalg.norm(gh - ec, axis=1)))
    traj = Trajectory(times=md.times, T_lab_humerus=T_h, T_lab_thorax=T_t,
                      humerus_length=length if length > 0 else None, side=side,
                      subject=_subject(md.raw_labels), trial=Path(md.path).stem,
                      source=f"c3d {md.path} ({name})")
    return C3DMotion(trajectory=traj, profile=name, gaps=tuple(gaps), gh=gh, elbow=ec,
                     markers=md, info=info)


def _subject(raw: tuple[str, ...]) -> str:
    pre = [r.rsplit(":", 1)[0] for r in raw if ":" in r]
    return max(set(pre), key=pre.count) if pre else ""


def read_c3d_trajectory(path: str | Path, *, side: Side = "right", max_gap_s: float = 0.1,
                        on_long_gap: Literal["raise", "nan"] = "raise") -> Trajectory:
    """Humerus and ISB thorax poses (lab frame of the file, m, s) from C3D markers.

    Short gaps (<= ``max_gap_s``) are interpolated; a longer gap in a marker the poses cannot do
    without raises :class:`InputFormatError` listing every such gap (``on_long_gap="raise"``)
    or leaves NaN poses in those frames (``"nan"``). Use :func:`read_c3d_motion` for the report.
    """
    mo = read_c3d_motion(path, side=side, max_gap_s=max_gap_s)
    bad = mo.unexplained_gaps
    if bad and on_long_gap == "raise":
        listed = "; ".join(f"{g.marker} {g.start_s:.2f}-{g.stop_s:.2f} s ({g.n_frames} frames)"
                           for g in bad)
        raise InputFormatError(f"gaps longer than {max_gap_s} s: {listed}", path=path,
                               field="POINT:DATA", expected="complete required markers")
    return mo.trajectory
