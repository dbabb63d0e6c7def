"""The real driver against the simulated controller over loopback: upload with read-back,
RUN with confirmation, STATUS lines, PAUSE/RESUME, ABORT (also while a call is blocked), the
joint stream, the controller's refusals and alarms."""

from __future__ import annotations

import socket
import threading
import time
from dataclasses import replace

import numpy as np
import pytest

from humrep_lab.robot.conventions import fanuc_to_urdf
from humrep_lab.robot.model import m20ia
from instruments.fanuc import ftp
from instruments.fanuc import protocol as P
from instruments.fanuc.client import FanucController
from instruments.fanuc.controller_model import simulate
from instruments.fanuc.errors import (
    ConfirmationRequired,
    ControllerError,
    DeviceFullError,
    ProgramInUseError,
    ProgramLoadError,
    WriteProtectedError,
)
from instruments.fanuc.interface import JointStream, ProgramState, RobotController
from instruments.fanuc.ls import ProgramValidationError, load_ls
from instruments.fanuc.settings import FanucSettings
from instruments.fanuc.sim import ERR_LIMIT, SimControllerServer, SimControllerSettings
from instruments.simclock import RobotStateSource

from .conftest import FAST, settings_for, write_programs

pytestmark = pytest.mark.timeout(60)
F32_DEG = 300.0 * 2.0 ** -23          # float32 rounding of a joint angle up to 300 deg, deg


