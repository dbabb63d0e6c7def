"""Protocol files: parsing, errors that name the field, the compiled step list."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from humrep_lab.errors import InputFormatError
from humrep_lab.session.protocol import load_protocol, parse_protocol

ROOT = Path(__file__).resolve().parents[2]


def test_shipped_protocols_parse_and_name_their_steps():
    for path in sorted((ROOT / "protocols").glob("*.toml")):
        proto = load_protocol(path)
        steps = proto.steps()
        assert steps, path
        assert [s.index for s in steps] == list(range(1, len(steps) + 1))
        assert len({s.name for s in steps}) == len(steps)


def test_steps_expand_per_trial_and_repetition(tmp_path):
    proto = parse_protocol({
        "protocol": {"name": "p", "repetitions": 2, "session_steps": ["connect"],
                     "trial_steps": ["prepare", "map"]},
        "settings": {"map": {"toolframes": 3}},
        "trials": [{"path": "a/JJ_01.amc"}, {"path": "b/JJ_01.c3d"}],
    }, tmp_path / "p.toml")
    names = [s.name for s in proto.steps()]
    assert names == ["01-connect",
                     "02-JJ_01-r1-prepare", "03-JJ_01-r1-map",
                     "04-JJ_01-r2-prepare", "05-JJ_01-r2-map",
                     "06-JJ_01_2-r1-prepare", "07-JJ_01_2-r1-map",
                     "08-JJ_01_2-r2-prepare", "09-JJ_01_2-r2-map"]
    steps = proto.steps()
    assert steps[2].settings == {"toolframes": 3}
    assert steps[1].trial.path == str((tmp_path / "a/JJ_01.amc").resolve())
    assert not steps[1].moves_robot


@pytest.mark.parametrize(("data", "field"), [
    ({}, "protocol.name"),
    ({"protocol": {"name": "p", "robot_consent": "yes"}}, "protocol.robot_consent"),
    ({"protocol": {"name": "p", "repetitions": 0}}, "protocol.repetitions"),
    ({"protocol": {"name": "p", "trial_steps": ["fly"]}}, "protocol.trial_steps"),
    ({"protocol": {"name": "p"}, "settings": {"fly": {}}}, "settings.fly"),
    ({"protocol": {"name": "p"}, "trials": [{"name": "x"}]}, "trials[0].path"),
    ({"protocol": {"name": "p"}, "trials": [{"path": "x", "start_s": "0"}]}, "trials[0].start_s"),
    ({"protocol": {"name": "p"}}, "trials"),
])
def test_bad_protocols_name_file_and_field(tmp_path, data, field):
    with pytest.raises(InputFormatError, match=re.escape(f"p.toml: field {field}:")):
        parse_protocol(data, tmp_path / "p.toml")


def test_unreadable_protocol_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[protocol\nname=")
    with pytest.raises(InputFormatError, match=r"bad\.toml: not a TOML file"):
        load_protocol(bad)
    with pytest.raises(InputFormatError, match="no such file"):
        load_protocol(tmp_path / "missing.toml")
