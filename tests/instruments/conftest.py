"""Fixtures for the controller instrument: a fresh simulated controller per test, the real
driver connected to it over loopback (optionally through a fault-injecting proxy), and short
programs (about a second of motion) to run on it. Everything is closed after each test."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from instruments.fanuc.client import FanucController
from instruments.fanuc.ls import save_ls
from instruments.fanuc.settings import FanucSettings
from instruments.fanuc.sim import SimControllerServer, SimControllerSettings
from instruments.fanuc.tp import Instruction, JointPosition, Motion, TPProgram

HOME_DEG = (0.0, 0.0, 0.0, 0.0, -90.0, 0.0)      # the simulator's start pose, FANUC deg
FAST = {"heartbeat_s": 0.1, "link_timeout_s": 0.8}   # short link timeouts: short tests


def settings_for(sim: SimControllerServer, **overrides) -> FanucSettings:
    """Driver settings pointing at ``sim`` (``overrides`` e.g. a proxy's port)."""
    a = sim.addresses()
    base = {"host": a["ftp"][0], "ftp_port": a["ftp"][1], "command_port": a["command"][1],
            "stream_port": a["stream"][1], "abort_port": a["abort"][1],
            "call_timeout_s": 3.0, **FAST}
    return FanucSettings(**{**base, **overrides})


def write_programs(folder: Path, name: str = "T", targets=((10.0, 5.0, 0.0, 0.0, -90.0, 0.0),
                                                           (20.0, 0.0, 5.0, 10.0, -80.0, 0.0)),
                   segment_s: float = 0.4) -> Path:
    """``NAME_INIT.LS`` (to the home pose) and ``NAME.LS`` (home, then ``targets`` in
    ``segment_s`` each, CNT100, last FINE), as ``humrep program`` lays them out."""
    frames = (Instruction("UTOOL_NUM=1"), Instruction("UFRAME_NUM=0"))
    init = TPProgram(f"{name}_INIT", (*frames, Motion("J", 1, 20, "%")),
                     {1: JointPosition(1, HOME_DEG)})
    body = [*frames, Motion("J", 1, 20, "%")]
    positions = {1: JointPosition(1, HOME_DEG)}
    for k, target in enumerate(targets, start=2):
        positions[k] = JointPosition(k, tuple(target))
        body.append(Motion("J", k, segment_s, "sec", None if k == len(targets) + 1 else 100))
    main = TPProgram(name, tuple(body), positions)
    save_ls(init, folder)
    return save_ls(main, folder, init=init)


@pytest.fixture(autouse=True)
def no_thread_left_behind():
    """Every thread a test starts (simulator servers, driver readers, proxies) has ended."""
    before = set(threading.enumerate())
    yield
    deadline = time.monotonic() + 10.0
    while (left := [t for t in threading.enumerate() if t not in before and t.is_alive()]):
        if time.monotonic() > deadline:
            raise AssertionError(f"threads left running: {[t.name for t in left]}")
        time.sleep(0.02)


@pytest.fixture
def sim_controller() -> Iterator[SimControllerServer]:
    """A fresh simulated controller on 127.0.0.1 (free ports), closed after the test."""
    with SimControllerServer(SimControllerSettings(**FAST)) as sim:
        yield sim


@pytest.fixture
def controller(sim_controller) -> Iterator[FanucController]:
    """The real driver connected to ``sim_controller``."""
    with FanucController(settings_for(sim_controller)) as c:
        yield c


@pytest.fixture
def program_path(tmp_path) -> Path:
    return write_programs(tmp_path)
