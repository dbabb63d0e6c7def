"""Calibration capture files: exact round trip (NaN kept), bad files named by field."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from humrep_lab.calibration.capture import read_capture, write_capture
from humrep_lab.calibration.simcapture import simulate_capture
from humrep_lab.errors import InputFormatError


def test_round_trip_exact(plan, truth, rng, tmp_path):
    cap = simulate_capture(plan.q[:8], truth, rng, frames_per_station=3, noise_m=1e-4)
    path = write_capture(cap, tmp_path / "cap.parquet", settings={"noise": 1e-4})
    back = read_capture(path)
    assert np.array_equal(back.station, cap.station) and np.array_equal(back.t, cap.t)
    assert np.array_equal(back.q, cap.q)
    assert np.array_equal(back.T_OT_HS, cap.T_OT_HS, equal_nan=True)
    assert np.array_equal(back.markers_OT, cap.markers_OT, equal_nan=True)
    assert np.array_equal(back.markers_HS, cap.markers_HS)
    assert np.isnan(back.markers_OT).any()              # lost markers survive as NaN
    assert back.source == "sim" and back.meta["settings"] == {"noise": 1e-4}
    assert back.n_stations == 8


def test_bad_files(tmp_path, plan, truth, rng):
    with pytest.raises(InputFormatError, match="no such file"):
        read_capture(tmp_path / "missing.parquet")
    (tmp_path / "junk.parquet").write_bytes(b"not parquet")
    with pytest.raises(InputFormatError, match="not a readable Parquet"):
        read_capture(tmp_path / "junk.parquet")
    pd.DataFrame({"t": [0.0]}).to_parquet(tmp_path / "plain.parquet")
    with pytest.raises(InputFormatError, match="not a calibration capture"):
        read_capture(tmp_path / "plain.parquet")
    cap = simulate_capture(plan.q[:6], truth, rng, frames_per_station=1, noise_m=0.0)
    path = write_capture(cap, tmp_path / "c.parquet")
    import pyarrow.parquet as pq
    table = pq.read_table(path)
    pq.write_table(table.drop_columns(["q3"]), tmp_path / "noq3.parquet")
    with pytest.raises(InputFormatError, match="q3"):
        read_capture(tmp_path / "noq3.parquet")
