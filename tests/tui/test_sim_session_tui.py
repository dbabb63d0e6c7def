"""The operator TUI through a whole simulated session (real drivers, simulated lab): the
operator confirms the probe in the divot and every robot motion, aborts the replay mid-run
(the simulated controller reports ABORTED, asked, not assumed), resumes, and the session
completes."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from humrep_lab.session.engine import Engine, EngineState
from humrep_lab.session.lab_steps import instrument_status
from humrep_lab.session.launch import open_session
from humrep_lab.tui.app import Confirm, OperatorApp
from humrep_lab.tui.model import OperatorConsent
from tests.tui.test_app import _wait_for

PROTOCOL = Path(__file__).resolve().parents[1] / "session" / "data" / "short-sim.toml"
pytestmark = pytest.mark.timeout(600)


def test_operator_runs_a_simulated_session_with_an_abort(tmp_path):
    ses = open_session(protocol=PROTOCOL, sessions_root=tmp_path, sim=True)
    consent = OperatorConsent()
    engine = Engine(ses.store, ses.steps, ses.handlers, consent=consent,
                    instruments=ses.instruments)
    lab = ses.instruments.extra["lab"]
    replay_name = "CMU_14_14"
    confirmations = []

    async def confirm_next(pilot, app):
        await _wait_for(pilot, lambda: isinstance(app.screen, Confirm), timeout=240)
        confirmations.append(engine.current.name)
        await pilot.press("y")

    async def go():
        app = OperatorApp(engine, consent,
                          instrument_status=lambda: instrument_status(ses.instruments))
        async with app.run_test(size=(120, 36)) as pilot:
            await pilot.press("r")
            for _ in range(3):       # probe in the divot (operator), calibration, digitizing
                await confirm_next(pilot, app)
            await confirm_next(pilot, app)             # the replay
            # abort once the simulated robot executes the replay (its program is running)
            def replaying() -> bool:
                st = lab.controller.controller.status()
                return engine.current.kind == "run" and st.program == replay_name
            await _wait_for(pilot, replaying, timeout=240)
            await pilot.press("a")
            await _wait_for(pilot, lambda: app.view.state is EngineState.ABORTED, timeout=120)
            assert lab.controller.controller.status().program == replay_name
            assert next(s for s, st in engine.status() if st == "aborted").kind == "run"
            assert dict(app.view.instruments).get("controller", "").startswith("aborted")
            await pilot.press("r")                     # resume: a new attempt of the run
            await confirm_next(pilot, app)
            await confirm_next(pilot, app)             # refinement moves the robot too
            await _wait_for(pilot, lambda: app.view.state is EngineState.COMPLETED,
                            timeout=300)
            await app.workers.wait_for_complete()
        return app

    try:
        app = asyncio.run(go())
    finally:
        ses.instruments.close()
    assert app.result.status == "completed"
    assert [st for _, st in engine.status()] == ["done"] * len(engine.steps)
    run = next(s for s in engine.steps if s.kind == "run")
    statuses = [ses.store.record(p).status for p in ses.store.attempts(run)]
    assert statuses == ["aborted", "done"]
    assert confirmations.count(run.name) == 2
