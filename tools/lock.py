"""Write ``requirements.lock``: the exact versions, installed in the running environment, of
every distribution that ``humrep-lab`` and its ``test`` extra need (the dependency closure,
environment markers evaluated here). Run it with the venv the whole suite just passed in:

    .venv/bin/python tools/lock.py > requirements.lock

pyproject.toml keeps the version ranges for library users; ``make`` installs this lock.
The ``bench`` extra (opencv) is not in it: ``make bench`` installs it under the lock's
constraints.
"""

from __future__ import annotations

import re
import sys
import tomllib
from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path

from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]


def _key(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def closure(roots: list[str]) -> dict[str, str]:
    """{normalized name: installed version} of ``roots`` and everything they require."""
    pinned: dict[str, str] = {}
    extras_seen: dict[str, set[str]] = {}
    stack = [Requirement(r) for r in roots]
    while stack:
        req = stack.pop()
        key = _key(req.name)
        extras = set(req.extras)
        if key in extras_seen and extras <= extras_seen[key]:
            continue
        try:
            dist = distribution(req.name)
        except PackageNotFoundError:
            sys.exit(f"tools/lock.py: {req} is required but not installed")
        pinned[key] = dist.version
        extras_seen.setdefault(key, set()).update(extras)
        for text in dist.requires or []:
            sub = Requirement(text)
            if sub.marker is None or any(sub.marker.evaluate({"extra": e})
                                         for e in (extras or {""})):
                stack.append(sub)
    return pinned


def main() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    roots = project["dependencies"] + project["optional-dependencies"]["test"]
    pins = closure(roots)
    print("# Exact versions the whole suite passed with (python "
          f"{sys.version.split()[0]}, x86-64 Linux); written by tools/lock.py, installed by make.")
    print("# Ranges for library users stay in pyproject.toml. Not hashed: the same versions from")
    print("# PyPI (pip --require-hashes would also pin the wheel of one platform and Python).")
    for name in sorted(pins):
        print(f"{name}=={pins[name]}")


if __name__ == "__main__":
    main()