def wait_for(controller, states, timeout_s=15.0):
    """Poll STATUS until its state is in ``states`` (generous timeout, never a fixed sleep)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        st = controller.status()
        if st.state in states:
            return st
        time.sleep(0.01)
    raise AssertionError(f"controller still {st} after {timeout_s} s")


def run_to_end(controller, name):
    controller.run(name, confirm=True)
    return wait_for(controller, {ProgramState.IDLE, ProgramState.ALARM, ProgramState.ABORTED})


def test_driver_and_simulator_conform_to_the_interfaces(controller, sim_controller):
    assert isinstance(controller, RobotController)
    assert isinstance(sim_controller.controller, RobotStateSource)
    with controller.open_joint_stream() as stream:
        assert isinstance(stream, JointStream)


def test_upload_reads_back_and_loads_init_with_main(controller, sim_controller, program_path):
    result = controller.upload(program_path)
    assert result.name == "T" and result.device == "MD:" and result.verified
    assert result.n_bytes == len(program_path.read_bytes())
    assert controller.programs() == ["T", "T_INIT"] == sim_controller.controller.programs()
    assert sim_controller.controller.program("T") == load_ls(program_path)


def test_a_program_that_fails_check_is_not_uploaded(controller, sim_controller, tmp_path):
    path = write_programs(tmp_path, targets=((10.0, 5.0, 0.0, 0.0, -90.0, 0.0),))
    text = path.read_text().replace("J1=   10.000000", "J1=  175.000000")
    assert "175.0" in text
    path.write_text(text)          # beyond J1's 170 deg limit
    with pytest.raises(ProgramValidationError, match="J1"):
        controller.upload(path)
    assert sim_controller.controller.programs() == []


def test_run_needs_explicit_confirmation(controller, sim_controller, program_path):
    controller.upload(program_path)
    for confirm in (False, None, 1):
        with pytest.raises(ConfirmationRequired):
            controller.run("T", confirm=confirm)  # type: ignore[arg-type]
    # and the server refuses an unconfirmed RUN on the wire, too (one client per server tag:
    # the driver lets go of the command connection first)
    controller.close()
    with socket.create_connection(sim_controller.command_address, timeout=5) as s:
        s.sendall(P.encode(P.Hello(1)) + P.encode(P.Run(2, "T", False)))
        r, got = P.FrameReader(), []
        while not any(isinstance(m, P.Ack) for m in got):
            got += r.feed(s.recv(4096))
    ack = next(m for m in got if isinstance(m, P.Ack))
    assert ack.code == P.ERR_NOT_CONFIRMED
    assert sim_controller.controller.runs == []
    assert sim_controller.controller.status().state == ProgramState.IDLE


def test_run_reports_lines_and_streams_the_controller_model_in_real_time(
        controller, sim_controller, program_path):
    ctrl = sim_controller.controller
    controller.upload(program_path)
    assert run_to_end(controller, "T_INIT").state == ProgramState.IDLE
    with controller.open_joint_stream() as stream:
        controller.run("T", confirm=True)
        lines = set()
        while (st := controller.status()).state == ProgramState.RUNNING:
            lines.add(st.line)
        samples = [stream.read(1.0)]
        end = samples[0].t_controller_s[-1]
        while not len(samples[-1]) or samples[-1].t_controller_s[-1] < end + 0.1:
            samples.append(stream.read(1.0))
    assert st.state == ProgramState.IDLE and st.program == "T" and st.error_code == 0
    assert lines <= {3, 4, 5} and 4 in lines       # /MN lines of the three motions
    seq = np.concatenate([s.seq for s in samples])
    t = np.concatenate([s.t_controller_s for s in samples])
    q = np.concatenate([s.q for s in samples])
    assert np.array_equal(seq, np.arange(seq[0], seq[0] + len(seq)))    # nothing lost
    period_ms = ctrl.settings.stream_period_s * 1000
    assert np.abs(np.diff(t) * 1000 - period_ms).max() <= 1.0          # ms clock rounding
    # ground truth: the plant's own prediction, placed at the time RUN started
    _name, t_start = ctrl.runs[-1]
    program = load_ls(program_path)
    run = simulate(program, start_joints_urdf=fanuc_to_urdf(np.radians(
        program.positions[1].joints_deg)), settings=ctrl.plant)
    t_lab = t - ctrl.settings.clock_offset_s
    tau = t_lab - t_start
    inside = (tau >= 0) & (tau <= run.achieved_duration_s)
    assert inside.sum() >= 0.9 * run.achieved_duration_s / ctrl.settings.stream_period_s
    ref = np.stack([np.interp(tau[inside], run.times, run.q[:, k]) for k in range(6)], axis=1)
    # bound: 0.5 ms timestamp rounding times the peak speed, plus float32 degrees
    bound = 0.5e-3 * np.abs(run.qd).max() + 2 * np.radians(F32_DEG)
    assert np.abs(q[inside] - ref).max() <= bound
    final = fanuc_to_urdf(np.radians(program.positions[3].joints_deg))
    assert np.abs(q[-1] - final).max() <= 2 * np.radians(F32_DEG)


def test_pause_freezes_and_resume_finishes(controller, sim_controller, program_path):
    controller.upload(program_path)
    run_to_end(controller, "T_INIT")
    controller.run("T", confirm=True)
    controller.pause()
    paused = wait_for(controller, {ProgramState.PAUSED})
    ctrl = sim_controller.controller
    now = ctrl.clock.now()
    q1 = ctrl.true_joints_at(now)
    q2 = ctrl.true_joints_at(now + 0.5)
    assert np.array_equal(q1, q2) and paused.line >= 3
    with pytest.raises(ControllerError, match="INTP-106"):
        controller.pause()                            # already paused: the controller says so
    controller.resume()
    assert wait_for(controller, {ProgramState.IDLE}).error_code == 0
    final = fanuc_to_urdf(np.radians(load_ls(program_path).positions[3].joints_deg))
    assert np.allclose(ctrl.true_joints_at(ctrl.clock.now()), final, atol=1e-12)


def test_abort_goes_through_while_another_call_is_blocked(sim_controller, program_path):
    controller = FanucController(settings_for(sim_controller, call_timeout_s=1.0))
    controller.upload(program_path)
    run_to_end(controller, "T_INIT")
    controller.run("T", confirm=True)
    sim_controller.faults.stall = True            # the command task hangs
    blocked = {}

    def status_call():
        try:
            controller.status()
        except ControllerError as exc:
            blocked["error"] = exc

    t = threading.Thread(target=status_call)
    t.start()
    controller.abort()                            # its own connection and server task
    assert sim_controller.controller.status().state == ProgramState.ABORTED
    t.join(timeout=30)
    assert "no answer" in str(blocked["error"])
    sim_controller.faults.stall = False
    st = controller.status()                      # asked again, not assumed
    controller.close()
    assert st.state == ProgramState.ABORTED and st.program == "T"


def test_abort_stops_the_robot(controller, sim_controller, program_path):
    controller.upload(program_path)
    run_to_end(controller, "T_INIT")
    controller.run("T", confirm=True)
    controller.abort()
    ctrl = sim_controller.controller
    assert controller.status().state == ProgramState.ABORTED
    now = ctrl.clock.now()
    assert np.array_equal(ctrl.true_joints_at(now), ctrl.true_joints_at(now + 1.0))
    controller.abort()                            # always accepted, also when nothing runs
    assert run_to_end(controller, "T").state == ProgramState.IDLE   # a new run after abort


def test_no_upload_over_a_running_or_selected_program(controller, sim_controller, program_path):
    controller.upload(program_path)
    run_to_end(controller, "T_INIT")
    controller.run("T", confirm=True)
    with pytest.raises(ProgramInUseError, match="running"):
        controller.upload(program_path)
    controller.abort()
    sim_controller.controller.selected = "T"      # selected on the pendant
    with pytest.raises(ProgramInUseError, match="in use"):
        controller.upload(program_path)
    assert sim_controller.controller.programs() == ["T", "T_INIT"]   # nothing replaced


def test_write_protected_and_device_full_are_reported(tmp_path, program_path):
    small = SimControllerSettings(device_capacity_bytes=1500, **FAST)
    with SimControllerServer(small) as sim, FanucController(settings_for(sim)) as c:
        with pytest.raises(DeviceFullError, match="device full"):
            c.upload(program_path)
        assert sim.controller.programs() == []         # the INIT that fitted was removed again
    with SimControllerServer(SimControllerSettings(**FAST)) as sim, \
            FanucController(settings_for(sim)) as c:
        c.upload(program_path)
        sim.controller.protect("T")
        with pytest.raises(WriteProtectedError, match="write protected"):
            c.upload(program_path)


def test_load_errors_come_back_with_the_controllers_text(sim_controller, program_path):
    prog = load_ls(program_path)
    bad = ftp.Sent("T", b"/PROG T\r\n/MN\r\n 1:J P[1] 20% FINE ;\r\n/POS\r\nP[1]{\r\n", prog)
    with pytest.raises(ProgramLoadError, match="error during load"):
        ftp.upload(settings_for(sim_controller), [bad])
    assert sim_controller.controller.programs() == []


def test_plant_limits_raise_a_limit_alarm_mid_program(tmp_path, program_path):
    lim = m20ia().limits             # the plant's software limits: J1 stops at 15 deg
    upper = lim.upper.copy()
    upper[0] = np.radians(15.0)
    with SimControllerServer(SimControllerSettings(**FAST)) as sim:
        sim.controller.limits = replace(lim, upper=upper)
        with FanucController(settings_for(sim)) as c:
            c.upload(program_path)
            run_to_end(c, "T_INIT")
            st = run_to_end(c, "T")
            assert st.state == ProgramState.ALARM and st.error_code == ERR_LIMIT
            assert st.error_text.startswith("MOTN-017") and "A:1" in st.error_text
            q = sim.controller.true_joints_at(sim.controller.clock.now())
            assert abs(q[0] - np.radians(15.0)) < np.radians(1.0)   # stopped at the limit


def test_server_survives_garbage_and_wrong_versions(sim_controller):
    for junk in (b"\x00\x00\x00\x05hello", P.encode(P.Hello(1, version=7)),
                 P.encode(P.StatusRequest(1))):
        with socket.create_connection(sim_controller.command_address, timeout=5) as s:
            s.sendall(junk)
            r, got = P.FrameReader(), []
            while not got:
                data = s.recv(4096)
                if not data:
                    break
                got += r.feed(data)
            assert isinstance(got[0], P.Error), got
    with FanucController(settings_for(sim_controller)) as controller:
        assert controller.status().state == ProgramState.IDLE


def test_credentials_stay_out_of_reprs_and_records():
    s = FanucSettings(host="10.0.0.5", ftp_user="robot", ftp_password="s3cret")
    assert "s3cret" not in repr(s) and "robot" not in repr(s)
    assert "ftp_password" not in s.record() and s.record()["host"] == "10.0.0.5"
    env = FanucSettings().with_env({"HUMREP_FANUC_HOST": "10.1.1.1",
                                    "HUMREP_FANUC_FTP_PASSWORD": "x"})
    assert env.host == "10.1.1.1" and env.ftp_password == "x"


def test_close_leaves_no_thread_behind(sim_controller, program_path):
    before = set(threading.enumerate())
    c = FanucController(settings_for(sim_controller))
    c.status()
    c.open_joint_stream().read(1.0)
    c.close()
    c.close()
    assert set(threading.enumerate()) <= before
    with pytest.raises(ControllerError, match="closed"):
        c.status()


def test_a_clean_close_leaves_the_program_running(sim_controller, program_path):
    """BYE: the operator's client may go away on purpose (`humrep robot run` without --wait)."""
    with FanucController(settings_for(sim_controller)) as c:
        c.upload(program_path)
        run_to_end(c, "T_INIT")
        c.run("T", confirm=True)
    with FanucController(settings_for(sim_controller)) as c:
        assert c.status().state == ProgramState.RUNNING
        assert wait_for(c, {ProgramState.IDLE, ProgramState.ABORTED}).state == ProgramState.IDLE


