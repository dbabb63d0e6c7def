"""Activities: parsing, per-activity settings, event windows (nearest frame, inclusive end)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from humrep_lab.errors import InputFormatError
from humrep_lab.geometry import make_pose, rot_x, rot_z
from humrep_lab.motion.activities import (
    SETTINGS,
    Activity,
    ActivitySettings,
    activity_of,
    activity_window,
    humerus_flexion,
    nearest_frame,
    parse_activity,
    settings_for,
    window,
    window_frames,
)
from humrep_lab.motion.trajectory import Trajectory


def _traj(n: int = 200, rate: float = 200.0, **kw: object) -> Trajectory:
    t = np.arange(n) / rate
    T = make_pose(np.eye(3), np.stack([t, 0 * t, 0 * t], axis=1))
    return Trajectory(times=t, T_lab_humerus=T, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize(("name", "code"), [
    ("JJ_free", Activity.JJ), ("jj_Free", Activity.JJ), ("UEK_015_JJ_free_01", Activity.JJ),
    ("IR90", Activity.IR), ("ir90", Activity.IR), ("JO_free", Activity.JO),
    ("UEK_015_JO_free_02._V3D.c3d.txt", Activity.JO), ("JL", Activity.JL), ("jl_03", Activity.JL),
    ("jumping jacks", Activity.JJ), ("Jogging", Activity.JO), ("jug-lift", Activity.JL),
    ("internal rotation", Activity.IR), ("generic", Activity.GENERIC),
])
def test_parse_activity_case_insensitive(name: str, code: Activity) -> None:
    assert parse_activity(name) is code


@pytest.mark.parametrize("name", ["JOHN", "walk", "", "irregular"])
def test_unknown_activity_strict_raises_and_lenient_is_generic(name: str) -> None:
    with pytest.raises(InputFormatError, match="unknown activity"):
        parse_activity(name)
    assert parse_activity(name, strict=False) is Activity.GENERIC


def test_activity_of_reads_metadata() -> None:
    assert activity_of(_traj(activity="JO_free")) is Activity.JO
    assert activity_of(_traj(trial="UEK_015_IR90_01")) is Activity.IR
    assert activity_of(_traj()) is Activity.GENERIC


def test_settings_follow_section_13() -> None:
    jj, jl, jo, ir = (SETTINGS[a] for a in (Activity.JJ, Activity.JL, Activity.JO, Activity.IR))
    for s in (jj, jl, jo, ir):
        assert (s.gauss_window, s.pad_length, s.pad_removal) == (15, 10, 7)
        assert s.smooth
    assert (jj.augment_frames, jl.augment_frames) == (0, 0)
    assert (jo.augment_frames, ir.augment_frames) == (30, 10)
    assert jo.pad_mode == ir.pad_mode == "odd"
    assert jj.margin_frames == jl.margin_frames == 15   # §14.2.1: widened for every smoothed
    assert jo.margin_frames == ir.margin_frames == 0    # the ramp joins the event frames
    assert settings_for("JO_free") is jo


def test_settings_are_frozen_and_validated() -> None:
    s = ActivitySettings()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.gauss_window = 3  # type: ignore[misc]
    with pytest.raises(InputFormatError, match="pad_removal"):
        ActivitySettings(pad_length=3, pad_removal=5)
    with pytest.raises(InputFormatError, match="gauss_window"):
        ActivitySettings(gauss_window=-1)


def test_nearest_frame_fixes_floor_bug() -> None:
    tr = _traj()
    # the reference's floor(t / period) gives 57 for the frame at 0.29 s (58 * 0.005)
    assert int(np.floor(0.29 / 0.005)) == 57
    assert nearest_frame(tr, 0.29) == 58
    assert nearest_frame(tr, -1.0) == 0
    assert nearest_frame(tr, 99.0) == len(tr) - 1
    assert nearest_frame(tr, 0.0024) == 0 and nearest_frame(tr, 0.0026) == 1


def test_event_window_is_inclusive_and_widened_for_smoothed_activities() -> None:
    ev = {"start": (0.29,), "end": (0.7,)}
    tr = _traj(activity="JJ_free", events=ev)
    assert activity_window(tr, margin=0) == (58, 141)      # frame 140 (0.7 s) included
    assert activity_window(tr) == (58 - 15, 141 + 15)
    assert activity_window(tr, "IR") == (58, 141)           # augmented: no margin
    near = _traj(events={"start": (0.02,), "end": (0.99,)})
    assert activity_window(near, "JL") == (0, 200)          # margin clipped, not skipped


def test_event_list_and_no_events() -> None:
    tr = _traj(events={"events": (0.1, 0.3, 0.5)})
    assert activity_window(tr, "JJ", margin=0) == (20, 101)
    assert activity_window(_traj(), "JJ") == (0, 200)


@pytest.mark.parametrize(("events", "match"), [
    ({"start": (2.0,), "end": (3.0,)}, "outside the trial"),
    ({"start": (0.5,), "end": (0.2,)}, "before start"),
])
def test_bad_events_raise(events: dict, match: str) -> None:
    with pytest.raises(InputFormatError, match=match):
        activity_window(_traj(events=events), "JJ")


def _jogging(n: int = 400, rate: float = 200.0, **kw: object) -> tuple[Trajectory, np.ndarray]:
    t = np.arange(n) / rate
    flex = 0.6 * np.sin(2 * np.pi * 1.3 * t)         # rad, arm swing about the thorax z axis
    hang = rot_x(-np.pi / 2)                          # humerus z (proximal) along thorax y (up)
    T_h = make_pose(rot_z(flex) @ hang, np.zeros((n, 3)))   # thorax = lab (identity)
    T_t = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    return Trajectory(times=t, T_lab_humerus=T_h, T_lab_thorax=T_t, **kw), flex  # type: ignore


def test_humerus_flexion_known_answer() -> None:
    tr, flex = _jogging()
    np.testing.assert_allclose(humerus_flexion(tr), flex, atol=1e-12)
    with pytest.raises(InputFormatError, match="thorax"):
        humerus_flexion(_traj())


def test_jogging_window_heel_strike_to_max_flexion() -> None:
    tr, flex = _jogging(events={"heel_strike": (0.5, 1.3)})
    start, end = activity_window(tr, "JO")
    assert start == 100
    peak = 100 + int(np.argmax(flex[100:260]))
    assert end == peak + 1
    assert flex[end - 1] == pytest.approx(flex[100:260].max(), abs=1e-12)
    assert flex[end - 1] > 0.59                       # a real maximum of the 0.6 rad swing


def test_jogging_without_heel_strike_uses_start_end_events() -> None:
    tr, _ = _jogging(events={"start": (0.1,), "end": (0.4,)})
    assert activity_window(tr, "JO") == (20, 81)


def test_window_seconds_exact_bounds_and_events() -> None:
    tr = _traj(events={"start": (0.1,), "end": (0.9,), "hs": (0.2, 0.5)})
    w = window(tr, 0.35, 0.7)
    assert len(w) == 71
    assert w.times[0] == pytest.approx(0.35, abs=1e-12)
    assert w.times[-1] == pytest.approx(0.7, abs=1e-12)
    assert w.events == {"hs": (0.5,)}
    np.testing.assert_array_equal(w.T_lab_humerus, tr.T_lab_humerus[70:141])
    assert len(window(tr, None, 0.1)) == 21 and len(window(tr, 0.9, None)) == 20


@pytest.mark.parametrize(("lo", "hi", "match"), [
    (0.5, 0.5, "not after start"), (0.7, 0.3, "not after start"),
    (5.0, 6.0, "no frames"), (float("nan"), 1.0, "finite"),
])
def test_window_rejects_bad_bounds(lo: float, hi: float, match: str) -> None:
    with pytest.raises(InputFormatError, match=match):
        window(_traj(), lo, hi)


def test_window_frames_bounds() -> None:
    tr = _traj()
    assert len(window_frames(tr, 10, 20)) == 10
    with pytest.raises(InputFormatError, match="outside"):
        window_frames(tr, 10, 201)
