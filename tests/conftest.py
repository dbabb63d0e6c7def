"""Shared fixtures: paths to the real recorded data, a seeded random generator, and a fresh
simulated lab per test (its servers on free loopback ports, closed after the test)."""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
# HUMREP_REALDATA overrides the location (a git worktree is not beside ../shared)
REALDATA = Path(os.environ.get("HUMREP_REALDATA") or REPO.parent / "shared" / "realdata")


@pytest.fixture
def rng() -> np.random.Generator:
    """A fixed-seed generator (tests are deterministic)."""
    return np.random.default_rng(20201118)


@pytest.fixture(scope="session")
def realdata() -> Path:
    """The shared real-data folder (../shared/realdata); tests needing it skip when absent."""
    if not REALDATA.is_dir():
        pytest.skip(f"real data not found at {REALDATA} (set HUMREP_REALDATA)")
    return REALDATA


@pytest.fixture
def sim_lab():
    """A fresh :class:`instruments.simlab.SimLab` on free ports; ``lab.driver_settings()`` gives
    the controller driver's settings."""
    from instruments.simlab import SimLab, SimLabSettings

    with SimLab(SimLabSettings.on_free_ports()) as lab:
        yield lab


@pytest.fixture(scope="session")
def cmu_jj() -> Path:
    """The bundled CMU 14_14 jumping-jack recording (14.asf, 14_14.amc; always present)."""
    return REPO / "humrep_lab" / "data" / "cmu_14_14"


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """Say what was skipped and why, grouped by reason, even without ``-rs``: a missing data
    folder must not look like a green suite."""
    skipped = terminalreporter.stats.get("skipped", [])
    if not skipped:
        return
    reasons: Counter[str] = Counter()
    for report in skipped:
        longrepr = report.longrepr
        reason = longrepr[2] if isinstance(longrepr, tuple) else str(longrepr)
        reasons[reason.removeprefix("Skipped: ")] += 1
    terminalreporter.section(f"{len(skipped)} skipped")
    for reason, n in reasons.most_common():
        terminalreporter.write_line(f"{n:4d} x {reason}")
