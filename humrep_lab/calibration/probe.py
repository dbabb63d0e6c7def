"""The probe's pivot calibration on a live tracker: the tip offset every digitized point uses.

The operator rests the probe's tip in a divot and swivels the probe about two axes while the
tracker records its poses; :func:`humrep_lab.geometry.pivot.pivot_calibration` solves for the
tip in the probe frame (``tip_probe_m``) and the divot in OT, with the residual of every pose.
A calibration whose RMS residual exceeds ``PivotSettings.threshold_m`` (or whose poses turn too
little, or about one axis only) is refused. The estimate — never a simulator's true tip — is what
:func:`humrep_lab.calibration.results.digitize_humerus_live` is given.

Files: ``pivot_frames.parquet`` (the raw tracker frames, ``instruments.optotrak.capture_file``;
a replay re-derives the tip from it) and ``probe.json`` (format ``humrep-probe``, also written
by ``humrep tracker pivot``): ``tip_probe_m``, ``pivot_OT_m``, ``rms_mm``, ``max_mm``,
``n_poses``, ``rotation_span_deg``, ``condition``, ``threshold_mm``, ``passed``, ``reason``,
``settings`` and the version.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from humrep_lab import __version__
from humrep_lab.errors import InputFormatError, check_known_keys

PROBE_FORMAT = "humrep-probe"


@dataclass(frozen=True)
class PivotSettings:
    """How the probe is pivot-calibrated (each default stated once, here)."""

    probe: str = "probe"            # the probe's rigid-body name in the tracker
    seconds: float = 10.0           # swivelling time, s of tracker time
    threshold_m: float = 0.5e-3     # refused above this RMS residual (m)
    min_span_deg: float = 15.0      # refused when the poses span less from their mean (deg)
    max_condition: float = 1e4      # refused above this condition number (one-axis swivel)
    idle_timeout_s: float = 10.0    # host time without a tracker frame: the tracker is lost

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], where: str) -> PivotSettings:
        """From a protocol's ``[settings.pivot_probe]`` table; unknown keys are refused."""
        known = {f.name for f in dataclasses.fields(cls)}
        check_known_keys(values, known, where,
                         f"PivotSettings fields ({', '.join(sorted(known))})")
        return cls(**values)


def solve_pivot(T_OT_probe: np.ndarray, settings: PivotSettings):
    """The pivot calibration of probe poses (N, 4, 4) m with ``settings``' acceptance."""
    from humrep_lab.geometry.pivot import pivot_calibration

    return pivot_calibration(T_OT_probe, threshold_m=settings.threshold_m,
                             min_span_deg=settings.min_span_deg,
                             max_condition=settings.max_condition)


def tip_sigma_m(T_OT_probe: np.ndarray, r) -> float:
    """The tip's standard error (m, the root of the trace of its 3 × 3 covariance) of the
    least-squares pivot ``r`` over the finite poses (N, 4, 4): ``σ² (AᵀA)⁻¹`` with the
    per-coordinate residual variance ``σ² = Σ|rᵢ|² / (3N − 6)`` and, from ``A = [Rᵢ −I]``,
    ``AᵀA = [[N·I, −ΣRᵢᵀ], [−ΣRᵢ, N·I]]``."""
    T = np.asarray(T_OT_probe, dtype=float)
    R = T[np.isfinite(T).all(axis=(1, 2)), :3, :3]
    n = len(R)
    S = R.sum(axis=0)
    AtA = np.block([[n * np.eye(3), -S.T], [-S, n * np.eye(3)]])
    var = float(np.sum(r.residuals_m ** 2)) / max(3 * n - 6, 1)
    return float(np.sqrt(var * np.trace(np.linalg.inv(AtA)[:3, :3])))


def capture_pivot(tracker, settings: PivotSettings, *,
                  on_prompt: Callable[[str], None] | None = None,
                  check_abort: Callable[[], None] | None = None) -> list:
    """Frames of a started ``tracker`` over ``settings.seconds`` of tracker time after
    ``on_prompt("pivot")`` (what was buffered before is dropped); ``on_prompt("done")`` at the
    end, whatever happens. ``check_abort()`` is called between reads (it raises to stop)."""
    from instruments.optotrak.errors import TrackerError

    frames: list = []
    try:
        if on_prompt is not None:
            on_prompt("pivot")
        tracker.get_frames(0.0)                    # frames of before the prompt are not this
        seen = time.monotonic()
        while True:
            if check_abort is not None:
                check_abort()
            got = tracker.get_frames(0.2)
            if got:
                seen = time.monotonic()
                frames += got
                if frames[-1].t_device_s - frames[0].t_device_s >= settings.seconds:
                    return frames
            elif time.monotonic() - seen > settings.idle_timeout_s:
                raise TrackerError(f"pivot: no tracker frame for {settings.idle_timeout_s:g} s "
                                   f"({len(frames)} frames so far)")
    finally:
        if on_prompt is not None:
            on_prompt("done")


