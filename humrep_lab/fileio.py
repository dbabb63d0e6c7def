"""Crash-safe file output: write to a temporary file beside the target, then rename.

A reader never sees a half-written result, and an exception while writing leaves any previous
file untouched. Temporaries are named ``.<target>.humrep-tmp-<pid>-<hex><suffix>`` so that
readers can skip them (:func:`is_temporary`) and the next write into the same folder removes the
ones a killed process (``kill -9``: no cleanup ran) left behind (:func:`remove_orphans`).
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

TEMP_MARK = ".humrep-tmp-"


def is_temporary(path: str | Path) -> bool:
    """True for a temporary of :func:`atomic_write`/:func:`atomic_path` (never a result).

    >>> is_temporary(".a.csv.humrep-tmp-12-0a1b2c.csv"), is_temporary("a.csv")
    (True, False)
    """
    name = Path(path).name
    return name.startswith(".") and TEMP_MARK in name


# errors of the place being written (not of the data): reported as OutputError naming the target
_PLACE_ERRNOS = frozenset(getattr(errno, name) for name in (
    "ENOSPC", "EDQUOT", "EROFS", "EACCES", "EPERM", "EIO", "EFBIG", "ENOTDIR", "EISDIR",
    "EEXIST", "ENAMETOOLONG", "ELOOP") if hasattr(errno, name))


def _output_error(path: Path, exc: OSError) -> Exception:
    from humrep_lab.errors import OutputError

    reason = exc.strerror or exc.__class__.__name__
    return OutputError(f"{path}: cannot write the result ({reason})")


def output_folder(path: str | Path, option: str = "--out") -> Path:
    """Create the output folder ``path`` (and parents) or raise one clear
    :class:`~humrep_lab.errors.OutputError`: it is a file, lies under a file, or cannot be
    created."""
    from humrep_lab.errors import OutputError

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{path}: {option} exists and is not a folder (expected an output "
                          "folder)")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputError(f"{path}: {option} lies under {parent}, which is a file")
            break
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{path}: {option}: cannot create the folder "
                          f"({exc.strerror or exc.__class__.__name__})") from None
    return path


def output_file(path: str | Path, option: str = "--out") -> Path:
    """Check that the output file ``path`` can be created (its folder is made if needed) and is
    not a folder; raise one clear :class:`~humrep_lab.errors.OutputError` otherwise."""
    from humrep_lab.errors import OutputError

    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: {option} is a folder (expected a file name)")
    output_folder(path.parent, option=f"the folder of {option}")
    return path


def same_file(a: str | Path, b: str | Path) -> bool:
    """True when ``a`` and ``b`` name the same file (so writing ``b`` would destroy ``a``)."""
    a, b = Path(a), Path(b)
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and a.samefile(b))
    except OSError:
        return False


def refuse_overwriting_input(inputs: list[str | Path], out: str | Path,
                             option: str = "--out") -> None:
    """Raise a one-line error when the output ``out`` is one of the ``inputs``."""
    from humrep_lab.errors import InputFormatError

    for path in inputs:
        if same_file(path, out):
            raise InputFormatError("is the input file: refusing to overwrite it", path=out,
                                   field=option, expected="a new output file")


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True                 # exists (another user's), or cannot tell: keep the file
    return True


def remove_orphans(folder: str | Path) -> list[Path]:
    """Remove temporaries in ``folder`` whose writing process no longer exists; return them.

    A temporary of a live process (a concurrent writer) is left alone.
    """
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        if not is_temporary(entry.name):
            continue
        try:
            pid = int(entry.name.split(TEMP_MARK, 1)[1].split("-", 1)[0])
        except ValueError:
            continue
        if not _pid_alive(pid):
            with contextlib.suppress(OSError):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
    return removed


def _create_temp(path: Path, suffix: str) -> tuple[int, str]:
    """Create a new file beside ``path``; return its descriptor (read/write) and name.

    Unlike ``tempfile.mkstemp`` (always mode 0600, which would leave every result unreadable to
    the rest of the lab once renamed), the file gets the permissions ``open(path, "w")`` would
    give it: an existing file's mode, else 0666 minus the umask.
    """
    remove_orphans(path.parent)
    flags = os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    for _ in range(100):
        # os.urandom, not secrets.token_hex: the same bytes without importing hmac/OpenSSL
        # into every command (humrep map's start-up)
        tmp = str(path.parent / f".{path.name}{TEMP_MARK}{os.getpid()}-{os.urandom(6).hex()}"
                                f"{suffix}")
        try:
            fd = os.open(tmp, flags, 0o666)
        except FileExistsError:
            continue
        with contextlib.suppress(FileNotFoundError):
            os.chmod(tmp, stat.S_IMODE(os.stat(path).st_mode))
        return fd, tmp
    raise FileExistsError(f"{path}: could not create a temporary file beside it")


@contextlib.contextmanager
def _replacing(path: Path, suffix: str) -> Iterator[tuple[int, str]]:
    """A new temporary file beside ``path`` (descriptor, name) for the block to fill: renamed
    to ``path`` when the block succeeds, removed otherwise; an error of the place (no space,
    no permission, ...) is raised as an :class:`OutputError` naming ``path``."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = _create_temp(path, suffix)
    except OSError as exc:
        raise _output_error(path, exc) from exc
    try:
        yield fd, tmp
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.errno in _PLACE_ERRNOS:
            raise _output_error(path, exc) from exc
        raise


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w", **open_kwargs: object) -> Iterator[IO]:
    """Open a temporary file for writing that replaces ``path`` only if the block succeeds.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with atomic_write(d / "a.txt") as f:
    ...     _ = f.write("hello")
    >>> (d / "a.txt").read_text()
    'hello'
    """
    with _replacing(Path(path), ".tmp") as (fd, _), \
            os.fdopen(fd, mode, **open_kwargs) as f:  # type: ignore[call-overload]
        yield f
        f.flush()
        os.fsync(f.fileno())


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path to hand to a library writer (e.g. ``DataFrame.to_parquet``); it is
    renamed to ``path`` when the block succeeds and removed otherwise."""
    path = Path(path)
    with _replacing(path, path.suffix) as (fd, tmp):
        os.close(fd)
        yield Path(tmp)


def json_safe(value: Any) -> Any:
    """A strict-JSON copy of ``value``: NaN/inf → ``None`` (null), numpy scalars and arrays →
    Python numbers and lists, paths → strings; dict keys become strings.

    >>> json_safe({"a": float("nan"), "b": np.float64(1.5), "c": (np.int64(2), float("inf"))})
    {'a': None, 'b': 1.5, 'c': [2, None]}
    """
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def read_json_object(path: str | Path, expected: str = "a JSON object") -> dict[str, Any]:
    """A JSON object from a file, or one :class:`~humrep_lab.errors.InputFormatError` naming the
    file: missing, a folder, not UTF-8, malformed (with its line), NaN/Infinity (not JSON), or
    not an object at the top."""
    from humrep_lab.errors import InputFormatError

    path = Path(path)
    if path.is_dir():
        raise InputFormatError("is a folder", path=path, expected=expected)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise InputFormatError("no such file", path=path, expected=expected) from None
    except OSError as exc:
        raise InputFormatError(f"cannot read ({exc.strerror or exc.__class__.__name__})",
                               path=path, expected=expected) from None
    except UnicodeDecodeError as exc:
        raise InputFormatError(f"not UTF-8 text (byte {exc.start})", path=path,
                               expected=expected) from None

    def refuse(name: str) -> None:
        raise ValueError(f"{name} is not JSON")

    try:
        data = json.loads(text, parse_constant=refuse)
    except json.JSONDecodeError as exc:
        raise InputFormatError(f"malformed JSON: {exc.msg} at column {exc.colno}", path=path,
                               line=exc.lineno, expected=expected) from None
    except (ValueError, RecursionError) as exc:
        raise InputFormatError(f"not strict JSON ({exc})", path=path, expected=expected
                               ) from None
    if not isinstance(data, dict):
        raise InputFormatError(f"the top level is a JSON {type(data).__name__}", path=path,
                               expected=expected)
    return data


def write_json(path: str | Path, data: Any) -> None:
    """Write ``json_safe(data)`` as indented strict JSON, atomically."""
    with atomic_write(path, encoding="utf-8") as f:
        json.dump(json_safe(data), f, indent=2, allow_nan=False)
        f.write("\n")
