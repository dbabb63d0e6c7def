"""The recorder, the schemas, the reader and the recovery: round trips through the official
``mcap`` reader, overflow reporting, and a writer process killed with SIGKILL."""

from __future__ import annotations

import json
import math
import threading
from pathlib import Path

import numpy as np
import pytest

from humrep_lab.recording import schemas as S
from humrep_lab.recording.reader import capture_from_items, read_capture
from humrep_lab.recording.recover import recover
from humrep_lab.recording.writer import Recorder, RecorderSettings, part_path
from instruments.fanuc.interface import ControllerStatus, JointSamples, ProgramState
from instruments.optotrak.interface import RigidBodyPose, TrackerFrame
from tests.fakes.capture_lab import LabTruth, attachments, make_items
from tests.recording.crash_child import kill_run

EPS = np.finfo(float).eps


def _validate(doc, schema, where="$"):
    """A small JSON-schema check (types, required, nested objects/arrays, enum, bounds)."""
    types = schema.get("type")
    if types is not None:
        names = types if isinstance(types, list) else [types]
        py = {"object": dict, "array": list, "string": str, "null": type(None),
              "integer": int, "number": (int, float)}
        ok = any(isinstance(doc, py[t]) and not (t in ("integer", "number")
                                                  and isinstance(doc, bool)) for t in names)
        assert ok, f"{where}: {doc!r} is not {names}"
    if "enum" in schema:
        assert doc in schema["enum"], f"{where}: {doc!r} not in {schema['enum']}"
    if isinstance(doc, dict):
        for key in schema.get("required", []):
            assert key in doc, f"{where}: missing {key}"
        for key, sub in schema.get("properties", {}).items():
            if key in doc:
                _validate(doc[key], sub, f"{where}.{key}")
        extra = schema.get("additionalProperties")
        if isinstance(extra, dict):
            for key, v in doc.items():
                _validate(v, extra, f"{where}.{key}")
    if isinstance(doc, list) and "items" in schema:
        assert len(doc) >= schema.get("minItems", 0)
        assert len(doc) <= schema.get("maxItems", len(doc))
        for i, v in enumerate(doc):
            _validate(v, schema["items"], f"{where}[{i}]")
    if isinstance(doc, int | float) and doc is not None:
        assert doc >= schema.get("minimum", -math.inf)
        assert doc <= schema.get("maximum", math.inf)


def _all_kinds(t=100.0):
    items = make_items(LabTruth(duration_s=0.2))
    items += [S.StatusSample(ControllerStatus(ProgramState.ALARM, "MAIN", 12, 17017,
                                              "MOTN-017 Limit error", 55.5), t),
              S.SessionEvent("operator_abort", t + 1, "stop pressed"),
              S.Overflow(t + 2, 3, {"TrackerFrame": 3}, 16)]
    return items


def test_every_message_matches_its_schema_and_channel():
    seen = set()
    for item in _all_kinds():
        for m in S.encode(item):
            schema = S.CHANNELS[m.key].schema
            doc = S.decode_message(schema, m.data)
            if schema in S.SCHEMAS:
                _validate(json.loads(m.data), S.SCHEMAS[schema])
            else:                       # every field decoded, and re-encoding is exact
                cls = S.PROTO_CLASSES[schema]
                assert set(doc) == {f.name for f in cls.DESCRIPTOR.fields}
                assert cls(**doc).SerializeToString() == m.data
                # another writer's message (an unknown field 200 appended) reads the same
                assert S.decode_message(schema, m.data + bytes.fromhex("c00c07")) == doc
                with pytest.raises(ValueError, match=schema):
                    S.decode_message(schema, m.data[:-1])
            assert m.log_time == round(doc["t_host_s"] * 1e9)
            seen.add(schema)
    assert seen == set(S.SCHEMAS) | set(S.PROTO_DOCS)   # every schema exercised, none unused
    for name in S.SCHEMAS:
        assert json.loads(S.schema_bytes(name))["title"] == name