def probe_report(r, settings: PivotSettings, T_OT_probe: np.ndarray, *,
                 source: Mapping[str, Any] | None = None,
                 frame_rate_hz: float | None = None) -> dict[str, Any]:
    """The ``probe.json`` document of a pivot result ``r`` (PivotResult) of the poses
    ``T_OT_probe`` (N, 4, 4)."""
    return {"format": PROBE_FORMAT, "humrep_lab_version": __version__, "probe": settings.probe,
            "tip_probe_m": r.tip_probe_m, "tip_sigma_mm": tip_sigma_m(T_OT_probe, r) * 1e3,
            "pivot_OT_m": r.pivot_m, "rms_mm": r.rms_m * 1e3,
            "max_mm": r.max_m * 1e3, "n_poses": r.n_poses,
            "rotation_span_deg": r.rotation_span_deg, "condition": r.condition,
            "threshold_mm": settings.threshold_m * 1e3, "passed": r.passed, "reason": r.reason,
            "settings": {**dataclasses.asdict(settings), "frame_rate_hz": frame_rate_hz,
                         **dict(source or {})}}


def pivot_probe_live(tracker, out_dir: str | Path, *, tracker_settings,
                     settings: PivotSettings | None = None,
                     on_prompt: Callable[[str], None] | None = None,
                     check_abort: Callable[[], None] | None = None,
                     source: Mapping[str, Any] | None = None):
    """Capture (:func:`capture_pivot`) and solve a pivot calibration; writes
    ``pivot_frames.parquet`` and ``probe.json`` into ``out_dir``; returns (PivotResult,
    report). ``tracker`` is configured with ``tracker_settings`` (which must include the probe
    body), started and stopped here. The result may be refused (``passed`` False, with
    the reason): the caller decides what a refusal means."""
    from humrep_lab.fileio import write_json
    from instruments.optotrak.capture_file import body_poses, frames_columns, write_frames

    s = settings or PivotSettings()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ts = tracker_settings
    if s.probe not in {b.name for b in ts.rigid_bodies}:
        raise InputFormatError(s.probe, field="settings.pivot_probe.probe",
                               expected="the name of one of the tracker's rigid bodies")
    tracker.configure(ts)
    tracker.start()
    try:
        frames = capture_pivot(tracker, s, on_prompt=on_prompt, check_abort=check_abort)
    finally:
        tracker.stop()
    write_frames(out / "pivot_frames.parquet", frames, ts,
                 {"kind": "probe pivot", "source": dict(source or {})})
    T = body_poses(frames_columns(frames, ts), s.probe)
    r = solve_pivot(T, s)
    report = probe_report(r, s, T, source=source, frame_rate_hz=ts.frame_rate_hz)
    report["inputs"] = {"frames": "pivot_frames.parquet", "n_frames": len(frames)}
    write_json(out / "probe.json", report)
    return r, report


def rederive_pivot(out_dir: str | Path):
    """The pivot calibration again from ``pivot_frames.parquet`` with the settings recorded in
    ``probe.json`` (the session replay); returns (PivotResult, stored report)."""
    import json

    from instruments.optotrak.capture_file import body_poses, read_frames

    out = Path(out_dir)
    stored = json.loads((out / "probe.json").read_text())
    known = {f.name for f in dataclasses.fields(PivotSettings)}
    s = PivotSettings(**{k: v for k, v in stored.get("settings", {}).items() if k in known})
    cols, _ = read_frames(out / "pivot_frames.parquet")
    return solve_pivot(body_poses(cols, s.probe), s), stored


def read_probe(path: str | Path) -> tuple[np.ndarray, dict[str, Any]]:
    """The tip offset (3,) m of a passed pivot calibration ``probe.json``, and the document."""
    import json

    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
        tip = np.asarray(doc["tip_probe_m"], dtype=float)
    except FileNotFoundError:
        raise InputFormatError("no such file", path=p) from None
    except (ValueError, KeyError, TypeError) as exc:
        raise InputFormatError(f"not a probe calibration ({exc})", path=p,
                               field="tip_probe_m") from None
    if doc.get("format") != PROBE_FORMAT:
        raise InputFormatError(f"{doc.get('format')!r}", path=p, field="format",
                               expected=PROBE_FORMAT)
    if tip.shape != (3,) or not np.isfinite(tip).all():
        raise InputFormatError(f"{doc['tip_probe_m']!r}", path=p, field="tip_probe_m",
                               expected="3 finite numbers, m")
    if not doc.get("passed"):
        raise InputFormatError(f"the pivot calibration was refused: {doc.get('reason')}",
                               path=p, field="passed", expected="a passed pivot calibration")
    return tip, doc


def probe_summary(path: str | Path, doc: Mapping[str, Any]) -> dict[str, Any]:
    """What a digitizing records of the probe calibration it used."""
    return {"file": str(path), "tip_probe_m": doc["tip_probe_m"], "rms_mm": doc["rms_mm"],
            "max_mm": doc["max_mm"], "n_poses": doc["n_poses"]}
