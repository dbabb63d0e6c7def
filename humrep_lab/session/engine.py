"""The session engine: runs a compiled protocol's steps in order against a session folder.

One engine holds the step-handler table, an explicit state machine and the session store (the
bluesky RunEngine's shape, kept small). It

* resumes at the first step without a ``done`` attempt (also in a new process after a crash);
* never overwrites: every run of a step is a new attempt folder;
* asks for consent before every step that moves the robot (:class:`Consent`: the operator in the
  TUI, or the protocol's explicit ``robot_consent = "granted"`` headless);
* suspends on :class:`~humrep_lab.session.errors.InstrumentFault` with the reason persisted, and
  resumes (a new attempt of that step) when :meth:`Engine.run` is called again;
* aborts on :meth:`Engine.request_abort` from any thread: the controller's ABORT is sent at once
  from the calling thread (it does not wait for the step to notice), and the running step stops
  at its next :meth:`StepContext.check_abort` or abortable wait.

It prints nothing: every change is published as an :class:`EngineEvent` to subscribers (the log,
the TUI, the CLI) and :meth:`Engine.run` returns a :class:`SessionResult`.
"""

from __future__ import annotations

import contextlib
import enum
import threading
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from humrep_lab.errors import HumrepError
from humrep_lab.session.errors import (
    AbortRequested,
    ConsentRefused,
    InstrumentFault,
    SessionError,
)
from humrep_lab.session.protocol import StepSpec
from humrep_lab.session.store import SessionStore, StepRecord, _utc_now


class EngineState(enum.Enum):
    IDLE = "idle"
    RUNNING = "running"
    WAITING_OPERATOR = "waiting_operator"
    SUSPENDED = "suspended"
    ABORTED = "aborted"
    COMPLETED = "completed"
    FAILED = "failed"


_S = EngineState
_TRANSITIONS: Mapping[EngineState, frozenset[EngineState]] = {
    _S.IDLE: frozenset({_S.RUNNING}),
    _S.RUNNING: frozenset({_S.WAITING_OPERATOR, _S.SUSPENDED, _S.ABORTED, _S.COMPLETED,
                           _S.FAILED, _S.IDLE}),
    _S.WAITING_OPERATOR: frozenset({_S.RUNNING, _S.ABORTED, _S.IDLE}),
    _S.SUSPENDED: frozenset({_S.RUNNING}),
    _S.ABORTED: frozenset({_S.RUNNING}),
    _S.COMPLETED: frozenset({_S.RUNNING}),
    _S.FAILED: frozenset({_S.RUNNING}),
}


@dataclass(frozen=True)
class EngineEvent:
    """One thing the engine did: ``kind`` is state, step_started, step_finished, progress,
    message or abort_requested (published from the aborting thread, at once)."""

    kind: str
    state: EngineState
    step: str = ""
    message: str = ""
    data: Mapping[str, Any] = field(default_factory=dict)
    t_monotonic: float = field(default_factory=time.monotonic)


@dataclass(frozen=True)
class SessionResult:
    """How :meth:`Engine.run` ended."""

    status: str                      # completed, suspended, aborted, failed, refused
    reason: str = ""
    step: str = ""                   # the step it ended on ("" when completed)
    completed_steps: tuple[str, ...] = ()


class Consent(Protocol):
    """Whether the robot may move now; ``ask`` blocks until the answer (the TUI's modal)."""

    def ask(self, prompt: str, step: StepSpec) -> bool: ...


@dataclass(frozen=True)
class ProtocolConsent:
    """The protocol's own consent (headless runs): granted or not, for every robot motion."""

    granted: bool

    def ask(self, prompt: str, step: StepSpec) -> bool:
        return self.granted


@dataclass
class Instruments:
    """The instruments a session uses (any may be None for offline steps)."""

    controller: Any = None       # instruments.fanuc.interface.RobotController
    tracker: Any = None          # instruments.optotrak.interface.Tracker
    trigger: Any = None          # instruments.optotrak.interface.TriggerBox
    extra: dict[str, Any] = field(default_factory=dict)  # e.g. the simulated lab for truth

    def close(self) -> None:
        """Close the drivers, then whatever else was opened with them (e.g. a simulated lab)."""
        for dev in (self.trigger, self.tracker, self.controller, self.extra.get("lab")):
            if dev is not None:
                with contextlib.suppress(Exception):  # closing must not mask why we stop
                    dev.close()


@dataclass(frozen=True)
class StepOutcome:
    """What a step handler returns: output files (key -> path inside the attempt folder) and a
    JSON-able summary shown by the TUI and the CLI."""

    outputs: Mapping[str, str] = field(default_factory=dict)
    summary: Mapping[str, Any] = field(default_factory=dict)


