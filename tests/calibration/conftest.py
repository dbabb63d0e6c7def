"""Shared calibration fixtures: the default plan (made once) and the constructed truth."""

from __future__ import annotations

import pytest

from humrep_lab.calibration.plan import make_plan
from humrep_lab.calibration.simcapture import default_truth


@pytest.fixture(scope="session")
def plan():
    return make_plan()


@pytest.fixture(scope="session")
def truth():
    return default_truth()
