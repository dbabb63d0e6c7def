"""Tracker time and controller time on one clock, with an independent cross-check.

**The synchronized clock** is seconds since the trigger edge on the host's monotonic clock.

- *Offset* (from the trigger edge). The trigger box starts the tracker's collection and signals
  the controller in one edge, which the box stamps on the host clock: tracker device time 0 (frame
  0) is the edge, unless a ``SyncEdge`` from device ``"tracker"`` gives the tracker's own time of
  it (a tracker that was already running); the controller stamps the same edge on its own
  clock (a ``SyncEdge`` from device ``"controller"``). Without that stamp, the controller's
  offset comes from the receive times' lower envelope (the fastest packet's latency taken as
  zero: ``offset_source`` says which).
- *Drift* (from the devices' own counters/timestamps over the capture): each device clock's
  rate against the host is the least-squares slope of host receive time on device time
  (receive latency jitter averages out over the capture; its standard error is reported).
  ``t_sync = rate · (t_device − t_device_at_edge)``.
- *Cross-check*, independent of the trigger and of any calibration: the flange's angular speed
  from forward kinematics of the joint stream and the tracked hemisphere's angular speed are the
  same signal (the hemisphere is rigid on the flange; |ω| does not depend on the frames), so the
  lag maximising their normalised cross-correlation on the synchronized clock is an independent
  estimate of the tracker–controller offset. The two must agree within ``bound_s``, else
  :class:`SyncError` (when the signal has enough motion to tell; otherwise ``conclusive`` is
  False and the trigger's offset stands, reported as such).

The result holds the synchronized arrays in SI (times s, poses m, joints rad): verification uses
this time base as known (no clock rate fitted).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from humrep_lab.recording.reader import Capture
from humrep_lab.recording.schemas import RecordingError


class SyncError(RecordingError):
    """The clocks cannot be synchronized, or the two offset estimates disagree."""


@dataclass(frozen=True)
class SyncSettings:
    """``bound_s``: largest allowed disagreement between the trigger's and the FK cross-check's
    offsets (the controller's trigger stamp is only as good as its 8 ms ITP sampling of the input
    when stamped on ticks, hence 10 ms); ``body``: the tracked rigid body on the flange;
    ``grid_hz``/``lowpass_hz``: the cross-check's common grid and the speed low-pass;
    ``max_lag_s``: the cross-check's search range; ``min_correlation``: below it the check is
    inconclusive; ``strict``: raise on disagreement."""

    bound_s: float = 0.010
    body: str = "hemisphere"
    grid_hz: float = 500.0
    lowpass_hz: float = 10.0
    max_lag_s: float = 0.25
    min_correlation: float = 0.8
    strict: bool = True


@dataclass(frozen=True)
class ClockFit:
    """``t_sync = rate · (t_device − device_at_edge_s)``; ``rate_stderr`` of the slope fit;
    ``latency_s``: mean receive latency (host − mapped device time); ``offset_source``."""

    device_at_edge_s: float
    rate: float
    rate_stderr: float
    latency_s: float
    offset_source: str

    def to_sync(self, t_device: np.ndarray) -> np.ndarray:
        return self.rate * (np.asarray(t_device, dtype=float) - self.device_at_edge_s)

    def as_dict(self) -> dict:
        return {"device_at_edge_s": self.device_at_edge_s, "rate": self.rate,
                "drift_ppm": (self.rate - 1.0) * 1e6, "rate_stderr": self.rate_stderr,
                "latency_s": self.latency_s, "offset_source": self.offset_source}


@dataclass(frozen=True, eq=False)
class SyncResult:
    """The synchronized capture: tracker and joint times on the one clock, the data in SI,
    both clock fits, and the cross-check (``cross_check_lag_s``: the FK estimate of the
    controller's offset minus the trigger's, i.e. their disagreement)."""

    t_trigger_host_s: float
    tracker: ClockFit
    controller: ClockFit
    t_tracker_s: np.ndarray
    T_OT_body: dict[str, np.ndarray]
    markers_m: np.ndarray
    t_joints_s: np.ndarray
    q: np.ndarray
    cross_check_lag_s: float
    cross_check_correlation: float
    conclusive: bool
    settings: SyncSettings = field(default_factory=SyncSettings)

    @property
    def agrees(self) -> bool:
        return (not self.conclusive) or abs(self.cross_check_lag_s) <= self.settings.bound_s

    def as_dict(self) -> dict:
        return {"clock": "seconds since the trigger edge, host monotonic clock",
                "t_trigger_host_s": self.t_trigger_host_s,
                "tracker": self.tracker.as_dict(), "controller": self.controller.as_dict(),
                "controller_offset_trigger_s": self.controller.device_at_edge_s,
                "controller_offset_fk_s": self.controller.device_at_edge_s
                + self.cross_check_lag_s / self.controller.rate,
                "cross_check_lag_s": self.cross_check_lag_s,
                "cross_check_correlation": self.cross_check_correlation,
                "conclusive": self.conclusive, "agrees": self.agrees,
                "bound_s": self.settings.bound_s,
                "tracker_frames": len(self.t_tracker_s), "joint_samples": len(self.t_joints_s)}


def _slope(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares slope of y on x and its standard error."""
    xc = x - x.mean()
    sxx = float(xc @ xc)
    if len(x) < 3 or sxx <= 0:
        return 1.0, math.inf
    b = float(xc @ (y - y.mean())) / sxx
    r = y - y.mean() - b * xc
    return b, math.sqrt(float(r @ r) / (len(x) - 2) / sxx)


