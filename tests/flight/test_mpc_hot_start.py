"""The flight MPC's hot start (``FlightMPC(hot_start=True)``, the default): the warm start's
active set, where it meets the KKT conditions, is the QP's minimiser and the solver is not
called. Checked against the solver itself on the same ticks and against a second solver
(quadprog, an active-set method) on each tick's QP, on both ticks, with the box loose (no
bound held: every tick hot but where the reference runs out) and tight (bounds taken and
released along the flight: both kinds of tick)."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers
from test_flight_mpc import KNEE, hover_state

from harpy_control import RobotModel
from harpy_control.flight import mpc as flight_mpc
from harpy_control.flight.mpc import BallisticReference, FlightMPC
from harpy_control.flight.two_body_model import TwoBodyModel

TIGHT = (6.0, 45.0, 3.0)  # [N, N, N m]: the weight is 40 N; bounds taken and released
IMPLEMENTATIONS = [
    "python",
    pytest.param(
        "compiled",
        marks=pytest.mark.skipif(
            flight_mpc.MPC.error() is not None, reason="compiled MPC not built"
        ),
    ),
]


@pytest.fixture
def model() -> TwoBodyModel:
    return TwoBodyModel.from_robot(RobotModel.load(), KNEE)


def flight(mpc: FlightMPC, ticks: int = 150) -> list[tuple]:
    """A closed loop from a disturbed hover (RK4 at 0.5 ms, zero-order hold): each tick's
    result and QP ``(H, g)``."""
    tb = mpc.model
    x = hover_state(mpc, speed=0.9)
    x[5], x[7] = 0.5, 1.0  # rising, pitching
    ref = BallisticReference(tuple(tb.com(x[:4]) + [0.05, 0.0]), 0.9, 0.8)
    u = np.array([0.0, tb.gravity * (tb.m1 + tb.m2), 0.0])
    out = []
    for i in range(ticks):
        t = i * mpc.dt
        res = mpc.step(x, u, ref.horizon(t, mpc.dt, mpc.N))
        H, g = mpc.qp_matrices()
        out.append((res, H.copy(), g.copy()))
        u = res.u
        for _ in range(round(mpc.dt / 5e-4)):
            x = tb.rk4_step(x, u, 5e-4)
    return out


@pytest.mark.parametrize("backend", IMPLEMENTATIONS)
@pytest.mark.parametrize("u_max", [(25.0, 75.0, 20.0), TIGHT])
def test_the_hot_start_plans_what_the_solver_plans(model, backend, u_max) -> None:
    hot = flight(FlightMPC(model, u_max=u_max, backend=backend))
    cold = flight(FlightMPC(model, u_max=u_max, backend=backend, hot_start=False))
    kinds = [res.hot for res, _, _ in hot]
    assert not any(res.hot for res, _, _ in cold)
    # both kinds of tick: with the tight box the active set changes along the flight; with
    # the loose one it changes only where the reference runs out and the plan saturates
    assert 0.3 * len(kinds) < sum(kinds) < len(kinds)
    lower, upper = FlightMPC(model, u_max=u_max).bounds()
    for (ours, H, g), (theirs, _, _) in zip(hot, cold, strict=True):
        assert ours.status == theirs.status == "solved"
        np.testing.assert_allclose(ours.plan, theirs.plan, rtol=0, atol=1e-9)
        other = qpsolvers.solve_qp(H, g, lb=lower, ub=upper, solver="quadprog")
        np.testing.assert_allclose(ours.plan.ravel(), other, rtol=0, atol=1e-7)


def test_the_solver_is_called_exactly_where_the_hot_start_misses(model) -> None:
    """Each miss is one solve, a hot tick none; without the hot start every tick solves."""
    for hot_start in (True, False):
        mpc = FlightMPC(model, u_max=TIGHT, backend="python", hot_start=hot_start)
        calls: list[int] = []

        def counted(H, g, guess, solve=mpc.solver.solve, calls=calls):
            calls.append(1)
            return solve(H, g, guess)

        mpc.solver.solve = counted  # type: ignore[method-assign]
        ticks = flight(mpc)
        misses = sum(not res.hot for res, _, _ in ticks)
        assert len(calls) == misses
        assert 0 < misses < len(ticks) if hot_start else misses == len(ticks)


@pytest.mark.parametrize("backend", IMPLEMENTATIONS)
def test_a_hot_tick_is_the_minimiser_of_its_qp(model, backend) -> None:
    """A hot tick's plan meets the QP's KKT conditions: the gradient is zero on the free
    inputs, pushes each held one out of the box, and the plan is in the box."""
    mpc = FlightMPC(model, u_max=TIGHT, backend=backend)
    lower, upper = mpc.bounds()
    checked = 0
    for res, H, g in flight(mpc):
        if not res.hot:
            continue
        U = res.plan.ravel()
        gradient = H @ U + g
        at_lower, at_upper = U == lower, U == upper
        free = ~(at_lower | at_upper)
        assert np.all((lower <= U) & (U <= upper))
        assert np.abs(gradient[free]).max() < 1e-9 * max(1.0, np.abs(g).max())
        assert np.all(gradient[at_lower] >= 0.0) and np.all(gradient[at_upper] <= 0.0)
        checked += int(at_lower.any() or at_upper.any())
    assert checked > 10  # hot ticks with bounds held


@pytest.mark.skipif(flight_mpc.MPC.error() is not None, reason="compiled MPC not built")
def test_both_ticks_solve_the_same_ticks_hot_and_plan_alike(model) -> None:
    """The compiled tick and the Python one on the same states (the Python flight's): the
    same ticks solved by the hot start, the same plans to 1e-9."""
    python = FlightMPC(model, u_max=TIGHT, backend="python")
    compiled = FlightMPC(model, u_max=TIGHT, backend="compiled")
    tb = model
    x = hover_state(python, speed=0.9)
    x[5], x[7] = 0.5, 1.0
    ref = BallisticReference(tuple(tb.com(x[:4]) + [0.05, 0.0]), 0.9, 0.8)
    u = np.array([0.0, tb.gravity * (tb.m1 + tb.m2), 0.0])
    kinds = []
    for i in range(150):
        horizon = ref.horizon(i * python.dt, python.dt, python.N)
        ours, theirs = compiled.step(x, u, horizon), python.step(x, u, horizon)
        assert ours.hot == theirs.hot and ours.status == theirs.status == "solved"
        np.testing.assert_allclose(ours.plan, theirs.plan, rtol=0, atol=1e-9)
        kinds.append(ours.hot)
        u = theirs.u
        for _ in range(round(python.dt / 5e-4)):
            x = tb.rk4_step(x, u, 5e-4)
    assert 0 < sum(kinds) < len(kinds)
