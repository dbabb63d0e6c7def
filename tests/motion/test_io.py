"""read_trajectory / write_trajectory: dispatch by file name, clear errors."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import numpy as np
import pytest

from humrep_lab.errors import InputFormatError
from humrep_lab.motion.formats import seed, v3d
from humrep_lab.motion.io import read_trajectory, write_trajectory
from tests.motion.test_formats import V3D_NAME, make_traj


@pytest.mark.parametrize("name", ["x.csv", "x.parquet", "UEK_015_JJ_free_01.smoothFrames.txt"])
def test_write_read_by_extension(tmp_path: Path, rng: np.random.Generator, name: str) -> None:
    traj = make_traj(rng, 10)
    write_trajectory(traj, tmp_path / name)
    back = read_trajectory(tmp_path / name, side="right")
    tol = 5e-9 if name.endswith(".txt") else 0.0
    assert np.abs(back.T_lab_humerus - traj.T_lab_humerus).max() <= tol
    assert np.abs(back.times - traj.times).max() <= 1e-9
    assert back.side == "right" and back.subject == "015"


def test_smooth_frames_written_in_seed_layout(tmp_path: Path, rng: np.random.Generator) -> None:
    traj = make_traj(rng, 5)
    write_trajectory(traj, tmp_path / "a.smoothFrames.txt")
    assert np.abs(seed.read_smooth_frames(tmp_path / "a.smoothFrames.txt").T_lab_humerus
                  - traj.T_lab_humerus).max() < 5e-9


@pytest.mark.parametrize("name", [V3D_NAME, "export.txt"])
def test_v3d_dispatch_and_rate(tmp_path: Path, rng: np.random.Generator, name: str) -> None:
    traj = make_traj(rng, 6)
    v3d.write_v3d(traj, tmp_path / name)
    assert np.abs(read_trajectory(tmp_path / name).times - traj.times).max() < 1e-12
    slow = read_trajectory(tmp_path / name, rate_hz=100.0)
    assert np.abs(slow.times - 2 * traj.times).max() < 1e-12


def test_unknown_missing_and_refused(tmp_path: Path, rng: np.random.Generator) -> None:
    with pytest.raises(InputFormatError, match=r"unknown kind.*\.smoothFrames\.txt") as e:
        read_trajectory(tmp_path / "a.xlsx")
    assert e.value.path is not None and e.value.path.endswith("a.xlsx")
    with pytest.raises(InputFormatError, match="no such file"):
        read_trajectory(tmp_path / "missing.csv")
    with pytest.raises(InputFormatError, match="joint-space file"):
        read_trajectory(tmp_path / "a.jointsTrajOpt.txt")
    write_trajectory(make_traj(rng, 4), tmp_path / "x.csv")
    with pytest.raises(InputFormatError, match="own times"):
        read_trajectory(tmp_path / "x.csv", rate_hz=100.0)
    with pytest.raises(InputFormatError, match="cannot write"):
        write_trajectory(make_traj(rng, 4), tmp_path / "x.json")
    assert not (tmp_path / "x.json").exists()


def test_write_is_atomic_on_failure(tmp_path: Path, rng: np.random.Generator) -> None:
    traj = make_traj(rng, 4)
    write_trajectory(traj, tmp_path / "x.csv")
    before = (tmp_path / "x.csv").read_text()
    T = traj.T_lab_humerus.copy()
    T[1, 0, 3] = np.nan
    with pytest.raises(ValueError, match="finite"):
        write_trajectory(traj.replace(T_lab_humerus=T), tmp_path / "x.csv")
    assert (tmp_path / "x.csv").read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.csv"]


@pytest.mark.parametrize(("ext", "module", "func"), [
    (".amc", "asf_amc", "read_amc_trajectory"), (".c3d", "c3d", "read_c3d_trajectory")])
def test_amc_and_c3d_dispatch_lazily(tmp_path: Path, rng: np.random.Generator,
                                     monkeypatch: pytest.MonkeyPatch, ext: str, module: str,
                                     func: str) -> None:
    calls: list[tuple[Path, str]] = []
    traj = make_traj(rng, 3)

    def reader(path: Path, side: str = "right") -> object:
        calls.append((Path(path), side))
        return traj

    fake = types.ModuleType(f"humrep_lab.motion.formats.{module}")
    setattr(fake, func, reader)
    monkeypatch.setitem(sys.modules, f"humrep_lab.motion.formats.{module}", fake)
    path = tmp_path / f"take{ext}"
    path.write_bytes(b"")
    assert read_trajectory(path) is traj
    assert read_trajectory(path, side="left") is traj
    assert calls == [(path, "right"), (path, "left")]
    if ext == ".amc":  # the fake reader takes no rate: refused clearly
        with pytest.raises(InputFormatError, match="rate_hz"):
            read_trajectory(path, rate_hz=120.0)


def test_missing_reader_module_is_a_clear_error(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "humrep_lab.motion.formats.c3d", None)  # import fails
    path = tmp_path / "take.c3d"
    path.write_bytes(b"")
    with pytest.raises(InputFormatError, match=r"no reader for \.c3d"):
        read_trajectory(path)


@pytest.mark.parametrize("name", ["x.csv", "x.parquet"])
def test_extra_metadata_is_stored_and_ignored_on_reading(tmp_path: Path,
                                                         rng: np.random.Generator,
                                                         name: str) -> None:
    traj = make_traj(rng, 4)
    write_trajectory(traj, tmp_path / name, metadata={"provenance": '{"op": "resample"}'})
    if name.endswith(".csv"):
        assert '# provenance: "{\\"op\\": \\"resample\\"}"' in (tmp_path / name).read_text()
    else:
        import pyarrow.parquet as pq
        meta = pq.read_schema(tmp_path / name).metadata
        assert meta[b"provenance"] == b'{"op": "resample"}'
    back = read_trajectory(tmp_path / name)
    assert np.array_equal(back.T_lab_humerus, traj.T_lab_humerus) and back.events == traj.events
    with pytest.raises(ValueError, match="reserved"):
        write_trajectory(traj, tmp_path / name, metadata={"side": "left"})


def test_rate_is_passed_to_a_reader_that_takes_it(tmp_path: Path, rng: np.random.Generator,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict[str, object] = {}
    traj = make_traj(rng, 3)

    def reader(path: Path, *, side: str = "right", rate: float | None = None) -> object:
        seen.update(side=side, rate=rate)
        return traj

    fake = types.ModuleType("humrep_lab.motion.formats.asf_amc")
    fake.read_amc_trajectory = reader  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "humrep_lab.motion.formats.asf_amc", fake)
    (tmp_path / "a.amc").write_bytes(b"")
    assert read_trajectory(tmp_path / "a.amc", rate_hz=120.0) is traj
    assert seen == {"side": "right", "rate": 120.0}
