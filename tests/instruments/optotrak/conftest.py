"""Fixtures for the Optotrak tests: a fake OAPI table, its binding and a driver on it."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from instruments.optotrak import oapi
from instruments.optotrak.driver import OptotrakDriverSettings, OptotrakTracker
from instruments.optotrak.errors import TrackerError
from instruments.optotrak.interface import RigidBodyDefinition
from tests.fakes.oapi import FakeOapi

# A 4-marker body (m, body frame) and where the fake shows it (T_OT_body).
BODY_M = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.06, 0.0], [0.01, 0.02, 0.04]])


def body_pose() -> np.ndarray:
    from scipy.spatial.transform import Rotation
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    T[:3, 3] = [0.1, -0.2, -2.4]
    return T


def body_markers_mm(T: np.ndarray) -> np.ndarray:
    return (BODY_M @ T[:3, :3].T + T[:3, 3]) * 1000.0


@pytest.fixture
def body() -> RigidBodyDefinition:
    return RigidBodyDefinition("probe", BODY_M, first_marker=2)


@pytest.fixture
def fake() -> FakeOapi:
    """Six markers: two loose ones, then the body's four at ``body_pose()``."""
    loose = np.array([[10.0, 20.0, -2500.0], [-30.0, 5.0, -2450.0]])
    f = FakeOapi(np.vstack([loose, body_markers_mm(body_pose())]))
    yield f
    f.release()


@pytest.fixture
def make_driver(fake):
    made = []

    def make(fake: FakeOapi = fake, **kw) -> OptotrakTracker:
        """A driver (settle 0 s, short timeouts) on ``fake`` (default: the fixture's)."""
        table = fake.table
        opts = dict(settle_s=0.0, call_timeout_s=2.0, system_timeout_s=2.0)
        opts.update(kw)
        settings = OptotrakDriverSettings(**opts)
        d = OptotrakTracker(oapi.Oapi(table, timeout_s=settings.call_timeout_s), settings)
        made.append(d)
        return d

    yield make
    fake.release()
    for d in made:
        with contextlib.suppress(TrackerError):
            d.close()
        d.oapi.close()
