"""The flight MPC's QP (section III-C): its solution against other solvers, its model, its
fallbacks."""

from __future__ import annotations

import math

import numpy as np
import pytest
import qpsolvers

from harpy_control import HarpyModel
from harpy_control.flight_mpc import BallisticReference, FlightMPC
from harpy_control.two_body_model import TwoBodyModel


@pytest.fixture(scope="module")
def mpc():
    return FlightMPC(TwoBodyModel.from_robot(HarpyModel.load(), 1.26))


def take_off_state(mpc: FlightMPC) -> np.ndarray:
    x = np.zeros(8)
    x[1] = 0.7
    x[2] = -(mpc.psi0 + mpc.q_c)  # legs already at the landing lean
    x[4:6] = (0.5, 0.3)
    return x


def test_ballistic_reference_integrates_its_rate() -> None:
    ref = BallisticReference((0.1, 0.7), a=0.9, b=0.8, period=1.5)
    dt = 1e-4
    p = np.array(ref.start)
    for k in range(int(1.5 / dt)):
        p = p + dt * np.array([0.9, 0.8 * math.sin(2 * math.pi * k * dt / 1.5)])
    np.testing.assert_allclose(ref.position(1.5), p, atol=1e-4)
    assert ref.position(0.75)[1] == pytest.approx(0.7 + 0.8 * 1.5 / math.pi)  # apex


@pytest.mark.parametrize("solver", ["quadprog", "daqp", "clarabel"])
def test_qp_solution_matches_another_solver(mpc, solver: str) -> None:
    if solver not in qpsolvers.available_solvers:
        pytest.skip(f"qpsolvers backend '{solver}' is not installed")
    x = take_off_state(mpc)
    ref = BallisticReference((0.0, 0.7), 0.9, 0.8)
    u_prev = np.array([0.0, 40.0, 0.0])
    res = mpc.step(x, u_prev, lambda k: ref.position(k * mpc.dt) + np.array([0.05, 0.0]))
    assert res.status == "solved"
    H, g = mpc.qp_matrices()
    other = qpsolvers.solve_qp(H, g, lb=mpc._lower, ub=mpc._upper, solver=solver)
    np.testing.assert_allclose(res.plan.ravel(), other, atol=1e-6)


def test_linearisation_predicts_one_step(mpc) -> None:
    """The discrete linear model matches RK4 on the nonlinear model over one 10 ms step, to
    its third-order remainder (measured: 3e-5 in positions and angles, 3.3e-3 in rates)."""
    tb = mpc.model
    x = take_off_state(mpc)
    x[6:] = (1.0, -0.5)
    u = np.array([2.0, 45.0, 0.5])
    Ad, Bd, cd = mpc._linearise(x, u)
    h, xn = 5e-4, x.copy()
    for _ in range(20):
        k1 = tb.derivative(xn, u)
        k2 = tb.derivative(xn + h / 2 * k1, u)
        k3 = tb.derivative(xn + h / 2 * k2, u)
        k4 = tb.derivative(xn + h * k3, u)
        xn = xn + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    error = np.abs(Ad @ x + Bd @ u + cd - xn)
    assert error[:4].max() < 1e-3 and error[4:].max() < 1e-2


def test_a_missed_deadline_applies_the_shifted_previous_plan() -> None:
    mpc = FlightMPC(TwoBodyModel.from_robot(HarpyModel.load(), 1.26), deadline_us=0.0)
    x = take_off_state(mpc)
    ref = BallisticReference((0.0, 0.7), 0.9, 0.8)
    mpc.plan = np.tile([1.0, 40.0, 0.0], (mpc.N, 1)) + np.arange(mpc.N)[:, None]
    res = mpc.step(x, np.array([0.0, 40.0, 0.0]), lambda k: ref.position(k * mpc.dt))
    assert res.status == "deadline"
    np.testing.assert_allclose(res.u, [2.0, 41.0, 1.0])  # what was planned for this tick
    np.testing.assert_allclose(res.plan[-1], res.plan[-2])
