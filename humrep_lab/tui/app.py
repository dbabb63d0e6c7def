"""``humrep tui``: the operator's screen for a session (Textual).

The app takes an engine (built by the CLI from a protocol and the instruments) and talks only
to :mod:`humrep_lab.session` and :mod:`humrep_lab.tui.model`: nothing here imports an
instrument. The engine runs in a thread worker; its events arrive through
:class:`~humrep_lab.tui.model.SessionModel` snapshots posted with ``call_from_thread``.
Keys: ``r`` run / resume, ``a`` abort (always), ``q`` quit. Before the robot moves a
:class:`Confirm` screen asks the operator; the engine waits for the answer.
"""

from __future__ import annotations

import threading
from dataclasses import replace
from pathlib import Path
from typing import ClassVar

from textual import on, work
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.reactive import reactive
from textual.screen import ModalScreen
from textual.widgets import Button, DataTable, Footer, Header, Log, ProgressBar, Static
from textual.widgets.data_table import RowDoesNotExist

from humrep_lab.session.engine import Engine, EngineState
from humrep_lab.tui.model import WHAT_TO_DO, OperatorConsent, SessionModel, SessionView


class Confirm(ModalScreen[bool]):
    """'The robot will move: go?' — returns True only on an explicit yes."""

    BINDINGS: ClassVar = [Binding("y", "answer(True)", "yes"), Binding("n", "answer(False)", "no"),
                Binding("escape", "answer(False)", "no")]

    def __init__(self, prompt: str) -> None:
        super().__init__()
        self.prompt = prompt

    def compose(self) -> ComposeResult:
        with Vertical(id="confirm-box"):
            yield Static(self.prompt, id="confirm-prompt")
            with Horizontal(id="confirm-buttons"):
                yield Button("Yes, move (y)", id="yes", variant="error")
                yield Button("No (n)", id="no", variant="primary")

    def action_answer(self, ok: bool) -> None:
        self.dismiss(ok)

    @on(Button.Pressed, "#yes")
    def _yes(self) -> None:
        self.dismiss(True)

    @on(Button.Pressed, "#no")
    def _no(self) -> None:
        self.dismiss(False)


class OperatorApp(App):
    """The session screen: steps, the current step's panel, instruments, log."""

    CSS_PATH = "app.tcss"
    TITLE = "humrep_lab"
    BINDINGS: ClassVar = [Binding("r", "run", "run / resume"),
                Binding("a", "abort", "ABORT", priority=True),
                Binding("q", "quit", "quit")]

    view: reactive[SessionView] = reactive(SessionView, always_update=True)

    def __init__(self, engine: Engine, consent: OperatorConsent, *,
                 instrument_status=None, refresh_s: float = 0.25) -> None:
        super().__init__()
        self.engine = engine
        self.consent = consent
        consent.request = self._request_consent
        self.model = SessionModel(engine, on_change=self._from_engine,
                                  instrument_status=instrument_status)
        self.refresh_s = refresh_s
        self.set_reactive(OperatorApp.view, self.model.view)
        self.result = None

    # -- layout ---------------------------------------------------------------------------
    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal(id="main"):
            yield DataTable(id="steps", cursor_type="row", zebra_stripes=True)
            with Vertical(id="panel"):
                yield Static(id="state")
                yield Static(id="step-title")
                yield Static(id="what-to-do")
                yield ProgressBar(id="progress", show_eta=False)
                yield Static(id="summary")
                yield Static(id="instruments")
        yield Log(id="log", max_lines=500)
        yield Footer()

    def on_mount(self) -> None:
        table = self.query_one("#steps", DataTable)
        table.add_columns("step", "status")
        for row in self.view.steps:
            table.add_row(row.name, row.status, key=row.name)
        self.sub_title = Path(self.view.session).name
        if self.model.instrument_status is not None:
            self.set_interval(self.refresh_s, self._refresh_instruments)
        self.watch_view(self.view)

    # -- engine → screen ------------------------------------------------------------------
    def _from_engine(self, view: SessionView) -> None:
        """Called on the engine's thread (or the UI's for instrument refreshes)."""
        try:
            self.call_from_thread(self._set_view, view)
        except RuntimeError:   # already on the app's thread
            self._set_view(view)

    def _set_view(self, view: SessionView) -> None:
        self.view = view

    def watch_view(self, view: SessionView) -> None:
        if not self.is_mounted:
            return
        for cls in [c for c in self.screen.classes if c.startswith("-")]:
            self.screen.remove_class(cls)
        self.screen.add_class(view.css_state)
        self.query_one("#state", Static).update(
            f"engine: [b]{view.state.value.replace('_', ' ')}[/b]"
            + (f" \N{EM DASH} {view.message}" if view.message else ""))
        table = self.query_one("#steps", DataTable)
        for row in view.steps:
            try:
                table.update_cell(row.name, table.ordered_columns[1].key, row.status)
            except RowDoesNotExist:   # a step added after mount
                table.add_row(row.name, row.status, key=row.name)
        kind = view.current_kind or (view.steps[0].kind if view.steps else "")
        self.query_one("#step-title", Static).update(f"[b]{view.current or 'ready'}[/b]")
        self.query_one("#what-to-do", Static).update(WHAT_TO_DO.get(kind, ""))
        bar = self.query_one("#progress", ProgressBar)
        if view.progress is not None and view.progress[1] > 0:
            bar.update(total=view.progress[1], progress=view.progress[0])
        else:   # no step progress: an empty bar (never the animated indeterminate one)
            bar.update(total=1, progress=1 if view.state is EngineState.COMPLETED else 0)
        self.query_one("#summary", Static).update(
            "\n".join(f"{k}: {v}" for k, v in view.summary) or "")
        self.query_one("#instruments", Static).update(
            "  ".join(f"[b]{k}[/b] {v}" for k, v in view.instruments) or "instruments: none")
        log = self.query_one("#log", Log)
        if len(view.log) > log.line_count:
            log.write_lines(view.log[log.line_count:])

    @work(thread=True, exclusive=True, exit_on_error=False, group="status")
    def _refresh_instruments(self) -> None:
        """Ask the instruments for their state off the UI thread (a slow link never freezes
        the screen); the answer arrives as a new view."""
        self.model.refresh_instruments()

    # -- consent --------------------------------------------------------------------------
    def _request_consent(self, prompt: str) -> None:
        """From the engine's thread: show the confirmation; its answer releases the engine."""
        self.call_from_thread(self.push_screen, Confirm(prompt), self.consent.answer)

    # -- actions --------------------------------------------------------------------------
    def action_run(self) -> None:
        if self.view.may_run:
            self._run_engine()

    @work(thread=True, exclusive=True, exit_on_error=False, group="engine")
    def _run_engine(self) -> None:
        self.result = self.engine.run()

    def action_abort(self) -> None:
        """Abort: the engine sends the controller's ABORT at once (from a thread, so a slow
        network never freezes the screen) and the step stops."""
        if self.engine.state in (EngineState.RUNNING, EngineState.WAITING_OPERATOR):
            # first: the ABORT leaves (a plain thread starts in microseconds; a network that
            # hangs never freezes the screen), then the screen says so
            threading.Thread(target=self.engine.request_abort, args=("operator abort (TUI)",),
                             name="tui-abort", daemon=True).start()
            self._set_view(replace(self.view, message="ABORT requested: sending the "
                                                      "controller's ABORT"))