def test_our_protobuf_schemas_are_foxglove_s_plus_fields_from_100():
    """Every field number below 100 is Foxglove's own (same name, type, sub-message), ours
    are all from 100 on; and a reader that knows only Foxglove's schema reads our messages."""
    import foxglove_schemas_protobuf.FrameTransform_pb2 as ft
    import foxglove_schemas_protobuf.PointCloud_pb2 as pc
    import foxglove_schemas_protobuf.PoseInFrame_pb2 as pf

    foxglove = {"foxglove.PoseInFrame": pf.PoseInFrame, "foxglove.PointCloud": pc.PointCloud,
                "foxglove.FrameTransform": ft.FrameTransform}
    assert set(foxglove) == set(S.PROTO_CLASSES) == set(S.PROTO_DOCS)
    for name, cls in S.PROTO_CLASSES.items():
        theirs = {f.number: f for f in foxglove[name].DESCRIPTOR.fields}
        for f in cls.DESCRIPTOR.fields:
            if f.number < 100:
                t = theirs.pop(f.number)
                assert (f.name, f.type, getattr(f.message_type, "full_name", None)) == \
                    (t.name, t.type, getattr(t.message_type, "full_name", None))
        assert not theirs                              # none of Foxglove's fields left out
    for item in _all_kinds():
        for m in S.encode(item):
            name = S.CHANNELS[m.key].schema
            if name in foxglove:
                msg = foxglove[name].FromString(m.data)
                ours = S.decode_message(name, m.data)
                assert msg.timestamp.seconds == ours["timestamp"]["seconds"]
                assert msg.timestamp.nanos == ours["timestamp"]["nanos"]


# Messages as the hand-written encoder before the switch to protobuf wrote them (every field,
# also zeros): files recorded then (the session in sessions/) must read back exactly.
_OLD = {
    "foxglove.PointCloud":
        "0a08080c1080cab5ee0112024f541a430a1b0900000000000000001100000000000000001900000000"
        "00000000122409000000000000000011000000000000000019000000000000000021000000000000f0"
        "3f25180000002a0a0a0178150000000018082a0a0a0179150800000018082a0a0a017a151000000018"
        "0832309a9999999999b93f9a9999999999c9bf333333333333d33f000000000000f87f000000000000"
        "f87f000000000000f87fa00607a906000000000000f87fb1060000000000002940ba06020002",
    "foxglove.PoseInFrame":
        "0a08080c1080cab5ee0112024f541a430a1b09000000000000c03f11000000000000e0bf1955555555"
        "5555d53f122409000000000000000011000000000000000019cc3b7f669ea0e63f21cd3b7f669ea0e6"
        "3fa00607a906000000000000f87fb1060000000000002940b9062d431cebe2360a3fc00606",
    "foxglove.FrameTransform":
        "0a0708031080e59a771201521a024f54221b09000000000000c03f11000000000000e0bf1955555555"
        "5555d53f2a2409000000000000000011000000000000000019cc3b7f669ea0e63f21cd3b7f669ea0e6"
        "3fb1060000000000000a40",
}


def test_messages_of_the_earlier_encoder_read_back_exactly():
    """A frame 7 at host time 12.5 s (no device time), markers (0.1, -0.2, 0.3) and a missing
    one flagged 2, the body at (0.125, -0.5, 1/3) turned 90° about z, rms 5e-5 m, 6 markers;
    a transform R ← OT the same at 3.25 s: decoded and re-encoded by today's code."""
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    T[:3, 3] = [0.125, -0.5, 1.0 / 3]
    docs = {k: S.decode_message(k, bytes.fromhex(v)) for k, v in _OLD.items()}
    cloud, pose, tf = (docs[k] for k in _OLD)
    xyz, flags = S.decode_markers(cloud)
    assert xyz[0].tolist() == [0.1, -0.2, 0.3] and np.isnan(xyz[1]).all()
    assert flags.tolist() == [0, 2]
    for d in (cloud, pose):
        assert (d["frame_number"], d["t_host_s"], d["frame_id"]) == (7, 12.5, "OT")
        assert math.isnan(d["t_device_s"])
        assert d["timestamp"] == {"seconds": 12, "nanos": 500_000_000}
    p = S.decode_pose(pose)
    assert (p.rms_error_m, p.n_markers_used) == (5e-5, 6)
    assert np.abs(p.T_OT_body - T).max() <= 4 * EPS
    assert p.T_OT_body[:3, 3].tolist() == T[:3, 3].tolist()        # positions bit for bit
    st = S.decode_transform(tf)
    assert (st.parent, st.child, st.t_host_s) == ("R", "OT", 3.25)
    assert np.abs(st.T_parent_child - T).max() <= 4 * EPS
    fr = TrackerFrame(7, math.nan, 12.5, xyz, flags, {"HS": p})
    new = {S.CHANNELS[m.key].schema: m.data for m in S.encode(fr)}
    new |= {S.CHANNELS[m.key].schema: m.data
            for m in S.encode(S.StaticTransform("R", "OT", st.T_parent_child, 3.25))}
    for k in _OLD:                 # today's bytes (zeros left out) hold the same values
        assert S.PROTO_CLASSES[k](**docs[k]).SerializeToString() == new[k]


