"""The HRMP wire protocol: round trips of every message, a pinned transcript, and a fuzzed
decoder that raises only :class:`ProtocolError` whatever the bytes."""

from __future__ import annotations

import contextlib
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from instruments.fanuc import protocol as P
from instruments.fanuc.interface import ProgramState

int32 = st.integers(-(2 ** 31), 2 ** 31 - 1)
text = st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=P.MAX_STRING)
f32 = st.floats(width=32, allow_nan=False)

messages = st.one_of(
    st.builds(P.Hello, int32, int32),
    st.builds(P.HelloAck, int32, int32, int32, int32, text),
    st.builds(P.Heartbeat, int32, int32),
    st.builds(P.Run, int32, text, st.booleans()),
    st.builds(P.Bye, int32), st.builds(P.Pause, int32), st.builds(P.Resume, int32),
    st.builds(P.Abort, int32),
    st.builds(P.StatusRequest, int32),
    st.builds(P.Ack, int32, int32, text),
    st.builds(P.StatusReply, int32, st.sampled_from(list(ProgramState)), int32, int32, int32,
              text, text),
    st.builds(P.Error, int32, int32, text),
    st.builds(P.Joints, int32, int32, int32, st.tuples(f32, f32, f32, f32, f32, f32)),
)


@given(messages)
def test_every_message_round_trips(m):
    frame = P.encode(m)
    back, used = P.decode(frame + b"\x00\x00")    # trailing bytes belong to the next frame
    assert back == m and used == len(frame)
    (length,) = struct.unpack(">i", frame[:4])
    assert length == len(frame) - 4 <= P.MAX_FRAME


@given(st.lists(messages, max_size=8), st.integers(1, 7))
def test_frames_split_anywhere_give_the_same_messages(ms, chunk):
    data = b"".join(P.encode(m) for m in ms)
    r = P.FrameReader()
    out = []
    for i in range(0, len(data), chunk):
        out += r.feed(data[i:i + chunk])
    assert out == ms and r.pending == 0


def test_transcript_bytes_are_pinned():
    """A protocol change shows up here as a readable diff of the wire bytes."""
    transcript = [
        (P.Hello(1), "00000010 00000001 00000001 48524d50 00000001"),
        (P.HelloAck(1, 1, 8000, 8000, "SIM"),
         "0000001f 00000002 00000001 48524d50 00000001 00001f40 00001f40 00000003 53494d"),
        (P.Run(2, "JJ_1", True), "00000014 0000000a 00000002 00000001 00000004 4a4a5f31"),
        (P.Ack(2, 0, ""), "00000010 00000014 00000002 00000000 00000000"),
        (P.StatusRequest(3), "00000008 0000000e 00000003"),
        (P.StatusReply(3, ProgramState.RUNNING, 5, 0, 3600123, "JJ_1", ""),
         "00000024 00000015 00000003 00000001 00000005 00000000 0036eefb 00000004 4a4a5f31"
         " 00000000"),
        (P.Heartbeat(0, 42), "0000000c 00000003 00000000 0000002a"),
        (P.Joints(0, 7, 3600008, (1.5, -2.0, 0.0, 0.0, -90.0, 0.0)),
         "00000028 0000001e 00000000 00000007 0036ee88 3fc00000 c0000000 00000000 00000000"
         " c2b40000 00000000"),
        (P.Abort(4), "00000008 0000000d 00000004"),
        (P.Bye(0), "00000008 00000004 00000000"),
    ]
    for m, hexes in transcript:
        assert P.encode(m).hex() == hexes.replace(" ", ""), m


def test_joint_samples_are_float32_degrees():
    m = P.Joints(0, 1, 2, (123.456789, 0.0, 0.0, 0.0, 0.0, 0.0))
    back, _ = P.decode(P.encode(m))
    assert back.deg[0] == pytest.approx(123.456789, abs=123.46 * 2.0 ** -23)


@pytest.mark.parametrize(("m", "match"), [
    (P.Run(1, "ÄBC", True), "not ASCII"),
    (P.Run(1, "A" * 255, True), "more than 254"),
    (P.Heartbeat(1, 2 ** 31), "int32"),
    (P.Joints(1, 0, 0, (0.0,) * 5), "expected 6"),  # type: ignore[arg-type]
])
def test_encoder_refuses_what_does_not_fit(m, match):
    with pytest.raises(P.ProtocolError, match=match):
        P.encode(m)


@pytest.mark.parametrize(("frame", "match"), [
    (struct.pack(">i", 4) + b"\0" * 4, "frame length 4"),
    (struct.pack(">i", 5000), "frame length 5000"),
    (struct.pack(">iii", 8, 99, 0), "unknown message type 99"),
    (struct.pack(">iiiii", 16, 1, 0, 0x1234, 1), "magic"),
    (struct.pack(">iiii", 12, 3, 0, 1) + b"", None),
    (struct.pack(">iiiii", 16, 10, 0, 2, 0), "confirmed: 2"),
    (struct.pack(">iiiii", 16, 10, 0, 1, 300), "length 300"),
    (struct.pack(">iiiii", 16, 10, 0, 1, 9), "9 bytes announced"),
    (struct.pack(">iiii", 12, 11, 0, 0), "bytes after the last field"),
    (struct.pack(">iiii", 12, 30, 0, 0), "expected 32"),
    (struct.pack(">iiiiiiii", 28, 21, 0, 9, 0, 0, 0, 0), "state: 9"),
])
def test_decoder_names_what_is_wrong(frame, match):
    if match is None:
        assert P.decode(frame)[0] == P.Heartbeat(0, 1)
        return
    with pytest.raises(P.ProtocolError, match=match):
        P.decode(frame)


def test_incomplete_frames_wait_for_more():
    frame = P.encode(P.StatusReply(1, program="X"))
    for n in range(len(frame)):
        assert P.decode(frame[:n]) == (None, 0)


@settings(max_examples=200)
@given(st.binary(max_size=200))
def test_garbage_never_crashes_the_decoder(data):
    r = P.FrameReader()
    with contextlib.suppress(P.ProtocolError):
        r.feed(data)


@settings(max_examples=150)
@given(messages, st.data())
def test_corrupted_frames_decode_or_raise_protocol_error(m, data):
    frame = bytearray(P.encode(m))
    i = data.draw(st.integers(0, len(frame) - 1))
    frame[i] ^= data.draw(st.integers(1, 255))
    with contextlib.suppress(P.ProtocolError):
        P.FrameReader().feed(bytes(frame))


def test_state_codes_cover_every_state():
    assert set(P.STATE_CODES) == set(ProgramState)
    assert sorted(P.STATE_CODES.values()) == list(range(len(ProgramState)))
    assert np.unique(list(P.STATE_CODES.values())).size == len(ProgramState)
