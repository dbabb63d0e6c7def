"""The exponential cost against the reference values of seed_pipeline.md §4.3."""

from __future__ import annotations

import numpy as np
import pytest

from humrep_lab.mapping.cost import ExponentialCost


def test_reference_values():
    c = ExponentialCost()
    assert c(0.0) == pytest.approx(0.0, abs=1e-15)
    assert c(0.5) == pytest.approx((np.exp(3.5) - 1) / 400, rel=1e-12)
    assert c(0.5) == pytest.approx(0.080, abs=5e-4)
    assert c(1.0) == pytest.approx(2.739, abs=5e-4)
    assert c(1.2) == pytest.approx(11.1152, abs=5e-4)
    assert c(2.0) == pytest.approx(100.0, abs=1e-9)


def test_continuous_increasing_and_derivative_matches_finite_differences():
    c = ExponentialCost()
    u = np.linspace(0.0, 2.5, 2001)
    v = c(u)
    assert np.all(np.diff(v) > 0)
    assert abs(c(1.2 + 1e-12) - c(1.2 - 1e-12)) < 1e-9
    h = 1e-6
    fd = (c(u + h) - c(u - h)) / (2 * h)
    away = np.abs(u - 1.2) > 1e-3
    np.testing.assert_allclose(c.derivative(u)[away], fd[away], rtol=1e-6)
    assert np.isnan(c(np.nan))
