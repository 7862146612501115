"""Harpy's GRF constraints (eq:erg_constraints) as affine functions of the applied reference."""

from __future__ import annotations

import numpy as np
import pytest

from harpy_control.grf_constraints import GRFConstraints, friction_pyramid_rows
from harpy_control.vlip import VLIP

RNG = np.random.default_rng(5)


def test_pyramid_rows_are_the_friction_pyramid() -> None:
    A = friction_pyramid_rows(0.6)
    inside = np.array([0.5, -0.5, 1.0])
    outside_x = np.array([0.7, 0.0, 1.0])
    outside_y = np.array([0.0, -0.61, 1.0])
    assert (A @ inside >= 0).all()
    assert (A @ outside_x < 0).any() and (A @ outside_y < 0).any()


@pytest.mark.parametrize("budget", [np.inf, 2.0])
def test_constraints_equal_the_model_evaluated_directly(budget: float) -> None:
    """h(x_w) = J x_w + d equals the pyramid and minimum-load rows applied to the VLIP's own
    ground-force prediction, around the linearisation point (exact for an affine piece)."""
    vlip = VLIP(4.1, 9.81, thrust_budget=budget)
    p, v, c = np.array([0.02, 0.0, 0.7]), np.array([0.1, 0.0, 0.0]), np.zeros(3)
    v_r, a_r = np.zeros(3), np.zeros(3)
    shares = np.array([0.7, 0.3])

    def model(x):
        return vlip.command(p, v, c, x, v_r, a_r).leg_force

    x0 = np.array([0.05, 0.0, 0.71])
    cons = GRFConstraints.from_model(model, 0.6, 3.0, shares, around=x0)
    for _ in range(5):
        x = x0 + RNG.normal(scale=1e-3, size=3)
        f = model(x)
        expected = np.r_[friction_pyramid_rows(0.6) @ f, shares * f[2] - 3.0]
        np.testing.assert_allclose(cons.values(x), expected, atol=1e-8)


def test_a_foot_out_of_support_has_no_load_row() -> None:
    vlip = VLIP(4.1, 9.81)
    cons = GRFConstraints.from_model(
        lambda x: vlip.ground_force(np.array([0, 0, 0.7]), np.zeros(3), np.zeros(3), x,
                                    np.zeros(3), np.zeros(3)),
        0.6, 3.0, np.array([1.0, 0.0]),
    )  # fmt: skip
    assert cons.J.shape == (5, 3)
