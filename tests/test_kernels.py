"""How the kernels run: the first-run notice reads numba's real cache index, so it says
"compiling" exactly when a kernel has no cached machine code (checked on a throw-away kernel and
on an empty cache); the AOT module is taken only when it was built from the current sources
(absent, stale or unloadable: the JIT path); the AOT argument check refuses what the compiled
code would misread. (AOT = JIT on real data: test_kernels_aot.py.)"""

from __future__ import annotations

import io
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import humrep_lab.kernels as kernels
from humrep_lab.kernels import (
    KERNEL_MODULES,
    KERNELS,
    KernelModeError,
    array_arguments,
    notify_if_compiling,
    uncached_kernels,
)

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
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": str(tmp_path),
           "HUMREP_KERNELS": "jit"}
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


def test_the_hash_covers_every_module_that_defines_kernels():
    """A kernel in a module missing from KERNEL_MODULES would be compiled into the AOT module
    without its source in the hash: an edit of it would not make the module stale."""
    users = sorted(
        ".".join(p.relative_to(ROOT).with_suffix("").parts)
        for p in (ROOT / "humrep_lab").rglob("*.py")
        if "\n@kernel(" in p.read_text(encoding="utf-8"))
    assert users == sorted(KERNEL_MODULES)


def test_no_module_compiles_outside_the_kernel_decorator():
    """A plain ``@njit`` (or a top-level ``import numba``) would bring numba's ≈ 1 s start back
    into every command that imports the module, AOT module or not: kernels go through
    ``humrep_lab.kernels.kernel``; only the kernels' own modules may import numba, lazily."""
    allowed = {ROOT / "humrep_lab" / "kernels.py", ROOT / "humrep_lab" / "kernels_build.py"}
    offenders = []
    for path in [*(ROOT / "humrep_lab").rglob("*.py"), *(ROOT / "instruments").rglob("*.py")]:
        text = path.read_text(encoding="utf-8")
        for line in text.splitlines():
            stripped = line.strip()
            if path not in allowed and (stripped.startswith(("from numba", "import numba"))
                                        or stripped.startswith(("@njit", "@jit", "@numba."))):
                offenders.append(f"{path.relative_to(ROOT)}: {stripped}")
    assert offenders == []


def test_signature_parsing_agrees_with_numba():
    """The AOT argument check reads each entry point's signature as numba compiles it."""
    import importlib

    from numba.core import sigutils, types

    for module in KERNEL_MODULES:
        importlib.import_module(module)
    assert len(kernels.ENTRY_POINTS) >= 10
    for (module, name), signature in kernels.ENTRY_POINTS.items():
        args, _ = sigutils.normalize_signature(signature)
        expect = [(i, str(t.dtype), t.ndim, t.layout == "C") for i, t in enumerate(args)
                  if isinstance(t, types.Array)]
        assert array_arguments(signature) == expect, f"{module}.{name}"
        assert all(t.layout in "CA" for t in args if isinstance(t, types.Array))


def test_the_argument_check_refuses_what_compiled_code_would_misread():
    seen = []

    def kern(a, n, b):
        seen.append((a.shape, n, b.shape))
        return 7

    call = kernels._checked(kern, kern, "f8(f8[:, ::1], i8, i8[:])")
    a, b = np.zeros((3, 4)), np.arange(5)
    assert call(a, 2, b) == 7 and call(a, 2, b[::2]) == 7          # any strides for [:]
    bad = [(a.T, b), (a[:, ::2], b), (a.astype(np.float32), b), (a[None], b), (a.tolist(), b),
           (a, b.astype(float)), (a, np.zeros((5, 1), dtype=np.int64))]
    for x, y in bad:
        with pytest.raises(TypeError, match="kern: argument"):
            call(x, 2, y)
    with pytest.raises(TypeError, match="3 arguments"):
        call(a, 2)
    assert len(seen) == 2
    with pytest.raises(ValueError, match="only"):
        array_arguments("void(f8[::1, :])")                            # Fortran order


@pytest.fixture
def status(monkeypatch, tmp_path):
    """aot_status() re-decided with the AOT folder at tmp_path (and decided again after)."""
    monkeypatch.setenv(kernels.DIR_ENV, str(tmp_path))
    monkeypatch.delenv(kernels.MODE_ENV, raising=False)
    kernels.aot_status.cache_clear()
    yield tmp_path
    kernels.aot_status.cache_clear()


def test_absent_stale_and_unloadable_modules_fall_back(status, monkeypatch):
    assert kernels.aot_status() == (None, "absent")
    suffix = kernels.aot_path().name.split(".", 1)[1]
    (status / f"{kernels.AOT_PREFIX}{'0' * 16}.{suffix}").write_bytes(b"")   # older sources
    kernels.aot_status.cache_clear()
    assert kernels.aot_status() == (None, "stale")
    kernels.aot_path().write_bytes(b"not an ELF file")
    kernels.aot_status.cache_clear()
    module, why = kernels.aot_status()
    assert module is None and why.startswith("unloadable: ")
    stream = io.StringIO()
    monkeypatch.setattr(kernels, "uncached_kernels", lambda: ["m.f"])
    assert notify_if_compiling(stream)
    assert ("the ahead-of-time build is unloadable: `make` or `python -m humrep_lab.kernels` "
            "rebuilds it" in stream.getvalue())
    monkeypatch.setenv(kernels.MODE_ENV, "aot")
    kernels.aot_status.cache_clear()
    with pytest.raises(KernelModeError, match="unloadable"):
        kernels.aot_status()
    monkeypatch.setenv(kernels.MODE_ENV, "fast")
    kernels.aot_status.cache_clear()
    with pytest.raises(KernelModeError, match="auto, aot, jit"):
        kernels.aot_status()


def test_the_hash_changes_with_a_kernel_source(monkeypatch, tmp_path):
    """An edited kernel makes the built module stale: its name no longer matches."""
    import shutil

    for rel in ("kernels_build.py", *(m.removeprefix("humrep_lab.").replace(".", "/") + ".py"
                                      for m in KERNEL_MODULES)):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / "humrep_lab" / rel, tmp_path / rel)
    monkeypatch.setattr(kernels, "PACKAGE_DIR", tmp_path)
    before = kernels.source_hash()
    path = tmp_path / "mapping" / "paths.py"
    path.write_text(path.read_text() + "\n# an edit\n")
    assert kernels.source_hash() != before


@pytest.mark.timeout(300)
def test_without_the_module_the_kernels_run_jit(tmp_path):
    """A process that finds no AOT module uses numba's dispatchers and gets the same IK."""
    code = ("import numpy as np; from humrep_lab import kernels; "
            "from humrep_lab.robot import fk, m20ia; import humrep_lab.robot.opw as o; "
            "from humrep_lab.robot.analytic_ik import ik_branches; "
            "m = m20ia(); q = np.radians([[10, 20, 30, 40, 50, 60]]); "
            "b = ik_branches(m, fk(m, q)); "
            "print(kernels.aot_status()[1], type(o.solve_branches).__name__, "
            "float(np.nanmin(np.abs(b.q - q[:, None]).max(axis=-1))))")
    env = {**os.environ, "PYTHONPATH": str(ROOT), kernels.DIR_ENV: str(tmp_path)}
    env.pop(kernels.MODE_ENV, None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=280, check=True)
    why, kind, err = out.stdout.split()
    assert (why, kind) == ("absent", "CPUDispatcher") and float(err) < 1e-9
