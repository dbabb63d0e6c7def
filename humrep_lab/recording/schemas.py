"""The single definition of every capture channel: topic, schema, units, frames, codec.

Everything the writer, the reader, the recovery and the rerun logger know about a channel comes
from :data:`CHANNELS` (a test checks every encoded message against its schema). Foxglove's
well-known schemas where one fits, as **Protobuf** (the encoding both Foxglove and rerun's MCAP
importer recognize; Foxglove's own definitions from ``foxglove-schemas-protobuf``, encoded and
decoded by ``protobuf``): ``foxglove.PoseInFrame`` for rigid-body poses, ``foxglove.PointCloud``
for the raw markers (float64 x, y, z), ``foxglove.FrameTransform`` for calibration transforms,
each with our fields appended from number 100 (:data:`PROTO_EXTRA`; readers of the Foxglove
schema skip them). Our own
``humrep.*`` schemas (joints, sync edges, session events, controller status, queue overflows)
are JSON Schema + JSON (:data:`SCHEMAS`).

Times. Every message carries the device's own timestamp (``t_device_s``: tracker frame time,
controller clock; NaN/null where the device has none) and the host receive time (``t_host_s``,
``time.monotonic()`` of the recording process), both as exact float64 seconds. The MCAP record's
``log_time`` is the host time in ns, ``publish_time`` the device time in ns (the host time when
the device has none), ``sequence`` the tracker frame number / joint sample seq. Foxglove
``timestamp`` fields hold the host time, the one clock all channels share.

Units and frames (SI): positions m, angles rad, times s. Tracker data are in the tracker frame
``OT``; joints are URDF convention (rad); transforms are ``T_parent_child``.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from foxglove_schemas_protobuf import FrameTransform_pb2, PointCloud_pb2, PoseInFrame_pb2
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.descriptor import Descriptor, FileDescriptor
from google.protobuf.message import DecodeError, Message
from mcap_protobuf.schema import build_file_descriptor_set

from humrep_lab.errors import HumrepError
from instruments.fanuc.interface import ControllerStatus, JointSamples, ProgramState
from instruments.optotrak.interface import RigidBodyPose, TrackerFrame, TriggerEdge

SCHEMA_VERSION = "1"


class RecordingError(HumrepError):
    """A capture file or record is not what the recorder expects (names the file and field)."""


# -- record types that have no home in the instrument interfaces --------------------------------
@dataclass(frozen=True)
class SyncEdge:
    """A synchronization edge seen by a device: ``device`` names it (``"trigger_box"``: the box's
    host-stamped edge; ``"controller"``: the controller's own timestamp of the same edge on its
    clock), ``t_device_s`` (NaN when the device has no clock of its own), ``t_host_s``."""

    device: str
    sequence: int
    t_host_s: float
    t_device_s: float = math.nan


@dataclass(frozen=True)
class SessionEvent:
    """Something that happened in the session: ``kind`` is one of :data:`EVENT_KINDS`; ``text``
    free text (e.g. the controller's alarm text), ``code`` a device code (0 = none)."""

    kind: str
    t_host_s: float
    text: str = ""
    code: int = 0
    device: str = ""
    t_device_s: float = math.nan


EVENT_KINDS = ("capture_started", "capture_stopped", "program_started", "program_ended",
               "alarm", "operator_abort", "tracker_dropout", "note")


@dataclass(frozen=True)
class StatusSample:
    """A controller STATUS answer and the host time it arrived."""

    status: ControllerStatus
    t_host_s: float


@dataclass(frozen=True)
class StaticTransform:
    """A calibrated transform ``T_parent_child`` (4, 4) m, e.g. ``R`` ← ``OT``."""

    parent: str
    child: str
    T_parent_child: np.ndarray
    t_host_s: float


@dataclass(frozen=True)
class Overflow:
    """The recorder's queue was full: ``dropped_total`` items lost since the start, per kind."""

    t_host_s: float
    dropped_total: int
    dropped_by_kind: Mapping[str, int] = field(default_factory=dict)
    queue_capacity: int = 0


# -- JSON schema building blocks (Foxglove's definitions, plus our fields) ------------------------
_NUM = {"type": "number"}
_INT = {"type": "integer"}
_STR = {"type": "string"}
_NUM_OR_NULL = {"type": ["number", "null"]}
_TIMES = {"t_device_s": dict(_NUM_OR_NULL, description="device clock, s (null: none)"),
          "t_host_s": dict(_NUM, description="host receive time, time.monotonic(), s")}


def _schema(title: str, description: str, properties: dict, required: list[str]) -> dict:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
            "description": description, "type": "object", "properties": properties,
            "required": required}


