"""Replay: results derived live and from the capture file (finished or recovered after a crash)
are bit-for-bit the same; the rerun view is readable by rerun; rerun imports our MCAP."""

from __future__ import annotations

import json
import shutil
import threading
from pathlib import Path

import numpy as np
import pytest

from humrep_lab.recording.reader import capture_from_items
from humrep_lab.recording.recover import recover
from humrep_lab.recording.replay import derive, replay
from humrep_lab.recording.schemas import RecordingError
from humrep_lab.recording.writer import Recorder
from tests.fakes.capture_lab import LabTruth, attachments, make_items

META = {"verify_settings": {"cutoff_hz": 8.0, "frame_fit": "yaw"}}


def _record(path: Path, items, atts, meta=META) -> None:
    with Recorder(path) as rec:
        for name, data in atts.items():
            rec.attach(name, data)
        for name, doc in meta.items():
            rec.add_metadata(name, doc)
        for it in items:
            rec.record(it)


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    d = tmp_path_factory.mktemp("replay")
    tr = LabTruth(duration_s=3.0)
    items, atts = make_items(tr), attachments(tr)
    path = d / "cap.mcap"
    _record(path, items, atts)
    live = capture_from_items(items, attachments=atts, metadata=META)
    doc, _, _ = derive(live, d / "live", name="cap.mcap")
    return {"dir": d, "path": path, "items": items, "atts": atts, "live_doc": doc}


