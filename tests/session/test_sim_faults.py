"""Instrument faults in a session against the simulated lab: a controller alarm (here 1 s into
the run step's first program) suspends the step with the controller's own alarm text (asked,
not assumed); once cleared, resuming runs the step again as a new attempt and the session
completes; the suspended attempt is kept."""

from __future__ import annotations

import pytest

from humrep_lab.session.engine import Engine, EngineState, ProtocolConsent
from humrep_lab.session.launch import open_session

pytestmark = pytest.mark.timeout(300)

PROTOCOL = """
[protocol]
name = "faults"
robot_consent = "granted"
session_steps = ["connect"]
trial_steps = ["prepare", "map", "program", "upload", "run"]
[settings.map]
toolframes = 3
[[trials]]
path = "bundled:cmu_14_14"
activity = "JJ"
start_s = 0.0
end_s = 3.8
"""


def test_controller_alarm_suspends_the_run_and_resume_completes(tmp_path):
    proto = tmp_path / "faults.toml"
    proto.write_text(PROTOCOL)
    ses = open_session(protocol=proto, sessions_root=tmp_path, sim=True)
    faults = ses.instruments.extra["lab"].controller.faults
    engine = Engine(ses.store, ses.steps, ses.handlers, consent=ProtocolConsent(True),
                    instruments=ses.instruments)
    run = next(s for s in ses.steps if s.kind == "run")
    try:
        faults.alarm_at_s = 1.0                  # a collision alarm 1 s into a program
        first = engine.run()
        assert (first.status, first.step) == ("suspended", run.name), first
        assert "SRVO-050" in first.reason and engine.state is EngineState.SUSPENDED
        faults.alarm_at_s = None                 # the operator cleared the cause
        second = engine.run()
    finally:
        ses.instruments.close()
    assert second.status == "completed", second
    attempts = ses.store.attempts(run)
    assert [ses.store.record(p).status for p in attempts] == ["suspended", "done"]
    assert "SRVO-050" in ses.store.record(attempts[0]).reason   # kept as it was
    log = [e["event"] for e in ses.store.read_log()]
    assert log.count("step_finished") == len(ses.steps) + 1
