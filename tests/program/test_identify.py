"""Identification of the controller model's constants from runs (``program/identify.py``) and
the refinement's optional virtual iterations on the identified model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from humrep_lab.errors import HumrepError
from humrep_lab.program.identify import IdentifySettings, identify
from humrep_lab.program.motion_program import to_tp
from humrep_lab.program.refine import RefineSettings, measure, refine
from instruments.fanuc.controller_model import ControllerSettings, simulate
from instruments.fanuc.plant import PlantConstants
from tests.program.test_refine import setup  # noqa: F401  (the module's fixture)

# a plant unlike the planner (24 ms, 96 ms, look-ahead 4, full CNT overlap): a longer filter
# and a 9.6 ms gap at every CNT point (a shorter line time than the planner's)
PLANT = PlantConstants(min_segment_s=0.018, accel_time_s=0.112, lookahead=3,
                       cnt_overlap_scale=0.914, fine_settle_s=0.03, round_time_to_itp=True)
OFFSET = 0.777          # the joint stream's clock offset (s), unknown to the identification


def _run(mp, plant=PLANT):
    run = simulate(to_tp(mp)[0], settings=plant.controller_settings())
    return run.times + OFFSET, run.q


@pytest.fixture(scope="module")
def identified(setup):  # noqa: F811
    _trial, desired, mp = setup
    return identify(desired, [(mp, *_run(mp))])


def test_identification_recovers_the_plant_it_is_not_told(setup, identified):  # noqa: F811
    _trial, desired, mp = setup
    res, s = identified, IdentifySettings()
    c = res.constants
    # the fit reproduces the run to the tolerance it calls consistent (the truth scores 0)
    assert res.objective <= s.profile_tolerance_s ** 2
    assert res.objective < 1e-3 * res.prior_objective
    # the truth lies within each constant's consistent interval, widened by the profile's own
    # resolution next to the estimate (tau: ±0.5 %, times: ±0.25 ms)
    truth = {"accel_time_s": PLANT.accel_time_s,
             "gap_s": (1 - PLANT.cnt_overlap_scale) * PLANT.accel_time_s,
             "min_segment_s": PLANT.min_segment_s}
    for name, value in truth.items():
        lo, hi = (v / 1e3 for v in c[name]["consistent_ms"])
        if name == "accel_time_s":
            lo, hi = lo * 0.995, hi * 1.005
        else:
            lo, hi = lo - 0.25e-3, hi + 0.25e-3
        assert lo <= value <= hi, (name, value, lo, hi)
    assert c["accel_time_s"]["determined"] and c["gap_s"]["determined"]
    assert PLANT.lookahead in c["lookahead"]["consistent"]
    # the stream's clock offset, up to what the model cannot see: the FINE settle of the
    # program's first line delays the start (plant 30 ms, the prior's 16 ms)
    settle = PLANT.fine_settle_s - ControllerSettings().fine_settle_s
    assert res.clock_offsets_s[0] == pytest.approx(OFFSET + settle, abs=0.002)
    assert not c["fine_settle_s"]["determined"]
    # the identified model predicts the run's pass times (within the consistency tolerance)
    sim = simulate(to_tp(mp)[0], settings=res.settings)
    p_sim = measure(desired, mp, sim.times, sim.q).p
    t, q = _run(mp)
    p_run = measure(desired, mp, t, q).p
    d = p_run - p_sim
    assert np.sqrt(np.mean((d - np.median(d)) ** 2)) <= s.profile_tolerance_s


def test_no_identification_without_virtual_iterations(setup, monkeypatch):  # noqa: F811
    import humrep_lab.program.identify as ident

    def fail(*a, **k):
        raise AssertionError("identify called with the hook off")

    monkeypatch.setattr(ident, "identify", fail)
    trial, desired, mp = setup
    its = refine(trial, np.eye(4), desired, mp, lambda p: _run(p),
                 RefineSettings(iterations=1, virtual_iterations=0))
    assert all("virtual" not in it.metrics for it in its)


def test_virtual_iterations_record_what_was_identified(setup, identified, monkeypatch):  # noqa: F811
    import humrep_lab.program.identify as ident

    calls = []

    def cached(desired, runs, **kw):      # the fixture's identification of the same run
        calls.append(len(runs))
        return identified

    monkeypatch.setattr(ident, "identify", cached)
    trial, desired, mp = setup
    its = refine(trial, np.eye(4), desired, mp, lambda p: _run(p),
                 RefineSettings(iterations=1, virtual_iterations=2))
    assert len(its) == 2 and calls == [1]
    v = its[1].metrics["virtual"]
    assert v["identified"] == identified.as_dict()
    assert 1 <= v["iterations"] <= 2 and 0 <= v["chosen"] <= v["iterations"]
    # the virtual refinement, run on the plant, beats the first run
    assert its[1].metrics["score"] < its[0].metrics["score"]


def test_bad_input_is_refused(setup):  # noqa: F811
    _trial, desired, mp = setup
    t, q = _run(mp)
    with pytest.raises(HumrepError, match="no runs"):
        identify(desired, [])
    with pytest.raises(HumrepError, match="run 0"):
        identify(desired, [(mp, t, q[:, :5])])
    with pytest.raises(HumrepError, match="run 0"):
        identify(desired, [(mp, t[::-1], q)])
    with pytest.raises(HumrepError, match="run 1"):
        identify(desired, [(mp, t, q), (mp, t)])
    with pytest.raises(HumrepError, match="accel_time_bounds_s"):
        IdentifySettings(accel_time_bounds_s=(0.1, 0.05))
    with pytest.raises(HumrepError):
        IdentifySettings(lookaheads=(0,))
    with pytest.raises(HumrepError, match="virtual_iterations"):
        RefineSettings(virtual_iterations=-1)
    with pytest.raises(HumrepError):      # a run that is not this program's motion
        identify(desired, [(mp, t, np.repeat(q[:1], len(q), axis=0))])


def test_identification_results_are_json_able(identified):
    import json

    d = identified.as_dict()
    assert json.loads(json.dumps(d)) == d
    assert dataclasses.is_dataclass(identified.settings)


def test_cli_refuses_negative_virtual_iterations(tmp_path, capsys):
    from humrep_lab.cli import main

    for name in ("t.parquet", "m.json", "p.LS", "plant.toml"):   # refused before reading
        (tmp_path / name).write_text("")
    capsys.readouterr()
    code = main(["program", "refine", "--desired", str(tmp_path / "t.parquet"),
                 "--mapping", str(tmp_path / "m.json"), "--program", str(tmp_path / "p.LS"),
                 "--plant", str(tmp_path / "plant.toml"), "--virtual-iterations", "-1",
                 "--out", str(tmp_path / "out")])
    assert code == 2
    assert "--virtual-iterations" in capsys.readouterr().err


def test_a_program_the_robot_ran_already_is_not_run_again(setup, identified,  # noqa: F811
                                                          monkeypatch):
    """When the best run is still run 0 (the virtual iterations' program ran worse), the next
    virtual step starts from the same program on the same model and would choose the same
    program: it is excluded (``already_run``), another one or an ordinary step is run."""
    import humrep_lab.program.identify as ident
    from humrep_lab.program.refine import Iteration, _virtual_step, same_program
    from humrep_lab.robot.model import m20ia

    monkeypatch.setattr(ident, "identify", lambda desired, runs, **kw: identified)
    trial, desired, mp = setup
    s = RefineSettings(iterations=1, virtual_iterations=2)
    t0, q0 = _run(mp)
    run0 = Iteration(0, mp, t0, q0, {})
    first, info1, _ = _virtual_step(trial, np.eye(4), desired, [run0], mp, s, m20ia(), None,
                                    None)
    assert info1["chosen"] > 0 and info1["already_run"] == 0
    t1, q1 = _run(first)
    runs = [run0, Iteration(1, first, t1, q1, {})]
    second, info2, _ = _virtual_step(trial, np.eye(4), desired, runs, mp, s, m20ia(), None,
                                     None)
    assert info2["already_run"] >= 1
    assert not same_program(second, first) or info2["chosen"] == 0


def test_same_program_is_the_run_s_resolution():
    from humrep_lab.program.motion_program import build_program
    from humrep_lab.program.refine import SAME_PROGRAM_RAD, SAME_PROGRAM_S, same_program
    from tests.program.test_motion_program import T_EE_H, mapped

    t, q = mapped()
    a = build_program(t, q, T_EE_H, 0.3, "A")
    assert same_program(a, a)
    nudged = dataclasses.replace(a, q=a.q + 0.5 * SAME_PROGRAM_RAD)
    assert same_program(a, nudged)
    moved = a.q.copy()
    moved[3, 4] += 2 * SAME_PROGRAM_RAD
    assert not same_program(a, dataclasses.replace(a, q=moved))
    assert not same_program(a, build_program(t[::2], q[::2], T_EE_H, 0.3, "B"))
    assert SAME_PROGRAM_S > 0