class StepContext:
    """What a step handler may use: its spec and attempt folder, earlier steps' outputs, the
    instruments, progress reporting, abort checks and abortable waits."""

    def __init__(self, engine: Engine, spec: StepSpec, attempt_dir: Path) -> None:
        self._engine = engine
        self.spec = spec
        self.dir = attempt_dir
        self.store = engine.store
        self.instruments = engine.instruments
        self.settings: Mapping[str, Any] = spec.settings

    def completed(self, kind: str, *, trial_level: bool = True) -> tuple[Path, StepRecord]:
        """The attempt folder and record of the latest completed step of ``kind`` before this
        one (the same trial and repetition for trial steps, else any)."""
        for spec in reversed(self._engine.steps[: self.spec.index - 1]):
            if spec.kind != kind:
                continue
            if trial_level and self.spec.trial is not None and spec.trial is not None and (
                    spec.trial != self.spec.trial or spec.repetition != self.spec.repetition):
                continue
            done = self.store.completed(spec)
            if done is None:
                raise SessionError(f"step {self.spec.name} needs {spec.name}, which has not "
                                   "completed")
            return done
        raise SessionError(f"step {self.spec.name} needs an earlier {kind!r} step; the protocol "
                           "has none")

    def output(self, kind: str, key: str, *, trial_level: bool = True) -> Path:
        """The file ``key`` of :meth:`completed` ``(kind)``."""
        path, rec = self.completed(kind, trial_level=trial_level)
        if key not in rec.outputs:
            raise SessionError(f"step {rec.step} has no output {key!r} "
                               f"(it has {', '.join(rec.outputs) or 'none'})")
        return path / rec.outputs[key]

    def has_step(self, kind: str) -> bool:
        return any(s.kind == kind for s in self._engine.steps[: self.spec.index - 1])

    def progress(self, done: float, total: float, message: str = "") -> None:
        self._engine._publish("progress", step=self.spec.name, message=message,
                              data={"done": done, "total": total})

    def message(self, text: str, **data: Any) -> None:
        self._engine._publish("message", step=self.spec.name, message=text, data=data)

    def check_abort(self) -> None:
        if self._engine._abort.is_set():
            raise AbortRequested(self._engine._abort_reason or "abort requested")

    def wait(self, seconds: float) -> None:
        """Sleep that an abort interrupts at once."""
        if self._engine._abort.wait(max(0.0, seconds)):
            self.check_abort()

    def require_consent(self, prompt: str) -> None:
        """Ask before the robot moves (also inside a step, e.g. before each program run)."""
        self._engine._ask_consent(prompt, self.spec)


StepHandler = Callable[[StepContext], StepOutcome]


