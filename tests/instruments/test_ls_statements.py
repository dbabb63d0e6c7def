"""Motion statements that are not TP (e.g. ``JP[2] 1.000sec CNT100``) are refused with their
line, by the reader and so by ``program check`` and ``simulate`` (which would otherwise skip
the move as an unknown instruction)."""

from __future__ import annotations

import pytest

from humrep_lab.cli import main
from humrep_lab.errors import InputFormatError
from instruments.fanuc.ls import parse_ls, write_ls
from instruments.fanuc.tp import Instruction, JointPosition, Motion, TPProgram

HOME = (0.0, 20.0, -30.0, 0.0, -20.0, 10.0)
NEXT = (1.0, 21.0, -29.0, 1.0, -19.0, 11.0)


def program_text() -> str:
    positions = {k: JointPosition(k, p, uframe=0, utool=1) for k, p in ((1, HOME), (2, NEXT))}
    body = (Instruction("UFRAME_NUM=0"), Instruction("UTOOL_NUM=1"),
            Motion("J", 1, 10, "%"), Motion("J", 2, 1.0, "sec"))
    return write_ls(TPProgram("GLUED", body, positions)).replace("\r\n", "\n")


@pytest.mark.parametrize("glued", ["JP[2] 1.000sec CNT100", "LP[2] 100mm/sec FINE",
                                   "JPR[1] 10% FINE", "AP[2] 100mm/sec CNT50"])
def test_glued_motion_is_not_a_statement(glued):
    good = program_text()
    assert "J P[2] 1.000sec FINE" in good
    bad = good.replace("J P[2] 1.000sec FINE", glued)
    line = bad[: bad.index(glued)].count("\n") + 1
    with pytest.raises(InputFormatError) as exc:
        parse_ls(bad, path="GLUED.LS")
    assert (exc.value.line, exc.value.field) == (line, "motion")
    assert "is not a TP statement" in str(exc.value)


@pytest.mark.parametrize("ok", ["JMP LBL[1]", "LBL[1]", "CALL SUB", "SKIP CONDITION DI[1]=ON",
                                "PR[1]=LPOS", "AR[1]=1"])
def test_instructions_that_start_like_motions_still_parse(ok):
    text = program_text().replace("J P[2] 1.000sec FINE ;", f"{ok} ;\n   5:J P[2] 1.000sec FINE ;")
    parse_ls(text, path="OK.LS")


def test_program_check_and_simulate_refuse_it_with_the_line(tmp_path, capsys):
    path = tmp_path / "GLUED.LS"
    path.write_text(program_text().replace("J P[2] 1.000sec FINE", "JP[2] 1.000sec CNT100"))
    for argv in (["program", "check", str(path)],
                 ["simulate", str(path), "--out", str(tmp_path / "run.parquet")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"error: {path}:") and "JP[2]" in err
    assert not (tmp_path / "run.parquet").exists()
