"""The probe's pivot calibration on the simulated tracker (virtual time) and what digitizing
does with it: the simulated operator swivels a probe whose true tip differs from the nominal
probe's (a bent probe); the estimate lands within a few of its own standard errors of the
truth, a refused pivot is refused, the session step records it, and the digitized humerus
follows the tip it is given (the estimate, not the nominal or the simulator's tip)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from humrep_lab.calibration.probe import (
    PivotSettings,
    pivot_probe_live,
    read_probe,
    rederive_pivot,
)
from humrep_lab.errors import InputFormatError
from instruments.optotrak.interface import TrackerSettings
from instruments.optotrak.sim import (
    SimTrackerKnobs,
    SimulatedTracker,
    SwayingRobot,
    operator_scene,
    probe_body,
)
from tests.fakes.clock import ManualClock

BENT_TIP = np.array([0.012, -0.152, -0.017])    # 12.6 mm from probe_body()'s nominal tip
AT_REST = SwayingRobot(q0=tuple(np.radians([0.0, 10.0, -20.0, 0.0, 30.0, 0.0])),
                       amplitude=(0.0,) * 6)


def lab(seed=3, knobs=None):
    clock = ManualClock(t=1.0)
    scene = operator_scene(tip_probe_m=BENT_TIP)
    trk = SimulatedTracker(AT_REST, clock, scene=scene, knobs=knobs,
                           rng=np.random.default_rng(seed), sleep=clock.sleep)
    ts = TrackerSettings(n_markers=scene.n_markers, rigid_bodies=scene.definitions())
    return scene, trk, ts


def test_pivot_recovers_the_true_tip_within_its_standard_error(tmp_path):
    scene, trk, ts = lab()
    assert np.linalg.norm(BENT_TIP - probe_body()[1]) > 0.01
    prompts = []
    r, rep = pivot_probe_live(trk, tmp_path, tracker_settings=ts,
                              settings=PivotSettings(seconds=5.0),
                              on_prompt=lambda k: (prompts.append(k), scene.operator.go(k)))
    assert prompts == ["pivot", "done"] and trk.state == "configured"
    assert r.passed, r.reason
    assert r.n_poses >= 450 and r.rotation_span_deg > 15.0
    # the least-squares standard error of the tip (from the residuals) bounds its error: the
    # 3D error of a 3-component Gaussian exceeds 5 of its root-trace sigmas with p < 1e-5
    sigma = rep["tip_sigma_mm"] * 1e-3
    assert 0 < sigma < 1e-4
    assert np.linalg.norm(r.tip_probe_m - BENT_TIP) <= 5 * sigma
    # the divot is found too (where the simulated operator holds it)
    assert np.linalg.norm(r.pivot_m - scene.operator.divot_OT_m) <= 5 * sigma + 1e-4
    tip, doc = read_probe(tmp_path / "probe.json")
    np.testing.assert_array_equal(tip, r.tip_probe_m)
    assert doc["passed"] and doc["settings"]["seconds"] == 5.0 and doc["humrep_lab_version"]
    # the raw frames re-derive the stored estimate bit for bit (the session replay)
    again, stored = rederive_pivot(tmp_path)
    np.testing.assert_array_equal(again.tip_probe_m, np.asarray(stored["tip_probe_m"]))


def test_a_noisy_pivot_is_refused_and_its_file_is_not_used(tmp_path):
    _scene, trk, ts = lab(knobs=SimTrackerKnobs(noise_rms_m=2e-3))
    scene = trk.scene
    r, rep = pivot_probe_live(trk, tmp_path, tracker_settings=ts,
                              settings=PivotSettings(seconds=2.0), on_prompt=scene.operator.go)
    assert not r.passed and "RMS residual" in r.reason and not rep["passed"]
    with pytest.raises(InputFormatError, match="refused"):
        read_probe(tmp_path / "probe.json")


def test_digitizing_follows_the_tip_it_is_given(tmp_path):
    """With the pivot's estimate the bent probe digitizes the true humerus within 4 reported
    sigmas; with the nominal probe's tip (what a probe file of the straight probe says) the
    humerus frame is off by millimetres: the tip matters, and the estimate is what works."""
    from humrep_lab.calibration.frames import frame_errors
    from humrep_lab.calibration.probe import probe_summary
    from humrep_lab.calibration.results import digitize_humerus_live

    scene, trk, ts = lab(seed=5)
    r, doc = pivot_probe_live(trk, tmp_path / "pivot", tracker_settings=ts,
                              settings=PivotSettings(seconds=5.0), on_prompt=scene.operator.go)
    errors = {}
    for name, tip in (("estimate", r.tip_probe_m), ("nominal", probe_body()[1])):
        res, _ = digitize_humerus_live(
            trk, tmp_path / name, T_EE_HS=scene.T_EE_HS, tip_offset_m=tip,
            tracker_settings=ts, on_prompt=scene.operator.go,
            probe=probe_summary(tmp_path / "pivot" / "probe.json", doc))
        errors[name] = (res, frame_errors(res.T_HS_H, scene.humerus.T_HS_H)[0])
        stored = json.loads((tmp_path / name / "humerus.json").read_text())
        np.testing.assert_array_equal(stored["inputs"]["tip_offset_m"], tip)
    res, err = errors["estimate"]
    assert res.accepted, res.reasons
    assert err <= 4 * np.linalg.norm(res.sigma_T_HS_H[:3])
    res_n, err_n = errors["nominal"]
    assert err_n > 4 * np.linalg.norm(res_n.sigma_T_HS_H[:3]) and err_n > 2e-3