def _fit(t_dev: np.ndarray, t_host: np.ndarray, t_edge_host: float,
         device_at_edge: float | None, what: str) -> ClockFit:
    ok = np.isfinite(t_dev) & np.isfinite(t_host)
    if ok.sum() < 3:
        raise SyncError(f"{what}: fewer than 3 samples with device and host times")
    x, y = t_dev[ok], t_host[ok]
    rate, se = _slope(x, y)
    if not 0.9 < rate < 1.1:
        raise SyncError(f"{what}: device clock rate {rate:.6f} against the host (expected "
                        "within 10 %): wrong device times?")
    source = "trigger edge"
    if device_at_edge is None:         # lower envelope: the fastest packet had zero latency
        device_at_edge = float(np.max(x - (y - t_edge_host) / rate))
        source = "receive-time lower envelope (no device stamp of the trigger edge)"
    latency = float(np.mean(y - t_edge_host - rate * (x - device_at_edge)))
    return ClockFit(float(device_at_edge), rate, se, latency, source)


def _angular_speed(t: np.ndarray, R: np.ndarray, grid: np.ndarray, s: SyncSettings
                   ) -> np.ndarray:
    from humrep_lab.geometry import interpolate_poses
    from humrep_lab.motion.kinematics import angular_velocity
    from humrep_lab.motion.smoothing import butterworth_filter

    T = np.zeros((len(t), 4, 4))
    T[:, :3, :3] = R
    T[:, 3, 3] = 1.0
    Rg = interpolate_poses(t, T, grid)[:, :3, :3]
    w = angular_velocity(grid, Rg)
    w = butterworth_filter(w, s.grid_hz, s.lowpass_hz, 4)
    return np.linalg.norm(w, axis=1)


def _cross_check(t_tr: np.ndarray, T_hs: np.ndarray, t_j: np.ndarray, q: np.ndarray,
                 s: SyncSettings) -> tuple[float, float]:
    """(lag s, correlation): tracked-speed time = FK-speed time + lag on the sync clock."""
    from humrep_lab.robot import fk, m20ia
    from humrep_lab.verify.align import align_time

    ok = np.isfinite(T_hs).all(axis=(1, 2))
    if ok.sum() < 3 or len(t_j) < 3:
        return math.nan, math.nan
    t0 = max(t_tr[ok][0], t_j[0]) + s.max_lag_s
    t1 = min(t_tr[ok][-1], t_j[-1]) - s.max_lag_s
    if t1 - t0 < 4 * s.max_lag_s:
        return math.nan, math.nan
    grid = np.arange(t0, t1, 1.0 / s.grid_hz)
    w_tr = _angular_speed(t_tr[ok], T_hs[ok][:, :3, :3], grid, s)
    w_fk = _angular_speed(t_j, fk(m20ia(), q)[:, :3, :3], grid, s)
    if np.std(w_fk) < 1e-3:            # < 0.06 deg/s of speed variation: nothing to correlate
        return math.nan, math.nan
    margin = round(s.max_lag_s * s.grid_hz)
    inner = slice(margin, len(grid) - margin)
    al = align_time(grid[inner], w_fk[inner], grid, w_tr, estimate_rate=False,
                    min_overlap=0.99)
    return float(al.offset_s), float(al.correlation)


def synchronize(capture: Capture, settings: SyncSettings | None = None) -> SyncResult:
    """Put the capture's tracker frames and joint samples on the trigger's clock (module
    docstring); raises :class:`SyncError` when the estimates disagree beyond the bound."""
    s = settings or SyncSettings()
    edges = [e for e in capture.sync if e.device == "trigger_box"]
    if not edges:
        raise SyncError(f"{capture.source}: no trigger edge recorded (channel /sync/edges, "
                        "device trigger_box)")
    edge = min(edges, key=lambda e: e.sequence)
    ctrl_edges = [e for e in capture.sync if e.device == "controller"
                  and e.sequence == edge.sequence and math.isfinite(e.t_device_s)]
    tr_edges = [e for e in capture.sync if e.device == "tracker"
                and e.sequence == edge.sequence and math.isfinite(e.t_device_s)]
    tr, jt = capture.tracker, capture.joints
    if len(tr) < 3 or len(jt) < 3:
        raise SyncError(f"{capture.source}: {len(tr)} tracker frames and {len(jt)} joint "
                        "samples (need at least 3 of each)")
    fit_tr = _fit(tr.t_device_s, tr.t_host_s, edge.t_host_s,
                  tr_edges[0].t_device_s if tr_edges else 0.0, "tracker")
    fit_c = _fit(jt.t_controller_s, jt.t_host_s, edge.t_host_s,
                 ctrl_edges[0].t_device_s if ctrl_edges else None, "controller")
    t_tr = fit_tr.to_sync(tr.t_device_s)
    t_j = fit_c.to_sync(jt.t_controller_s)
    lag, corr = math.nan, math.nan
    if s.body in tr.T_OT_body:
        lag, corr = _cross_check(t_tr, tr.T_OT_body[s.body], t_j, jt.q, s)
    conclusive = bool(math.isfinite(lag) and corr >= s.min_correlation)
    res = SyncResult(edge.t_host_s, fit_tr, fit_c, t_tr, dict(tr.T_OT_body), tr.markers_m, t_j,
                     jt.q, lag, corr, conclusive, s)
    if s.strict and not res.agrees:
        raise SyncError(f"{capture.source}: the trigger's and the FK cross-check's clock "
                        f"offsets disagree by {lag * 1e3:.2f} ms (bound "
                        f"{s.bound_s * 1e3:.1f} ms; correlation {corr:.3f})")
    return res
