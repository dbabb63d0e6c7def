"""The session's ``pivot_probe`` step on the simulated tracker in virtual time (no robot): the
operator is told what to do and asked to confirm, the pivot is captured and solved, its
estimate and residual are the step's outputs; a residual above the setting fails the step, a
refused confirmation refuses it, and digitizing without a pivot step is refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from humrep_lab.session.engine import Engine, Instruments, ProtocolConsent
from humrep_lab.session.lab_steps import HANDLERS
from humrep_lab.session.protocol import parse_protocol
from humrep_lab.session.store import SessionStore
from instruments.optotrak.interface import TrackerSettings
from instruments.optotrak.sim import SimulatedTracker, SwayingRobot, operator_scene
from tests.fakes.clock import ManualClock

pytestmark = pytest.mark.timeout(120)


def run(tmp_path, steps, settings=None, consent=True):
    proto = parse_protocol({"protocol": {"name": "pivot", "session_steps": steps,
                                         "trial_steps": []},
                            "settings": settings or {}}, tmp_path / "p.toml")
    clock = ManualClock(t=1.0)
    scene = operator_scene(tip_probe_m=[0.012, -0.152, -0.017])
    trk = SimulatedTracker(SwayingRobot(amplitude=(0.0,) * 6), clock, scene=scene,
                           rng=np.random.default_rng(1), sleep=clock.sleep)
    ts = TrackerSettings(n_markers=scene.n_markers, rigid_bodies=scene.definitions())
    store = SessionStore.create(tmp_path, "pivot", proto)
    engine = Engine(store, proto.steps(), HANDLERS, consent=ProtocolConsent(consent),
                    instruments=Instruments(tracker=trk, extra={
                        "tracker_settings": ts, "sim_operator": scene.operator}))
    events = []
    engine.subscribe(events.append)
    return engine.run(), store, engine, events


def test_pivot_step_records_the_estimate_and_its_residual(tmp_path):
    result, store, engine, events = run(tmp_path, ["pivot_probe"],
                                        {"pivot_probe": {"seconds": 3.0}})
    assert result.status == "completed", result
    path, rec = store.completed(engine.steps[0])
    doc = json.loads((path / rec.outputs["probe"]).read_text())
    assert doc["passed"] and doc["settings"]["seconds"] == 3.0
    assert rec.summary["rms_mm"] == doc["rms_mm"] and rec.summary["rms_mm"] < 0.5
    np.testing.assert_allclose(rec.summary["tip_probe_mm"], np.asarray(doc["tip_probe_m"]) * 1e3)
    assert (path / rec.outputs["frames"]).stat().st_size > 0
    said = [e.message for e in events if e.kind == "message"]
    assert any("divot" in m for m in said) and any("swivel the probe now" in m for m in said)


def test_a_pivot_above_the_threshold_fails_the_step(tmp_path):
    result, *_ = run(tmp_path, ["pivot_probe"],
                     {"pivot_probe": {"seconds": 2.0, "threshold_m": 1e-5}})
    assert result.status == "failed" and "probe pivot refused: RMS residual" in result.reason


def test_the_operator_must_confirm(tmp_path):
    result, *_ = run(tmp_path, ["pivot_probe"], consent=False)
    assert result.status == "refused" and "divot" in result.reason


def test_unknown_setting_and_digitizing_without_a_pivot(tmp_path):
    result, *_ = run(tmp_path / "a", ["pivot_probe"], {"pivot_probe": {"secs": 3}})
    assert result.status == "failed" and "secs" in result.reason
    result, *_ = run(tmp_path / "b", ["digitize_humerus"])
    assert result.status == "failed" and "'pivot_probe' step before" in result.reason
