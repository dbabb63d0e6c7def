"""The statistics window trims exactly what the preparation widened (provenance round trip
through the file), and a known achieved clock is used as given (no offset fit)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from humrep_lab.motion.io import read_provenance, write_trajectory
from humrep_lab.motion.prepare import ConvertSettings, prepare
from humrep_lab.verify.verification import (
    TRIM_FRAMES,
    VerifySettings,
    summary,
    trim_from_provenance,
    verify,
)
from tests.verify.test_metrics import _desired
from tests.verify.test_strict_time import NO_FILTER, _replay


def _with_events(rate: float = 100.0):
    """A 100 Hz JJ trial with start/end events well inside it (margins not clipped)."""
    d = _desired(n=600, rate=rate)
    return d.replace(events={"start": (1.0,), "end": (4.5,)})


@pytest.mark.parametrize("kind", ["parquet", "csv"])
def test_verification_trims_what_the_window_widened(tmp_path, kind):
    raw = _with_events()
    traj, prov = prepare(raw, ConvertSettings(rate_hz=200.0, smooth=True, activity="JJ"))
    op = next(o for o in prov["operations"] if o["op"] == "activity_window")
    assert op["widened_frames"] == [15, 15]                    # at the trial's 100 Hz
    assert op["widened_s"] == [pytest.approx(0.15), pytest.approx(0.15)]
    path = tmp_path / f"trial.{kind}"
    write_trajectory(traj, path, metadata={"humrep_provenance": json.dumps(prov)})
    back = read_provenance(path)
    assert back == json.loads(json.dumps(prov))
    trim = trim_from_provenance(back, traj.rate)
    assert trim == (33, 33)          # 0.15 s at 200 Hz + the 3 padded frames smoothing kept
    assert trim != TRIM_FRAMES[traj_activity(traj)]            # not the activity default (10)
    r = verify(traj, traj, settings=VerifySettings(trim_frames=trim, **NO_FILTER))
    assert r.window_frames == (33, len(traj) - 33)
    # the first frame kept is the start event's frame: the widened frames are all left out
    assert r.times[0] == pytest.approx(1.0, abs=0.5 / traj.rate)


def traj_activity(traj):
    from humrep_lab.motion.activities import activity_of
    return activity_of(traj)


def test_a_clipped_margin_and_an_augmentation_are_trimmed_as_done():
    raw = _desired(n=600, rate=100.0).replace(events={"start": (0.05,), "end": (4.0,)})
    traj, prov = prepare(raw, ConvertSettings(rate_hz=100.0, smooth=True, activity="JJ",
                                              augment=20))
    op = next(o for o in prov["operations"] if o["op"] == "activity_window")
    assert op["widened_frames"] == [5, 15]                     # clipped at the capture start
    assert trim_from_provenance(prov, traj.rate) == (5 + 3 + 20, 15 + 3 + 20)   # + pads, ramps
    assert trim_from_provenance(None, 100.0) is None
    assert trim_from_provenance({"operations": [{"op": "resample"}]}, 100.0) is None


def test_a_file_without_provenance_reads_none(tmp_path):
    d = _desired(n=50)
    write_trajectory(d, tmp_path / "a.parquet")
    assert read_provenance(tmp_path / "a.parquet") is None
    assert read_provenance(tmp_path / "missing.parquet") is None


def test_a_known_clock_is_used_as_given_and_the_tempo_still_reported():
    d = _desired()
    delay = 0.037
    r = verify(d, _replay(d, 1.0, delay=delay),
               settings=VerifySettings(known_offset_s=delay, **NO_FILTER))
    assert r.tempo.clock == "known" and r.alignment.offset_s == delay
    assert r.alignment.rate == 1.0 and r.all_passed
    # what is left is the replay's 8 ms linear resampling: A (2 pi f)^2 h^2 / 8 over the span
    # is below 0.1 % for these sinusoids (0.15 m at 0.8 Hz, span 0.3 m)
    assert r.nmae_percent["position"]["magnitude_of_difference"] < 0.1
    # a wrong known offset is not corrected by a fit: it shows as error
    wrong = verify(d, _replay(d, 1.0, delay=delay),
                   settings=VerifySettings(known_offset_s=delay + 0.05, **NO_FILTER))
    assert wrong.alignment.offset_s == pytest.approx(delay + 0.05)
    assert (wrong.nmae_percent["linear_velocity"]["magnitude_of_difference"]
            > 10 * r.nmae_percent["linear_velocity"]["magnitude_of_difference"] + 1.0)
    # a slow replay on a known clock still fails its tempo (measured, not absorbed)
    slow = verify(d, _replay(d, 1.05, delay=delay),
                  settings=VerifySettings(known_offset_s=delay, **NO_FILTER))
    assert slow.tempo.error_percent == pytest.approx(5.0, abs=0.1) and not slow.all_passed
    doc = summary(slow)
    assert doc["tempo"]["clock"] == "known" and doc["alignment"]["correlation"] is None
    with pytest.raises(Exception, match="known_offset_s"):
        VerifySettings(known_offset_s=float("nan"))


def test_verify_cli_takes_the_trim_from_provenance_and_a_known_offset(tmp_path):
    from humrep_lab.cli import main

    traj, prov = prepare(_with_events(), ConvertSettings(rate_hz=200.0, smooth=True,
                                                         activity="JJ"))
    path = tmp_path / "trial.parquet"
    write_trajectory(traj, path, metadata={"humrep_provenance": json.dumps(prov)})
    rc = main(["verify", "--desired", str(path), "--achieved", str(path), "--out",
               str(tmp_path / "v"), "--no-kinetics", "--cutoff", "0", "--frame-fit", "none",
               "--known-offset", "0"])
    doc = json.loads((tmp_path / "v" / "verification.json").read_text())
    assert rc == 0 and doc["window_frames"] == [33, len(traj) - 33]
    assert doc["settings"]["trim_frames"] == [33, 33] and doc["tempo"]["clock"] == "known"
    assert np.isclose(doc["alignment"]["offset_s"], 0.0)
