"""The KAREL server sources cannot be compiled here; this holds them to the protocol they must
speak: every message code, magic, version, error code and frame size in the .kl files equals
``instruments/fanuc/protocol.py``'s, and the start program is a valid TP program."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import pytest

from instruments.fanuc import protocol as P
from instruments.fanuc.ls import load_ls, validate

KAREL = Path(P.__file__).with_name("karel")
SOURCES = sorted(KAREL.glob("*.kl"))


def constants() -> dict[str, int]:
    text = (KAREL / "hrmp_io.kl").read_text()
    return {m.group(1): int(m.group(2))
            for m in re.finditer(r"^\s*(HR_\w+)\s*=\s*(-?\d+)", text, re.M)}


def test_message_codes_match_the_protocol():
    c = constants()
    types = {"HELLO": P.Hello, "HELLO_ACK": P.HelloAck, "HEARTBEAT": P.Heartbeat,
             "BYE": P.Bye, "RUN": P.Run, "PAUSE": P.Pause, "RESUME": P.Resume,
             "ABORT": P.Abort, "STATUS": P.StatusRequest, "ACK": P.Ack,
             "STATUS_REP": P.StatusReply, "ERROR": P.Error, "JOINTS": P.Joints}
    for name, cls in types.items():
        assert c[f"HR_{name}"] == cls.TYPE, name
    assert c["HR_MAGIC"] == P.MAGIC and c["HR_VERSION"] == P.VERSION
    assert c["HR_MAX_FRAME"] == P.MAX_FRAME
    for name, value in (("PROTO", P.ERR_PROTOCOL), ("VERS", P.ERR_VERSION),
                        ("UNKN", P.ERR_UNKNOWN), ("NOCONF", P.ERR_NOT_CONFIRMED),
                        ("HOST", P.ERR_HOST_LOST)):
        assert c[f"HR_ERR_{name}"] == value, name


def test_fixed_frame_lengths_match_the_protocol():
    def length(m: P.Message) -> int:
        return struct.unpack(">i", P.encode(m)[:4])[0]

    strm = (KAREL / "hrmp_strm.kl").read_text()
    assert f"hr_head({length(P.Joints())}, HR_JOINTS, 0)" in strm
    io = (KAREL / "hrmp_io.kl").read_text()
    assert f"hr_head({length(P.Heartbeat())}, HR_HEARTBEAT, 0)" in io
    assert "hr_head(8 + 4 + hr_strlen(txt), HR_ACK, rid)" in io
    assert length(P.Ack(0, 0, "ab")) == 8 + 4 + 4 + 2
    assert "hr_head(8 + 16 + hr_strlen(id), HR_HELLO_ACK, rid)" in io
    assert length(P.HelloAck(0, 1, 1, 1, "ab")) == 8 + 16 + 4 + 2
    cmd = (KAREL / "hrmp_cmd.kl").read_text()
    assert "8 + 16 + hr_strlen(run_name) + hr_strlen(err_text), HR_STATUS_REP" in cmd
    assert length(P.StatusReply(0, program="ab", error_text="c")) == 8 + 16 + 6 + 5


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: p.name)
def test_sources_are_balanced_and_name_their_program(path):
    text = path.read_text()
    code = "\n".join(re.sub(r"'[^']*'", "''", line.split("--", 1)[0])
                     for line in text.splitlines())          # no comments, no string contents
    blocks = len(re.findall(r"^\s*(?:ROUTINE|PROGRAM)\s+\w+", code, re.M))
    assert blocks == len(re.findall(r"^\s*END\s+\w+", code, re.M)), path.name
    for word, opener in (("WHILE", r"\bWHILE\b"), ("IF", r"\bIF\b"), ("FOR", r"\bFOR\b"),
                         ("SELECT", r"\bSELECT\b"), ("CONDITION", r"\bCONDITION\[\d+\]\s*:")):
        opened = len(re.findall(opener, code))
        assert opened == len(re.findall(rf"\bEND{word}\b", code)), (path.name, word)
    if path.name != "hrmp_io.kl":
        name = re.search(r"^PROGRAM\s+(\w+)", code, re.M).group(1)
        assert re.search(rf"^END\s+{name}\s*$", code, re.M), path.name
        assert "%INCLUDE hrmp_io" in code
    assert "NOT COMPILED HERE" in text


def test_start_program_is_valid_tp():
    program = load_ls(KAREL / "HRMP_START.LS")
    assert validate(program).ok
    assert [b.text for b in program.body[1:]] == ["RUN HRMP_CMD", "RUN HRMP_STRM",
                                                  "RUN HRMP_ABRT"]