def test_quaternion_codec_matches_scipy(rng):
    from scipy.spatial.transform import Rotation

    R = Rotation.random(200, random_state=1).as_matrix()
    R[0] = np.diag([1.0, -1.0, -1.0])       # 180° turns: the other pivots
    R[1] = np.diag([-1.0, 1.0, -1.0])
    R[2] = np.diag([-1.0, -1.0, 1.0])
    for Ri in R:
        q = np.array(S.quat_from_matrix(Ri))
        ref = Rotation.from_matrix(Ri).as_quat()
        ref = ref if ref[3] >= 0 else -ref
        assert np.allclose(q, ref, atol=20 * EPS) or np.allclose(q, -ref, atol=20 * EPS)
        assert np.abs(S.matrix_from_quat(*q) - Ri).max() < 20 * EPS


def _record_all(path, items, atts=None, **kw):
    with Recorder(path, session={"operator": "test"}, settings_doc={"k": 1}, **kw) as rec:
        for name, data in (atts or {}).items():
            rec.attach(name, data, "application/octet-stream")
        rec.add_metadata("trial", {"name": "synthetic", "rate_hz": 200.0})
        assert part_path(path).exists() and not path.exists()
        for it in items:
            assert rec.record(it)
    return rec


def test_round_trip_through_the_official_reader(tmp_path):
    from mcap.reader import make_reader

    items = _all_kinds()
    atts = attachments(LabTruth(duration_s=1.0))
    path = tmp_path / "cap.mcap"
    rec = _record_all(path, items, atts)
    assert path.exists() and not part_path(path).exists()
    c = rec.counters()
    n_msgs = sum(len(S.encode(i)) for i in items)
    assert (c.received, c.written_records, c.written_messages, c.dropped) == \
        (len(items), len(items), n_msgs, 0)
    with open(path, "rb") as f:
        r = make_reader(f)
        summary = r.get_summary()
        assert summary.statistics.message_count == n_msgs
        counts = {ch.topic: summary.statistics.channel_message_counts.get(cid, 0)
                  for cid, ch in summary.channels.items()}
        frames = [i for i in items if isinstance(i, TrackerFrame)]
        assert counts["/tracker/markers"] == len(frames)
        assert counts["/tracker/body/hemisphere"] == sum(
            np.isfinite(f.bodies["hemisphere"].T_OT_body).all() for f in frames)
        assert {s.name for s in summary.schemas.values()} == set(S.SCHEMAS) | set(S.PROTO_DOCS)
        assert summary.chunk_indexes                      # compacted: chunked, indexed
        got = {a.name: a.data for a in r.iter_attachments()}
        assert got == atts
        meta = {m.name: m.metadata for m in r.iter_metadata()}
        assert set(meta) >= {"recording", "trial", "recorder_statistics", "stop"}
        assert json.loads(meta["stop"]["exit_status"]) == "success"
        assert sum(1 for _ in r.iter_messages()) == n_msgs
        ch = next(ch for ch in summary.channels.values() if ch.topic == "/robot/joints")
        assert ch.metadata["units"] == "rad" and ch.message_encoding == "json"
    from mcap_protobuf.decoder import DecoderFactory

    # the protobuf channels decoded from the file's own schema records alone (mcap's protobuf
    # support builds the classes from each FileDescriptorSet), not from our classes
    pb_topics = [ch.topic for ch in summary.channels.values() if ch.message_encoding == "protobuf"]
    n_pb = 0
    with open(path, "rb") as f:
        r = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, _, msg, proto in r.iter_decoded_messages(topics=pb_topics):
            assert {fd.name for fd in proto.DESCRIPTOR.fields} == \
                {fd.name for fd in S.PROTO_CLASSES[schema.name].DESCRIPTOR.fields}
            assert proto.SerializeToString() == msg.data
            assert round(proto.t_host_s * 1e9) == msg.log_time
            n_pb += 1
    assert n_pb == sum(counts[t] for t in pb_topics) > 0

    cap = read_capture(path)
    live = capture_from_items(items, attachments=atts,
                              metadata={"trial": {"name": "synthetic", "rate_hz": 200.0}})
    frames = sorted((i for i in items if isinstance(i, TrackerFrame)),
                    key=lambda f: f.frame_number)
    tr = cap.tracker
    assert np.array_equal(tr.frame_number, [f.frame_number for f in frames])
    assert np.array_equal(tr.t_host_s, [f.t_host_s for f in frames])        # exact floats
    assert np.array_equal(tr.t_device_s, [f.t_device_s for f in frames])
    assert np.array_equal(tr.markers_m, np.stack([f.markers_m for f in frames]),
                          equal_nan=True)
    T_in = np.stack([f.bodies["hemisphere"].T_OT_body for f in frames])
    assert np.array_equal(np.isnan(tr.T_OT_body["hemisphere"]), np.isnan(T_in))
    ok = np.isfinite(T_in).all(axis=(1, 2))
    # the quaternion round trip: a few eps
    assert np.abs(tr.T_OT_body["hemisphere"][ok] - T_in[ok]).max() < 20 * EPS
    pages = [i for i in items if isinstance(i, JointSamples)]
    assert np.array_equal(cap.joints.q, np.concatenate([p.q for p in pages]))
    assert np.array_equal(cap.joints.t_controller_s,
                          np.concatenate([p.t_controller_s for p in pages]))
    assert [e.kind for e in cap.events] == ["program_started", "operator_abort"]
    assert cap.status[0].status.error_text == "MOTN-017 Limit error"
    assert cap.transforms[0].parent == "R"
    assert cap.metadata["recording"]["session"] == {"operator": "test"}
    # the file and the live path give the same arrays, bit for bit
    for a, b in [(cap.tracker.T_OT_body["hemisphere"], live.tracker.T_OT_body["hemisphere"]),
                 (cap.tracker.markers_m, live.tracker.markers_m), (cap.joints.q, live.joints.q)]:
        assert np.array_equal(a, b, equal_nan=True)


