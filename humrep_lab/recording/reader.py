"""Load a capture back into arrays: tracker frames, rigid bodies, joints, sync edges, events,
attachments and metadata (SI units, the tracker frame ``OT``, joints URDF rad).

:func:`read_capture` reads any capture, finished, recovered or still ``.part`` (by the linear
scan of :mod:`humrep_lab.recording.records`). :func:`capture_from_items` builds the same
:class:`Capture` from the records a session handed to the recorder, through the same encoder
and decoder, so that results derived live and from the file are bit-for-bit the same.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from humrep_lab.recording import schemas as S
from humrep_lab.recording.schemas import RecordingError
from instruments.optotrak.interface import TrackerFrame


@dataclass(frozen=True, eq=False)
class TrackerArrays:
    """N tracker frames, ordered by frame number: ``frame_number`` (N,), ``t_device_s``,
    ``t_host_s`` (N,) s, ``markers_m`` (N, M, 3) in OT (NaN missing), ``marker_flags`` (N, M),
    and per rigid body ``T_OT_body[name]`` (N, 4, 4) (NaN where undetermined),
    ``rms_error_m[name]`` and ``n_markers_used[name]`` (N,)."""

    frame_number: np.ndarray
    t_device_s: np.ndarray
    t_host_s: np.ndarray
    markers_m: np.ndarray
    marker_flags: np.ndarray
    T_OT_body: Mapping[str, np.ndarray] = field(default_factory=dict)
    rms_error_m: Mapping[str, np.ndarray] = field(default_factory=dict)
    n_markers_used: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.frame_number.shape[0])


@dataclass(frozen=True, eq=False)
class JointArrays:
    """N joint samples ordered by ``seq``: ``t_controller_s``, ``t_host_s`` (N,) s, ``q`` (N, 6)
    rad URDF."""

    seq: np.ndarray
    t_controller_s: np.ndarray
    t_host_s: np.ndarray
    q: np.ndarray

    def __len__(self) -> int:
        return int(self.seq.shape[0])


@dataclass(frozen=True, eq=False)
class Capture:
    """A capture's content. ``metadata[name]`` maps keys to decoded JSON values;
    ``attachments[name]`` are the attached bytes; ``complete``: the file was finished (or
    recovered: then ``metadata["recovery"]`` says from what)."""

    tracker: TrackerArrays
    joints: JointArrays
    sync: tuple[S.SyncEdge, ...] = ()
    events: tuple[S.SessionEvent, ...] = ()
    status: tuple[S.StatusSample, ...] = ()
    transforms: tuple[S.StaticTransform, ...] = ()
    overflows: tuple[S.Overflow, ...] = ()
    attachments: Mapping[str, bytes] = field(default_factory=dict)
    metadata: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    complete: bool = True
    source: str = ""

    @property
    def dropped(self) -> int:
        """Records the recorder dropped (queue overflow), from its statistics or overflows."""
        stats = self.metadata.get("recorder_statistics")
        if stats is not None:
            return int(stats["dropped"])
        return max((o.dropped_total for o in self.overflows), default=0)

    def attachment_json(self, name: str) -> Any:
        """An attachment parsed as JSON (e.g. the mapping report)."""
        try:
            return json.loads(self.attachments[name])
        except KeyError:
            raise RecordingError(f"{self.source}: no attachment {name!r} (has "
                                 f"{sorted(self.attachments)})") from None


def _tracker(markers: list[dict], bodies: Mapping[str, list[dict]]) -> TrackerArrays:
    markers = sorted(markers, key=lambda d: d["frame_number"])
    fn = np.array([d["frame_number"] for d in markers], dtype=np.int64)
    if len(fn) > 1 and (np.diff(fn) <= 0).any():       # duplicates: keep the first of each
        keep = np.concatenate([[True], np.diff(fn) > 0])
        markers = [d for d, k in zip(markers, keep, strict=True) if k]
        fn = fn[keep]
    t_dev = np.array([S._unf(d["t_device_s"]) for d in markers])
    t_host = np.array([float(d["t_host_s"]) for d in markers])
    decoded = [S.decode_markers(d) for d in markers]
    n_m = max((m.shape[0] for m, _ in decoded), default=0)
    xyz = np.full((len(fn), n_m, 3), np.nan)
    flags = np.zeros((len(fn), n_m), np.uint8)
    for i, (m, fl) in enumerate(decoded):
        xyz[i, :m.shape[0]] = m
        flags[i, :fl.shape[0]] = fl
    T_b, rms_b, used_b = {}, {}, {}
    for name, docs in bodies.items():
        T = np.full((len(fn), 4, 4), np.nan)
        rms = np.full(len(fn), np.nan)
        used = np.zeros(len(fn), np.int64)
        b_fn = np.array([d["frame_number"] for d in docs], dtype=np.int64)
        idx = np.searchsorted(fn, b_fn)
        ok = (idx < len(fn)) & (fn[np.minimum(idx, max(len(fn) - 1, 0))] == b_fn) \
            if len(fn) else np.zeros(len(b_fn), bool)
        for d, i, good in zip(docs, idx, ok, strict=True):
            if good:
                p = S.decode_pose(d)
                T[i], rms[i], used[i] = p.T_OT_body, p.rms_error_m, p.n_markers_used
        T_b[name], rms_b[name], used_b[name] = T, rms, used
    return TrackerArrays(fn, t_dev, t_host, xyz, flags, T_b, rms_b, used_b)


def _joints(docs: list[dict]) -> JointArrays:
    docs = sorted(docs, key=lambda d: d["seq"])
    seq = np.array([d["seq"] for d in docs], dtype=np.int64)
    if len(seq) > 1 and (np.diff(seq) <= 0).any():
        keep = np.concatenate([[True], np.diff(seq) > 0])
        docs = [d for d, k in zip(docs, keep, strict=True) if k]
        seq = seq[keep]
    return JointArrays(seq, np.array([S._unf(d["t_device_s"]) for d in docs]),
                       np.array([float(d["t_host_s"]) for d in docs]),
                       np.array([d["q"] for d in docs], dtype=float).reshape(-1, 6))


def assemble(messages: Iterable[tuple[str, str, dict]], *, topics: Iterable[str],
             attachments: Mapping[str, bytes], metadata: Mapping[str, Mapping[str, Any]],
             complete: bool, source: str) -> Capture:
    """A :class:`Capture` from decoded messages ``(topic, schema name, JSON document)``;
    ``topics`` are every channel's topic (a rigid body without a single pose still appears)."""
    prefix = S.CHANNELS["body"].topic.split("{", 1)[0]
    markers: list[dict] = []
    bodies: dict[str, list[dict]] = {t[len(prefix):]: [] for t in topics
                                     if t.startswith(prefix)}
    joints: list[dict] = []
    lists: dict[str, list] = defaultdict(list)
    decoders = {"humrep.SyncEdge": ("sync", S.decode_sync),
                "humrep.SessionEvent": ("events", S.decode_event),
                "humrep.ControllerStatus": ("status", S.decode_status),
                "foxglove.FrameTransform": ("transforms", S.decode_transform),
                "humrep.Overflow": ("overflows", S.decode_overflow)}
    for topic, schema, doc in messages:
        if topic == S.CHANNELS["markers"].topic:
            markers.append(doc)
        elif topic.startswith(prefix) and schema == "foxglove.PoseInFrame":
            bodies.setdefault(topic[len(prefix):], []).append(doc)
        elif schema == "humrep.JointSample":
            joints.append(doc)
        elif schema in decoders:
            key, dec = decoders[schema]
            lists[key].append(dec(doc))
    return Capture(tracker=_tracker(markers, bodies), joints=_joints(joints),
                   **{k: tuple(v) for k, v in lists.items()},
                   attachments=dict(attachments), metadata=dict(metadata), complete=complete,
                   source=source)


