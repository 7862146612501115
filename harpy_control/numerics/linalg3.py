"""3x3 inverse, solve and damped least squares on Python floats, for the per-leg systems.

A leg has three joints, so its Jacobian and the damped least-squares system of the IK are
3x3 (the IK works on nested lists of floats throughout its iteration). ``numpy.linalg``
spends microseconds per call on checks and dispatch for matrices this small; the adjugate
formula on floats does the same in a fraction of that. It is exact in exact arithmetic and,
for these well-conditioned systems (a leg away from singularity, or a damped normal
matrix), agrees with LU to rounding (``tests/numerics/test_linalg3.py``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["damped_least_squares3", "inv3", "solve3"]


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


def damped_least_squares3(
    jac: list[list[float]], err: tuple[float, float, float], damping2: float
) -> list[float]:
    """The damped least-squares step ``J^T (J J^T + d^2 I)^-1 e`` for a 3x3 ``J`` given as
    rows of floats, on floats (``J J^T + d^2 I`` is symmetric: six products, one adjugate).

    Raises:
        numpy.linalg.LinAlgError: ``J J^T + d^2 I`` is singular (``J`` singular, no damping).
    """
    (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = jac
    a00 = j00 * j00 + j01 * j01 + j02 * j02 + damping2
    a01 = j00 * j10 + j01 * j11 + j02 * j12
    a02 = j00 * j20 + j01 * j21 + j02 * j22
    a11 = j10 * j10 + j11 * j11 + j12 * j12 + damping2
    a12 = j10 * j20 + j11 * j21 + j12 * j22
    a22 = j20 * j20 + j21 * j21 + j22 * j22 + damping2
    c00 = a11 * a22 - a12 * a12  # cofactors (symmetric)
    c01 = a12 * a02 - a01 * a22
    c02 = a01 * a12 - a11 * a02
    det = a00 * c00 + a01 * c01 + a02 * c02
    if det == 0.0 or not math.isfinite(det):
        raise np.linalg.LinAlgError(f"singular 3x3 matrix (determinant {det!r})")
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    e0, e1, e2 = err
    y0 = (c00 * e0 + c01 * e1 + c02 * e2) / det
    y1 = (c01 * e0 + c11 * e1 + c12 * e2) / det
    y2 = (c02 * e0 + c12 * e1 + c22 * e2) / det
    return [
        j00 * y0 + j10 * y1 + j20 * y2,
        j01 * y0 + j11 * y1 + j21 * y2,
        j02 * y0 + j12 * y1 + j22 * y2,
    ]
