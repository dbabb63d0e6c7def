"""``humrep robot upload|run|abort|status|stream`` and ``humrep sim ...`` against the simulated
controller, and the whole chain: a program written by ``humrep program`` from a mapping runs on
the simulator, and its streamed joints go straight into ``humrep verify``."""

from __future__ import annotations

import json
import threading

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from humrep_lab.cli import main
from humrep_lab.geometry import make_pose, rot_y
from humrep_lab.motion.io import write_trajectory
from humrep_lab.motion.trajectory import Trajectory
from humrep_lab.robot import fanuc_to_urdf, fk, m20ia
from instruments.fanuc.interface import ProgramState
from instruments.simlab import SimLab, SimLabSettings

from .conftest import settings_for

pytestmark = pytest.mark.timeout(90)


@pytest.fixture
def env(monkeypatch, sim_controller):
    """The CLI pointed at ``sim_controller`` through the environment (as an operator would)."""
    s = settings_for(sim_controller)
    for name in ("host", "ftp_port", "command_port", "stream_port", "abort_port"):
        monkeypatch.setenv(f"HUMREP_FANUC_{name.upper()}", str(getattr(s, name)))
    return sim_controller


def cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_status_upload_run_abort_from_the_command_line(capsys, env, program_path):
    code, out, _ = cli(capsys, "robot", "status", "--json")
    assert code == 0 and json.loads(out)["state"] == "idle"
    code, out, _ = cli(capsys, "robot", "upload", program_path)
    assert code == 0 and json.loads(out) == {"name": "T", "device": "MD:",
                                             "n_bytes": program_path.stat().st_size,
                                             "verified": True}
    code, _, err = cli(capsys, "robot", "run", "T_INIT")
    assert code == 2 and "--confirm" in err and env.controller.runs == []
    code, out, _ = cli(capsys, "robot", "run", "T_INIT", "--confirm", "--wait", "--json")
    assert code == 0 and json.loads(out)["state"] == "idle"
    code, out, _ = cli(capsys, "robot", "run", "T", "--confirm")
    assert code == 0 and out.startswith("running T")
    code, out, _ = cli(capsys, "robot", "abort", "--json")
    assert code == 0 and json.loads(out)["state"] == "aborted"
    env.faults.alarm_at_s = 0.2
    code, out, _ = cli(capsys, "robot", "run", "T", "--confirm", "--wait")
    assert code == 1 and "SRVO-050" in out


def test_no_controller_given_is_one_clear_line(capsys, monkeypatch):
    monkeypatch.delenv("HUMREP_FANUC_HOST", raising=False)
    code, _, err = cli(capsys, "robot", "status")
    assert code == 2 and err.count("\n") == 1 and "--host" in err


def test_unreachable_controller_is_reported_with_a_checklist(capsys, monkeypatch):
    monkeypatch.setenv("HUMREP_FANUC_COMMAND_PORT", "9")       # discard port: nobody listens
    code, _, err = cli(capsys, "robot", "status", "--host", "127.0.0.1")
    assert code == 2 and "cannot connect" in err and "check:" in err


def test_sim_lab_serves_and_stops(capsys):
    code, out, _ = cli(capsys, "sim", "controller", "--seconds", "0.2")
    addresses = json.loads(out)
    assert code == 0 and set(addresses) == {"ftp", "command", "stream", "abort"}
    with SimLab(SimLabSettings.on_free_ports(),
                tracker_factory=lambda clock, robot: Probe(clock, robot)) as lab:
        assert lab.tracker.robot is lab.controller.controller
        assert lab.tracker.clock is lab.clock is lab.controller.controller.clock
        assert set(lab.addresses()) == {"controller", "trigger_box"}
    assert lab.tracker.closed


def test_the_sim_lab_fixture_drives_like_a_controller(sim_lab, program_path):
    from instruments.fanuc.client import FanucController

    with FanucController(sim_lab.driver_settings()) as c:
        assert c.upload(program_path).verified
        c.run("T_INIT", confirm=True)
        robot = sim_lab.controller.controller
        assert c.status().program == "T_INIT"
        q = robot.true_joints_at(sim_lab.clock.now())
        assert q.shape == (6,) and np.isfinite(q).all()


