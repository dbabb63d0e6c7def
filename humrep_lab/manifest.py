"""Run manifests: a run's output files are one unit, and the manifest, written last, vouches for it.

A stage that writes several files (``map``: joints + mapping report; ``program``: the two .LS
programs + the program report) first removes the manifest of the unit it replaces and the files
it will not write again, then writes its files, then writes ``<name>.manifest.json`` listing
every file with its SHA-256, the settings, the humrep_lab version and whether the result may be
used (``feasible``). A reader that finds no manifest, a file missing, or a hash that differs
knows the unit is stale or half-replaced (a run was killed, a file was edited or copied in from
another run) and refuses it: stale joints never become a program, a stale program never passes
``program check``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from humrep_lab import __version__
from humrep_lab.errors import HumrepError, OutputError
from humrep_lab.fileio import write_json

FORMAT = "humrep-manifest-1"


class StaleResultError(HumrepError):
    """A run's outputs are missing, half-replaced, altered or were marked unusable."""


def manifest_path(folder: str | Path, name: str) -> Path:
    """Where the manifest of unit ``name`` lives: ``<folder>/<name>.manifest.json``."""
    return Path(folder) / f"{name}.manifest.json"


def sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass(frozen=True)
class Manifest:
    """A verified manifest: the unit's kind, files (name → SHA-256), usability and settings."""

    path: Path
    kind: str
    files: dict[str, str]
    feasible: bool
    settings: dict[str, Any]
    version: str


def invalidate(folder: str | Path, name: str, files: tuple[str, ...] = ()) -> None:
    """Retire unit ``name`` before it is replaced: the manifest first (so that an interruption
    from here on leaves a unit that readers refuse), then the listed files and those the old
    manifest named."""
    mpath = manifest_path(folder, name)
    old: list[str] = []
    with contextlib.suppress(OSError, ValueError, AttributeError, TypeError):
        old = list(json.loads(mpath.read_text(encoding="utf-8")).get("files", {}))
    for path in [mpath, *(Path(folder) / f for f in sorted({*files, *old}) if Path(f).name == f)]:
        try:
            path.unlink()
        except FileNotFoundError:
            pass
        except OSError as exc:
            raise OutputError(f"{path}: cannot remove the earlier result "
                              f"({exc.strerror or exc.__class__.__name__})") from None


def write_manifest(folder: str | Path, name: str, kind: str, files: list[str | Path], *,
                   feasible: bool, settings: dict[str, Any]) -> Path:
    """Write the manifest of unit ``name`` (call it after every file of the unit is written)."""
    folder = Path(folder)
    entries = {Path(f).name: sha256(folder / Path(f).name) for f in files}
    path = manifest_path(folder, name)
    write_json(path, {"format": FORMAT, "kind": kind, "name": name, "feasible": bool(feasible),
                      "files": entries, "settings": settings,
                      "humrep_lab_version": __version__})
    return path


def read_manifest(folder: str | Path, name: str, *, kind: str,
                  require: tuple[str, ...] = ()) -> Manifest:
    """The verified manifest of unit ``name``; raises :class:`StaleResultError` when it is
    missing or unreadable, of another kind, lacks a ``require``d file, or any file's bytes
    differ from its recorded hash."""
    path = manifest_path(folder, name)
    if not path.exists():
        raise StaleResultError(
            f"{path}: no manifest: the outputs beside it are from an interrupted or older run "
            f"(re-run humrep {kind})")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        files = {str(k): str(v) for k, v in data["files"].items()}
        man = Manifest(path=path, kind=str(data["kind"]), files=files,
                       feasible=data["feasible"] is True, settings=dict(data.get("settings") or {}),
                       version=str(data.get("humrep_lab_version")))
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise StaleResultError(f"{path}: unreadable manifest ({exc.__class__.__name__})"
                               ) from None
    if man.kind != kind:
        raise StaleResultError(f"{path}: a {man.kind} manifest (expected {kind})")
    for fname in require:
        if fname not in files:
            raise StaleResultError(f"{path}: does not list {fname} (outputs of another run)")
    for fname, digest in files.items():
        fpath = Path(folder) / fname
        if not fpath.exists():
            raise StaleResultError(f"{fpath}: listed in {path.name} but missing "
                                   "(interrupted or removed)")
        if sha256(fpath) != digest:
            raise StaleResultError(f"{fpath}: differs from the file {path.name} recorded "
                                   "(stale, edited or from another run)")
    return man