SCHEMAS: dict[str, dict] = {
    "humrep.JointSample": _schema(
        "humrep.JointSample", "One joint sample of the controller's stream.",
        {"seq": _INT, **_TIMES,
         "q": {"type": "array", "items": _NUM, "minItems": 6, "maxItems": 6,
               "description": "joints 1-6, rad, URDF convention"}},
        ["seq", "t_device_s", "t_host_s", "q"]),
    "humrep.SyncEdge": _schema(
        "humrep.SyncEdge", "A synchronization edge as one device saw it.",
        {"device": _STR, "sequence": _INT, **_TIMES}, ["device", "sequence", "t_host_s"]),
    "humrep.SessionEvent": _schema(
        "humrep.SessionEvent", "A session event (program started, alarm, operator abort, ...).",
        {"kind": {"type": "string", "enum": list(EVENT_KINDS)}, "text": _STR, "code": _INT,
         "device": _STR, **_TIMES}, ["kind", "t_host_s"]),
    "humrep.ControllerStatus": _schema(
        "humrep.ControllerStatus", "A controller STATUS answer.",
        {"state": {"type": "string", "enum": [s.value for s in ProgramState]},
         "program": _STR, "line": _INT, "error_code": _INT, "error_text": _STR, **_TIMES},
        ["state", "t_host_s"]),
    "humrep.Overflow": _schema(
        "humrep.Overflow", "The recorder's bounded queue was full and items were dropped.",
        {"t_host_s": _NUM, "dropped_total": _INT, "queue_capacity": _INT,
         "dropped_by_kind": {"type": "object", "additionalProperties": _INT}},
        ["t_host_s", "dropped_total", "dropped_by_kind"]),
}


# Foxglove's schemas (foxglove-schemas-protobuf) with our fields appended from number 100: device
# and host times, frame number, fit quality. Built into a pool of their own, so the package's
# unextended classes in protobuf's default pool stay as they are.
_FD = descriptor_pb2.FieldDescriptorProto
_TIMES_PB = (("frame_number", 100, _FD.TYPE_INT64), ("t_device_s", 101, _FD.TYPE_DOUBLE),
             ("t_host_s", 102, _FD.TYPE_DOUBLE))
PROTO_EXTRA: dict[str, tuple[FileDescriptor, tuple[tuple[str, int, int], ...]]] = {
    "foxglove.PoseInFrame": (PoseInFrame_pb2.DESCRIPTOR, (
        *_TIMES_PB, ("rms_error_m", 103, _FD.TYPE_DOUBLE),
        ("n_markers_used", 104, _FD.TYPE_INT32))),
    "foxglove.PointCloud": (PointCloud_pb2.DESCRIPTOR, (
        *_TIMES_PB, ("marker_flags", 103, _FD.TYPE_BYTES))),
    "foxglove.FrameTransform": (FrameTransform_pb2.DESCRIPTOR, (
        ("t_host_s", 102, _FD.TYPE_DOUBLE),)),
}


def _proto_classes() -> dict[str, type[Message]]:
    """The message class of every :data:`PROTO_EXTRA` schema, Foxglove's fields + ours."""
    pool = descriptor_pool.DescriptorPool()
    extra = {full: fields for full, (_, fields) in PROTO_EXTRA.items()}
    added: set[str] = set()

    def add(fd: FileDescriptor) -> None:
        if fd.name in added:
            return
        for dep in fd.dependencies:
            add(dep)
        proto = descriptor_pb2.FileDescriptorProto()
        fd.CopyToProto(proto)
        for m in proto.message_type:
            for name, number, type_ in extra.get(f"{proto.package}.{m.name}", ()):
                m.field.add(name=name, number=number, type=type_, label=_FD.LABEL_OPTIONAL)
        pool.Add(proto)
        added.add(fd.name)

    for fd, _ in PROTO_EXTRA.values():
        add(fd)
    return {full: message_factory.GetMessageClass(pool.FindMessageTypeByName(full))
            for full in PROTO_EXTRA}


PROTO_CLASSES = _proto_classes()