class Engine:
    """Runs ``steps`` against ``store`` with the ``handlers`` table (kind → handler)."""

    def __init__(self, store: SessionStore, steps: Sequence[StepSpec],
                 handlers: Mapping[str, StepHandler], *, consent: Consent,
                 instruments: Instruments | None = None) -> None:
        missing = sorted({s.kind for s in steps} - set(handlers))
        if missing:
            raise SessionError(f"no handler for step kind(s) {', '.join(missing)}")
        self.store = store
        self.steps = list(steps)
        self.handlers = dict(handlers)
        self.consent = consent
        self.instruments = instruments or Instruments()
        self._state = EngineState.IDLE
        self._lock = threading.RLock()
        self._abort = threading.Event()
        self._abort_reason = ""
        self._subscribers: list[Callable[[EngineEvent], None]] = []
        self.current: StepSpec | None = None

    # -- observation ----------------------------------------------------------------------
    @property
    def state(self) -> EngineState:
        return self._state

    def subscribe(self, callback: Callable[[EngineEvent], None]) -> None:
        """``callback(event)`` for every event, called from the engine's thread."""
        self._subscribers.append(callback)

    def _publish(self, kind: str, *, step: str = "", message: str = "",
                 data: Mapping[str, Any] | None = None) -> None:
        ev = EngineEvent(kind, self._state, step, message, dict(data or {}))
        if kind != "progress":
            self.store.log({"event": kind, "state": ev.state.value, "step": step,
                            "message": message, "data": ev.data})
        for cb in list(self._subscribers):
            cb(ev)

    def _set_state(self, new: EngineState, message: str = "") -> None:
        with self._lock:
            if new is self._state:
                return
            if new not in _TRANSITIONS[self._state]:
                raise SessionError(f"illegal engine transition {self._state.value} -> "
                                   f"{new.value}")
            self._state = new
        self._publish("state", step=self.current.name if self.current else "", message=message)

    def status(self) -> list[tuple[StepSpec, str]]:
        """Each step and its latest status (``pending``, ``interrupted`` or a record status)."""
        out = []
        for spec in self.steps:
            if self.store.completed(spec) is not None:
                out.append((spec, "done"))
                continue
            latest = self.store.latest(spec)
            if latest is None:
                out.append((spec, "pending"))
            else:
                out.append((spec, "interrupted" if latest[1] is None else latest[1].status))
        return out

    def next_step(self) -> StepSpec | None:
        """The first step without a done attempt."""
        for spec in self.steps:
            if self.store.completed(spec) is None:
                return spec
        return None

    # -- control --------------------------------------------------------------------------
    def request_abort(self, reason: str = "operator abort") -> None:
        """Abort from any thread: the controller's ABORT goes out now; the step stops next."""
        self._abort_reason = reason
        self._abort.set()
        cancel = getattr(self.consent, "cancel", None)   # an open question is answered "no"
        if cancel is not None:
            cancel()
        ctrl = self.instruments.controller
        sent = "no controller"
        if ctrl is not None:
            try:
                ctrl.abort()
                sent = "the controller's ABORT was sent"
            except HumrepError as exc:  # the step will report; the log keeps it
                sent = f"the controller's ABORT FAILED: {exc}"
        self._publish("abort_requested", step=self.current.name if self.current else "",
                      message=f"{reason}: {sent}")

    def _ask_consent(self, prompt: str, spec: StepSpec) -> None:
        self._set_state(EngineState.WAITING_OPERATOR, prompt)
        try:
            ok = self.consent.ask(prompt, spec)
        finally:
            if self._state is EngineState.WAITING_OPERATOR:
                self._set_state(EngineState.RUNNING)
        if self._abort.is_set():
            raise AbortRequested(self._abort_reason or "abort requested")
        if not ok:
            raise ConsentRefused(f"robot motion not allowed: {prompt}")

    def run(self, *, until: str | None = None) -> SessionResult:
        """Run from the first unfinished step to the end (or through step ``until``); returns
        how it ended. Call again to resume after a suspension, abort or refusal."""
        self._abort.clear()
        self._abort_reason = ""
        self._set_state(EngineState.RUNNING, "run")
        done: list[str] = []
        while True:
            spec = self.next_step()
            if spec is None:
                self.current = None
                self._set_state(EngineState.COMPLETED, "all steps done")
                return SessionResult("completed", completed_steps=tuple(done))
            result = self._run_step(spec)
            if result is not None:
                return SessionResult(result[0], result[1], spec.name, tuple(done))
            done.append(spec.name)
            if until is not None and spec.name == until:
                self.current = None
                self._set_state(EngineState.IDLE, f"stopped after {until}")
                return SessionResult("stopped", f"stopped after {until}", spec.name,
                                     tuple(done))

    def _run_step(self, spec: StepSpec) -> tuple[str, str] | None:
        """Run one attempt of ``spec``; None when done, else (status, reason)."""
        self.current = spec
        k, attempt_dir = self.store.new_attempt(spec)
        started = _utc_now()
        self._publish("step_started", step=spec.name, data={"attempt": k, "kind": spec.kind})

        def finish(status: str, reason: str = "", outcome: StepOutcome | None = None) -> None:
            outcome = outcome or StepOutcome()
            rec = StepRecord(step=spec.name, kind=spec.kind, attempt=k, status=status,
                             reason=reason, started_utc=started, finished_utc=_utc_now(),
                             outputs=dict(outcome.outputs), summary=dict(outcome.summary))
            self.store.finish(attempt_dir, rec)
            self._publish("step_finished", step=spec.name, message=reason,
                          data={"attempt": k, "status": status, "summary": rec.summary})

        ctx = StepContext(self, spec, attempt_dir)
        try:
            ctx.check_abort()
            if spec.moves_robot:
                ctx.require_consent(f"{spec.name}: the robot will move. Cell clear, specimen "
                                    "mounted, abort at hand?")
            outcome = self.handlers[spec.kind](ctx)
        except AbortRequested as exc:
            finish("aborted", str(exc))
            self._set_state(EngineState.ABORTED, str(exc))
            return "aborted", str(exc)
        except ConsentRefused as exc:
            finish("refused", str(exc))
            self._set_state(EngineState.IDLE, str(exc))
            return "refused", str(exc)
        except InstrumentFault as exc:
            finish("suspended", str(exc))
            self._set_state(EngineState.SUSPENDED, str(exc))
            return "suspended", str(exc)
        except HumrepError as exc:
            finish("failed", str(exc))
            self._set_state(EngineState.FAILED, str(exc))
            return "failed", str(exc)
        except Exception as exc:  # an internal error: recorded with its traceback, not hidden
            (attempt_dir / "traceback.txt").write_text(traceback.format_exc(), encoding="utf-8")
            finish("failed", f"internal error: {type(exc).__name__}: {exc}")
            self._set_state(EngineState.FAILED, str(exc))
            return "failed", f"internal error: {type(exc).__name__}: {exc}"
        if self._abort.is_set():   # the step finished, but an abort arrived meanwhile
            finish("aborted", self._abort_reason)
            self._set_state(EngineState.ABORTED, self._abort_reason)
            return "aborted", self._abort_reason
        finish("done", outcome=outcome)
        return None
