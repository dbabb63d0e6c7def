"""A whole session headless against the simulated lab (real drivers over loopback): every step
done, the calibration within its goal of the simulator's truth, captures recorded, and
``humrep replay SESSION_DIR`` re-derives every result bit for bit; a tampered result is found."""

from __future__ import annotations

import json
import shutil
import threading
from pathlib import Path

import pytest

from humrep_lab.cli import main
from humrep_lab.session.store import SessionStore

ROOT = Path(__file__).resolve().parent
pytestmark = pytest.mark.timeout(600)


def _threads() -> set[str]:
    return {t.name for t in threading.enumerate()}


BENT_TIP = (0.012, -0.152, -0.017)     # the simulated probe's true tip, 12.6 mm from nominal


def test_simulated_session_end_to_end_and_replay(tmp_path, capsys, monkeypatch):
    import numpy as np

    import instruments.optotrak.sim as sim

    # the lab's probe is bent: its true tip is not the nominal probe's; only a pivot
    # calibration finds it, and the digitizing must use that estimate
    nominal_scene = sim.operator_scene
    monkeypatch.setattr(sim, "operator_scene",
                        lambda **kw: nominal_scene(tip_probe_m=BENT_TIP, **kw))
    before = _threads()
    rc = main(["run", str(ROOT / "data" / "short-sim.toml"), "--sim", "--sessions",
               str(tmp_path), "--json"])
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert doc["status"] == "completed", doc
    assert rc == 0 and set(doc["steps"].values()) == {"done"}
    store = SessionStore.open(doc["session"])
    steps = {p.name.split("-", 1)[1]: p for p in (store.root / "steps").iterdir()}
    cal = json.loads((steps["calibrate_frames"] / "attempt-1" / "truth_error.json").read_text())
    sigma = json.loads((steps["calibrate_frames"] / "attempt-1" / "frames.json").read_text())
    # the error against the truth is within 4 reported sigmas (and the study's 1 mm, 1 deg)
    assert cal["truth_error_mm"]["T_R_OT"] < max(4 * sigma["sigma_summary"]["T_R_OT_mm"], 0.05)
    assert cal["truth_error_mm"]["T_R_OT"] < 1.0 and cal["truth_error_deg"]["T_R_OT"] < 1.0
    # the pivot: within 5 of its standard errors of the true (bent) tip; the digitizing used
    # exactly that estimate and found the true humerus within 4 of its reported sigmas
    piv = steps["pivot_probe"] / "attempt-1"
    probe = json.loads((piv / "probe.json").read_text())
    tip_err = json.loads((piv / "truth_error.json").read_text())["tip_truth_error_mm"]
    assert probe["passed"] and tip_err <= 5 * probe["tip_sigma_mm"]
    dig = steps["digitize_humerus"] / "attempt-1"
    hum = json.loads((dig / "humerus.json").read_text())
    assert hum["inputs"]["tip_offset_m"] == probe["tip_probe_m"] != list(BENT_TIP)
    assert hum["inputs"]["probe"]["file"].endswith("probe.json")
    dig_err = json.loads((dig / "truth_error.json").read_text())
    assert dig_err["truth_error_mm"] <= 4 * np.linalg.norm(hum["sigma_T_HS_H_mm_deg"][:3])
    run = next(p for k, p in steps.items() if k.endswith("-run"))
    rec = json.loads((run / "attempt-1" / "result.json").read_text())
    assert rec["summary"]["dropped"] == 0 and rec["summary"]["joint_samples"] > 100
    assert (run / "attempt-1" / "capture.mcap").stat().st_size > 0
    # no simulator thread outlives the session (servers, tracker, trigger box)
    leaked = {n for n in _threads() - before if n.startswith(("sim-", "fanuc-"))}
    assert not leaked, leaked

    assert main(["replay", doc["session"], "--out", str(tmp_path / "replay"), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    kinds = {s["kind"] for s in rep["steps"] if s["status"] == "same"}
    assert {"pivot_probe", "calibrate_frames", "digitize_humerus", "verify", "refine"} <= kinds
    assert rep["different"] == []

    # a stored result that no longer follows from its raw data is reported
    copy = tmp_path / "tampered"
    shutil.copytree(doc["session"], copy)
    frames = copy / "steps" / steps["calibrate_frames"].name / "attempt-1" / "frames.json"
    d = json.loads(frames.read_text())
    d["T_R_OT"][0][3] += 1e-3
    frames.write_text(json.dumps(d))
    assert main(["replay", str(copy), "--out", str(tmp_path / "replay2"), "--json"]) == 1
    rep2 = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rep2["different"] == [steps["calibrate_frames"].name]