class Probe:
    """Stands in for the simulated tracker in the SimLab slot."""

    def __init__(self, clock, robot):
        self.clock, self.robot, self.closed = clock, robot, False

    def close(self):
        self.closed = True


def test_a_mapped_program_runs_on_the_simulator_and_verifies(capsys, env, tmp_path):
    """End to end: mapping folder → `humrep program` → upload → run while streaming →
    `humrep verify` of the streamed joints against the desired humerus."""
    rate, n = 200.0, 300
    t = np.arange(n) / rate
    base = np.radians([10.0, 20.0, -10.0, 30.0, -60.0, 45.0])
    amp = np.radians([12.0, 8.0, 10.0, 20.0, 15.0, 25.0])
    q = fanuc_to_urdf(base + amp * np.sin(2 * np.pi * 0.6 * t[:, None]))
    T_EE_H = make_pose(rot_y(np.pi / 2), [0.0, 0.05, 0.18])
    T_R_MC = np.eye(4)                    # the lab is the robot base: humerus = FK · tool frame
    mapping = tmp_path / "map"
    mapping.mkdir()
    pd.DataFrame({"t": t, **{f"q{k + 1}": q[:, k] for k in range(6)}}).to_parquet(
        mapping / "trial.joints.parquet", index=False)
    (mapping / "trial.mapping.json").write_text(json.dumps({
        "file": "trial.csv", "T_EE_H": T_EE_H.tolist(), "humerus_length_m": 0.3,
        "feasible": True, "placement": {"T_R_MC": T_R_MC.tolist()}}))
    from humrep_lab.manifest import write_manifest  # the map run's unit, as humrep map writes

    write_manifest(mapping, "trial", "map", ["trial.joints.parquet", "trial.mapping.json"],
                   feasible=True, settings={})
    trial = tmp_path / "trial.csv"
    write_trajectory(Trajectory(times=t, T_lab_humerus=fk(m20ia(), q, T_EE_H),
                                activity="GENERIC"), trial)
    code, out, err = cli(capsys, "program", mapping, "--out", tmp_path / "prog", "--name", "E2E",
                         "--uniform")
    assert code == 0, err
    programmed = json.loads(out)["programmed_duration_s"]
    ls = tmp_path / "prog" / "E2E.LS"
    assert cli(capsys, "robot", "upload", ls)[0] == 0
    assert cli(capsys, "robot", "run", "E2E_INIT", "--confirm", "--wait")[0] == 0
    achieved = tmp_path / "run.parquet"
    streamed = {}

    def stream():
        streamed["code"] = main(["robot", "stream", "--seconds", str(programmed + 1.5),
                                 "--out", str(achieved)])

    th = threading.Thread(target=stream)
    th.start()
    code, out, _ = cli(capsys, "robot", "run", "E2E", "--confirm", "--wait", "--json")
    th.join(timeout=60)
    assert code == 0 and json.loads(out)["state"] == ProgramState.IDLE.value
    assert streamed["code"] == 0
    table = pd.read_parquet(achieved)
    assert {"t", "q1", "q6", "t_controller", "t_host", "seq"} <= set(table.columns)
    assert (np.diff(table["seq"]) == 1).all()
    meta = json.loads(pq.read_schema(achieved).metadata[b"humrep"])
    assert meta["lost"] == 0 and meta["humrep_lab_version"] and meta["controller"]["host"]
    assert "ftp_password" not in json.dumps(meta)
    code, out, err = cli(capsys, "verify", "--desired", trial, "--achieved", achieved,
                         "--mapping", mapping / "trial.mapping.json", "--out",
                         tmp_path / "verify", "--json", "--no-kinetics")
    assert code in (0, 1), err
    result = json.loads((tmp_path / "verify" / "verification.json").read_text())
    assert result["alignment"]["correlation"] > 0.99
    for variable in ("position", "orientation", "linear_velocity", "angular_velocity"):
        assert result["pass"][variable], (variable, result["nmae_percent"][variable])
