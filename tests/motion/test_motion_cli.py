"""``humrep motion info|convert|plot`` through ``humrep_lab.cli.main`` (exit codes, output)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from humrep_lab import __version__
from humrep_lab.cli import main
from humrep_lab.geometry import make_pose, rot_x
from humrep_lab.motion.io import read_trajectory, write_trajectory
from humrep_lab.motion.trajectory import Trajectory

FS = 200.0
F_SWING = 0.8        # Hz, elevation swing
V_X = 0.3            # m/s, constant linear velocity


def _synthetic(n: int = 600, **kw: object) -> Trajectory:
    """Humerus moving at V_X along lab x while elevating 0..1 rad about lab x (no thorax)."""
    t = np.arange(n) / FS
    theta = 0.5 * (1.0 - np.cos(2 * np.pi * F_SWING * t))
    p = np.stack([V_X * t, 0.1 + 0 * t, 1.4 + 0 * t], axis=1)
    return Trajectory(times=t, T_lab_humerus=make_pose(rot_x(theta), p), **kw)  # type: ignore


@pytest.fixture
def trial(tmp_path: Path) -> Path:
    path = tmp_path / "UEK_015_JJ_free_01.csv"
    write_trajectory(_synthetic(activity="JJ_free", side="right"), path)
    return path


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_info_json_values(trial: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _run(capsys, "motion", "info", str(trial), "--json")
    assert code == 0 and err == ""
    info = json.loads(out)
    assert info["frames"] == 600
    assert info["rate_hz"] == pytest.approx(FS, rel=1e-9)
    assert info["duration_s"] == pytest.approx(599 / FS, abs=1e-12)
    assert info["activity"] == "JJ" and info["side"] == "right"
    assert info["elevation_reference"] == "lab vertical"
    lo, hi = info["elevation_deg"]
    assert lo == pytest.approx(0.0, abs=1e-6) and hi == pytest.approx(np.degrees(1.0), abs=0.01)
    np.testing.assert_allclose(info["speed_m_s"], [V_X, V_X], rtol=1e-9)
    peak = np.degrees(0.5 * 2 * np.pi * F_SWING)      # max d(theta)/dt
    assert info["angular_speed_deg_s"][1] == pytest.approx(peak, rel=1e-3)
    assert info["angular_speed_deg_s"][0] == pytest.approx(0.0, abs=0.05)


def test_info_human_readable(trial: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "motion", "info", str(trial))
    assert code == 0
    assert "frames        600" in out
    assert "200 Hz" in out and "JJ (jumping jacks)" in out
    assert "0.300 .. 0.300 m/s" in out


@pytest.mark.parametrize("suffix", [".csv", ".parquet", ".smoothFrames.txt"])
def test_convert_pipeline_order_and_provenance(trial: Path, tmp_path: Path, suffix: str,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / f"out{suffix}"
    code, stdout, err = _run(capsys, "motion", "convert", str(trial), "--out", str(out),
                             "--start", "0.5", "--end", "1.5", "--smooth", "--augment", "10")
    assert code == 0, err
    assert "window -> smooth -> augment" in stdout
    back = read_trajectory(out)
    # 201 frames in [0.5, 1.5] s; odd-padded smoothing keeps them; + 2 x 10 ramp frames
    assert len(back) == 201 + 20
    assert back.rate == pytest.approx(FS, rel=1e-6)
    T = back.T_lab_humerus
    np.testing.assert_allclose(T[1, :3, 3], T[0, :3, 3], atol=V_X / FS * 3 / 100)  # at rest
    if suffix == ".parquet":
        import pyarrow.parquet as pq

        meta = pq.read_schema(out).metadata
        prov = json.loads(meta[b"humrep_provenance"])
    elif suffix == ".csv":
        line = next(ln for ln in out.read_text().splitlines()
                    if ln.startswith("# humrep_provenance:"))
        prov = json.loads(json.loads(line.partition(":")[2]))
    else:
        return
    assert prov["humrep_lab_version"] == __version__
    assert [op["op"] for op in prov["operations"]] == ["window", "smooth", "augment"]
    smooth = prov["operations"][1]
    assert (smooth["window"], smooth["pad_mode"]) == (15, "odd")
    assert prov["operations"][2]["frames_per_side"] == 10


def test_convert_resample_and_hold_smoothing(trial: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.csv"
    code, _, err = _run(capsys, "motion", "convert", str(trial), "--out", str(out),
                        "--rate", "100", "--smooth")
    assert code == 0, err
    back = read_trajectory(out)
    assert len(back) == 300 + 6                      # 600 frames at 200 Hz -> 300; hold 10/7
    assert back.rate == pytest.approx(100.0, rel=1e-6)


def test_convert_activity_default_augment(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "trial.csv"
    write_trajectory(_synthetic(events={"start": (0.5,), "end": (1.0,)}), src)
    out = tmp_path / "o.csv"
    code, _, err = _run(capsys, "motion", "convert", str(src), "--out", str(out),
                        "--activity", "IR90", "--augment")
    assert code == 0, err
    back = read_trajectory(out)
    assert len(back) == 101 + 2 * 10                 # IR event window, 10-frame ramps
    assert back.activity == "IR90"


def test_plot_writes_png(trial: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
                         ) -> None:
    out = tmp_path / "fig" / "trial.png"
    code, stdout, err = _run(capsys, "motion", "plot", str(trial), "--out", str(out))
    assert code == 0, err
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    assert [p.name for p in out.parent.iterdir()] == ["trial.png"]   # no temp file left
    assert str(out) in stdout


@pytest.mark.parametrize(("argv", "match"), [
    (["motion", "info", "{missing}"], "no such file"),
    (["motion", "convert", "{trial}", "--out", "{tmp}/o.csv", "--start", "abc"],
     "not a finite time"),
    (["motion", "convert", "{trial}", "--out", "{tmp}/o.csv", "--start", "2", "--end", "1"],
     "not after start"),
    (["motion", "convert", "{trial}", "--out", "{tmp}/o.csv", "--start", "10", "--end", "20"],
     "no frames"),
    (["motion", "convert", "{trial}", "--out", "{tmp}/o.csv", "--activity", "swimming"],
     "unknown activity"),
    (["motion", "convert", "{trial}", "--out", "{tmp}/o.xlsx"], "unknown output format"),
    (["motion", "convert", "{trial}", "--out", "{tmp}/o.csv", "--rate", "-5"], "rate > 0"),
    (["motion", "convert", "{trial}", "--out", "{tmp}/o.csv", "--augment"],
     "no default ramp length"),
    (["motion", "convert", "{trial}", "--out", "{tmp}/o.csv", "--augment", "-3"], "frames >= 0"),
    (["motion", "plot", "{trial}", "--out", "{tmp}/o.gif"], "cannot plot"),
    (["motion", "info"], "required"),
])
def test_bad_input_exit_2_one_line(argv: list[str], match: str, trial: Path, tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    # the trial is named JJ (no default ramp), so "--augment" alone must fail
    args = [a.format(missing=tmp_path / "nope.csv", trial=trial, tmp=tmp_path) for a in argv]
    code, out, err = _run(capsys, *args)
    assert code == 2
    assert out == ""
    assert err.startswith("error: ") and err.endswith("\n") and err.count("\n") == 1
    assert match in err
    assert not (tmp_path / "o.csv").exists()


def test_real_cmu_trial_info_and_convert(cmu_jj: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    amc = cmu_jj / "14_14.amc"
    code, out, err = _run(capsys, "motion", "info", str(amc), "--json")
    assert code == 0, err
    info = json.loads(out)
    assert info["frames"] == 4653
    assert info["rate_hz"] == pytest.approx(120.0, rel=1e-6)
    assert info["thorax"] is True
    lo, hi = info["elevation_deg"]
    assert 0.0 <= lo < 5.0 and 110.0 < hi < 135.0       # README: ~1-128 deg during the jacks
    dst = tmp_path / "jj.parquet"
    code, _, err = _run(capsys, "motion", "convert", str(amc), "--out", str(dst), "--start",
                        "0", "--end", "3.8", "--rate", "200", "--smooth")
    assert code == 0, err
    back = read_trajectory(dst)
    assert len(back) == 761 + 6
    assert np.isfinite(back.T_lab_humerus).all()


def test_convert_lowpass_removes_what_the_study_s_capture_filtered(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--lowpass 6``: a 25 Hz ripple of 0.02 rad on the 0.8 Hz swing is removed (the zero-
    phase 4th-order Butterworth's power gain there is 1/(1 + (25/6)^8) ≈ 1e-5) and the swing
    and the constant velocity pass (gain 1 − 1e-7 at 0.8 Hz; odd padding keeps linear
    trends), away from the ends; recorded in the provenance, before the resampling."""
    t = np.arange(600) / FS
    swing = 0.5 * (1.0 - np.cos(2 * np.pi * F_SWING * t))
    ripple = 0.02 * np.sin(2 * np.pi * 25.0 * t)
    p = np.stack([V_X * t, 0.1 + 0 * t, 1.4 + 0 * t], axis=1)
    path = tmp_path / "UEK_015_JJ_free_01.parquet"
    write_trajectory(Trajectory(times=t, T_lab_humerus=make_pose(rot_x(swing + ripple), p),
                                activity="JJ_free", side="right"), path)
    out = tmp_path / "low.parquet"
    code, _, err = _run(capsys, "motion", "convert", str(path), "--out", str(out),
                        "--lowpass", "6", "--rate", "100", "--json")
    assert code == 0, err
    back = read_trajectory(out)
    R = back.T_lab_humerus[:, :3, :3]
    angle = np.arctan2(R[:, 2, 1], R[:, 1, 1])          # the rotation about lab x
    inner = (back.times > 0.5) & (back.times < back.times[-1] - 0.5)
    want = 0.5 * (1.0 - np.cos(2 * np.pi * F_SWING * back.times))
    assert np.max(np.abs(angle - want)[inner]) < 1e-3            # ripple 0.02 rad gone
    np.testing.assert_allclose(back.T_lab_humerus[inner, 0, 3], V_X * back.times[inner],
                               atol=1e-4)
    import pyarrow.parquet as pq

    prov = json.loads(pq.read_schema(out).metadata[b"humrep_provenance"])
    ops = [op["op"] for op in prov["operations"]]
    assert ops.index("lowpass") < ops.index("resample")
    low = prov["operations"][ops.index("lowpass")]
    assert (low["cutoff_hz"], low["order"], low["zero_phase"]) == (6.0, 4, True)
    assert prov["settings"]["lowpass_hz"] == 6.0
    # a cut-off the trial's sampling cannot carry: one line naming it, nothing written
    bad = tmp_path / "bad.parquet"
    code, _, err = _run(capsys, "motion", "convert", str(path), "--out", str(bad),
                        "--lowpass", "150")
    assert code == 2 and "Nyquist" in err and len(err.strip().splitlines()) == 1
    assert not bad.exists()
