"""Opening a session: bad lab settings are one-line errors and leave no session folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from humrep_lab.cli import main

PROTOCOL = Path(__file__).resolve().parents[2] / "protocols" / "sim-session.toml"


@pytest.mark.parametrize(("extra", "message"), [
    ([], "needs its settings file"),
    (["--lab-settings", "missing.toml"], "missing.toml"),
    (["--lab-settings", "{bad}"], "missing rigid bodies or trigger port"),
])
def test_real_lab_without_valid_settings_is_refused(tmp_path, capsys, extra, message):
    if "{bad}" in extra:
        bad = tmp_path / "lab.toml"
        bad.write_text('[optotrak]\nlibrary = "/nowhere/liboapi.so"\n')
        extra = ["--lab-settings", str(bad)]
    sessions = tmp_path / "sessions"
    rc = main(["run", str(PROTOCOL), "--host", "192.0.2.1", "--sessions", str(sessions),
               *extra])
    assert rc == 2
    assert message in capsys.readouterr().err
    assert not sessions.exists() or not any(sessions.iterdir())


def test_a_lab_protocol_needs_sim_or_host(tmp_path, capsys):
    assert main(["run", str(PROTOCOL), "--sessions", str(tmp_path / "s")]) == 2
    assert "--sim" in capsys.readouterr().err
    assert main(["protocol", "check", str(PROTOCOL), "--json"]) == 0
