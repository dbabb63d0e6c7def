"""humrep_lab.fileio: write to a temporary file beside the target, rename on success."""

from __future__ import annotations

import doctest
import os
import stat
from pathlib import Path

import numpy as np
import pytest

import humrep_lab.fileio
from humrep_lab.fileio import atomic_path, atomic_write


class Boom(RuntimeError):
    pass


def leftovers(folder: Path, keep: set[str]) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name not in keep)


def current_umask() -> int:
    probe = os.umask(0)
    os.umask(probe)
    return probe


def test_atomic_write_text_and_binary(tmp_path):
    with atomic_write(tmp_path / "a.txt") as f:
        f.write("hello\n")
    assert (tmp_path / "a.txt").read_text() == "hello\n"
    with atomic_write(tmp_path / "b.bin", "wb") as f:
        f.write(b"\x00\x01\xff")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01\xff"
    with atomic_write(str(tmp_path / "c.txt"), encoding="utf-16") as f:   # kwargs reach open
        f.write("θ")
    assert (tmp_path / "c.txt").read_text(encoding="utf-16") == "θ"
    assert leftovers(tmp_path, {"a.txt", "b.bin", "c.txt"}) == []


def test_atomic_write_numpy_roundtrip(tmp_path):
    data = np.random.default_rng(7).normal(size=(5, 4, 4))
    with atomic_write(tmp_path / "poses.npy", "wb") as f:
        np.save(f, data)
    np.testing.assert_allclose(np.load(tmp_path / "poses.npy"), data, rtol=0, atol=0)


def test_atomic_write_replaces_only_on_success(tmp_path):
    target = tmp_path / "result.txt"
    target.write_text("old")
    with atomic_write(target) as f:
        f.write("new, half")
        f.flush()
        assert target.read_text() == "old"          # a reader never sees the partial file
        (tmp,) = leftovers(tmp_path, {"result.txt"})  # beside the target: rename is atomic
        assert tmp.startswith(".result.txt.")
        assert (tmp_path / tmp).read_text() == "new, half"
    assert target.read_text() == "new, half"
    assert leftovers(tmp_path, {"result.txt"}) == []


def test_atomic_write_exception_leaves_previous_file(tmp_path):
    target = tmp_path / "result.txt"
    target.write_text("old")
    with pytest.raises(Boom, match="mid-write"), atomic_write(target) as f:
        f.write("garbage")
        raise Boom("mid-write")
    assert target.read_text() == "old"
    assert leftovers(tmp_path, {"result.txt"}) == []


def test_atomic_write_exception_without_previous_file(tmp_path):
    with pytest.raises(KeyboardInterrupt), atomic_write(tmp_path / "new.txt") as f:
        f.write("x")
        raise KeyboardInterrupt
    assert leftovers(tmp_path, set()) == []


def test_atomic_write_creates_parent_folders(tmp_path):
    target = tmp_path / "a" / "b" / "c.txt"
    with atomic_write(target) as f:
        f.write("deep")
    assert target.read_text() == "deep"


def test_atomic_write_permissions_match_plain_open(tmp_path):
    """Regression: mkstemp's 0600 used to leave results unreadable to the rest of the lab."""
    with open(tmp_path / "plain.txt", "w") as f:
        f.write("x")
    with atomic_write(tmp_path / "atomic.txt") as f:
        f.write("x")
    mode = stat.S_IMODE((tmp_path / "atomic.txt").stat().st_mode)
    assert mode == stat.S_IMODE((tmp_path / "plain.txt").stat().st_mode)
    assert mode == 0o666 & ~current_umask()
    # an existing file keeps its mode, as with open(path, "w")
    target = tmp_path / "kept.txt"
    target.write_text("old")
    target.chmod(0o640)
    with atomic_write(target) as f:
        f.write("new")
    assert stat.S_IMODE(target.stat().st_mode) == 0o640
    with atomic_path(target) as p:
        p.write_text("newer")
    assert stat.S_IMODE(target.stat().st_mode) == 0o640


def test_atomic_path_success(tmp_path):
    target = tmp_path / "table.parquet"
    with atomic_path(target) as p:
        assert p.parent == tmp_path
        assert p.suffix == ".parquet"               # libraries that sniff the extension
        assert p != target
        assert not target.exists()
        p.write_bytes(b"PAR1")
    assert target.read_bytes() == b"PAR1"
    assert leftovers(tmp_path, {"table.parquet"}) == []


def test_atomic_path_failure_keeps_previous(tmp_path):
    target = tmp_path / "table.csv"
    target.write_text("old")
    with pytest.raises(Boom, match="writer failed"), atomic_path(target) as p:
        p.write_text("partial")
        raise Boom("writer failed")
    assert target.read_text() == "old"
    assert leftovers(tmp_path, {"table.csv"}) == []


def test_atomic_path_writer_that_deletes_its_file(tmp_path):
    """A writer failing after removing its own output must not mask the original error."""
    with pytest.raises(Boom, match="gone"), atomic_path(tmp_path / "x.bin") as p:
        p.unlink()
        raise Boom("gone")
    assert leftovers(tmp_path, set()) == []


def test_temporary_names_do_not_collide(tmp_path):
    target = tmp_path / "same.txt"
    with atomic_write(target) as f1, atomic_write(target) as f2:
        assert len(leftovers(tmp_path, set())) == 2
        f1.write("one")
        f2.write("two")
    assert target.read_text() == "one"              # outer block finishes last
    assert leftovers(tmp_path, {"same.txt"}) == []


def test_fileio_doctests():
    result = doctest.testmod(humrep_lab.fileio)
    assert result.attempted >= 1
    assert result.failed == 0
