"""3x3 inverse and solve on Python floats, for the controllers' per-leg systems.

A leg has three joints, so its Jacobian and the damped least-squares system of the IK are
3x3. ``numpy.linalg`` spends microseconds per call on checks and dispatch for matrices this
small; the adjugate formula on floats does the same in a fraction of that. It is exact in
exact arithmetic and, for these well-conditioned systems (a leg away from singularity, or a
damped normal matrix), agrees with LU to rounding (``tests/test_linalg3.py``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["inv3", "solve3"]


def inv3(a: np.ndarray) -> np.ndarray:
    """The inverse of a 3x3 matrix.

    Raises:
        numpy.linalg.LinAlgError: ``a`` is singular (zero or non-finite determinant), as
            ``numpy.linalg.inv`` would.
    """
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = np.asarray(a, dtype=float).tolist()
    c00 = a11 * a22 - a12 * a21  # cofactors of the first row
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    if det == 0.0 or not math.isfinite(det):
        raise np.linalg.LinAlgError(f"singular 3x3 matrix (determinant {det!r})")
    r = 1.0 / det
    return np.array(
        [
            [c00 * r, (a02 * a21 - a01 * a22) * r, (a01 * a12 - a02 * a11) * r],
            [c01 * r, (a00 * a22 - a02 * a20) * r, (a02 * a10 - a00 * a12) * r],
            [c02 * r, (a01 * a20 - a00 * a21) * r, (a00 * a11 - a01 * a10) * r],
        ]
    )


def solve3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``x`` with ``a x = b`` for a 3x3 ``a`` and a 3-vector ``b``.

    Raises:
        numpy.linalg.LinAlgError: ``a`` is singular.
    """
    return inv3(a).dot(b)
