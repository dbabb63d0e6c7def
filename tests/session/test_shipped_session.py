"""The recorded session shipped in sessions/ replays on a fresh clone: every step that has raw
data (frame calibration capture, probe points, the captures of the replay and of the
refinement) re-derives to the stored results."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from humrep_lab.cli import main

SHIPPED = sorted((Path(__file__).resolve().parents[2] / "sessions").glob("*-recorded-demo"))


@pytest.mark.timeout(300)
@pytest.mark.skipif(not SHIPPED, reason="no recorded session in sessions/")
def test_shipped_session_replays_to_its_stored_results(tmp_path, capsys):
    assert main(["replay", str(SHIPPED[-1]), "--out", str(tmp_path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert doc["different"] == []
    same = {s["kind"] for s in doc["steps"] if s["status"] == "same"}
    assert {"calibrate_frames", "digitize_humerus", "verify", "refine"} <= same
    assert main(["session", "status", str(SHIPPED[-1]), "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["next"] is None
