"""``program check`` clearance: waypoints and the controller model's interpolated path."""

from __future__ import annotations

import json

import numpy as np

from humrep_lab.cell.cell import Cell, cell_toml
from humrep_lab.cell.specimen import Specimen
from humrep_lab.cli import main
from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes
from humrep_lab.program.motion_program import build_program, to_tp
from instruments.fanuc.clearance import check_clearance
from instruments.fanuc.ls import save_ls

T_EE_H = virtual_toolframes(Fixture(humerus_length=0.3)).T_EE_H[0]
SPECIMEN = Specimen.for_activity("JJ", 0.3)


def _program(dip_deg: float):
    """A 1 s J2 swing that lowers the arm by ``dip_deg`` at mid-time (URDF rad)."""
    t = np.arange(0, 1.0 + 1e-9, 0.005)
    q = np.zeros((len(t), 6))
    q[:, 1] = np.radians(dip_deg) * np.sin(np.pi * t) ** 2
    q[:, 2] = q[:, 1] + np.radians(-10.0)
    q[:, 4] = np.radians(-45.0)
    mp = build_program(t, q, T_EE_H, 0.3, "SWING")
    return to_tp(mp)


def test_safe_program_is_clear():
    main_p, init = _program(20.0)
    problems, summary = check_clearance(main_p, init=init, specimen=SPECIMEN, T_EE_H=T_EE_H)
    assert not [p for p in problems if p.severity == "error"]
    assert summary["path"]["min_m"] >= 0.05 and summary["waypoints"]["min_m"] >= 0.05
    assert summary["path"]["samples"] > 100


def test_program_into_the_floor_is_refused():
    """J2 swung 115° forward with the forearm level puts the wrist and specimen in the floor:
    the waypoints and the path are both reported, naming the pair."""
    main_p, init = _program(115.0)
    problems, summary = check_clearance(main_p, init=init, specimen=SPECIMEN, T_EE_H=T_EE_H)
    errors = [str(p) for p in problems if p.severity == "error"]
    assert any("waypoint clearance" in e and "vs floor" in e for e in errors)
    assert any("interpolated path clearance" in e for e in errors)
    assert summary["path"]["min_m"] < 0.0
    # a margin of 0 and a floor 3 m down: clear
    deep = Cell(floor_z=-3.0, margin=0.0)
    problems, _ = check_clearance(main_p, init=init, cell=deep, specimen=SPECIMEN,
                                  T_EE_H=T_EE_H)
    assert not [p for p in problems if p.severity == "error"]


def test_program_check_cli_uses_the_cell(tmp_path, capsys):
    main_p, init = _program(135.0)          # the robot alone (no program.json) hits the floor
    save_ls(init, tmp_path, validate=False)
    path = save_ls(main_p, tmp_path, validate=False)
    assert main(["program", "check", str(path)]) == 1
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert not out["valid"] and any("clearance" in e for e in out["errors"])
    assert any("specimen unknown" in w for w in out["warnings"])
    cell = tmp_path / "deep.toml"
    cell.write_text(cell_toml(Cell(name="deep", floor_z=-3.0, margin=0.0)))
    assert main(["program", "check", str(path), "--cell", str(cell)]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["valid"] and out["clearance"]["cell"] == "deep"