def test_a_recorder_never_overwrites_and_refuses_unknown_records(tmp_path):
    path = tmp_path / "a.mcap"
    _record_all(path, [])
    with pytest.raises(S.RecordingError, match="exists"):
        Recorder(path).start()
    with Recorder(tmp_path / "b.mcap") as rec, pytest.raises(S.RecordingError,
                                                             match="cannot record a dict"):
        rec.record({"x": 1})
    with pytest.raises(S.RecordingError, match=r"must end in \.mcap"):
        Recorder(tmp_path / "c.bin")


@pytest.mark.timeout(60)
def test_a_failing_writer_keeps_the_part_and_says_so(tmp_path):
    path = tmp_path / "fail.mcap"
    rec = Recorder(path)

    def broken(item):
        raise OSError(28, "No space left on device")

    rec._write = broken
    rec.start()
    frame = TrackerFrame(0, 0.0, 1.0, np.zeros((2, 3)), np.zeros(2, np.uint8), {})
    rec.record(frame)
    with pytest.raises(S.RecordingError, match=r"No space left.*recover"):
        rec.close()
    assert part_path(path).exists() and not path.exists()
    assert not rec._thread.is_alive()
    with pytest.raises(S.RecordingError, match="crashed capture"):
        Recorder(path).start()
    assert read_capture(part_path(path)).metadata["recording"]["schema_version"] == "1"


