"""The VLIP tracking law in 3-D against its closed form written out here: the demand
``F = m (a_ref + kp (x_ref - p) + kd (v_ref - v) - g)`` with ``g = (0, 0, -9.81)``, the
thrust ``T = B - (B.r / |r|^2) r`` (``B = F`` or the feed-forward ``m (a_ref - g)``) scaled
to the budget, the leg force ``F - s T``; and the leg-force Jacobian in 3-D against central
differences. The sagittal default, the degenerate leg, a zero budget, the contract's
messages and read-only constants."""

from __future__ import annotations

import numpy as np
import pytest
from test_erg_closed_form import central_differences

from harpy_control.walking.vlip import VLIP

RNG = np.random.default_rng(23)
M, G = 4.1, 9.81
KP, KD = np.array([60.0, 40.0, 50.0]), np.array([15.0, 10.0, 12.0])


def expected_command(p, v, c, x_r, v_r, a_r, mask, thrust_from, budget):
    """(acceleration, thrust, leg force, lambda) by the formulas above."""
    g = np.array([0.0, 0.0, -G])
    a = mask * (a_r + KP * (x_r - p) + KD * (v_r - v))
    F = mask * M * (a - g)
    r = mask * (p - c)
    B = F if thrust_from == "demand" else mask * M * (a_r - g)
    lam = float(B @ r) / float(r @ r)
    T = B - lam * r
    s = min(1.0, budget / float(np.linalg.norm(T)))
    return a, s * T, F - s * T, lam


def case():
    p = np.array([0.03, 0.02, 0.7]) + RNG.normal(scale=0.03, size=3)
    c = np.array([0.01, 0.05, 0.0]) + RNG.normal(scale=0.02, size=3)
    v, v_r = RNG.normal(scale=0.3, size=3), RNG.normal(scale=0.3, size=3)
    a_r = RNG.normal(scale=2.0, size=3)
    x_r = p + RNG.normal(scale=0.05, size=3)
    return p, v, c, x_r, v_r, a_r


@pytest.mark.parametrize("thrust_from", ["demand", "feedforward"])
@pytest.mark.parametrize("budget", [np.inf, 3.0])
@pytest.mark.parametrize("sagittal", [False, True])
def test_command_in_closed_form(thrust_from: str, budget: float, sagittal: bool) -> None:
    mask = np.array([1.0, 0.0, 1.0]) if sagittal else np.ones(3)
    vlip = VLIP(
        M, G, kp=KP, kd=KD, sagittal=sagittal, thrust_from=thrust_from, thrust_budget=budget
    )
    for _ in range(10):
        args = case()
        a, T, leg, lam = expected_command(*args, mask, thrust_from, budget)
        cmd = vlip.command(*args)
        np.testing.assert_allclose(cmd.acceleration, a, rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(cmd.thrust, T, rtol=0.0, atol=1e-11)
        np.testing.assert_allclose(cmd.leg_force, leg, rtol=0.0, atol=1e-11)
        assert cmd.lam == pytest.approx(lam, rel=1e-12)
        assert cmd.acceleration.dtype == np.float64 and cmd.thrust.dtype == np.float64


def test_the_default_is_sagittal() -> None:
    """No y force, acceleration or lever by default, whatever y demand."""
    vlip = VLIP(M, G, kp=KP, kd=KD)
    p, v, c, x_r, v_r, a_r = case()
    cmd = vlip.command(p, v, c, x_r, v_r, a_r)
    assert cmd.acceleration[1] == 0.0 and cmd.thrust[1] == 0.0 and cmd.leg_force[1] == 0.0
    mask = np.array([1.0, 0.0, 1.0])
    _, T, leg, _ = expected_command(p, v, c, x_r, v_r, a_r, mask, "demand", np.inf)
    np.testing.assert_allclose(cmd.leg_force, leg, rtol=0.0, atol=1e-11)


@pytest.mark.parametrize("binding", [False, True])
def test_leg_force_jacobian_in_3d_equals_finite_differences(binding: bool) -> None:
    for _ in range(10):
        p, v, c, x_r, v_r, a_r = case()
        free = VLIP(M, G, kp=KP, kd=KD, sagittal=False)
        size = float(np.linalg.norm(free.command(p, v, c, x_r, v_r, a_r).thrust))
        vlip = VLIP(
            M, G, kp=KP, kd=KD, sagittal=False, thrust_budget=0.5 * size if binding else np.inf
        )
        leg, jac = vlip.leg_force_jacobian(p, v, c, x_r, v_r, a_r)
        expected = central_differences(vlip, p, v, c, x_r, v_r, a_r)
        np.testing.assert_allclose(jac, expected, rtol=0.0, atol=1e-6 * np.abs(expected).max())


def test_on_the_leg_there_is_no_multiplier_and_a_zero_budget_is_no_thrust() -> None:
    """|r| = 0 (body over the centre of pressure): lambda = 0 and the thrust is the whole
    demand; a demand along the leg has no thrust part, so a zero budget leaves the leg the
    whole demand m (a - g)."""
    vlip = VLIP(M, G, kp=KP, kd=KD, sagittal=False)
    p = np.array([0.0, 0.0, 0.5])
    cmd = vlip.command(p, np.zeros(3), p, p + 0.01, np.zeros(3), np.zeros(3))
    assert cmd.lam == 0.0
    np.testing.assert_allclose(cmd.thrust, M * (0.01 * KP + [0.0, 0.0, G]), rtol=1e-12)
    none = VLIP(M, G, kp=KP, kd=KD, sagittal=False, thrust_budget=0.0)
    cmd = none.command(p, np.zeros(3), np.zeros(3), p, np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(cmd.thrust, 0.0)
    np.testing.assert_allclose(cmd.leg_force, [0.0, 0.0, M * G], rtol=1e-15)


def test_a_leg_of_squared_length_1e12_is_degenerate() -> None:
    """|r|^2 <= 1e-12 counts as no leg direction (lambda = 0, the thrust takes the demand)."""
    vlip = VLIP(M, G, kp=KP, kd=KD, sagittal=False)
    p, c = np.array([1e-6, 0.0, 0.5]), np.array([0.0, 0.0, 0.5])
    x_r = p + np.array([0.01, 0.01, 0.0])
    cmd = vlip.command(p, np.zeros(3), c, x_r, np.zeros(3), np.zeros(3))
    assert cmd.lam == 0.0
    np.testing.assert_allclose(
        cmd.thrust, M * np.array([0.01 * KP[0], 0.01 * KP[1], G]), rtol=1e-12
    )
    _, jac = vlip.leg_force_jacobian(p, np.zeros(3), c, x_r, np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(jac, 0.0)  # the thrust takes every change of the demand


def test_gains_in_any_precision_are_floats_and_constants_are_read_only() -> None:
    vlip = VLIP(
        M,
        G,
        kp=np.array([60, 40, 50]),
        kd=np.array([15, 10, 12], dtype=np.longdouble),
        sagittal=False,
    )
    assert vlip.kp.dtype == np.float64 and vlip.kd.dtype == np.float64
    for arr in (vlip.g, vlip.kp, vlip.kd, vlip.mask):
        with pytest.raises(ValueError):
            arr[0] = 1.0
    with pytest.raises(ValueError) as err:
        VLIP(M, G, thrust_from="legs")
    assert str(err.value) == "thrust_from = 'legs': 'demand' or 'feedforward'"
