"""The reference pipeline's exponential velocity-utilisation cost (seed_pipeline.md §4.3).

``u`` is |joint speed| / speed limit. ``c(u) = (exp(7u) - 1) / 400`` up to ``u = 1.2``, then a
straight line through ``c(1.2)`` that reaches 100 at ``u = 2`` (continuous, increasing). The
trajectory cost is the sum of ``c`` over frames and joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ExponentialCost:
    """Constants of the cost (reference values stated once, here)."""

    multiplier: float = 7.0
    denominator: float = 400.0
    breakpoint: float = 1.2
    value_at_two: float = 100.0

    @property
    def parameters(self) -> Array:
        """(multiplier, denominator, breakpoint, value_at_two) for the compiled evaluation."""
        return np.array([self.multiplier, self.denominator, self.breakpoint,
                         self.value_at_two])

    def __call__(self, u: ArrayLike) -> Array:
        """Cost per element of utilisation ``u`` (any shape); NaN stays NaN."""
        u = np.asarray(u, dtype=float)
        c_b = (np.exp(self.multiplier * self.breakpoint) - 1.0) / self.denominator
        slope = (self.value_at_two - c_b) / (2.0 - self.breakpoint)
        expo = np.expm1(self.multiplier * np.minimum(u, self.breakpoint)) / self.denominator
        return np.where(u <= self.breakpoint, expo, c_b + slope * (u - self.breakpoint))

    def derivative(self, u: ArrayLike) -> Array:
        """dc/du per element."""
        u = np.asarray(u, dtype=float)
        c_b = (np.exp(self.multiplier * self.breakpoint) - 1.0) / self.denominator
        slope = (self.value_at_two - c_b) / (2.0 - self.breakpoint)
        expo = self.multiplier * np.exp(self.multiplier * np.minimum(u, self.breakpoint))
        return np.where(u <= self.breakpoint, expo / self.denominator, slope)