@pytest.mark.timeout(60)
def test_queue_overflow_is_counted_reported_and_recorded(tmp_path):
    """A stalled writer (disk stall): the producer never blocks, drops are counted, the
    overflow callback fires and the file records them."""
    gate = threading.Event()
    reports = []
    path = tmp_path / "ov.mcap"
    rec = Recorder(path, RecorderSettings(queue_items=8), on_overflow=reports.append)
    real_write = rec._write

    def stalled_write(item):
        gate.wait(30)
        real_write(item)

    rec._write = stalled_write
    rec.start()
    frame = TrackerFrame(0, 0.0, 1.0, np.zeros((2, 3)), np.zeros(2, np.uint8),
                         {"HS": RigidBodyPose(np.eye(4), 0.0, 3)})
    results = [rec.record(frame) for _ in range(50)]
    # at most the queue plus the one item the writer holds were accepted
    assert 8 <= sum(results) <= 9
    assert rec.counters().dropped == 50 - sum(results)
    gate.set()
    rec.close()
    assert reports and reports[-1].dropped == 50 - sum(results)
    cap = read_capture(path)
    assert cap.dropped == 50 - sum(results)
    assert cap.overflows[-1].dropped_total == 50 - sum(results)
    assert cap.overflows[-1].dropped_by_kind == {"TrackerFrame": 50 - sum(results)}
    assert cap.metadata["recorder_statistics"]["queue_capacity"] == 8


@pytest.mark.timeout(120)
def test_kill_9_at_random_moments_loses_at_most_100_ms(tmp_path):
    from mcap.reader import make_reader

    rng = np.random.default_rng(16)
    for run, (target, phase) in enumerate(zip(rng.integers(1, 400, 4),
                                              rng.uniform(0, 0.12, 4), strict=True)):
        n, t_last, flushed, part = kill_run(tmp_path, run, int(target), float(phase))
        assert flushed >= target and part.exists()
        res = recover(part)
        assert not res.source_complete and res.out.name == f"crash{run}.mcap"
        with open(res.out, "rb") as f:                # the official reader, with a summary
            r = make_reader(f)
            stats = r.get_summary().statistics
            assert stats.message_count == res.messages
            assert [a.name for a in r.iter_attachments()] == ["MAIN.LS"]
            assert {m.name for m in r.iter_metadata()} >= {"recording", "recovery"}
        cap = read_capture(res.out)
        got = cap.tracker
        assert len(got) >= flushed                    # everything reported flushed is there
        assert np.array_equal(got.frame_number, np.arange(len(got)))      # no holes
        lost_s = t_last - got.t_host_s[-1]
        assert n >= len(got) and lost_s <= 0.100, (run, n, len(got), lost_s)
        assert cap.metadata["recovery"]["source_complete"] is False


def test_recover_a_finished_file_keeps_everything_and_refuses_to_overwrite(tmp_path):
    items = _all_kinds()
    path = tmp_path / "done.mcap"
    _record_all(path, items)
    res = recover(path)
    assert res.source_complete and res.out.name == "done.recovered.mcap"
    assert res.messages == sum(len(S.encode(i)) for i in items)
    with pytest.raises(S.RecordingError, match="exists"):
        recover(path)
    a, b = read_capture(path), read_capture(res.out)
    assert np.array_equal(a.tracker.markers_m, b.tracker.markers_m, equal_nan=True)
    assert np.array_equal(a.joints.q, b.joints.q)


def test_a_truncated_file_is_read_up_to_the_damage(tmp_path):
    """The live (unchunked) format, cut in the middle as a crash during a write leaves it."""
    items = _all_kinds()
    path = tmp_path / "t.mcap"
    _record_all(path, items, settings=RecorderSettings(compact=False))
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap.part"
    cut.write_bytes(data[: len(data) // 2])
    cap = read_capture(cut)
    assert not cap.complete and 0 < len(cap.tracker) < sum(isinstance(i, TrackerFrame)
                                                           for i in items)
    with pytest.raises(S.RecordingError, match="not an MCAP"):
        read_capture(_write(tmp_path / "junk.mcap", b"\x89MCAP0\r"))


def _write(p: Path, b: bytes) -> Path:
    p.write_bytes(b)
    return p


def test_cli_recover_and_info(tmp_path, capsys):
    from humrep_lab.cli import main

    _, _, flushed, part = kill_run(tmp_path, 9, 50)
    assert main(["record", "recover", str(part), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert doc["messages"] > 0 and not doc["source_complete"]
    assert main(["record", "info", doc["out"], "--json"]) == 0
    info = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert info["tracker_frames"] >= flushed and info["rigid_bodies"] == ["HS"]
    assert main(["record", "recover", str(part)]) == 2           # exists: refused
    assert "exists" in capsys.readouterr().err