def _tree(root: Path, skip: tuple[str, ...] = ()) -> dict[str, bytes]:
    """Every file below root, with the root's own path (reports cite their folder) blanked."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if p.is_file() and not rel.startswith(skip):
            out[rel] = p.read_bytes().replace(str(root).encode(), b"<OUT>")
    return out


def test_replay_from_the_file_is_bit_for_bit_the_live_result(lab, capsys):
    from humrep_lab.cli import main

    out = lab["dir"] / "file"
    rrd = lab["dir"] / "view.rrd"
    code = main(["replay", str(lab["path"]), "--out", str(out), "--rerun", str(rrd), "--json"])
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 0 and doc["all_pass"] and doc["achieved_source"] == "/tracker/body/hemisphere"
    live, got = _tree(lab["dir"] / "live"), _tree(out)
    assert set(live) == set(got) and {"verification/verification.json", "sync.json",
                                      "verification/kinetics.parquet", "report/index.html",
                                      "verification/signals.parquet"} <= set(live)
    for name in live:
        assert live[name] == got[name], name
    assert doc["sync"]["agrees"] and abs(doc["sync"]["cross_check_lag_s"]) < 2e-3

    import rerun.chunk as rc

    entries = rc.RrdReader(rrd).recordings()
    assert [e.recording_id for e in entries] == ["cap"]
    paths = set(rc.RrdReader(rrd).store().schema().entity_paths())
    assert {f"/world/robot/joint_{i}" for i in range(1, 7)} | {
        "/world/robot/tool0", "/world/tracker/markers", "/world/tracker/hemisphere",
        "/world/humerus/achieved", "/world/humerus/desired", "/joints"} <= paths


@pytest.mark.timeout(120)
def test_replay_of_a_recovered_crash_gives_the_same_results(lab):
    """A writer that died after flushing everything (no summary, no footer, no rename)."""
    d = lab["dir"]
    path = d / "crash.mcap"
    flushed = threading.Event()
    n = len(lab["items"])

    def on_flush(c):
        if c.written_records >= n:
            flushed.set()

    rec = Recorder(path, on_flush=on_flush)
    rec.start()
    for name, data in lab["atts"].items():
        rec.attach(name, data)
    for name, doc in META.items():
        rec.add_metadata(name, doc)
    for it in lab["items"]:
        rec.record(it)
    assert flushed.wait(60)
    crashed = d / "cap2.mcap.part"
    shutil.copyfile(rec.path, crashed)        # the file as a kill at this moment leaves it
    rec.close()
    res = recover(crashed)
    assert not res.source_complete and res.out.name == "cap2.mcap"
    doc = replay(res.out, d / "recovered", report=False)
    live = _tree(d / "live", skip=("report",))
    got = _tree(d / "recovered")
    live = {k: v.replace(b"cap.mcap", b"cap2.mcap") for k, v in live.items()}
    assert set(got) == set(live)
    for name in live:
        if name != "replay.json":
            assert live[name] == got[name], name
    assert doc["all_pass"] and doc["complete"]


def test_rerun_imports_our_mcap_and_recognizes_poses_markers_transforms(lab):
    """rerun's own MCAP importer: our Foxglove protobuf channels become poses, points and a
    transform; our JSON channels stay raw messages; attachments and metadata are read."""
    import rerun.chunk as rc

    store = rc.McapReader(lab["path"]).stream().collect()
    found = {(c.entity_path, str(c.archetype).rsplit(".", 1)[-1])
             for c in store.schema().component_columns()}
    assert {("/tracker/body/hemisphere", "InstancePoses3D"),
            ("/tracker/body/probe", "InstancePoses3D"),
            ("/tracker/markers", "Points3D"), ("/tf", "Transform3D"),
            ("/robot/joints", "McapMessage"), ("/sync/edges", "McapMessage"),
            ("/session/events", "McapMessage")} <= found
    assert {"/__mcap_attachments", "/__mcap_metadata"} <= {p for p, _ in found}


def test_replay_needs_the_trial_and_mapping(tmp_path):
    tr = LabTruth(duration_s=1.5)
    atts = attachments(tr)
    del atts["trial.parquet"]
    path = tmp_path / "nt.mcap"
    _record(path, make_items(tr), atts, meta={})
    with pytest.raises(RecordingError, match="no desired trial"):
        replay(path, tmp_path / "o", report=False)
    from humrep_lab.cli import main

    assert main(["replay", str(path), "--out", str(tmp_path / "o3")]) == 2   # bad input
    bad = {**attachments(tr), "mapping.json": json.dumps({"placement": {}}).encode()}
    path2 = tmp_path / "nm.mcap"
    _record(path2, make_items(tr), bad, meta={})
    with pytest.raises(RecordingError, match="T_R_MC"):
        replay(path2, tmp_path / "o2", report=False)


def test_calibration_as_the_calibrate_commands_write_it(tmp_path):
    """frames.json (T_R_OT, T_EE_HS) + humerus.json (T_HS_H), attached as written, give the
    same verification as one calibration.json."""
    tr = LabTruth(duration_s=3.0)
    atts = attachments(tr)
    calib = json.loads(atts.pop("calibration.json"))
    split = {**atts, "frames.json": json.dumps({"kind": "frames calibration",
                                                "T_R_OT": calib["T_R_OT"],
                                                "T_EE_HS": calib["T_EE_HS"]}).encode(),
             "humerus.json": json.dumps({"T_HS_H": calib["T_HS_H"]}).encode()}
    items = make_items(tr)
    a, _, _ = derive(capture_from_items(items, attachments=split), tmp_path / "a", name="c.mcap",
                     report=False)
    derive(capture_from_items(items, attachments={**atts, "calibration.json":
                                                  json.dumps(calib).encode()}),
           tmp_path / "b", name="c.mcap", report=False)
    assert a["achieved_source"] == "/tracker/body/hemisphere"
    assert (tmp_path / "a/verification/verification.json").read_bytes() == \
        (tmp_path / "b/verification/verification.json").read_bytes()


def test_without_calibration_the_joint_stream_is_verified(tmp_path):
    tr = LabTruth(duration_s=3.0)
    atts = attachments(tr)
    del atts["calibration.json"]
    doc, result, _ = derive(capture_from_items(make_items(tr), attachments=atts),
                               tmp_path / "j", name="j.mcap", report=False)
    assert doc["achieved_source"] == "/robot/joints" and doc["all_pass"]
    assert result.alignment.rate == 1.0                 # no clock rate fitted
    assert np.isfinite(result.alignment.offset_s)
