"""Floating-point error bounds for the tests, derived instead of the tightest number that
passed once (those fail on a CPU that rounds differently, e.g. another SIMD path of numpy's
transcendental functions, or another LAPACK build).

Model (Higham, *Accuracy and Stability of Numerical Algorithms*, §2-3): every operation is
exact up to a relative error u = eps/2; a result built from k dependent operations on values
of magnitude ≤ ``scale`` is within γ_k·scale ≈ k·u·scale, and a problem with condition number
κ amplifies that by κ. numpy's float64 ``sin``/``cos``/``arctan2``/``arccos``... are within
:data:`LIBM_ULP` ulp on every code path (its documented worst case), so a call counts as that
many roundings. A comparison of two implementations carries both errors.
"""

from __future__ import annotations

import numpy as np

EPS = float(np.finfo(np.float64).eps)   # 2.22e-16 = 2u
LIBM_ULP = 4                            # worst ulp error of numpy's float64 transcendentals


def bound(roundings: float, scale: float = 1.0, cond: float = 1.0) -> float:
    """Absolute error bound k·eps·scale·κ for a value of magnitude ≤ ``scale`` that went through
    ``roundings`` operations (count each transcendental call as :data:`LIBM_ULP`), conditioned by
    ``cond`` (eps = 2u covers the rounding of both sides of a comparison).

    >>> bound(8) == 8 * EPS
    True
    """
    return roundings * EPS * scale * cond


# Unit-size quantities (rotation entries, unit vectors, angles ≤ π) from one closed form: a
# 3×3 product or Rodrigues' R = I + sinθ K + (1−cosθ) K² is ≤ 6 dependent operations per
# entry plus two transcendental calls (2 × LIBM_ULP): 14 roundings, twice for two
# implementations compared.
CLOSED_FORM = bound(2 * (6 + 2 * LIBM_ULP))                   # 6.2e-15
# A chain of up to four such steps (exp then log, compose then invert, a pose difference):
# errors add along the chain.
CHAIN = bound(4 * 2 * (6 + 2 * LIBM_ULP))                     # 2.5e-14
# Forward kinematics: six joint transforms composed (each a closed form as above), positions
# ≤ 2 m (the M-20iA reaches 1.8 m), compared between two evaluations.
FK_CHAIN = bound(2 * 6 * (6 + 2 * LIBM_ULP), scale=2.0)      # 7.5e-14
