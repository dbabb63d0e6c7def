"""Plan → run on a (fake) controller while a (fake) tracker captures → identify → compare with
the truth the fakes hold. The fakes follow the lab's Protocols; the tracker's clock is offset
from the controller's, so the capture must come from the rests, not from timestamps."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.calibration.capture import read_capture
from humrep_lab.calibration.frames import CalibrationError, frame_errors
from humrep_lab.calibration.run import run_plan
from instruments.fanuc.interface import RobotController
from instruments.optotrak.interface import Tracker
from tests.calibration.fakes import FakeController, FakeLab, FakeTracker


@pytest.fixture
def lab(truth, rng):
    return FakeLab(truth=truth, q0=np.radians([0.0, 0.0, 0.0, 0.0, -60.0, 0.0]), rng=rng)


def test_fakes_follow_the_protocols(lab):
    assert isinstance(FakeController(lab), RobotController)
    assert isinstance(FakeTracker(lab), Tracker)


@pytest.mark.timeout(120)
def test_calibrate_frames_live_writes_results(plan, truth, lab, tmp_path):
    """The seam for the session engine: plan → run → capture file → identify → result files;
    the truth error is computed here, by the test, from what the fakes hold."""
    import json

    from humrep_lab.calibration.results import calibrate_frames_live

    ctl, trk = FakeController(lab), FakeTracker(lab)
    res, report = calibrate_frames_live(ctl, trk, tmp_path, confirm=True,
                                        tracker_settings=trk.settings(), plan=plan)
    assert ctl.ran == ["HUMREP_CAL_INIT", "HUMREP_CAL"]
    assert trk.stopped == 1 and all(s.closed for s in ctl.streams) and ctl.aborted == 0
    assert (tmp_path / "HUMREP_CAL.LS").is_file() and (tmp_path / "HUMREP_CAL_INIT.LS").is_file()
    cap = read_capture(tmp_path / "capture.parquet")
    assert cap.n_stations == len(plan.q) and len(np.unique(cap.q, axis=0)) == len(plan.q)
    assert res.accepted, res.reasons
    assert report["inputs"]["stations"] == len(plan.q)
    on_disk = json.loads((tmp_path / "frames.json").read_text())
    assert on_disk["accepted"] and "truth_error_mm" not in on_disk
    assert (tmp_path / "capture.parquet").is_file()
    assert (tmp_path / "hemisphere_toolframe.csv").is_file()
    for est, true in ((res.T_R_OT, truth.T_R_OT), (res.T_EE_HS, truth.T_EE_HS)):
        dt, dr = frame_errors(est, true)
        assert dt < 2e-4 and np.degrees(dr) < 0.1


@pytest.mark.timeout(60)
def test_alarm_aborts_and_cleans_up(plan, lab, tmp_path):
    ctl, trk = FakeController(lab, alarm_after_s=3.0, alarm_in="HUMREP_CAL"), FakeTracker(lab)
    with pytest.raises(CalibrationError, match="alarm"):
        run_plan(ctl, trk, plan, tmp_path, confirm=True, tracker_settings=trk.settings())
    assert ctl.aborted == 1
    assert trk.stopped == 1 and len(ctl.streams) == 1 and ctl.streams[0].closed


def test_refuses_without_confirmation_or_body(plan, lab, tmp_path):
    ctl, trk = FakeController(lab), FakeTracker(lab)
    with pytest.raises(CalibrationError, match="confirm"):
        run_plan(ctl, trk, plan, tmp_path, confirm=False, tracker_settings=trk.settings())
    from instruments.optotrak.interface import TrackerSettings
    with pytest.raises(CalibrationError, match="no rigid body"):
        run_plan(ctl, trk, plan, tmp_path, confirm=True,
                 tracker_settings=TrackerSettings(n_markers=16))
    assert ctl.ran == []