# what each Foxglove schema is, and what our added fields (>= 100) mean
PROTO_DOCS = {
    "foxglove.PoseInFrame": "a rigid body's pose T_OT_body (m); frame_number, t_device_s "
                            "(tracker clock), t_host_s, rms_error_m (marker fit residual, m), "
                            "n_markers_used",
    "foxglove.PointCloud": "the tracker's markers of one frame, float64 x, y, z (m, NaN where "
                           "missing); frame_number, t_device_s, t_host_s, marker_flags (uint8 "
                           "per marker)",
    "foxglove.FrameTransform": "a calibrated transform, child in parent (m); t_host_s",
}


def schema_encoding(name: str) -> str:
    """``protobuf`` for the Foxglove schemas, ``jsonschema`` for ours."""
    return "protobuf" if name in PROTO_CLASSES else "jsonschema"


@dataclass(frozen=True)
class ChannelDef:
    """A channel: its topic (``{name}`` filled per rigid body), schema, units and frame."""

    topic: str
    schema: str
    units: str
    frame: str
    description: str

    @property
    def message_encoding(self) -> str:
        return "protobuf" if self.schema in PROTO_CLASSES else "json"

    def metadata(self) -> dict[str, str]:
        """The MCAP channel metadata (the descriptor: units, frame, what it is)."""
        return {"units": self.units, "frame": self.frame, "description": self.description,
                "humrep_schema_version": SCHEMA_VERSION}


CHANNELS: dict[str, ChannelDef] = {
    "markers": ChannelDef("/tracker/markers", "foxglove.PointCloud", "m", "OT",
                          "tracker 3D markers per frame, NaN where missing"),
    "body": ChannelDef("/tracker/body/{name}", "foxglove.PoseInFrame", "m", "OT",
                       "rigid body pose T_OT_{name} per frame (only determined poses)"),
    "joints": ChannelDef("/robot/joints", "humrep.JointSample", "rad", "URDF joints",
                         "controller joint stream, one message per sample"),
    "status": ChannelDef("/robot/status", "humrep.ControllerStatus", "", "",
                         "controller status answers"),
    "sync": ChannelDef("/sync/edges", "humrep.SyncEdge", "s", "",
                       "trigger/sync edges (trigger box host stamp, controller's stamp)"),
    "events": ChannelDef("/session/events", "humrep.SessionEvent", "s", "", "session events"),
    "tf": ChannelDef("/tf", "foxglove.FrameTransform", "m", "T_parent_child",
                     "calibrated transforms"),
    "overflow": ChannelDef("/recorder/overflow", "humrep.Overflow", "items", "",
                           "recorder queue overflows (dropped items)"),
}


def encode_metadata(doc: Mapping[str, Any]) -> dict[str, str]:
    """MCAP metadata values are strings: each value is stored JSON-encoded."""
    return {str(k): json.dumps(v, sort_keys=True, allow_nan=False) for k, v in doc.items()}


def decode_metadata(data: Mapping[str, str]) -> dict[str, Any]:
    """The values of :func:`encode_metadata` (a string that is not JSON stays a string)."""
    out: dict[str, Any] = {}
    for k, v in data.items():
        try:
            out[k] = json.loads(v)
        except ValueError:
            out[k] = v
    return out


def schema_bytes(name: str) -> bytes:
    """The schema of ``name`` as registered in the file: a FileDescriptorSet for the Foxglove
    (protobuf) ones, the JSON schema for ours."""
    if name in PROTO_CLASSES:
        return build_file_descriptor_set(PROTO_CLASSES[name]).SerializeToString()
    return json.dumps(SCHEMAS[name], sort_keys=True).encode()


@functools.cache
def _plan(d: Descriptor) -> tuple[tuple[str, bool, bool], ...]:
    """(name, is a message, is repeated) of each field of a message type."""
    return tuple((f.name, f.message_type is not None, f.is_repeated) for f in d.fields)


def _doc(msg: Message) -> dict[str, Any]:
    """A protobuf message as a dict: every field (proto3 defaults where absent), sub-messages as
    dicts, enums as numbers."""
    out: dict[str, Any] = {}
    for name, sub, rep in _plan(msg.DESCRIPTOR):
        v = getattr(msg, name)
        if sub:
            v = [_doc(x) for x in v] if rep else _doc(v)
        out[name] = v
    return out


