"""The operator TUI driven headless with Textual's Pilot: run, confirm, refuse, abort mid-run;
the assertions are on the session folder and the engine, not on pixels (one snapshot aside)."""

from __future__ import annotations

import asyncio
import datetime as dt
import threading
from pathlib import Path

import pytest

from humrep_lab.session.engine import Engine, EngineState, Instruments, StepOutcome
from humrep_lab.session.protocol import parse_protocol
from humrep_lab.session.store import SessionStore
from humrep_lab.tui.app import Confirm, OperatorApp
from humrep_lab.tui.model import OperatorConsent
from tests.session import _toy

pytestmark = pytest.mark.timeout(120)


def _engine(tmp_path: Path, run_handler=None, controller=None):
    proto = parse_protocol({"protocol": {"name": "tui", "trial_steps": ["prepare", "map", "run",
                                                                        "report"]},
                            "trials": [{"path": "bundled:cmu_14_14", "name": "t"}]},
                           tmp_path / "tui.toml")
    store = SessionStore.create(tmp_path, "tui", proto, date=dt.date(2026, 1, 1))
    handlers = _toy.handlers()
    handlers["run"] = run_handler or (lambda ctx: StepOutcome({}, {"moved": True}))
    consent = OperatorConsent()
    engine = Engine(store, proto.steps(), handlers, consent=consent,
                    instruments=Instruments(controller=controller))
    return engine, consent, store


async def _wait_for(pilot, condition, timeout=30.0):
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while not condition():
        if loop.time() > end:
            raise AssertionError("condition not reached")
        await pilot.pause(0.02)


def test_run_asks_before_the_robot_moves_and_completes_on_yes(tmp_path):
    engine, consent, _store = _engine(tmp_path)

    async def go():
        app = OperatorApp(engine, consent)
        async with app.run_test(size=(110, 32)) as pilot:
            await pilot.press("r")
            await _wait_for(pilot, lambda: isinstance(app.screen, Confirm))
            assert engine.state is EngineState.WAITING_OPERATOR
            assert [s for _, s in engine.status()][:2] == ["done", "done"]
            await pilot.press("y")
            await app.workers.wait_for_complete()
            await _wait_for(pilot, lambda: app.view.state is EngineState.COMPLETED)
            assert "-completed" in app.screen.classes
        return app

    app = asyncio.run(go())
    assert app.result.status == "completed"
    assert [s for _, s in engine.status()] == ["done"] * 4


def test_no_means_the_robot_does_not_move(tmp_path):
    moved = []
    engine, consent, _store = _engine(tmp_path, lambda ctx: moved.append(1) or StepOutcome())

    async def go():
        app = OperatorApp(engine, consent)
        async with app.run_test(size=(110, 32)) as pilot:
            await pilot.press("r")
            await _wait_for(pilot, lambda: isinstance(app.screen, Confirm))
            await pilot.press("n")
            await app.workers.wait_for_complete()
        return app

    app = asyncio.run(go())
    assert app.result.status == "refused" and not moved
    assert [s for _, s in engine.status()] == ["done", "done", "refused", "pending"]


def test_abort_key_mid_run_reaches_the_controller(tmp_path):
    started = threading.Event()

    def run(ctx):
        started.set()
        ctx.wait(120.0)
        return StepOutcome()

    ctrl = _toy.AbortRecorder()
    engine, consent, _store = _engine(tmp_path, run, ctrl)

    async def go():
        app = OperatorApp(engine, consent)
        async with app.run_test(size=(110, 32)) as pilot:
            await pilot.press("r")
            await _wait_for(pilot, lambda: isinstance(app.screen, Confirm))
            await pilot.press("y")
            await _wait_for(pilot, started.is_set)
            await pilot.press("a")
            await app.workers.wait_for_complete()
            await _wait_for(pilot, lambda: app.view.state is EngineState.ABORTED)
        return app

    app = asyncio.run(go())
    assert ctrl.aborted.wait(30)   # sent from its own thread
    assert app.result.status == "aborted"
    assert [s for _, s in engine.status()] == ["done", "done", "aborted", "pending"]


def test_abort_while_the_question_is_open_answers_no(tmp_path):
    ctrl = _toy.AbortRecorder()
    engine, consent, _store = _engine(tmp_path, controller=ctrl)

    async def go():
        app = OperatorApp(engine, consent)
        async with app.run_test(size=(110, 32)) as pilot:
            await pilot.press("r")
            await _wait_for(pilot, lambda: isinstance(app.screen, Confirm))
            await pilot.press("a")        # priority binding: works over the modal
            await app.workers.wait_for_complete()
        return app

    app = asyncio.run(go())
    assert ctrl.aborted.wait(30) and app.result.status == "aborted"


def test_ui_does_not_import_instruments():
    root = Path(__file__).resolve().parents[2] / "humrep_lab" / "tui"
    for path in root.glob("*.py"):
        text = path.read_text()
        assert "import instruments" not in text and "from instruments" not in text, path


def test_snapshot_after_a_completed_offline_session(tmp_path, snap_compare):
    engine, consent, _store = _engine(tmp_path)

    async def run_before(pilot):
        await pilot.press("r")
        await _wait_for(pilot, lambda: isinstance(pilot.app.screen, Confirm))
        await pilot.press("y")
        await pilot.app.workers.wait_for_complete()
        await _wait_for(pilot, lambda: pilot.app.view.state is EngineState.COMPLETED)
        await pilot.pause()

    assert snap_compare(OperatorApp(engine, consent), terminal_size=(110, 32),
                        run_before=run_before)
