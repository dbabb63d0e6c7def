"""Clock synchronization against a synthetic lab with known clocks (tests/fakes/capture_lab)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from humrep_lab.recording.reader import capture_from_items
from humrep_lab.recording.schemas import SyncEdge
from humrep_lab.recording.sync import SyncError, SyncSettings, synchronize
from instruments.optotrak.interface import TriggerEdge
from tests.fakes.capture_lab import LabTruth, make_items


def _capture(tr: LabTruth, edit=None):
    items = make_items(tr)
    if edit is not None:
        items = [edit(i) for i in items]
    return capture_from_items([i for i in items if i is not None])


def test_offsets_and_drifts_are_recovered_and_the_cross_check_agrees():
    tr = LabTruth(duration_s=4.0)
    cap = _capture(tr)
    s = synchronize(cap)
    # drift: rates within 5 standard errors of the truth (the fit's own uncertainty)
    assert abs(s.tracker.rate - 1 / (1 + tr.tracker_drift)) < 5 * s.tracker.rate_stderr
    assert abs(s.controller.rate - 1 / (1 + tr.ctrl_drift)) < 5 * s.controller.rate_stderr
    assert s.controller.device_at_edge_s == tr.ctrl_offset_s
    assert s.tracker.offset_source == s.controller.offset_source == "trigger edge"
    # synchronized times against the true times: error = t · rate error ≤ T · 5σ
    tau_tr = cap.tracker.t_device_s / (1 + tr.tracker_drift)
    tau_j = (cap.joints.t_controller_s - tr.ctrl_offset_s) / (1 + tr.ctrl_drift)
    assert np.abs(s.t_tracker_s - tau_tr).max() <= 5 * s.tracker.rate_stderr * tr.duration_s
    assert np.abs(s.t_joints_s - tau_j).max() <= (5 * s.controller.rate_stderr
                                                   * (tr.duration_s + 0.1))
    # mean latencies: the truth's plus the mean of its exponential jitter (0.5 ms, 1 ms)
    assert s.tracker.latency_s == pytest.approx(tr.tracker_latency_s + 5e-4, abs=3e-4)
    assert s.controller.latency_s == pytest.approx(tr.ctrl_latency_s + 1e-3, abs=6e-4)
    # the independent estimate agrees (truth: 0) far inside the bound
    assert s.conclusive and s.agrees and abs(s.cross_check_lag_s) < 1e-3
    assert s.cross_check_correlation > 0.99
    d = s.as_dict()
    assert d["controller_offset_fk_s"] == pytest.approx(tr.ctrl_offset_s, abs=1e-3)


def test_a_wrong_trigger_stamp_is_caught_by_the_cross_check():
    shift = 0.02

    def late(i):
        if isinstance(i, SyncEdge) and i.device == "controller":
            return dataclasses.replace(i, t_device_s=i.t_device_s + shift)
        return i

    cap = _capture(LabTruth(duration_s=3.0), late)
    with pytest.raises(SyncError, match="disagree by 20"):
        synchronize(cap)
    s = synchronize(cap, SyncSettings(strict=False))
    assert not s.agrees and s.cross_check_lag_s == pytest.approx(shift, abs=1e-3)


def test_without_the_controllers_stamp_the_lower_envelope_is_used():
    tr = LabTruth(duration_s=3.0, ctrl_stamps_trigger=False)
    s = synchronize(_capture(tr))
    assert s.controller.offset_source.startswith("receive-time lower envelope")
    # the envelope takes the fastest packet's latency as zero, so the edge is placed that
    # much too early on the controller's clock (the latency is 5 ms + jitter here)
    err = s.controller.device_at_edge_s - tr.ctrl_offset_s
    assert -(tr.ctrl_latency_s + 1e-3) <= err < -tr.ctrl_latency_s * 0.9
    assert s.agrees and s.cross_check_lag_s == pytest.approx(err, abs=1e-3)


def test_a_robot_at_rest_leaves_the_cross_check_inconclusive():
    s = synchronize(_capture(LabTruth(duration_s=2.0, motion=0.0)))
    assert not s.conclusive and s.agrees                  # the trigger's offset stands


def test_missing_trigger_or_data_is_an_error():
    cap = _capture(LabTruth(duration_s=1.5),
                   lambda i: None if isinstance(i, SyncEdge | TriggerEdge) else i)
    with pytest.raises(SyncError, match="no trigger edge"):
        synchronize(cap)
