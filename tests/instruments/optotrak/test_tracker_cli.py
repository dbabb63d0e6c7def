"""`humrep tracker status|capture|pivot` on the simulator, and their bad-input paths."""

from __future__ import annotations

import json

import numpy as np
import pytest

from humrep_lab.cli import main
from instruments.optotrak.capture_file import read_frames

pytestmark = pytest.mark.timeout(120)


def last_json(capsys):
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_status_sim(capsys):
    assert main(["tracker", "status", "--sim"]) == 0
    out = last_json(capsys)
    assert out["markers"] == 11 and out["frames"] > 0
    assert out["max_frame_rate_hz"] == pytest.approx(4600 / 13)
    assert set(out["bodies_determined_fraction"]) == {"hemisphere", "probe"}


def test_capture_sim_round_trip(tmp_path, capsys):
    out = tmp_path / "cap.parquet"
    assert main(["tracker", "capture", "--sim", "--seconds", "0.5", "--rate", "200",
                 "--out", str(out)]) == 0
    summary = last_json(capsys)
    cols, meta = read_frames(out)
    assert len(cols["frame"]) == summary["frames"] > 0
    assert np.all(np.diff(cols["frame"]) == 1)
    np.testing.assert_allclose(cols["t_device_s"], cols["frame"] / 200.0)
    assert meta["settings"]["frame_rate_hz"] == 200.0 and meta["source"] == "simulator"
    assert "humrep_lab_version" in meta
    R = np.stack([cols[f"hemisphere_r{i}{j}"] for i in (1, 2, 3) for j in (1, 2, 3)], 1)
    R = R.reshape(-1, 3, 3)
    ok = np.isfinite(R).all(axis=(1, 2))
    assert ok.any()
    np.testing.assert_allclose(R[ok] @ np.swapaxes(R[ok], 1, 2),
                               np.broadcast_to(np.eye(3), (ok.sum(), 3, 3)), atol=1e-9)
    assert {f"m{i}_x" for i in range(11)} <= set(cols)


def test_pivot_sim(tmp_path, capsys):
    out = tmp_path / "probe.json"
    assert main(["tracker", "pivot", "--sim", "--seconds", "2", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["passed"] and res["n_poses"] > 100
    # the simulator's probe tip (instruments.optotrak.sim.probe_body), within a millimetre
    np.testing.assert_allclose(res["tip_probe_m"], [0.010, -0.140, -0.020], atol=1e-3)


@pytest.mark.parametrize("argv, message", [
    (["tracker", "status"], "no tracker settings"),
    (["tracker", "capture", "--sim", "--seconds", "1", "--out", "x.csv"], "FILE.parquet"),
    (["tracker", "capture", "--sim", "--seconds", "0", "--out", "x.parquet"], "--seconds"),
    (["tracker", "pivot", "--sim", "--probe", "pen", "--out", "p.json"], "--probe"),
])
def test_bad_input(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_settings_file_errors(tmp_path, capsys):
    lab = tmp_path / "lab.toml"
    lab.write_text('[optotrak]\nlibrary = "/nonexistent/liboapi.so"\n')
    assert main(["tracker", "status", "--settings", str(lab), "--markers", "4"]) == 2
    assert "no such file" in capsys.readouterr().err
    lab.write_text('[optotrak]\nlibary = "typo"\n')
    assert main(["tracker", "status", "--settings", str(lab), "--markers", "4"]) == 2
    assert "optotrak.libary: unknown key" in capsys.readouterr().err
