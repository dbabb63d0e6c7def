"""Waiting for a program to end (instruments/fanuc/idle.py): idle returns the status, an alarm
or an abort raises with the controller's own code and text, overtime raises; the caller's
sleep and abort check are used between polls. Scripted STATUS answers, no real time."""

from __future__ import annotations

import math

import pytest

from instruments.fanuc.errors import ProgramOverdueError, ProgramStoppedError
from instruments.fanuc.idle import ended, wait_ended
from instruments.fanuc.interface import ControllerStatus, ProgramState

RUN = ControllerStatus(ProgramState.RUNNING, "MAIN", 4)
IDLE = ControllerStatus(ProgramState.IDLE, "", 0)


class Scripted:
    """A controller whose STATUS answers are given in advance (the last one repeats)."""

    def __init__(self, *answers: ControllerStatus) -> None:
        self.answers = list(answers)
        self.asked = 0

    def status(self) -> ControllerStatus:
        self.asked += 1
        return self.answers.pop(0) if len(self.answers) > 1 else self.answers[0]


def test_wait_returns_the_idle_status_after_sleeping_between_polls():
    ctl = Scripted(RUN, RUN, ControllerStatus(ProgramState.PAUSED, "MAIN", 5), IDLE)
    slept, checked = [], []
    st = wait_ended(ctl, "MAIN", math.inf, poll_s=0.25, sleep=slept.append,
                    check=lambda: checked.append(ctl.asked))
    assert st is IDLE and ctl.asked == 4
    assert slept == [0.25] * 3 and checked == [0, 1, 2, 3]      # the check before each poll


@pytest.mark.parametrize("state", [ProgramState.ALARM, ProgramState.ABORTED])
def test_an_alarm_or_abort_raises_with_the_controller_s_text(state):
    stop = ControllerStatus(state, "MAIN", 17, 11050, "SRVO-050 Collision Detect alarm")
    with pytest.raises(ProgramStoppedError, match=rf"MAIN line 17: controller {state.value} "
                                                  r"\(code 11050: SRVO-050") as exc:
        wait_ended(Scripted(RUN, stop), "MAIN", math.inf, poll_s=0.0, sleep=lambda s: None)
    assert (exc.value.code, exc.value.text) == (11050, "SRVO-050 Collision Detect alarm")
    # the program name comes from the caller when the controller reports none
    with pytest.raises(ProgramStoppedError, match=r"^INIT line 0"):
        ended(Scripted(ControllerStatus(state)), "INIT", math.inf)


def test_overtime_raises_and_an_abort_check_stops_the_wait():
    with pytest.raises(ProgramOverdueError, match="MAIN still running at line 4"):
        ended(Scripted(RUN), "MAIN", -math.inf)
    assert ended(Scripted(RUN), "MAIN", math.inf) is None
    assert ended(Scripted(IDLE), "MAIN", -math.inf) is IDLE     # idle wins over the deadline

    class Abort(Exception):
        pass

    def check():
        raise Abort

    ctl = Scripted(RUN)
    with pytest.raises(Abort):
        wait_ended(ctl, "MAIN", math.inf, poll_s=0.0, check=check)
    assert ctl.asked == 0