def test_plant_speed_limit_and_cell_clearance_raise_alarms(program_path):
    lim = m20ia().limits
    slow = lim.velocity.copy()
    slow[0] = np.radians(10.0)      # the plant allows J1 10 deg/s; the program asks 25 deg/s
    with SimControllerServer(SimControllerSettings(**FAST)) as sim, \
            FanucController(settings_for(sim)) as c:
        sim.controller.limits = replace(lim, velocity=slow)
        c.upload(program_path)
        run_to_end(c, "T_INIT")
        st = run_to_end(c, "T")
        assert st.state == ProgramState.ALARM and st.error_text.startswith("HRMP-031 J1")
    with SimControllerServer(SimControllerSettings(**FAST),
                             clearance=lambda q: q[:, 0] > np.radians(12.0)) as sim, \
            FanucController(settings_for(sim)) as c:
        c.upload(program_path)
        run_to_end(c, "T_INIT")
        st = run_to_end(c, "T")
        assert st.state == ProgramState.ALARM and "clearance" in st.error_text
        q = sim.controller.true_joints_at(sim.controller.clock.now())
        assert np.radians(11.0) < q[0] <= np.radians(12.5)   # stopped at the first hit sample


def test_an_abort_while_run_is_being_prepared_wins(monkeypatch, program_path):
    from instruments.fanuc import sim as sim_module
    from instruments.fanuc.ls import write_ls

    ctrl = sim_module.SimController()
    for p in (program_path.with_name("T_INIT.LS"), program_path):
        assert ctrl.load(p.name, write_ls(load_ls(p)).encode())[0] is None
    real = sim_module.simulate

    def abort_meanwhile(*a, **k):
        ctrl.abort()                  # the operator's ABORT lands during the RUN's preparation
        return real(*a, **k)

    monkeypatch.setattr(sim_module, "simulate", abort_meanwhile)
    code, text = ctrl.start("T", True)
    assert code == sim_module.ERR_RUN_FAILED and "aborted while starting" in text
    assert ctrl.status().state == ProgramState.IDLE and ctrl.runs == []


@pytest.mark.parametrize(("file_name", "reply"), [
    ("1ABC.LS", "not a letter"),
    ("A" * 37 + ".LS", "more than 36"),
    ("BAD-NAME.LS", "contains '-'"),
    ("GOOD.TP", "only .LS programs"),
    ("OTHER.LS", "does not match the file name"),
])
def test_the_controller_applies_its_naming_rules(sim_controller, program_path, file_name,
                                                 reply):
    import ftplib
    import io

    data = program_path.read_bytes().replace(b"/PROG  T\r\n", b"/PROG  X\r\n")
    session = ftp.connect(settings_for(sim_controller))
    try:
        with pytest.raises(ftplib.error_perm, match=reply):
            session.storbinary(f"STOR {file_name}", io.BytesIO(data))
        with pytest.raises(ftplib.error_perm, match="upload programs to MD:"):
            session.storbinary("STOR /X.LS", io.BytesIO(data))
    finally:
        session.close()
    assert sim_controller.controller.programs() == []