def decode_message(schema: str, data: bytes) -> dict[str, Any]:
    """A message's document (protobuf or JSON by its schema), the same shape either way
    (a malformed message raises ValueError)."""
    cls = PROTO_CLASSES.get(schema)
    if cls is None:
        return json.loads(data)
    try:
        return _doc(cls.FromString(data))
    except DecodeError as exc:
        raise ValueError(f"not a {schema} message ({exc})") from None


# -- encoding -----------------------------------------------------------------------------------
def _ns(t_s: float) -> int:
    """Seconds → uint64 ns (clamped at 0; MCAP times are unsigned)."""
    return max(0, round(t_s * 1e9)) if math.isfinite(t_s) else 0


def _f(x: float) -> float | None:
    """A float for JSON (NaN → null)."""
    x = float(x)
    return x if math.isfinite(x) else None


def _unf(x: float | None) -> float:
    return math.nan if x is None else float(x)


def quat_from_matrix(R: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w), w >= 0, of one rotation matrix (Shepperd's method: the
    largest of 1 + trace and the diagonal terms is the pivot, so no catastrophic division)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = np.asarray(R, dtype=float).tolist()
    tr = m00 + m11 + m22
    if tr >= m00 and tr >= m11 and tr >= m22:
        k = 0
    elif m00 >= m11 and m00 >= m22:
        k = 1
    else:
        k = 2 if m11 >= m22 else 3
    if k == 0:
        r = math.sqrt(1.0 + tr) * 2.0
        x, y, z, w = (m21 - m12) / r, (m02 - m20) / r, (m10 - m01) / r, 0.25 * r
    elif k == 1:
        r = math.sqrt(1.0 + m00 - m11 - m22) * 2.0
        x, y, z, w = 0.25 * r, (m01 + m10) / r, (m02 + m20) / r, (m21 - m12) / r
    elif k == 2:
        r = math.sqrt(1.0 + m11 - m00 - m22) * 2.0
        x, y, z, w = (m01 + m10) / r, 0.25 * r, (m12 + m21) / r, (m02 - m20) / r
    else:
        r = math.sqrt(1.0 + m22 - m00 - m11) * 2.0
        x, y, z, w = (m02 + m20) / r, (m12 + m21) / r, 0.25 * r, (m10 - m01) / r
    n = math.sqrt(x * x + y * y + z * z + w * w)
    sgn = -1.0 if w < 0 else 1.0
    return x * sgn / n, y * sgn / n, z * sgn / n, w * sgn / n


def matrix_from_quat(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w), normalised first."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def pose_from_matrix(T: np.ndarray) -> dict:
    q = quat_from_matrix(T[:3, :3])
    p = T[:3, 3]
    return {"position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
            "orientation": {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]),
                            "w": float(q[3])}}


def matrix_from_pose(pose: Mapping[str, Any]) -> np.ndarray:
    """4×4 from a Foxglove pose/transform dict (position or translation, orientation or
    rotation)."""
    p = pose.get("position", pose.get("translation"))
    o = pose.get("orientation", pose.get("rotation"))
    T = np.eye(4)
    T[:3, :3] = matrix_from_quat(o["x"], o["y"], o["z"], o["w"])
    T[:3, 3] = [p["x"], p["y"], p["z"]]
    return T


