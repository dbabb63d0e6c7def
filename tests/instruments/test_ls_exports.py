"""The .LS reader on the forms real controllers export and users write (one file per form in
``data/exports/``, written for these tests after the formats in fanuc.md §1.5-1.6): wrapped
lines, controller-made names, ``UF : F`` and untaught ``********`` positions, frames after
``CALL``, register speeds, a second motion group and an extended axis. Each test failed on the
reader before it learnt the form."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from humrep_lab.errors import InputFormatError
from instruments.fanuc.ls import load_ls, parse_ls, save_ls, validate, write_ls
from instruments.fanuc.tp import CartesianPosition, Instruction, JointPosition, Motion

EXPORTS = Path(__file__).parent / "data" / "exports"


def _load(name: str):
    return load_ls(EXPORTS / f"{name}.LS")


def _fields(problems) -> set[str]:
    return {p.field for p in problems}


@pytest.mark.parametrize("path", sorted(EXPORTS.glob("*.LS")), ids=lambda p: p.name)
def test_every_export_parses_validates_and_round_trips(path: Path):
    p = load_ls(path)
    validate(p)
    if p.name[0].isalpha():
        assert parse_ls(write_ls(p)) == p


def test_wrapped_lines_are_joined_to_their_statement():
    p = _load("WRAPPED")
    texts = [b.text for b in p.body if isinstance(b, Instruction)]
    assert ("IF (R[11:cycle count]<R[12:cycles wanted] AND DI[101:door closed]=ON AND "
            "DI[102:clamp ok]=ON),JMP LBL[10]") in texts
    assert "! this comment was typed on the pendant and is long enough to wrap" in texts
    kinds = [(m.kind, m.via, m.position, m.line) for m in p.motions()]
    assert kinds == [("J", None, 1, 3), ("C", 2, 3, 7), ("J", None, 4, 8)]
    assert p.positions[1].comment == "start of the jumping jack replay"
    assert validate(p).ok


def test_a_line_without_its_end_and_no_continuation_is_still_an_error():
    text = (EXPORTS / "WRAPPED.LS").read_text().replace("    :  DI[102:clamp ok]=ON),JMP LBL[10] ;",
                                                        "   5:  DI[102] ;")
    with pytest.raises(InputFormatError, match="does not end with") as exc:
        parse_ls(text, path="W.LS")
    assert exc.value.line == 26


@pytest.mark.parametrize("name", ["-BCKEDT-", "_BGTSK_TEMP"])
def test_controller_made_names_are_read_but_never_written(name, tmp_path):
    p = _load(name)
    assert p.name == name
    report = validate(p)
    assert report.ok and "name" in _fields(report.warnings)
    with pytest.raises(InputFormatError, match="not a letter"):
        save_ls(p, tmp_path)
    assert not list(tmp_path.iterdir())


def test_bgtsk_keeps_its_subtype():
    assert _load("_BGTSK_TEMP").attributes["PROG_SUBTYPE"] == "Macro"


def test_untaught_positions_parse_and_moving_to_one_is_an_error():
    p = _load("UNTAUGHT")
    p2, p3 = p.positions[2], p.positions[3]
    assert isinstance(p2, CartesianPosition) and isinstance(p3, JointPosition)
    assert (p2.uframe, p2.utool, p3.uframe, p3.utool) == (None, None, None, None)
    assert all(math.isnan(v) for v in (*p2.xyzwpr, *p3.joints_deg))
    report = validate(p)
    assert not report.ok
    errors = [(e.line, e.field) for e in report.errors]
    assert errors == [(4, "P[2]")]                   # line 4 moves to the untaught P[2]
    assert "P[3]" in _fields(report.warnings)        # untaught, never moved to: a warning
    assert {"UFRAME_NUM", "UTOOL_NUM"} <= _fields(report.warnings)   # UF : F not compared
    text = write_ls(p)
    assert "UF : F, UT : F" in text and "J1=           * deg" in text
    assert parse_ls(text) == p


def test_frames_after_call_are_unknown_and_register_speeds_use_their_positions():
    p = _load("CALL_REG")
    report = validate(p)
    # P[2..4] are in UT 2 while UTOOL_NUM=1 was set before `CALL SET_TOOL2`: not an error
    assert report.ok, str(report)
    after_call = [w for w in report.warnings if "after a CALL" in w.message]
    assert [w.line for w in after_call] == [6]
    # J P[1] R[1]% and L P[2] R[2]sec use P[1] and P[2]: no "not used" warning
    assert "/POS" not in _fields(report.warnings)


def test_the_same_frame_mismatch_without_a_call_is_still_an_error():
    text = (EXPORTS / "CALL_REG.LS").read_text().replace("CALL SET_TOOL2", "! no call")
    report = validate(parse_ls(text))
    assert not report.ok
    assert {(e.line, e.field) for e in report.errors} == {(6, "UTOOL_NUM"), (7, "UTOOL_NUM")}


def test_unused_positions_are_still_reported():
    text = (EXPORTS / "CALL_REG.LS").read_text().replace("J P[1] R[1:speed]% FINE",
                                                         "J PR[1] R[1:speed]% FINE")
    report = validate(parse_ls(text))
    assert any(w.field == "/POS" and "[1]" in w.message for w in report.warnings)


def test_second_group_and_extended_axis_are_kept_and_named_as_unchecked():
    p = _load("TWO_GROUPS")
    pos = p.positions[1]
    assert isinstance(pos, JointPosition)
    assert pos.joints_deg == (0.0, 10.0, -20.0, 0.0, -70.0, 0.0)
    assert pos.extended == ((1500.0, "mm"),)
    assert pos.groups == ((2, ("UF : 0, UT : 1,", "J1=    45.000 deg,\tJ2=     0.000 deg")),)
    report = validate(p)
    assert report.ok
    assert {"DEFAULT_GROUP", "/POS"} <= _fields(report.warnings)
    assert all("M-20iA" in w.message for w in report.warnings if w.field in ("DEFAULT_GROUP",
                                                                              "/POS"))
    assert isinstance(p.body[2], Motion)
    assert parse_ls(write_ls(p)) == p


@pytest.mark.parametrize("bad, message", [
    ("   GP2:", "GP2 before GP1"),                    # GP2 replacing GP1
    ("   GP1:\n   GP1:", "out of order or repeated"),
])
def test_malformed_groups_name_the_line(bad, message):
    text = (EXPORTS / "TWO_GROUPS.LS").read_text().replace("   GP1:", bad, 1)
    with pytest.raises(InputFormatError, match=message):
        parse_ls(text, path="G.LS")
