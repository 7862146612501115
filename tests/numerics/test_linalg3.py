"""The 3x3 inverse and solve against numpy's LU."""

from __future__ import annotations

import numpy as np
import pytest

from harpy_control.numerics.linalg3 import damped_least_squares3, inv3, solve3

RNG = np.random.default_rng(5)


def test_inverse_and_solve_equal_numpy_on_random_matrices() -> None:
    for _ in range(500):
        a = RNG.normal(size=(3, 3))
        if np.linalg.cond(a) > 1e6:
            continue
        b = RNG.normal(size=3)
        cond = np.linalg.cond(a)
        np.testing.assert_allclose(inv3(a) @ a, np.eye(3), atol=1e-14 * cond)
        np.testing.assert_allclose(inv3(a), np.linalg.inv(a), rtol=0, atol=1e-14 * cond**2)
        x = solve3(a, b)
        np.testing.assert_allclose(a @ x, b, atol=1e-14 * cond * np.abs(x).max())


def test_a_singular_matrix_raises_as_numpy_does() -> None:
    a = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]])
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.inv(a)
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        inv3(a)
    with pytest.raises(np.linalg.LinAlgError):
        solve3(np.full((3, 3), np.nan), np.ones(3))


def test_damped_least_squares_step_equals_the_normal_equations() -> None:
    for damping2 in (0.0, 1e-6, 1e-2):
        for _ in range(200):
            jac = RNG.normal(size=(3, 3))
            if np.linalg.cond(jac) > 1e5:
                continue
            err = RNG.normal(size=3)
            expected = jac.T @ np.linalg.solve(jac @ jac.T + damping2 * np.eye(3), err)
            got = damped_least_squares3(jac.tolist(), tuple(err), damping2)
            np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
    singular = [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    with pytest.raises(np.linalg.LinAlgError):
        damped_least_squares3(singular, (1.0, 1.0, 1.0), 0.0)
    assert np.all(np.isfinite(damped_least_squares3(singular, (1.0, 1.0, 1.0), 1e-6)))
