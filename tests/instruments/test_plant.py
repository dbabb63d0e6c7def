"""The plant (simulated controller constants): drawn in range, TOML round trip, bad files,
``humrep sim plant`` and ``humrep simulate --plant``."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from humrep_lab.cli import main
from humrep_lab.errors import InputFormatError
from instruments.fanuc.controller_model import ControllerSettings, simulate
from instruments.fanuc.plant import (
    PLANT_RANGES,
    PlantConstants,
    draw_plant,
    load_plant,
    random_plant,
    save_plant,
)
from instruments.fanuc.tp import JointPosition, Motion, TPProgram


def test_drawn_plants_stay_in_range_differ_and_are_reproducible():
    plants = [random_plant(seed) for seed in range(40)]
    for p in plants:
        for name, (lo, hi) in PLANT_RANGES.items():
            assert lo <= getattr(p, name) <= hi
    assert random_plant(3) == random_plant(3)
    # the range is explored, not one point: both rounding rules and several look-aheads occur
    assert {p.round_time_to_itp for p in plants} == {True, False}
    assert len({p.lookahead for p in plants}) >= 4
    spread = np.ptp([p.min_segment_s for p in plants])
    assert spread > 0.5 * np.subtract(*PLANT_RANGES["min_segment_s"][::-1])
    assert draw_plant(np.random.default_rng(3), seed=3) == random_plant(3)


def test_toml_round_trip_is_exact_and_settings_carry_every_constant(tmp_path):
    for seed in (0, 1, 99):
        p = random_plant(seed)
        assert load_plant(save_plant(p, tmp_path / "p.toml")) == p
    p = random_plant(5)
    s = p.controller_settings()
    assert isinstance(s, ControllerSettings)
    for name in ("min_segment_s", "accel_time_s", "lookahead", "cnt_overlap_scale",
                 "fine_settle_s", "round_time_to_itp", "itp_s"):
        assert getattr(s, name) == getattr(p, name)


@pytest.mark.parametrize(("text", "field"), [
    ("[plant]\nmin_segment_s = 0.02\n", "plant.accel_time_s"),           # missing
    ("[plant]\n" + "\n".join(f"{k} = {v!r}" for k, v in dataclasses.asdict(
        random_plant(1)).items() if v is not None).replace("True", "true")
     .replace("False", "false") + "\nbogus = 1\n", "plant.bogus"),           # unknown
    (None, "plant.min_segment_s"),                                          # out of range
])
def test_bad_plant_files_name_the_field(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    if text is None:
        save_plant(random_plant(2), path)
        text = "\n".join("min_segment_s = 0.5" if line.startswith("min_segment_s") else line
                         for line in path.read_text().splitlines())
    path.write_text(text)
    with pytest.raises(InputFormatError) as err:
        load_plant(path)
    assert str(path) in str(err.value) and field in str(err.value)


def test_missing_and_non_toml_files(tmp_path):
    with pytest.raises(InputFormatError, match="no such file"):
        load_plant(tmp_path / "none.toml")
    (tmp_path / "x.toml").write_text("[plant\n")
    with pytest.raises(InputFormatError, match="not TOML"):
        load_plant(tmp_path / "x.toml")


def _dense_program(n: int = 40, dt: float = 0.016) -> TPProgram:
    base = np.array([0.0, 10.0, 0.0, 0.0, -30.0, 0.0])
    pos, body = {}, []
    for i in range(n):
        j = base + np.array([20.0 * np.sin(i / n * np.pi), 0, 0, 0, 0, 0])
        pos[i + 1] = JointPosition(i + 1, tuple(float(v) for v in j))
        body.append(Motion("J", i + 1, dt, "sec", 100 if i < n - 1 else None, line=i + 1))
    return TPProgram("DENSE", tuple(body), pos)


def test_a_slower_line_time_plant_falls_behind_where_the_planner_does_not():
    prog = _dense_program()
    planner = simulate(prog)
    fast = dataclasses.replace(random_plant(0), min_segment_s=0.012, lookahead=8,
                               cnt_overlap_scale=1.0)
    slow = dataclasses.replace(fast, min_segment_s=0.036)
    t_fast = simulate(prog, settings=fast.controller_settings()).achieved_duration_s
    t_slow = simulate(prog, settings=slow.controller_settings()).achieved_duration_s
    # 40 lines (the first settles on P[1]) of 16 ms: every line starts 36 ms after the
    # previous one, the last runs its 16 ms, then the filter tail and the FINE settle
    assert t_slow == pytest.approx(39 * 0.036 + 0.016 + slow.accel_time_s + slow.fine_settle_s,
                                   abs=1e-9)
    assert t_fast < planner.achieved_duration_s < t_slow


def test_cli_sim_plant_and_simulate_on_it(tmp_path, capsys):
    from instruments.fanuc.ls import save_ls

    toml = tmp_path / "plant.toml"
    assert main(["sim", "plant", "--random", "11", "--out", str(toml), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert PlantConstants(**doc["plant"]) == load_plant(toml) == random_plant(11)
    ls = save_ls(_dense_program(), tmp_path, validate=False)
    out = tmp_path / "run.parquet"
    assert main(["simulate", str(ls), "--plant", str(toml), "--out", str(out), "--json"]) == 0
    got = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    want = simulate(_dense_program(), settings=random_plant(11).controller_settings())
    assert got["achieved_duration_s"] == pytest.approx(want.achieved_duration_s, abs=1e-4)
    assert got["executed_on"].startswith("plant")
    assert main(["sim", "plant", "--random", "-1", "--out", str(toml)]) == 2
