"""Protocols: a TOML file listing a session's steps and their settings, compiled to a flat,
named list of :class:`StepSpec` (the unit the engine persists and resumes).

A protocol is data that describes work; it never does the work, so it can be checked (and a
dry run walked) without instruments. Format (every key but ``protocol.name`` optional)::

    [protocol]
    name = "dry-run"
    description = "one trial, simulated lab"
    robot_consent = "ask"       # "ask": the operator confirms each robot motion (TUI);
                                # "granted": this protocol consents for headless runs
    repetitions = 1             # every trial's steps run this many times
    session_steps = ["connect", "pivot_probe", "calibrate_frames", "digitize_humerus"]
    trial_steps = ["prepare", "map", "program", "upload", "run", "verify", "report"]

    [settings.map]              # per step kind, handed to that step as its settings
    toolframes = 36

    [[trials]]
    path = "trials/14_14.amc"   # relative to the protocol file; "bundled:cmu_14_14" is the demo
    activity = "JJ"
    start_s = 0.0
    end_s = 3.8

Step names are ``NN-kind`` for session steps and ``NN-<trial>-rK-kind`` for trial steps.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from humrep_lab.errors import InputFormatError

#: Every step kind a protocol may name, in the order a session normally runs them.
SESSION_KINDS = ("connect", "pivot_probe", "calibrate_frames", "digitize_humerus")
TRIAL_KINDS = ("prepare", "map", "program", "predict", "upload", "run", "verify", "refine",
               "report")
#: Kinds that move the robot: the engine asks for consent before each.
MOVES_ROBOT = frozenset({"calibrate_frames", "digitize_humerus", "run", "refine"})
CONSENT_MODES = ("ask", "granted")


@dataclass(frozen=True)
class Trial:
    """One motion trial of a protocol: where it is and how it is prepared."""

    path: str
    name: str
    activity: str | None = None
    side: str = "right"
    start_s: float | None = None
    end_s: float | None = None


@dataclass(frozen=True)
class StepSpec:
    """One step of a compiled protocol."""

    index: int
    name: str
    kind: str
    trial: Trial | None = None
    repetition: int = 0
    settings: Mapping[str, Any] = field(default_factory=dict)

    @property
    def moves_robot(self) -> bool:
        return self.kind in MOVES_ROBOT


@dataclass(frozen=True)
class Protocol:
    """A parsed protocol file."""

    name: str
    description: str = ""
    robot_consent: str = "ask"
    repetitions: int = 1
    session_steps: tuple[str, ...] = ()
    trial_steps: tuple[str, ...] = ("prepare", "map", "program", "predict", "verify", "report")
    settings: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    trials: tuple[Trial, ...] = ()
    source: str = ""

    def steps(self) -> list[StepSpec]:
        """The flat step list: session steps, then each trial's steps per repetition."""
        out: list[StepSpec] = []

        def add(kind: str, trial: Trial | None, rep: int) -> None:
            k = len(out) + 1
            label = kind if trial is None else f"{trial.name}-r{rep + 1}-{kind}"
            out.append(StepSpec(k, f"{k:02d}-{label}", kind, trial, rep,
                                dict(self.settings.get(kind, {}))))

        for kind in self.session_steps:
            add(kind, None, 0)
        for trial in self.trials:
            for rep in range(self.repetitions):
                for kind in self.trial_steps:
                    add(kind, trial, rep)
        return out


_SAFE = re.compile(r"[^A-Za-z0-9_]+")


def _trial_name(path: str) -> str:
    stem = path.split(":", 1)[1] if path.startswith("bundled:") else Path(path).name
    for suffix in (".smoothFrames.txt", ".parquet", ".csv", ".amc", ".c3d", ".txt"):
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
    return _SAFE.sub("_", stem).strip("_") or "trial"


