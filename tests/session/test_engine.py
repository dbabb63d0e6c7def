"""The session engine: order, persistence, resume after a kill at every step boundary and
inside a step, never overwriting, consent, abort from another thread, faults that suspend."""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

import pytest

from humrep_lab.session.engine import Engine, EngineState, ProtocolConsent, StepOutcome
from humrep_lab.session.errors import InstrumentFault, SessionError
from humrep_lab.session.protocol import parse_protocol
from humrep_lab.session.store import SessionStore
from tests.session import _toy

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def store(tmp_path):
    return SessionStore.create(tmp_path, "toy", _toy.protocol(tmp_path), operator="op")


def test_runs_every_step_in_order_and_persists_each(store, tmp_path):
    engine = Engine(store, _toy.protocol(tmp_path).steps(), _toy.handlers(),
                    consent=ProtocolConsent(False))
    events = []
    engine.subscribe(events.append)
    result = engine.run()
    assert result.status == "completed"
    assert [s for _, s in engine.status()] == ["done"] * 4
    started = [e.step for e in events if e.kind == "step_started"]
    assert started == [s.name for s in engine.steps]
    for spec in engine.steps:
        path, rec = store.completed(spec)
        assert (path / rec.outputs["file"]).read_text() == spec.name
        assert rec.attempt == 1
    info = store.info()
    assert info["session"]["operator"] == "op" and "humrep_lab" in info["versions"]
    logged = [e["event"] for e in store.read_log()]
    assert logged.count("step_finished") == 4 and logged[-1] == "state"
    assert engine.state is EngineState.COMPLETED


def test_outputs_of_earlier_steps_are_found(store, tmp_path):
    seen = {}
    handlers = _toy.handlers()

    def program(ctx):
        seen["map"] = ctx.output("map", "file").read_text()
        return handlers["program"](ctx)

    handlers["program"] = program
    Engine(store, _toy.protocol(tmp_path).steps(), handlers,
           consent=ProtocolConsent(False)).run()
    assert seen["map"] == "02-t-r1-map"


@pytest.mark.timeout(120)
@pytest.mark.parametrize("mode", ["after", "inside"])
def test_resume_after_kill_at_every_step(tmp_path, mode):
    names = [s.name for s in _toy.protocol(tmp_path).steps()]
    for kill_at in names:
        root = SessionStore.create(tmp_path / f"{mode}-{kill_at}", "toy",
                                   _toy.protocol(tmp_path)).root
        proc = subprocess.run([sys.executable, "-m", "tests.session._toy", str(root), kill_at,
                               mode], cwd=ROOT, capture_output=True, timeout=60)
        assert proc.returncode == -9, proc.stderr.decode()
        store = SessionStore.open(root)
        engine = Engine(store, _toy.protocol(tmp_path).steps(), _toy.handlers(),
                        consent=ProtocolConsent(True))
        k = names.index(kill_at)
        nxt = engine.next_step()
        if mode == "inside":
            assert nxt.name == kill_at
        elif k + 1 < len(names):
            assert nxt.name == names[k + 1]
        else:
            assert nxt is None
        assert engine.run().status == "completed"
        for spec in engine.steps:
            attempts = store.attempts(spec)
            done = [p for p in attempts if (r := store.record(p)) and r.status == "done"]
            assert len(done) == 1, (mode, kill_at, spec.name)
            if mode == "inside" and spec.name == kill_at:
                # the interrupted attempt is kept as it was, the resume is a new attempt
                assert len(attempts) == 2
                assert store.record(attempts[0]) is None
                assert (attempts[0] / "partial.txt").read_text() == "half"
            else:
                assert len(attempts) == 1


def test_a_rerun_adds_an_attempt_and_never_overwrites(store, tmp_path):
    steps = _toy.protocol(tmp_path).steps()
    Engine(store, steps, _toy.handlers(), consent=ProtocolConsent(False)).run()
    k, path = store.new_attempt(steps[1])
    assert k == 2 and path.name == "attempt-2"
    assert (store.attempts(steps[1])[0] / "map.txt").exists()


