"""The shipped dry-run protocol end to end through ``humrep run`` (the real handlers, the
bundled trial): every step done, outputs where the records say, a verification result."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from humrep_lab.cli import main
from humrep_lab.session.protocol import load_protocol
from humrep_lab.session.store import SessionStore
from humrep_lab.verify.signals import VARIABLES

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.timeout(300)
def test_dry_run_protocol_runs_headless_and_resumes_nothing_twice(tmp_path, capsys):
    protocol = ROOT / "protocols" / "dry-run.toml"
    assert main(["run", str(protocol), "--sessions", str(tmp_path), "--json"]) in (0, 1)
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    store = SessionStore.open(doc["session"])
    steps = load_protocol(store.protocol_path()).steps()
    assert doc["status"] == "completed", doc
    assert set(doc["steps"].values()) == {"done"}
    for spec in steps:
        path, rec = store.completed(spec)
        for rel in rec.outputs.values():
            assert (path / rel).exists(), (spec.name, rel)
    verify = next(s for s in steps if s.kind == "verify")
    _, rec = store.completed(verify)
    assert set(rec.summary["nmae_percent"]) == set(VARIABLES)
    assert all(v is None or v >= 0 for v in rec.summary["nmae_percent"].values())
    # the bundled CMU trial has its skeleton's humerus length: no output assumes one
    path, _ = store.completed(verify)
    kin = json.loads((path / "verification" / "kinetics.json").read_text())
    _, prog = store.completed(next(s for s in steps if s.kind == "program"))
    mapped, mrec = store.completed(next(s for s in steps if s.kind == "map"))
    mapping = json.loads((mapped / mrec.outputs["mapping"]).read_text())
    assert mapping["humerus_length_m"] == kin["model"]["humerus_length_m"] > 0.2
    assert kin["humerus_length_assumed_m"] is None
    assert prog.summary["humerus_length_assumed_m"] is None
    assert mapping["humerus_length_assumed_m"] is None
    # a second run of a completed session does nothing and adds no attempt
    assert main(["run", "--resume", doc["session"], "--json"]) == 0
    assert all(len(store.attempts(s)) == 1 for s in steps)
    assert main(["session", "status", doc["session"], "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["next"] is None


PREPARE_ONLY = """[protocol]
name = "prepare-only"
robot_consent = "ask"
trial_steps = ["prepare"]

[settings.prepare]
{table}

[[trials]]
path = "bundled:cmu_14_14"
activity = "JJ"
start_s = 0.0
end_s = 3.8
"""


@pytest.mark.timeout(120)
def test_the_prepare_table_low_passes_and_refuses_an_unknown_key(tmp_path, capsys):
    """``[settings.prepare] lowpass_hz``: the prepared trial is low-passed as the study's data
    were at capture (recorded in its provenance); a misspelt key fails the step naming the
    table, before the trial is read."""
    from humrep_lab.motion.io import read_provenance

    good = tmp_path / "good.toml"
    good.write_text(PREPARE_ONLY.format(table="lowpass_hz = 6.0"))
    assert main(["run", str(good), "--sessions", str(tmp_path / "s"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    store = SessionStore.open(doc["session"])
    spec = load_protocol(store.protocol_path()).steps()[0]
    path, rec = store.completed(spec)
    ops = read_provenance(path / rec.outputs["trajectory"])["operations"]
    low = next(op for op in ops if op["op"] == "lowpass")
    assert low["cutoff_hz"] == 6.0
    assert [op["op"] for op in ops].index("lowpass") < [op["op"] for op in ops].index(
        "resample")
    bad = tmp_path / "bad.toml"
    bad.write_text(PREPARE_ONLY.format(table="lowpass = 6.0"))
    code = main(["run", str(bad), "--sessions", str(tmp_path / "b"), "--json"])
    out = capsys.readouterr()
    assert code != 0
    assert "settings.prepare" in out.out + out.err and "lowpass" in out.out + out.err
