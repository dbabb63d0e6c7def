"""The session folder: ``session.toml``, one folder per step with numbered attempts, the log.

Layout::

    sessions/<YYYY-MM-DD>-<name>/
        session.toml          operator, specimen, cell, protocol, settings, versions
        protocol.toml         the protocol exactly as it was run
        session.log           JSON lines: every engine event (state, step, message)
        steps/<NN-name>/attempt-<K>/
            ...               the step's outputs
            result.json       written last, atomically: status, outputs, summary, times

A step is complete when one of its attempts has ``result.json`` with status ``done``. An attempt
folder without ``result.json`` is one a crash interrupted; it is kept, and the next run adds a
new attempt. Nothing is ever overwritten.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import re
import threading
import tomllib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from humrep_lab import __version__
from humrep_lab.errors import InputFormatError
from humrep_lab.fileio import atomic_write, json_safe
from humrep_lab.session.protocol import Protocol, StepSpec

STATUSES = ("done", "failed", "aborted", "suspended", "refused")
_NAME = re.compile(r"[^A-Za-z0-9_.-]+")


@dataclass(frozen=True)
class StepRecord:
    """What ``result.json`` says about one attempt of one step."""

    step: str
    kind: str
    attempt: int
    status: str
    reason: str = ""
    started_utc: str = ""
    finished_utc: str = ""
    outputs: Mapping[str, str] = field(default_factory=dict)   # key -> path relative to attempt
    summary: Mapping[str, Any] = field(default_factory=dict)
    humrep_lab_version: str = __version__


def _utc_now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"humrep_lab": __version__}
    for dist in ("numpy", "scipy", "pin", "mcap", "textual"):
        with contextlib.suppress(PackageNotFoundError):
            out[dist] = version(dist)
    return out


class SessionStore:
    """A session folder. Create one with :meth:`create`, reopen one with :meth:`open`."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self._log_lock = threading.Lock()

    # -- creation -------------------------------------------------------------------------
    @classmethod
    def create(cls, parent: str | Path, name: str, protocol: Protocol, *, operator: str = "",
               specimen: str = "", cell: str = "default", lab: str = "",
               settings: Mapping[str, Any] | None = None,
               date: _dt.date | None = None) -> SessionStore:
        """A new session folder ``parent/<date>-<name>`` (``-2``, ``-3`` … when it exists)."""
        import tomli_w

        date = date or _dt.date.today()
        base = f"{date.isoformat()}-{_NAME.sub('_', name).strip('_') or 'session'}"
        parent = Path(parent)
        parent.mkdir(parents=True, exist_ok=True)
        root, n = parent / base, 2
        while True:
            try:
                root.mkdir()
                break
            except FileExistsError:
                root, n = parent / f"{base}-{n}", n + 1
        store = cls(root)
        (root / "steps").mkdir()
        if protocol.source and Path(protocol.source).is_file():
            with atomic_write(root / "protocol.toml") as f:
                f.write(Path(protocol.source).read_text(encoding="utf-8"))
        doc = {"session": {"name": name, "created_utc": _utc_now(), "operator": operator,
                           "specimen": specimen, "cell": cell, "lab": lab,
                           "protocol": protocol.name, "protocol_source": protocol.source},
               "settings": json_safe(dict(settings or {})),
               "versions": _versions()}
        with atomic_write(root / "session.toml", "wb") as f:
            tomli_w.dump(doc, f)
        return store

    @classmethod
    def open(cls, root: str | Path) -> SessionStore:
        root = Path(root)
        if not (root / "session.toml").is_file():
            raise InputFormatError("not a session folder (no session.toml)", path=root)
        return cls(root)

    def info(self) -> dict[str, Any]:
        """``session.toml`` as a dict."""
        return tomllib.loads((self.root / "session.toml").read_text(encoding="utf-8"))

    def protocol_path(self) -> Path:
        return self.root / "protocol.toml"

    # -- steps ----------------------------------------------------------------------------
    def step_dir(self, spec: StepSpec) -> Path:
        return self.root / "steps" / spec.name

    def attempts(self, spec: StepSpec) -> list[Path]:
        """Attempt folders of a step, oldest first."""
        d = self.step_dir(spec)
        if not d.is_dir():
            return []
        found = [(int(p.name.split("-", 1)[1]), p) for p in d.iterdir()
                 if p.is_dir() and re.fullmatch(r"attempt-\d+", p.name)]
        return [p for _, p in sorted(found)]

    def new_attempt(self, spec: StepSpec) -> tuple[int, Path]:
        """Create the next attempt folder (exclusively: two engines never share one)."""
        d = self.step_dir(spec)
        d.mkdir(parents=True, exist_ok=True)
        k = len(self.attempts(spec)) + 1
        while True:
            p = d / f"attempt-{k}"
            try:
                p.mkdir()
                return k, p
            except FileExistsError:
                k += 1

    def record(self, attempt_dir: Path) -> StepRecord | None:
        """The attempt's record, or None when it never finished (a crash)."""
        p = attempt_dir / "result.json"
        if not p.is_file():
            return None
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
            return StepRecord(**data)
        except (ValueError, TypeError) as exc:
            raise InputFormatError(f"unreadable step record: {exc}", path=p) from None

    def finish(self, attempt_dir: Path, record: StepRecord) -> None:
        """Write ``result.json`` last and atomically: the step's completion is persisted."""
        if record.status not in STATUSES:
            raise ValueError(f"status {record.status!r} not in {STATUSES}")
        with atomic_write(attempt_dir / "result.json") as f:
            json.dump(json_safe(asdict(record)), f, indent=2, allow_nan=False)

    def completed(self, spec: StepSpec) -> tuple[Path, StepRecord] | None:
        """The latest ``done`` attempt of a step, if any."""
        for p in reversed(self.attempts(spec)):
            rec = self.record(p)
            if rec is not None and rec.status == "done":
                return p, rec
        return None

    def latest(self, spec: StepSpec) -> tuple[Path, StepRecord | None] | None:
        """The latest attempt of a step and its record (None when interrupted)."""
        att = self.attempts(spec)
        return (att[-1], self.record(att[-1])) if att else None

    # -- log ------------------------------------------------------------------------------
    def log(self, event: Mapping[str, Any]) -> None:
        """Append one JSON line to ``session.log`` (flushed: it survives a crash)."""
        line = json.dumps(json_safe({"utc": _utc_now(), **event}), allow_nan=False)
        with self._log_lock, open(self.root / "session.log", "a", encoding="utf-8") as f:
            f.write(line + "\n")
            f.flush()
            os.fsync(f.fileno())

    def read_log(self) -> list[dict[str, Any]]:
        p = self.root / "session.log"
        if not p.is_file():
            return []
        out = []
        for line in p.read_text(encoding="utf-8").splitlines():
            try:
                out.append(json.loads(line))
            except ValueError:  # a line a kill cut short
                continue
        return out