def read_capture(path: str | Path) -> Capture:
    """Read a capture (finished, recovered or ``.part``) into a :class:`Capture`."""
    from humrep_lab.recording.records import scan

    sc = scan(path)
    schema_of = {cid: (sc.schemas[ch.schema_id].name if ch.schema_id in sc.schemas else "")
                 for cid, ch in sc.channels.items()}

    def messages():
        for m in sc.messages:
            ch = sc.channels.get(m.channel_id)
            if ch is None or ch.message_encoding not in ("json", "protobuf"):
                continue
            try:
                doc = S.decode_message(schema_of[m.channel_id], m.data)
            except ValueError as exc:
                raise RecordingError(f"{path}: message on {ch.topic} (sequence {m.sequence}) "
                                     f"cannot be decoded ({exc})") from None
            yield ch.topic, schema_of[m.channel_id], doc

    meta = {m.name: S.decode_metadata(m.metadata) for m in sc.metadata}
    try:
        return assemble(messages(), topics=[ch.topic for ch in sc.channels.values()],
                        attachments={a.name: a.data for a in sc.attachments},
                        metadata=meta, complete=sc.complete or "recovery" in meta,
                        source=str(path))
    except (KeyError, TypeError, ValueError) as exc:
        raise RecordingError(f"{path}: unexpected message content ({type(exc).__name__}: "
                             f"{exc})") from None


def capture_from_items(items: Iterable[object], *, attachments: Mapping[str, bytes] | None = None,
                       metadata: Mapping[str, Mapping[str, Any]] | None = None,
                       source: str = "live") -> Capture:
    """The :class:`Capture` a file holding ``items`` would give, without the file (same
    encoder and decoder as the recorder and :func:`read_capture`)."""
    items = list(items)
    topics = {S.body_topic(n) for it in items if isinstance(it, TrackerFrame)
              for n in it.bodies}

    def messages():
        for item in items:
            for m in S.encode(item):
                schema = S.CHANNELS[m.key].schema
                yield m.topic, schema, S.decode_message(schema, m.data)

    return assemble(messages(), topics=topics, attachments=attachments or {},
                    metadata={k: S.decode_metadata(S.encode_metadata(v))
                              for k, v in (metadata or {}).items()}, complete=True,
                    source=source)
