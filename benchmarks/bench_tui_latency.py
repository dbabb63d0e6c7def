"""Operator TUI latency during a capture at the tracker's full rate (simulated lab, Certus
maximum for the hemisphere + probe markers, 4600 / (11 + 2) ≈ 353 Hz, and the joint stream):

* ``key_to_screen``: the abort key pressed → the screen's state line says the abort is
  requested (goal < 50 ms);
* ``key_to_sent_on_screen``: → the screen says the controller's ABORT was sent (the engine's
  own event, from the aborting thread);
* ``key_to_controller``: the same key → the simulated controller reports ABORTED, polled from
  another thread (the session's goal: < 100 ms);
* ``key_to_stopped``: → the engine is ABORTED (the step's finalizers done: acquisition
  threads joined, tracker stopped, the capture file finished and compacted);
* ``screen_updates``: how often the screen received a new view during the capture.

Three aborts, each of a fresh run attempt; one JSON line per case."""

from __future__ import annotations

import asyncio
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit

from humrep_lab.session.engine import Engine, EngineState
from humrep_lab.session.lab_steps import instrument_status
from humrep_lab.session.launch import open_session
from humrep_lab.tui.app import Confirm, OperatorApp
from humrep_lab.tui.model import OperatorConsent
from instruments.fanuc.interface import ProgramState

PROTOCOL = """
[protocol]
name = "tui-latency"
robot_consent = "ask"
session_steps = ["connect"]
trial_steps = ["prepare", "map", "program", "upload", "run"]
[settings.map]
toolframes = 3
[settings.run]
frame_rate_hz = 353.0
[[trials]]
path = "bundled:cmu_14_14"
activity = "JJ"
start_s = 0.0
end_s = 3.8
"""


async def _until(pilot, cond, timeout=120.0, step=0.001):
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise TimeoutError("condition not reached")
        await pilot.pause(step)


def main(repeats: int = 3) -> None:
    with tempfile.TemporaryDirectory() as d:
        proto = Path(d) / "p.toml"
        proto.write_text(PROTOCOL)
        ses = open_session(protocol=proto, sessions_root=d, sim=True)
        consent = OperatorConsent()
        engine = Engine(ses.store, ses.steps, ses.handlers, consent=consent,
                        instruments=ses.instruments)
        ctrl_sim = ses.instruments.extra["lab"].controller.controller
        screen, sent, controller, stopped, updates = [], [], [], [], []

        async def go():
            app = OperatorApp(engine, consent,
                              instrument_status=lambda: instrument_status(ses.instruments))
            n_views = {"n": 0}
            orig = app._set_view

            abort_shown: list[float] = []
            sent_shown: list[float] = []

            def counting(view):
                n_views["n"] += 1
                orig(view)              # the screen's widgets now show this view
                if "ABORT requested" in view.message and not abort_shown:
                    abort_shown.append(time.perf_counter())
                if "ABORT was sent" in view.message and not sent_shown:
                    sent_shown.append(time.perf_counter())
            app._set_view = counting
            def capturing() -> bool:
                mon = ses.instruments.extra.get("monitor")
                return mon is not None and mon.frames > 300


            async with app.run_test(size=(120, 36)) as pilot:
                for _ in range(repeats):
                    await pilot.press("r")
                    await _until(pilot, lambda: isinstance(app.screen, Confirm))
                    await pilot.press("y")
                    await _until(pilot, capturing)
                    n0, t0 = n_views["n"], time.monotonic()
                    await pilot.pause(1.0)
                    updates.append((n_views["n"] - n0) / (time.monotonic() - t0))
                    seen: dict[str, float] = {}

                    def watch(t0: float, seen: dict[str, float] = seen) -> None:
                        while ctrl_sim.status().state is not ProgramState.ABORTED:
                            time.sleep(0.0005)
                        seen["controller"] = time.perf_counter() - t0

                    abort_shown.clear()
                    sent_shown.clear()
                    t_key = time.perf_counter()
                    watcher = threading.Thread(target=watch, args=(t_key,))
                    watcher.start()
                    await pilot.press("a")
                    await _until(pilot, lambda: bool(abort_shown) and bool(sent_shown))
                    screen.append(abort_shown[0] - t_key)
                    sent.append(sent_shown[0] - t_key)
                    await _until(pilot, lambda: engine.state is EngineState.ABORTED)
                    stopped.append(time.perf_counter() - t_key)
                    watcher.join(30)
                    controller.append(seen["controller"])
                    await app.workers.wait_for_complete()
        try:
            asyncio.run(go())
        finally:
            ses.instruments.close()
    emit("tui/key_to_screen", len(screen), statistics.median(screen),
         max_s=max(screen), goal_s=0.05, rate_hz=353.0)
    emit("tui/key_to_sent_on_screen", len(sent), statistics.median(sent), max_s=max(sent))
    emit("tui/key_to_controller", len(controller), statistics.median(controller),
         max_s=max(controller), goal_s=0.1)
    emit("tui/key_to_stopped", len(stopped), statistics.median(stopped), max_s=max(stopped))
    emit("tui/screen_updates_per_s", len(updates), 0.0, median=statistics.median(updates))


if __name__ == "__main__":
    main()
