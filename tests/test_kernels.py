"""The first-run notice: it reads numba's real cache index, so it says "compiling" exactly when
a kernel has no cached machine code (checked on a throw-away kernel and on an empty cache)."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from humrep_lab.kernels import KERNELS, notify_if_compiling, uncached_kernels

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.timeout(120)
def test_detects_a_missing_cache_then_the_compiled_one(tmp_path, monkeypatch):
    (tmp_path / "tiny_kernel_12a.py").write_text(textwrap.dedent("""
        from numba import njit

        @njit(cache=True)
        def plus_one(x):
            return x + 1
        """))
    monkeypatch.syspath_prepend(str(tmp_path))
    kernels = (("tiny_kernel_12a", "plus_one"),)
    assert uncached_kernels(kernels) == ["tiny_kernel_12a.plus_one"]
    import tiny_kernel_12a

    assert tiny_kernel_12a.plus_one(1) == 2          # compiles and writes the cache
    assert uncached_kernels(kernels) == []


@pytest.mark.timeout(180)
def test_empty_cache_prints_one_line(tmp_path):
    """With numba's cache pointed at an empty folder every kernel counts as uncompiled and the
    notice is one line naming the expected time."""
    code = ("import sys; from humrep_lab.kernels import notify_if_compiling, uncached_kernels; "
            "print(len(uncached_kernels())); notify_if_compiling()")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=150, check=True)
    assert out.stdout.split() == [str(len(KERNELS))]
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("compiling the numba kernels once")
    assert " s;" in lines[0]


def test_silent_when_nothing_is_missing(monkeypatch):
    import humrep_lab.kernels as k

    monkeypatch.setattr(k, "uncached_kernels", lambda: [])
    stream = io.StringIO()
    assert notify_if_compiling(stream) is False and stream.getvalue() == ""
    assert uncached_kernels(()) == []
