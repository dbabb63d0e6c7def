"""Fault injection between the driver and the simulated controller: each fault is reported
clearly, nothing is left half-uploaded, and the controller's state is asked afterwards."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest

from instruments.fanuc import protocol as P
from instruments.fanuc.client import FanucController
from instruments.fanuc.errors import (
    ControllerConnectionError,
    ControllerLoginError,
    ControllerTimeoutError,
    ReadbackMismatchError,
)
from instruments.fanuc.interface import ProgramState
from instruments.fanuc.sim import SimControllerServer, SimControllerSettings
from tests.fakes.tcp_proxy import FaultyProxy

from .conftest import FAST, settings_for
from .test_fanuc_driver import run_to_end, wait_for

pytestmark = pytest.mark.timeout(60)


def until(predicate, timeout_s=15.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.01)
    raise AssertionError(f"condition not met within {timeout_s} s")


@pytest.fixture
def proxied(sim_controller) -> Iterator[tuple[FanucController, FaultyProxy, FaultyProxy]]:
    """The driver talking to the simulator through proxies on the command and stream ports."""
    cmd = FaultyProxy(sim_controller.command_address)
    stream = FaultyProxy(sim_controller.stream_address)
    c = FanucController(settings_for(sim_controller, command_port=cmd.port,
                                     stream_port=stream.port, call_timeout_s=1.0))
    try:
        yield c, cmd, stream
    finally:
        c.close()
        cmd.close()
        stream.close()


def test_ftp_drop_mid_upload_leaves_nothing_behind(controller, sim_controller, program_path):
    init_size = len(program_path.with_name("T_INIT.LS").read_bytes())
    assert len(program_path.read_bytes()) > init_size + 100
    sim_controller.faults.drop_upload_after_bytes = init_size + 100   # INIT goes, T breaks
    with pytest.raises(ControllerConnectionError, match="removed T_INIT again") as err:
        controller.upload(program_path)
    assert "upload of T.LS" in str(err.value)
    assert sim_controller.controller.programs() == []
    sim_controller.faults.drop_upload_after_bytes = None
    assert controller.programs() == []                  # asked: the device holds neither
    assert controller.upload(program_path).verified     # and the next upload works


def test_refused_login_is_reported(controller, sim_controller, program_path):
    sim_controller.faults.refuse_login = True
    with pytest.raises(ControllerLoginError, match=r"login refused.*530"):
        controller.upload(program_path)
    assert sim_controller.controller.programs() == []


def test_corrupted_read_back_is_an_error_and_nothing_runs(controller, sim_controller,
                                                         program_path):
    sim_controller.faults.corrupt_readback = True
    with pytest.raises(ReadbackMismatchError, match=r"P\[1\] differs"):
        controller.upload(program_path)
    assert sim_controller.controller.programs() == []
    assert sim_controller.controller.runs == []
    assert controller.status().state == ProgramState.IDLE


def test_socket_drop_mid_run_aborts_and_is_reported(proxied, sim_controller, program_path):
    c, cmd, stream_proxy = proxied
    c.upload(program_path)
    run_to_end(c, "T_INIT")
    stream = c.open_joint_stream()
    c.run("T", confirm=True)
    assert len(stream.read(5.0))
    cmd.drop()
    stream_proxy.drop()
    with pytest.raises(ControllerConnectionError):
        while True:                                   # what arrived before the drop, then...
            stream.read(5.0)
    st = wait_for(c, {ProgramState.ABORTED})          # asked again over a new connection
    assert st.error_code == P.ERR_HOST_LOST and "host connection lost" in st.error_text


def test_without_abort_on_host_loss_the_program_carries_on(program_path):
    settings = SimControllerSettings(abort_on_host_loss=False, **FAST)
    with SimControllerServer(settings) as sim, FaultyProxy(sim.command_address) as cmd, \
            FanucController(settings_for(sim, command_port=cmd.port)) as c:
        c.upload(program_path)
        run_to_end(c, "T_INIT")
        c.run("T", confirm=True)
        cmd.drop()
        assert c.status().state == ProgramState.RUNNING       # asked over a new connection
        assert wait_for(c, {ProgramState.IDLE, ProgramState.ABORTED}).state == ProgramState.IDLE


def test_stalled_controller_heartbeats_are_detected(proxied, sim_controller):
    c, _, _ = proxied
    assert c.status().state == ProgramState.IDLE
    sim_controller.faults.stall = True
    until(lambda: "no heartbeat" in c.link_note)      # the heartbeat thread noticed
    with pytest.raises(ControllerTimeoutError, match="no answer"):
        c.status()
    sim_controller.faults.stall = False
    assert c.status().state == ProgramState.IDLE      # reconnects, and the state is asked


def test_stalled_host_heartbeats_abort_the_run(proxied, sim_controller, program_path):
    c, cmd, _ = proxied
    c.upload(program_path)
    run_to_end(c, "T_INIT")
    c.run("T", confirm=True)
    cmd.stall = True                                  # nothing from the host reaches the server
    ctrl = sim_controller.controller
    until(lambda: ctrl.status().state == ProgramState.ABORTED)
    assert ctrl.status().error_code == P.ERR_HOST_LOST
    cmd.stall = False
    cmd.drop()
    assert wait_for(c, {ProgramState.ABORTED}).error_code == P.ERR_HOST_LOST


def test_alarm_mid_program_stops_and_is_reported(controller, sim_controller, program_path):
    controller.upload(program_path)
    run_to_end(controller, "T_INIT")
    sim_controller.faults.alarm_at_s = 0.3
    st = run_to_end(controller, "T")
    assert st.state == ProgramState.ALARM and st.program == "T"
    assert st.error_code == 11050 and st.error_text.startswith("SRVO-050")
    ctrl = sim_controller.controller
    now = ctrl.clock.now()
    assert np.array_equal(ctrl.true_joints_at(now), ctrl.true_joints_at(now + 1.0))
    sim_controller.faults.alarm_at_s = None
    assert run_to_end(controller, "T").state == ProgramState.IDLE   # runs again after reset


def test_slow_network_loses_nothing(proxied, program_path):
    c, cmd, stream_proxy = proxied
    cmd.delay_s = stream_proxy.delay_s = 0.03         # 30 ms each way, every chunk
    c.upload(program_path)
    run_to_end(c, "T_INIT")
    with c.open_joint_stream() as stream:
        st = run_to_end(c, "T")
        pages = [stream.read(2.0) for _ in range(3)]
    assert st.state == ProgramState.IDLE
    seq = np.concatenate([p.seq for p in pages])
    assert len(seq) > 10 and np.array_equal(seq, np.arange(seq[0], seq[0] + len(seq)))
