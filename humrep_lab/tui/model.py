"""What the operator screen shows, as plain data built from the engine's events (no Textual).

:class:`SessionModel` subscribes to an :class:`~humrep_lab.session.engine.Engine` and keeps one
frozen :class:`SessionView` snapshot, replaced on every event; the TUI only renders snapshots.
Testable without a terminal.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from humrep_lab.session.engine import Engine, EngineEvent, EngineState

#: What the operator does at each kind of step (shown on the step's panel).
WHAT_TO_DO: dict[str, str] = {
    "connect": "Connect the controller and the tracker. Check both are powered and on the "
               "network; the status bar shows them once connected.",
    "pivot_probe": "Pivot the probe: rest its tip in the divot, confirm, then swivel it about "
                   "two axes (±20-30°) until the step ends. The tip offset and its residual "
                   "are shown; above the threshold the pivot is refused (repeat it).",
    "calibrate_frames": "The robot runs the calibration motion while the tracker watches the "
                        "hemisphere. Keep the cell clear; the result shows the residual and "
                        "accept/reject.",
    "digitize_humerus": "Digitize the humerus with the probe: the head (about 100 points), then "
                        "the medial and lateral epicondyles. Counts and coverage update live.",
    "prepare": "The trial is read, windowed, resampled and smoothed.",
    "map": "The motion is placed in the workspace for every tool frame; the feasible one with "
           "the lowest cost is chosen. Feasibility and clearance are shown when done.",
    "program": "The replay and INIT programs are written and validated.",
    "predict": "The controller model predicts the replay (assumed constants).",
    "upload": "The programs are uploaded to the controller and read back for comparison.",
    "run": "The robot replays the trial while the tracker records. Confirm only with the cell "
           "clear and the specimen mounted; [b]a[/b] aborts at any time.",
    "verify": "Achieved vs desired motion and interface loads, against the study's goals.",
    "refine": "Segment timing is corrected from the measured run and the replay repeated "
              "until the goals are met.",
    "report": "The trial's report is written.",
}


@dataclass(frozen=True)
class StepRow:
    name: str
    kind: str
    status: str        # pending, running, done, failed, aborted, suspended, refused, interrupted


@dataclass(frozen=True)
class SessionView:
    """One snapshot of the session for the screen."""

    session: str = ""
    state: EngineState = EngineState.IDLE
    steps: tuple[StepRow, ...] = ()
    current: str = ""
    current_kind: str = ""
    progress: tuple[float, float] | None = None      # (done, total)
    progress_text: str = ""
    message: str = ""
    summary: tuple[tuple[str, str], ...] = ()         # the last finished step's summary
    consent_prompt: str = ""
    instruments: tuple[tuple[str, str], ...] = ()     # (name, one-line status)
    log: tuple[str, ...] = ()

    @property
    def may_run(self) -> bool:
        """Run/resume is possible when nothing is running and a step is left."""
        return self.state not in (EngineState.RUNNING, EngineState.WAITING_OPERATOR) and any(
            r.status != "done" for r in self.steps)

    @property
    def css_state(self) -> str:
        """The engine state as a CSS class (styles live in app.tcss)."""
        return "-" + self.state.value.replace("_", "-")


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, dict):
        return ", ".join(f"{k} {_fmt(x)}" for k, x in list(v.items())[:6])
    if isinstance(v, list | tuple):
        return "; ".join(_fmt(x) for x in v[:4]) or "-"
    return str(v)


class SessionModel:
    """Keeps the latest :class:`SessionView` of ``engine``; ``on_change(view)`` after each event
    (called from the engine's thread: the TUI forwards it with ``call_from_thread``)."""

    MAX_LOG = 200

    def __init__(self, engine: Engine, on_change: Callable[[SessionView], None] | None = None,
                 instrument_status: Callable[[], tuple[tuple[str, str], ...]] | None = None
                 ) -> None:
        self.engine = engine
        self.on_change = on_change
        self.instrument_status = instrument_status
        self._lock = threading.Lock()
        self.view = SessionView(session=str(engine.store.root), state=engine.state,
                                steps=self._rows())
        engine.subscribe(self.handle)

    def _rows(self, running: str = "") -> tuple[StepRow, ...]:
        return tuple(StepRow(s.name, s.kind, "running" if s.name == running else st)
                     for s, st in self.engine.status())

    def refresh_instruments(self) -> None:
        if self.instrument_status is not None:
            self._set(instruments=self.instrument_status())

    def _set(self, **changes: Any) -> None:
        with self._lock:
            self.view = replace(self.view, **changes)
            view = self.view
        if self.on_change is not None:
            self.on_change(view)

    def handle(self, ev: EngineEvent) -> None:
        v = self.view
        log = v.log
        if ev.kind != "progress":
            line = f"{ev.kind.replace('_', ' ')} {ev.step} {ev.message}".strip()
            if ev.kind == "step_finished":
                line = f"{ev.step}: {ev.data.get('status')} {ev.message}".strip()
            elif ev.kind == "state":
                line = f"engine {ev.state.value.replace('_', ' ')}" + (
                    f": {ev.message}" if ev.message else "")
            log = (*log, line)[-self.MAX_LOG:]
        changes: dict[str, Any] = {"state": ev.state, "log": log}
        if ev.kind == "step_started":
            kind = str(ev.data.get("kind", ""))
            changes.update(current=ev.step, current_kind=kind, progress=None, progress_text="",
                           steps=self._rows(running=ev.step), message="")
        elif ev.kind == "step_finished":
            summary = tuple((k, _fmt(x)) for k, x in dict(ev.data.get("summary", {})).items())
            changes.update(steps=self._rows(), summary=summary, progress=None,
                           message=ev.message)
        elif ev.kind == "progress":
            changes.update(progress=(float(ev.data.get("done", 0)),
                                     float(ev.data.get("total", 0))),
                           progress_text=ev.message)
        elif ev.kind in ("message", "abort_requested"):
            changes.update(message=ev.message)
        elif ev.kind == "state":
            prompt = ev.message if ev.state is EngineState.WAITING_OPERATOR else ""
            changes.update(consent_prompt=prompt, message=ev.message)
            if ev.state in (EngineState.COMPLETED, EngineState.IDLE, EngineState.ABORTED,
                            EngineState.FAILED, EngineState.SUSPENDED):
                changes.update(steps=self._rows())
        self._set(**changes)


@dataclass
class OperatorConsent:
    """Consent asked of the operator: ``ask`` blocks the engine's thread until ``answer`` is
    called (by the TUI's confirmation screen) or an abort arrives."""

    request: Callable[[str], None] = field(default=lambda prompt: None)
    _event: threading.Event = field(default_factory=threading.Event)
    _answer: bool = False

    def ask(self, prompt: str, step: Any) -> bool:
        self._event.clear()
        self._answer = False
        self.request(prompt)
        self._event.wait()
        return self._answer

    def answer(self, ok: bool) -> None:
        self._answer = bool(ok)
        self._event.set()

    def cancel(self) -> None:
        """An abort while the question is open: the answer is no."""
        self.answer(False)
