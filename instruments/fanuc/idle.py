"""Waiting for a program to end: the one reading of STATUS every caller shares.

A program has ended well when the controller is ``IDLE``; ``ALARM`` or ``ABORTED`` end it badly
(:class:`~instruments.fanuc.errors.ProgramStoppedError`, with the controller's own code and
text), and still ``RUNNING``/``PAUSED`` past the caller's deadline is
:class:`~instruments.fanuc.errors.ProgramOverdueError`. Callers translate these into their
own error types (a calibration error, a session's instrument fault). Times are
``time.monotonic()`` seconds.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from instruments.fanuc.errors import ProgramOverdueError, ProgramStoppedError
from instruments.fanuc.interface import ControllerStatus, ProgramState, RobotController


def ended(controller: RobotController, name: str, deadline: float) -> ControllerStatus | None:
    """Ask STATUS once: the status when the controller is idle, None while program ``name``
    still runs (or is paused) before ``deadline``; raise when it stopped or is overdue."""
    st = controller.status()
    if st.state is ProgramState.IDLE:
        return st
    if st.state in (ProgramState.ALARM, ProgramState.ABORTED):
        raise ProgramStoppedError(
            f"{st.program or name} line {st.line}: controller {st.state.value} "
            f"(code {st.error_code}: {st.error_text or 'no text'})",
            code=st.error_code, text=st.error_text)
    if time.monotonic() > deadline:
        raise ProgramOverdueError(f"{name} still {st.state.value} at line {st.line} when the "
                                  "time allowed for it had passed")
    return None


def wait_ended(controller: RobotController, name: str, deadline: float, *, poll_s: float,
               sleep: Callable[[float], None] = time.sleep,
               check: Callable[[], None] | None = None) -> ControllerStatus:
    """Poll :func:`ended` every ``poll_s`` until the controller is idle (its status returned).
    ``sleep`` waits between polls (e.g. one that an abort interrupts), ``check`` runs before
    each poll (e.g. raises when the operator aborted)."""
    while True:
        if check is not None:
            check()
        st = ended(controller, name, deadline)
        if st is not None:
            return st
        sleep(poll_s)