def test_fault_suspends_and_resume_is_a_new_attempt(store, tmp_path):
    steps = _toy.protocol(tmp_path).steps()
    handlers = _toy.handlers()
    calls = {"n": 0}
    plain = handlers["program"]

    def flaky(ctx):
        calls["n"] += 1
        if calls["n"] == 1:
            raise InstrumentFault("tracker", "hemisphere not visible for 2.0 s")
        return plain(ctx)

    handlers["program"] = flaky
    engine = Engine(store, steps, handlers, consent=ProtocolConsent(False))
    first = engine.run()
    assert (first.status, first.step) == ("suspended", "03-t-r1-program")
    assert "tracker: hemisphere not visible" in first.reason
    assert engine.state is EngineState.SUSPENDED
    assert [s for _, s in engine.status()] == ["done", "done", "suspended", "pending"]
    assert engine.run().status == "completed"
    recs = [store.record(p).status for p in store.attempts(steps[2])]
    assert recs == ["suspended", "done"]


@pytest.mark.timeout(60)
def test_abort_from_another_thread_reaches_the_controller_and_stops_the_step(tmp_path):
    proto = parse_protocol({"protocol": {"name": "mv", "trial_steps": ["prepare", "run"]},
                            "trials": [{"path": "bundled:cmu_14_14", "name": "t"}]},
                           tmp_path / "mv.toml")
    store = SessionStore.create(tmp_path, "mv", proto)
    started = threading.Event()
    handlers = _toy.handlers()

    def run(ctx):
        started.set()
        ctx.wait(120.0)   # a long capture; the abort must interrupt it
        return StepOutcome()

    handlers["run"] = run
    from humrep_lab.session.engine import Instruments

    ctrl = _toy.AbortRecorder()
    engine = Engine(store, proto.steps(), handlers, consent=ProtocolConsent(True),
                    instruments=Instruments(controller=ctrl))
    out = {}
    worker = threading.Thread(target=lambda: out.update(r=engine.run()))
    worker.start()
    assert started.wait(30)
    engine.request_abort("operator pressed abort")
    assert ctrl.aborted.is_set()          # sent from the calling thread, before the step noticed
    worker.join(30)
    assert not worker.is_alive()
    assert out["r"].status == "aborted" and out["r"].step == "02-t-r1-run"
    assert engine.state is EngineState.ABORTED
    assert store.record(store.attempts(proto.steps()[1])[0]).status == "aborted"


def test_robot_steps_need_consent(tmp_path):
    proto = parse_protocol({"protocol": {"name": "mv", "trial_steps": ["prepare", "run"]},
                            "trials": [{"path": "bundled:cmu_14_14", "name": "t"}]},
                           tmp_path / "mv.toml")
    store = SessionStore.create(tmp_path, "mv", proto)
    handlers = _toy.handlers()
    ran = []
    handlers["run"] = lambda ctx: ran.append(1) or StepOutcome()
    asked = []

    class Ask:
        def ask(self, prompt, step):
            asked.append((step.name, engine.state))
            return False

    engine = Engine(store, proto.steps(), handlers, consent=Ask())
    result = engine.run()
    assert result.status == "refused" and not ran
    assert asked == [("02-t-r1-run", EngineState.WAITING_OPERATOR)]
    assert engine.state is EngineState.IDLE
    engine.consent = ProtocolConsent(True)
    assert engine.run().status == "completed" and ran == [1]


def test_missing_handler_and_illegal_transition(store, tmp_path):
    steps = _toy.protocol(tmp_path).steps()
    with pytest.raises(SessionError, match="no handler for step kind"):
        Engine(store, steps, {}, consent=ProtocolConsent(False))
    engine = Engine(store, steps, _toy.handlers(), consent=ProtocolConsent(False))
    with pytest.raises(SessionError, match="illegal engine transition idle -> suspended"):
        engine._set_state(EngineState.SUSPENDED)


def test_internal_error_fails_the_step_with_its_traceback_kept(store, tmp_path):
    steps = _toy.protocol(tmp_path).steps()
    handlers = _toy.handlers()
    handlers["map"] = lambda ctx: 1 / 0
    result = Engine(store, steps, handlers, consent=ProtocolConsent(False)).run()
    assert result.status == "failed" and "ZeroDivisionError" in result.reason
    att = store.attempts(steps[1])[0]
    assert "ZeroDivisionError" in (att / "traceback.txt").read_text()