_IDENTITY_POSE = {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                  "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
_XYZ_FIELDS = [{"name": n, "offset": 8 * i, "type": 8} for i, n in enumerate("xyz")]  # FLOAT64


@dataclass(frozen=True)
class Encoded:
    """One MCAP message: channel key and topic, times (ns), sequence and payload bytes (JSON
    or protobuf, by the channel's schema)."""

    key: str
    topic: str
    log_time: int
    publish_time: int
    sequence: int
    data: bytes


def _dump(doc: dict | str) -> bytes:
    """JSON bytes of a document (a str is already JSON)."""
    if isinstance(doc, str):
        return doc.encode()
    return json.dumps(doc, separators=(",", ":"), allow_nan=False).encode()


def _msg(key: str, t_host: float, t_dev: float, seq: int, doc: dict | str,
         topic: str | None = None) -> Encoded:
    t_pub = t_dev if math.isfinite(t_dev) else t_host
    return Encoded(key, topic or CHANNELS[key].topic, _ns(t_host), _ns(t_pub), int(seq),
                   _dump(doc))


@functools.lru_cache(maxsize=256)
def body_topic(name: str) -> str:
    """Topic of rigid body ``name`` (letters, digits, ``_``, ``-``)."""
    if not name or not all(c.isalnum() or c in "_-" for c in name):
        raise RecordingError(f"rigid body name {name!r}: expected letters, digits, _ or -")
    return CHANNELS["body"].topic.format(name=name)


# The joint stream formats its JSON directly: repr() of a float is the shortest string that
# parses back to the same float, so the file holds exact float64.
def _j(x: float) -> str:
    x = float(x)
    return repr(x) if math.isfinite(x) else "null"


def _pb_stamp(t_s: float) -> dict[str, int]:
    ns = _ns(t_s)
    return {"seconds": ns // 1_000_000_000, "nanos": ns % 1_000_000_000}


_POSE_IN_FRAME = PROTO_CLASSES["foxglove.PoseInFrame"]
_POINT_CLOUD = PROTO_CLASSES["foxglove.PointCloud"]


def encode_tracker_frame(fr: TrackerFrame) -> list[Encoded]:
    """The markers message and one pose message per determined rigid body of a frame
    (Foxglove protobuf: doubles are fixed64, NaN and every bit survive)."""
    m = np.ascontiguousarray(np.asarray(fr.markers_m, dtype="<f8").reshape(-1, 3)).tobytes()
    flags = np.asarray(fr.marker_flags).astype(np.uint8).reshape(-1).tobytes()
    fn, th, td = int(fr.frame_number), float(fr.t_host_s), float(fr.t_device_s)
    stamp = _pb_stamp(th)
    log, pub = _ns(th), _ns(td if math.isfinite(td) else th)
    out = [Encoded("markers", CHANNELS["markers"].topic, log, pub, fn, _POINT_CLOUD(
        timestamp=stamp, frame_id="OT", pose=_IDENTITY_POSE, point_stride=24, fields=_XYZ_FIELDS,
        data=m, frame_number=fn, t_device_s=td, t_host_s=th, marker_flags=flags
    ).SerializeToString())]
    for name, body in fr.bodies.items():
        T = np.asarray(body.T_OT_body, dtype=float)
        if not np.isfinite(T).all():
            continue                      # undetermined this frame: the reader fills NaN
        out.append(Encoded("body", body_topic(name), log, pub, fn, _POSE_IN_FRAME(
            timestamp=stamp, frame_id="OT", pose=pose_from_matrix(T), frame_number=fn,
            t_device_s=td, t_host_s=th, rms_error_m=float(body.rms_error_m),
            n_markers_used=int(body.n_markers_used)).SerializeToString()))
    return out


def encode_joint_samples(js: JointSamples) -> list[Encoded]:
    """One message per joint sample of a page."""
    q = np.asarray(js.q, dtype=float).reshape(-1, 6).tolist()
    return [_msg("joints", th, tc, s,
                 f'{{"seq":{int(s)},"t_device_s":{_j(tc)},"t_host_s":{_j(th)},'
                 f'"q":[{",".join(map(_j, qi))}]}}')
            for s, tc, th, qi in zip(js.seq.tolist(), js.t_controller_s.tolist(),
                                     js.t_host_s.tolist(), q, strict=True)]


def encode_sync(edge: SyncEdge | TriggerEdge) -> list[Encoded]:
    if isinstance(edge, TriggerEdge):
        edge = SyncEdge("trigger_box", edge.sequence, edge.t_host_s)
    return [_msg("sync", edge.t_host_s, edge.t_device_s, edge.sequence, {
        "device": edge.device, "sequence": int(edge.sequence),
        "t_device_s": _f(edge.t_device_s), "t_host_s": float(edge.t_host_s)})]


def encode_event(ev: SessionEvent) -> list[Encoded]:
    if ev.kind not in EVENT_KINDS:
        raise RecordingError(f"session event kind {ev.kind!r}: expected one of {EVENT_KINDS}")
    return [_msg("events", ev.t_host_s, ev.t_device_s, 0, {
        "kind": ev.kind, "text": ev.text, "code": int(ev.code), "device": ev.device,
        "t_device_s": _f(ev.t_device_s), "t_host_s": float(ev.t_host_s)})]


def encode_status(st: StatusSample) -> list[Encoded]:
    s = st.status
    return [_msg("status", st.t_host_s, s.controller_time_s, s.line, {
        "state": s.state.value, "program": s.program, "line": int(s.line),
        "error_code": int(s.error_code), "error_text": s.error_text,
        "t_device_s": _f(s.controller_time_s), "t_host_s": float(st.t_host_s)})]


def encode_transform(tr: StaticTransform) -> list[Encoded]:
    pose = pose_from_matrix(np.asarray(tr.T_parent_child, dtype=float))
    th = float(tr.t_host_s)
    return [Encoded("tf", CHANNELS["tf"].topic, _ns(th), _ns(th), 0,
                    PROTO_CLASSES["foxglove.FrameTransform"](
                        timestamp=_pb_stamp(th), parent_frame_id=tr.parent,
                        child_frame_id=tr.child, translation=pose["position"],
                        rotation=pose["orientation"], t_host_s=th).SerializeToString())]


def encode_overflow(ov: Overflow) -> list[Encoded]:
    return [_msg("overflow", ov.t_host_s, math.nan, ov.dropped_total, {
        "t_host_s": float(ov.t_host_s), "dropped_total": int(ov.dropped_total),
        "queue_capacity": int(ov.queue_capacity),
        "dropped_by_kind": {k: int(v) for k, v in ov.dropped_by_kind.items()}})]


ENCODERS: dict[type, Callable[[Any], list[Encoded]]] = {
    TrackerFrame: encode_tracker_frame, JointSamples: encode_joint_samples,
    TriggerEdge: encode_sync, SyncEdge: encode_sync, SessionEvent: encode_event,
    StatusSample: encode_status, StaticTransform: encode_transform, Overflow: encode_overflow,
}


def kind_of(item: object) -> str:
    """The record kind of an item (its class name), for counters."""
    return type(item).__name__


def encode(item: object) -> list[Encoded]:
    """The MCAP messages of one record (a TrackerFrame gives 1 + bodies, a JointSamples page
    one per sample)."""
    try:
        enc = ENCODERS[type(item)]
    except KeyError:
        raise RecordingError(f"cannot record a {type(item).__name__}: expected one of "
                             f"{', '.join(t.__name__ for t in ENCODERS)}") from None
    return enc(item)


# -- decoding (the reader's side of the same definitions) ---------------------------------------
def decode_markers(doc: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """(markers (M, 3) m, flags (M,)) of a markers message."""
    if doc.get("point_stride") != 24 or [f["name"] for f in doc["fields"]] != ["x", "y", "z"] \
            or any(f["type"] != 8 for f in doc["fields"]):
        raise RecordingError("markers message: expected float64 x, y, z with stride 24")
    m = np.frombuffer(doc["data"], dtype="<f8").reshape(-1, 3)
    return m.astype(float), np.frombuffer(doc["marker_flags"], dtype=np.uint8).copy()


def decode_pose(doc: Mapping[str, Any]) -> RigidBodyPose:
    return RigidBodyPose(T_OT_body=matrix_from_pose(doc["pose"]),
                         rms_error_m=_unf(doc.get("rms_error_m")),
                         n_markers_used=int(doc.get("n_markers_used", 0)))


def decode_sync(doc: Mapping[str, Any]) -> SyncEdge:
    return SyncEdge(doc["device"], int(doc["sequence"]), float(doc["t_host_s"]),
                    _unf(doc.get("t_device_s")))


def decode_event(doc: Mapping[str, Any]) -> SessionEvent:
    return SessionEvent(doc["kind"], float(doc["t_host_s"]), doc.get("text", ""),
                        int(doc.get("code", 0)), doc.get("device", ""),
                        _unf(doc.get("t_device_s")))


def decode_status(doc: Mapping[str, Any]) -> StatusSample:
    return StatusSample(ControllerStatus(ProgramState(doc["state"]), doc.get("program", ""),
                                         int(doc.get("line", 0)), int(doc.get("error_code", 0)),
                                         doc.get("error_text", ""),
                                         _unf(doc.get("t_device_s")) or 0.0),
                        float(doc["t_host_s"]))


def decode_transform(doc: Mapping[str, Any]) -> StaticTransform:
    return StaticTransform(doc["parent_frame_id"], doc["child_frame_id"],
                           matrix_from_pose(doc), float(doc.get("t_host_s", 0.0)))


def decode_overflow(doc: Mapping[str, Any]) -> Overflow:
    return Overflow(float(doc["t_host_s"]), int(doc["dropped_total"]),
                    dict(doc["dropped_by_kind"]), int(doc.get("queue_capacity", 0)))