def _kinds(value: Any, allowed: tuple[str, ...], path: Path, fieldname: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise InputFormatError("not a list of step names", path=path, field=fieldname,
                               expected=f"a list of {', '.join(allowed)}")
    for v in value:
        if v not in allowed:
            raise InputFormatError(f"unknown step {v!r}", path=path, field=fieldname,
                                   expected=", ".join(allowed))
    return tuple(value)


def _optional_float(t: Mapping[str, Any], key: str, path: Path, where: str) -> float | None:
    v = t.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise InputFormatError(f"{v!r} is not a number", path=path, field=f"{where}.{key}",
                               expected="seconds")
    return float(v)


def parse_protocol(data: Mapping[str, Any], path: Path) -> Protocol:
    """Build a :class:`Protocol` from parsed TOML; every error names the file and field."""
    head = data.get("protocol")
    if not isinstance(head, dict) or not isinstance(head.get("name"), str):
        raise InputFormatError("missing [protocol] name", path=path, field="protocol.name",
                               expected="a string")
    consent = head.get("robot_consent", "ask")
    if consent not in CONSENT_MODES:
        raise InputFormatError(f"{consent!r}", path=path, field="protocol.robot_consent",
                               expected=" or ".join(CONSENT_MODES))
    reps = head.get("repetitions", 1)
    if isinstance(reps, bool) or not isinstance(reps, int) or reps < 1:
        raise InputFormatError(f"{reps!r}", path=path, field="protocol.repetitions",
                               expected="a whole number >= 1")
    session_steps = _kinds(head.get("session_steps", []), SESSION_KINDS, path,
                           "protocol.session_steps")
    trial_steps = _kinds(head.get("trial_steps", list(Protocol.trial_steps)), TRIAL_KINDS, path,
                         "protocol.trial_steps")
    settings = data.get("settings", {})
    if not isinstance(settings, dict) or not all(isinstance(v, dict) for v in settings.values()):
        raise InputFormatError("not a table of tables", path=path, field="settings",
                               expected="[settings.<step kind>] tables")
    for kind in settings:
        if kind not in SESSION_KINDS + TRIAL_KINDS:
            raise InputFormatError(f"unknown step kind {kind!r}", path=path,
                                   field=f"settings.{kind}",
                                   expected=", ".join(SESSION_KINDS + TRIAL_KINDS))
    trials = []
    raw_trials = data.get("trials", [])
    if not isinstance(raw_trials, list):
        raise InputFormatError("not an array of tables", path=path, field="trials",
                               expected="[[trials]] entries")
    names: set[str] = set()
    for k, t in enumerate(raw_trials):
        where = f"trials[{k}]"
        if not isinstance(t, dict) or not isinstance(t.get("path"), str):
            raise InputFormatError("missing path", path=path, field=f"{where}.path",
                                   expected="a trial file path")
        p = t["path"]
        if not p.startswith("bundled:") and not Path(p).is_absolute():
            p = str((path.parent / p).resolve())
        name = t.get("name") or _trial_name(t["path"])
        base, n = name, 2
        while name in names:  # two files with one stem get distinct step names
            name, n = f"{base}_{n}", n + 1
        names.add(name)
        side = t.get("side", "right")
        if side not in ("right", "left"):
            raise InputFormatError(f"{side!r}", path=path, field=f"{where}.side",
                                   expected="right or left")
        trials.append(Trial(path=p, name=name, activity=t.get("activity"), side=side,
                            start_s=_optional_float(t, "start_s", path, where),
                            end_s=_optional_float(t, "end_s", path, where)))
    if trial_steps and not trials and not session_steps:
        raise InputFormatError("no trials and no session steps", path=path, field="trials",
                               expected="at least one [[trials]] entry")
    return Protocol(name=head["name"], description=str(head.get("description", "")),
                    robot_consent=consent, repetitions=reps, session_steps=session_steps,
                    trial_steps=trial_steps, settings=settings, trials=tuple(trials),
                    source=str(path))


def load_protocol(path: str | Path) -> Protocol:
    """Read and check a protocol TOML file."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputFormatError("no such file", path=p) from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputFormatError(f"not a TOML file: {exc}", path=p) from None
    return parse_protocol(data, p)
