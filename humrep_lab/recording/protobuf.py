"""Just enough Protocol Buffers for Foxglove's well-known messages, without the protobuf package.

Foxglove and rerun recognize poses, transforms and point clouds only as Foxglove's *Protobuf*
schemas (rerun's MCAP importer turns ``foxglove.PoseInFrame`` into poses, ``FrameTransform``
into transforms, ``PointCloud`` into points; JSON channels stay raw). A message type is a table
of fields (:class:`Field`); from the same table come the schema (a serialized
``FileDescriptorSet``, what MCAP stores for ``protobuf`` schemas), the encoder (dict → bytes) and
the decoder (bytes → dict, missing fields get proto3 defaults). Every field is written, also
zeros, so NaN doubles and exact float64 values survive (fixed64). Supported types: double,
int64, int32, fixed32, string, bytes, enum, message; no repeated scalars except messages.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

# FieldDescriptorProto.Type numbers and the wire type each uses
_TYPES = {"double": (1, 1), "int64": (3, 0), "int32": (5, 0), "fixed32": (7, 5),
          "string": (9, 2), "message": (11, 2), "bytes": (12, 2), "enum": (14, 0)}
_DEFAULTS = {"double": 0.0, "int64": 0, "int32": 0, "fixed32": 0, "string": "", "bytes": b"",
             "enum": 0}


class ProtobufError(ValueError):
    """Bytes that are not the expected protobuf message."""


@dataclass(frozen=True)
class Field:
    """A field: name, number, type (a key of ``_TYPES``), message/enum type (full name, for
    ``message``/``enum``), repeated (messages only)."""

    name: str
    number: int
    type: str
    type_name: str = ""
    repeated: bool = False


@dataclass(frozen=True)
class MessageType:
    """A message type: its full name (``package.Name``), the ``.proto`` file it lives in, its
    fields, nested enums ``{name: {value name: number}}`` and the files it imports."""

    full_name: str
    file: str
    fields: tuple[Field, ...]
    enums: Mapping[str, Mapping[str, int]] | None = None
    imports: tuple[str, ...] = ()


# -- wire format --------------------------------------------------------------------------------
def varint(n: int) -> bytes:
    """Base-128 varint of an unsigned (or two's-complement 64-bit) integer."""
    n &= (1 << 64) - 1                      # negative int64/int32: two's complement, 10 bytes
    out = bytearray()
    while n > 0x7F:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def key(number: int, wire: int) -> bytes:
    """A field's key: number and wire type."""
    return varint((number << 3) | wire)


def length_delimited(number: int, payload: bytes) -> bytes:
    """A length-delimited field (string, bytes, sub-message)."""
    return key(number, 2) + varint(len(payload)) + payload


_ld = length_delimited


def read_varint(b: bytes, i: int) -> tuple[int, int]:
    """The varint at ``b[i:]`` and the index after it."""
    shift = n = 0
    while True:
        if i >= len(b):
            raise ProtobufError("truncated varint")
        c = b[i]
        i += 1
        n |= (c & 0x7F) << shift
        if not c & 0x80:
            return n, i
        shift += 7
        if shift > 63:
            raise ProtobufError("varint longer than 10 bytes")


def _signed(n: int, bits: int) -> int:
    n &= (1 << bits) - 1
    return n - (1 << bits) if n >> (bits - 1) else n


# -- encode / decode ----------------------------------------------------------------------------
def encode(types: Mapping[str, MessageType], name: str, doc: Mapping[str, Any]) -> bytes:
    """Serialize ``doc`` (field name → value; nested messages as dicts) as message ``name``."""
    out = bytearray()
    for f in types[name].fields:
        if f.type == "message":
            values = doc.get(f.name, [] if f.repeated else {})
            for v in (values if f.repeated else [values]):
                out += _ld(f.number, encode(types, f.type_name, v))
            continue
        v = doc.get(f.name, _DEFAULTS[f.type])
        if f.type == "double":
            out += key(f.number, 1) + struct.pack("<d", v)
        elif f.type == "fixed32":
            out += key(f.number, 5) + struct.pack("<I", v)
        elif f.type == "string":
            out += _ld(f.number, v.encode())
        elif f.type == "bytes":
            out += _ld(f.number, bytes(v))
        else:                                # int64, int32, enum
            out += key(f.number, 0) + varint(int(v))
    return bytes(out)


def decode(types: Mapping[str, MessageType], name: str, data: bytes) -> dict[str, Any]:
    """Parse message ``name``; unknown fields are skipped, missing ones get their default."""
    fields = {f.number: f for f in types[name].fields}
    doc: dict[str, Any] = {}
    i, n = 0, len(data)
    while i < n:
        k, i = read_varint(data, i)
        num, wire = k >> 3, k & 7
        f = fields.get(num)
        if wire == 0:
            v, i = read_varint(data, i)
        elif wire == 1:
            if i + 8 > n:
                raise ProtobufError("truncated fixed64")
            v = data[i:i + 8]
            i += 8
        elif wire == 5:
            if i + 4 > n:
                raise ProtobufError("truncated fixed32")
            v = data[i:i + 4]
            i += 4
        elif wire == 2:
            ln, i = read_varint(data, i)
            if i + ln > n:
                raise ProtobufError("truncated length-delimited field")
            v = data[i:i + ln]
            i += ln
        else:
            raise ProtobufError(f"unsupported wire type {wire}")
        if f is None:
            continue
        if f.type == "message":
            sub = decode(types, f.type_name, v)
            if f.repeated:
                doc.setdefault(f.name, []).append(sub)
            else:
                doc[f.name] = sub
        elif f.type == "double":
            doc[f.name] = struct.unpack("<d", v)[0]
        elif f.type == "fixed32":
            doc[f.name] = struct.unpack("<I", v)[0]
        elif f.type == "string":
            doc[f.name] = bytes(v).decode()
        elif f.type == "bytes":
            doc[f.name] = bytes(v)
        elif f.type == "int32":
            doc[f.name] = _signed(v, 32)
        elif f.type == "int64":
            doc[f.name] = _signed(v, 64)
        else:
            doc[f.name] = v
    for f in types[name].fields:
        if f.name not in doc:
            doc[f.name] = ([] if f.repeated else decode(types, f.type_name, b"")) \
                if f.type == "message" else _DEFAULTS[f.type]
    return doc


# -- descriptors (google/protobuf/descriptor.proto field numbers) -------------------------------
def _field_descriptor(f: Field) -> bytes:
    b = _ld(1, f.name.encode()) + key(3, 0) + varint(f.number)
    b += key(4, 0) + varint(3 if f.repeated else 1)          # LABEL_REPEATED / OPTIONAL
    b += key(5, 0) + varint(_TYPES[f.type][0])
    if f.type_name:
        b += _ld(6, ("." + f.type_name).encode())
    return b


def _message_descriptor(m: MessageType) -> bytes:
    b = _ld(1, m.full_name.rsplit(".", 1)[-1].encode())
    for f in m.fields:
        b += _ld(2, _field_descriptor(f))
    for ename, values in (m.enums or {}).items():
        e = _ld(1, ename.encode())
        for vname, num in values.items():
            e += _ld(2, _ld(1, vname.encode()) + key(2, 0) + varint(num))
        b += _ld(4, e)
    return b


def file_descriptor_set(types: Mapping[str, MessageType], name: str) -> bytes:
    """The serialized ``FileDescriptorSet`` of message ``name`` and every file it needs
    (dependencies first), as an MCAP ``protobuf`` schema's data."""
    by_file: dict[str, list[MessageType]] = {}
    for m in types.values():
        by_file.setdefault(m.file, []).append(m)
    order: list[str] = []

    def visit(file: str) -> None:
        if file in order:
            return
        for m in by_file[file]:
            for dep in m.imports:
                visit(dep)
        order.append(file)

    visit(types[name].file)
    out = b""
    for file in order:
        ms = by_file[file]
        imports = sorted({d for m in ms for d in m.imports})
        fd = _ld(1, file.encode()) + _ld(2, ms[0].full_name.rsplit(".", 1)[0].encode())
        fd += b"".join(_ld(3, d.encode()) for d in imports)
        fd += b"".join(_ld(4, _message_descriptor(m)) for m in ms)
        fd += _ld(12, b"proto3")
        out += _ld(1, fd)
    return out
