"""Harpy's GRF constraints (eq:erg_constraints) as affine functions of the applied reference."""

from __future__ import annotations

import numpy as np
import pytest

from harpy_control.erg.grf_constraints import GRFConstraints, friction_pyramid_rows
from harpy_control.walking.vlip import VLIP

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


def test_double_support_split_balances_force_and_moment() -> None:
    """The split's normal forces sum to f_z and, with the shared tangential ratio, give no
    moment about the body; accelerating forward (the ground pushing the feet forward) loads
    the rear foot and unloads the front one, as braking does the opposite."""
    from harpy_control.erg.grf_constraints import double_support_split

    body = np.array([0.02, 0.0, 0.7])
    feet = np.array([[0.17, 0.04, 0.0], [-0.14, -0.04, 0.0]])  # front, rear
    split = double_support_split(body, feet)
    assert split is not None
    for f in (np.array([0.0, 0.0, 40.0]), np.array([6.0, 0.0, 40.0]), np.array([-4.0, 1.0, 35.0])):
        fz = split(f)
        assert fz.sum() == pytest.approx(f[2])
        forces = np.array([[f[0] * n / f[2], f[1] * n / f[2], n] for n in fz])
        moment = sum(np.cross(p - body, fk) for p, fk in zip(feet, forces, strict=True))
        assert moment[1] == pytest.approx(0.0, abs=1e-9)
    pushed, still = split(np.array([6.0, 0.0, 40.0])), split(np.array([0.0, 0.0, 40.0]))
    assert pushed[1] > still[1] and pushed[0] < still[0]  # load moves to the rear foot
    assert double_support_split(body, np.array([[0.0, 0.04, 0.0], [0.0, -0.04, 0.0]])) is None


def test_per_foot_constraints_equal_the_rows_applied_to_each_foot() -> None:
    def feet(x):
        base = np.array([[1.0, 0.5, 20.0], [-2.0, 0.0, 15.0]])
        return base + np.outer([1.0, 2.0], [300.0 * x[0], 0.0, 50.0 * x[2]])

    x0 = np.array([0.01, 0.0, 0.02])
    cons = GRFConstraints.from_feet(feet, 0.5, 4.0, np.array([True, True]), around=x0)
    x = np.array([0.03, 0.0, -0.01])
    F = feet(x)
    A = np.vstack([friction_pyramid_rows(0.5), [[0.0, 0.0, 1.0]]])
    expected = np.r_[A @ F[0] - [0, 0, 0, 0, 4.0], A @ F[1] - [0, 0, 0, 0, 4.0]]
    np.testing.assert_allclose(cons.values(x), expected, atol=1e-6)
    one = GRFConstraints.from_feet(feet, 0.5, 4.0, np.array([False, True]), around=x0)
    np.testing.assert_allclose(one.values(x), expected[5:], atol=1e-6)


def test_constraints_with_the_double_support_split_are_the_rows_on_the_split() -> None:
    """``from_model`` with ``normal_split``: the pyramid on the total force, then each
    supporting foot's normal force from the split minus ``u_z,min``; values, Jacobian and
    the force at the linearisation point all by hand on an affine model."""
    from harpy_control.erg.grf_constraints import double_support_split

    body = np.array([0.02, 0.0, 0.7])
    feet = np.array([[0.17, 0.04, 0.0], [-0.14, -0.04, 0.0]])
    split = double_support_split(body, feet)
    G = np.array([[300.0, 0.0, 10.0], [0.0, 80.0, 0.0], [20.0, 0.0, 500.0]])
    f_at_zero = np.array([1.0, -0.5, 40.0])

    def model(x):
        return f_at_zero + G @ x

    x0 = np.array([0.01, 0.002, -0.01])
    for shares, rows in ((np.array([0.6, 0.4]), 6), (np.array([0.0, 1.0]), 5)):
        cons = GRFConstraints.from_model(model, 0.5, 4.0, shares, around=x0, normal_split=split)
        assert cons.J.shape == (rows, 3)
        np.testing.assert_allclose(cons.G, G, rtol=1e-9)
        np.testing.assert_allclose(cons.f0, f_at_zero, atol=1e-9)
        for x in (x0, x0 + [0.02, -0.01, 0.005], np.zeros(3)):
            f = model(x)
            normal = split(f)
            expected = [*(friction_pyramid_rows(0.5) @ f)]
            expected += [normal[k] - 4.0 for k in range(2) if shares[k] > 0.0]
            np.testing.assert_allclose(cons.values(x), expected, atol=1e-7)
