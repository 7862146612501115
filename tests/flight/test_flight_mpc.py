"""The flight MPC (section III-C): its QP against other solvers, its model, its fallbacks, and
the closed loop on the two-body pendulum."""

from __future__ import annotations

import math

import numpy as np
import pytest
import qpsolvers

from harpy_control import RobotModel
from harpy_control.flight.mpc import BallisticReference, FlightMPC
from harpy_control.flight.two_body_model import TwoBodyModel

KNEE = 0.38  # flight knee angle [rad] (the jump controller's): nearly straight legs


@pytest.fixture
def model() -> TwoBodyModel:
    """The flight model, derived afresh for each test (a module-scoped one would be derived
    in the first test only, and the mutation tester would run only that test on a change
    to the derivation)."""
    return TwoBodyModel.from_robot(RobotModel.load(), KNEE)


def hover_state(mpc: FlightMPC, speed: float = 0.9, theta: float | None = None) -> np.ndarray:
    """Legs at the landing lean, torso at the balanced pitch (or ``theta``), moving forward."""
    x, _ = mpc.hover_state(height=0.7)
    if theta is not None:  # the legs keep their lean in the world
        x[2] += x[3] - theta
        x[3] = theta
    x[4] = speed
    return x


def fly(mpc: FlightMPC, x: np.ndarray, a: float, b: float, duration: float = 1.5):
    """Closed loop: the MPC at 1/dt, zero-order hold, RK4 at 0.5 ms on the nonlinear model.
    Returns the CoM errors [m], the states after each tick, and the statuses."""
    tb = mpc.model
    ref = BallisticReference(tuple(tb.com(x[:4])), a, b)
    u = np.array([0.0, tb.gravity * (tb.m1 + tb.m2), 0.0])
    errors, states, statuses = [], [], []
    sub = round(mpc.dt / 5e-4)
    for i in range(round(duration / mpc.dt)):
        t = i * mpc.dt
        res = mpc.step(
            x,
            u,
            lambda k, t=t: (ref.position(t + k * mpc.dt), ref.velocity(t + k * mpc.dt)),
        )
        u = res.u
        statuses.append(res.status)
        for _ in range(sub):
            x = tb.rk4_step(x, u, 5e-4)
        errors.append(np.linalg.norm(tb.com(x[:4]) - ref.position(t + mpc.dt)))
        states.append(x.copy())
    return np.array(errors), np.array(states), statuses


def test_ballistic_reference_integrates_its_rate() -> None:
    ref = BallisticReference((0.1, 0.7), a=0.9, b=0.8, period=1.5)
    dt = 1e-4
    p = np.array(ref.start)
    for k in range(int(1.5 / dt)):
        p = p + dt * ref.velocity(k * dt)
    np.testing.assert_allclose(ref.position(1.5), p, atol=1e-4)
    assert ref.position(0.75)[1] == pytest.approx(0.7 + ref.apex())
    assert ref.apex() == pytest.approx(0.8 * 1.5 / math.pi)


def test_hover_pitch_puts_the_com_under_the_thrust_point(model) -> None:
    mpc = FlightMPC(model)
    th = mpc.theta_h
    c = model.com(np.array([0.0, 0.0, -(th + mpc.psi0 + mpc.q_c), th]))
    assert abs(c[0]) < 1e-9 and c[1] < 0.0  # straight below the torso origin
    # the closed form for small offsets: sum of first moments about the torso origin is zero
    m1a1 = model.m1 * model.a1[1] + model.m2 * model.hip[1]
    lever = np.hypot(*model.a2)
    assert math.sin(th) * -m1a1 == pytest.approx(model.m2 * lever * math.sin(mpc.q_c), rel=1e-9)
    assert FlightMPC(model, q_c=0.0).theta_h == pytest.approx(0.0, abs=1e-12)
    for lean in np.radians([-30.0, -10.0, 10.0, 23.0]):  # each lean: the CoM hangs below
        th = mpc.hover_pitch(float(lean))
        c = model.com(np.array([0.0, 0.0, -(th + mpc.psi0 + lean), th]))
        assert abs(c[0]) < 1e-9 and c[1] < 0.0


@pytest.mark.parametrize("solver", ["quadprog", "daqp", "clarabel"])
def test_qp_solution_matches_another_solver(model, solver: str) -> None:
    if solver not in qpsolvers.available_solvers:
        pytest.skip(f"qpsolvers backend '{solver}' is not installed")
    mpc = FlightMPC(model)
    x = hover_state(mpc, speed=0.5)
    x[5] = 0.3
    ref = BallisticReference(tuple(model.com(x[:4]) + [0.05, 0.0]), 0.9, 0.8)
    u_prev = np.array([0.0, 40.0, 0.0])
    res = mpc.step(x, u_prev, lambda k: (ref.position(k * mpc.dt), ref.velocity(k * mpc.dt)))
    assert res.status == "solved"
    H, g = mpc.qp_matrices()
    lb, ub = mpc.bounds()
    other = qpsolvers.solve_qp(H, g, lb=lb, ub=ub, solver=solver)
    np.testing.assert_allclose(res.plan.ravel(), other, atol=1e-6)


def test_linearisation_predicts_one_step(model) -> None:
    """The discrete linear model matches RK4 on the nonlinear model over one 10 ms step, to
    its third-order remainder (measured: 3e-5 in positions and angles, 3.3e-3 in rates)."""
    mpc = FlightMPC(model)
    x = hover_state(mpc)
    x[6:] = (1.0, -0.5)
    u = np.array([2.0, 45.0, 0.5])
    Ad, Bd, cd = mpc._linearise(x, u)
    xn = x.copy()
    for _ in range(20):
        xn = model.rk4_step(xn, u, 5e-4)
    error = np.abs(Ad @ x + Bd @ u + cd - xn)
    assert error[:4].max() < 1e-3 and error[4:].max() < 1e-2


@pytest.mark.parametrize("tilt", [0.0, 0.5, -0.7])
def test_error_map_is_the_com_and_leg_lean_to_first_order(model, tilt: float) -> None:
    """About the hover and about tilted, swung states (where the CoM's height moves with
    the torso's pitch, which it does not at the balanced hover)."""
    mpc = FlightMPC(model)
    x = hover_state(mpc, theta=mpc.theta_h + tilt)
    x[2] += 0.8 * tilt
    E, e0 = mpc.error_map(x)
    dx = np.zeros(8)
    dx[2:4] = (0.01, -0.02)
    dx[6:] = (0.3, 0.1)
    e = E @ (x + dx) + e0
    np.testing.assert_allclose(e[:2], model.com(x[:4] + dx[:4]), atol=5e-4)  # O(dx^2)
    # and its first-order part is the CoM's central differences
    h = 1e-6
    for i in (2, 3):
        step = np.zeros(4)
        step[i] = h
        slope = (model.com(x[:4] + step) - model.com(x[:4] - step)) / (2 * h)
        np.testing.assert_allclose(E[:2, i], slope, atol=1e-8)
    assert e[2] == pytest.approx(-(x[2] + dx[2] + x[3] + dx[3] + mpc.psi0))
    assert e[6] == pytest.approx(-0.4) and e[7] == pytest.approx(0.1)


def test_a_spent_iteration_budget_applies_the_shifted_previous_plan(model) -> None:
    mpc = FlightMPC(model, max_iter=1, hot_start=False)
    x = hover_state(mpc)
    ref = BallisticReference((0.0, 0.7), 0.9, 0.8)
    mpc.plan = np.tile([1.0, 40.0, 0.0], (mpc.N, 1)) + np.arange(mpc.N)[:, None]
    res = mpc.step(x, np.array([0.0, 40.0, 0.0]), lambda k: (ref.position(0), ref.velocity(0)))
    assert res.status.startswith("failed") and "MAX_ITER" in res.status
    np.testing.assert_allclose(res.u, [2.0, 41.0, 1.0])  # what was planned for this tick
    np.testing.assert_allclose(res.plan[-1], res.plan[-2])


def test_a_late_solve_is_applied_and_flagged(model) -> None:
    """The wall clock never changes a plan: a solve over its deadline is flagged, not
    replaced (so a run's record does not depend on the machine's load)."""
    ref = BallisticReference((0.0, 0.7), 0.9, 0.8)
    plans = []
    for deadline in (0.0, 1e9):
        mpc = FlightMPC(model, deadline_us=deadline)
        x = hover_state(mpc)
        res = mpc.step(x, np.array([0.0, 40.0, 0.0]), lambda k: (ref.position(0), ref.velocity(0)))
        assert res.status == "solved" and res.late == (deadline == 0.0)
        plans.append(res.plan)
    np.testing.assert_array_equal(plans[0], plans[1])


def test_closed_loop_tracks_the_ballistic_reference(model) -> None:
    """From take-off at the reference's speed, legs at the landing lean: the whole jump
    (a = 0.9, b = 0.8, 1.5 s) on the nonlinear two-body model. Measured: RMS CoM error
    0.4 mm, largest 0.9 mm; the legs and torso stay within 0.01 deg of their targets."""
    # no wall-clock deadline: every solve must succeed however loaded the machine is (the
    # deadline's fallback has its own test; solve times are the bench's)
    mpc = FlightMPC(model, deadline_us=math.inf)
    errors, states, statuses = fly(mpc, hover_state(mpc), 0.9, 0.8)
    assert set(statuses) == {"solved"}
    rms = float(np.sqrt(np.mean(errors**2)))
    assert rms < 0.005 and errors.max() < 0.01
    lean = -(states[:, 2] + states[:, 3] + mpc.psi0)
    assert np.abs(lean - mpc.q_c).max() < math.radians(1.0)
    assert np.abs(states[:, 3] - mpc.theta_h).max() < math.radians(2.0)


def test_closed_loop_brings_the_torso_to_its_balanced_pitch(model) -> None:
    """Take-off with the torso 15 deg short of its balanced pitch (second jump, a = 1.2,
    b = 0.3): the MPC swings it there and keeps the reference. Measured: RMS 2.0 cm, largest
    2.8 cm, overshoot 2.7 deg. (From 40 deg off, upright, the linearisation is too far from
    the flight and the RMS error is 0.42 m: take-off must start near the balanced pitch,
    which is why the jump controller crouches into it on the ground.)"""
    mpc = FlightMPC(model)
    theta0 = mpc.theta_h - math.radians(15.0)
    errors, states, _ = fly(mpc, hover_state(mpc, speed=1.2, theta=theta0), 1.2, 0.3)
    rms = float(np.sqrt(np.mean(errors**2)))
    assert rms < 0.04
    assert abs(states[-1, 3] - mpc.theta_h) < math.radians(1.0)
    assert np.abs(states[:, 3]).max() < mpc.theta_h + math.radians(5.0)


def test_paper_cost_alone_cannot_fly_this_robot(model) -> None:
    """The paper's cost (positions and hip angle only, no terminal cost) on the same jump
    from an upright torso: the torso spins (measured: 469 deg) and the RMS error is 0.38 m.
    This is why the cost has the extra rows (see the module docstring)."""
    mpc = FlightMPC(model, w_extra=(0.0, 0.0, 0.0, 0.0, 0.0), terminal=False)
    _, states, _ = fly(mpc, hover_state(mpc, theta=0.0), 0.9, 0.8)
    assert np.abs(states[:, 3]).max() > math.radians(90.0)


def test_hover_input_holds_the_balanced_hover(model) -> None:
    mpc = FlightMPC(model)
    x, u = mpc.hover_state()
    np.testing.assert_allclose(model.derivative(x, u), 0.0, atol=1e-9)
    assert u[1] == pytest.approx(model.gravity * (model.m1 + model.m2))


def test_flight_reference_is_smooth_and_its_rates_are_its_derivatives() -> None:
    from harpy_control.flight.jump_planner import FlightReference

    ref = FlightReference((0.2, 0.6), 0.9, 0.8)
    h = 1e-5
    for t in np.linspace(0.0, ref.duration - 1e-3, 400):
        p, v, a = ref.state(t)
        p2, v2, _ = ref.state(t + h)
        np.testing.assert_allclose((p2 - p) / h, v, atol=1e-3)
        np.testing.assert_allclose((v2 - v) / h, a, atol=2e-3)
    for edge in (ref.t_takeoff, ref.period - ref.t_landing):
        before, after = ref.state(edge - 1e-9), ref.state(edge + 1e-9)
        np.testing.assert_allclose(before[0], after[0], atol=1e-6)  # position
        np.testing.assert_allclose(before[1], after[1], atol=1e-6)  # velocity
        # acceleration: continuous forward; upward, the paper's reference itself starts and
        # ends with b w = 3.35 m/s^2, a step the hanging robot takes through its thrust
        assert before[2][0] == pytest.approx(after[2][0], abs=1e-6)
    p0, v0, _ = ref.state(0.0)
    np.testing.assert_allclose(v0, 0.0, atol=1e-12)
    _, vb, _ = ref.state(ref.t_takeoff + 0.3)
    assert vb[0] == pytest.approx(0.9)
    p_end, v_end, a_end = ref.state(ref.duration)
    np.testing.assert_allclose(v_end, 0.0, atol=1e-9)
    assert p_end[1] == pytest.approx(0.6 - ref.sink)
    assert ref.phase(0.1) == "takeoff" and ref.phase(1.0) == "ballistic"
    assert ref.phase(ref.duration - 0.1) == "landing" and ref.phase(ref.duration + 1) == "done"


def test_smoothstep_integral_and_derivatives_are_consistent() -> None:
    from harpy_control.numerics.profiles import smoothstep

    h = 1e-6
    for u in np.linspace(0.01, 0.99, 25):
        F, f, df, ddf = smoothstep(u)
        F2, f2, df2, _ = smoothstep(u + h)
        assert (F2 - F) / h == pytest.approx(f, abs=1e-5)
        assert (f2 - f) / h == pytest.approx(df, abs=1e-5)
        assert (df2 - df) / h == pytest.approx(ddf, abs=1e-4)
    assert smoothstep(0.0)[1:] == (0.0, 0.0, 0.0) and smoothstep(1.0)[:2] == (0.5, 1.0)
    assert smoothstep(1.0)[2:] == (0.0, 0.0)


def test_structured_linearisation_equals_plain_finite_differences(model) -> None:
    """The exact input and rate Jacobians and the two configuration differences equal a
    finite difference of every state and input (central, 1e-6)."""
    mpc = FlightMPC(model)
    x = hover_state(mpc)
    x[4:] = (0.7, -0.3, 1.1, -0.6)
    u = np.array([3.0, 44.0, -0.8])
    Ad, Bd, cd = mpc._linearise(x, u)
    h = 1e-6
    f = model.derivative
    A = np.column_stack([(f(x + h * e, u) - f(x - h * e, u)) / (2 * h) for e in np.eye(8)])
    B = np.column_stack([(f(x, u + h * e) - f(x, u - h * e)) / (2 * h) for e in np.eye(3)])
    dt = mpc.dt
    np.testing.assert_allclose(Ad, np.eye(8) + dt * A + 0.5 * dt * dt * A @ A, atol=1e-7)
    np.testing.assert_allclose(Bd, dt * B + 0.5 * dt * dt * A @ B, atol=1e-9)
    f0 = f(x, u)
    c = dt * f0 + 0.5 * dt * dt * A @ f0 - Ad @ x - Bd @ u + x
    np.testing.assert_allclose(cd, c, atol=1e-7)
    dx, dz, lx, lz, tx, tz = model.com_lever(float(x[2]), float(x[3]))
    Jfd = np.column_stack(
        [(model.com(x[:4] + h * e) - model.com(x[:4] - h * e)) / (2 * h) for e in np.eye(4)]
    )
    np.testing.assert_allclose([[1.0, 0.0, lx, tx], [0.0, 1.0, lz, tz]], Jfd, atol=1e-9)
    np.testing.assert_allclose(x[:2] + (dx, dz), model.com(x[:4]), atol=1e-15)


def hand_targets(mpc: FlightMPC, c_ref, v_ref, a_ref) -> np.ndarray:
    """The error-space targets from their definition, step by step: the CoM reference, the
    legs' lean ``q_c`` and the torso's ``theta_h`` tilted rigidly by ``d = atan(a_x / (g +
    a_z))`` (legs back, nose down), the tilt's rate by forward differences over the MPC's
    step (held after the horizon), ``phi' = -theta'`` for a rigid tilt."""
    rows = []
    g = mpc.model.gravity
    tilts = [math.atan2(ax, g + az) for ax, az in a_ref]
    for k, (c, v, d) in enumerate(zip(c_ref, v_ref, tilts, strict=True)):
        rate = (tilts[k + 1] - d) / mpc.dt if k + 1 < len(tilts) else 0.0
        rows.append([c[0], c[1], mpc.q_c - d, mpc.theta_h + d, v[0], v[1], -rate, rate])
    return np.array(rows)


def test_targets_are_the_hand_computed_tilts(model) -> None:
    """Accelerations whose tilts are 0, 45, 60 and 30 degrees (``a_x = g tan d``, and one
    with ``a_z = g``: ``atan(g / 2g)``): the attitude targets and their rates by hand."""
    mpc = FlightMPC(model, horizon=5)
    g = model.gravity
    a = np.array(
        [[0.0, 0.0], [g, 0.0], [g * math.sqrt(3.0), 0.0], [g / math.sqrt(3.0), 0.0], [2.0 * g, g]]
    )
    d = np.array([0.0, math.pi / 4, math.pi / 3, math.pi / 6, math.atan(1.0)])
    c = np.arange(10.0).reshape(5, 2)
    v = -np.arange(10.0).reshape(5, 2)
    goal = mpc.targets(c, v, a)
    np.testing.assert_array_equal(goal[:, :2], c)
    np.testing.assert_array_equal(goal[:, 4:6], v)
    np.testing.assert_allclose(goal[:, 2], mpc.q_c - d, atol=1e-15)
    np.testing.assert_allclose(goal[:, 3], mpc.theta_h + d, atol=1e-15)
    rates = np.array([math.pi / 4, math.pi / 12, -math.pi / 6, math.pi / 12, 0.0]) / mpc.dt
    np.testing.assert_allclose(goal[:, 7], rates, rtol=1e-12, atol=1e-9)  # theta'
    np.testing.assert_allclose(goal[:, 6], -rates, rtol=1e-12, atol=1e-9)  # phi' = -theta'
    np.testing.assert_allclose(goal, hand_targets(mpc, c, v, a), atol=1e-9)
    # without accelerations: the balanced posture, at rest
    still = mpc.targets(c, v)
    np.testing.assert_array_equal(still[:, 2:4], [[mpc.q_c, mpc.theta_h]] * 5)
    np.testing.assert_array_equal(still[:, 6:], 0.0)


@pytest.mark.parametrize(("light", "terminal"), [(False, True), (True, True), (False, False)])
@pytest.mark.parametrize("horizon", [1, 2, 3, 5, 10, 13])
def test_condensed_qp_is_the_cost_along_the_linear_prediction(
    model, horizon: int, light: bool, terminal: bool
) -> None:
    """H and g (unit-scaled) equal the cost's quadratic form built plainly: the prediction
    stepped through (Ad, Bd, cd) one input at a time, the error map applied per step, W on
    every error and P_e on the last, W_u on the input changes. The horizons exercise every
    pattern of the doubled propagation and of the Toeplitz gather; ``light`` weights keep
    every entry of H below 1, where the unit scale leaves it as it is."""
    from harpy_control.flight.jump_planner import FlightReference

    light_weights = {"scale": 1e-7, "w_u": (1e-4, 1e-4, 1e-4)} if light else {}
    mpc = FlightMPC(model, horizon=horizon, terminal=terminal, **light_weights)
    N, n = mpc.N, 3 * mpc.N
    x = hover_state(mpc)
    x[4:] = (0.9, 0.2, 0.5, -0.3)
    u_prev = np.array([1.0, 40.0, 0.2])
    reference = FlightReference(
        tuple(model.com(x[:4]) + [0.02, 0.01]), 0.9, 0.8, t_takeoff=0.6, t_landing=0.6
    )
    horizon_ref = reference.horizon(0.4, mpc.dt, N)  # take-off: the targets tilt
    mpc.step(x, u_prev, horizon_ref)
    H, g = mpc.qp_matrices()

    Ad, Bd, cd = mpc._linearise(x, u_prev)
    E, e0 = mpc.error_map(x)
    goal = hand_targets(mpc, *horizon_ref)
    Gam = np.zeros((8 * N, n))
    for j in range(N):  # the response of every error to each input
        for i in range(3):
            xs = np.zeros(8)
            for k in range(j, N):
                xs = Ad @ xs + (Bd[:, i] if k == j else 0.0)
                Gam[8 * k : 8 * k + 8, 3 * j + i] = E @ xs
    rhs = np.zeros(8 * N)  # the errors with U = 0
    xs = x.copy()
    for k in range(N):
        xs = Ad @ xs + cd
        rhs[8 * k : 8 * k + 8] = E @ xs + e0 - goal[k]
    W = np.kron(np.eye(N), np.diag(mpc.w))
    if terminal:
        W[-8:, -8:] += mpc._terminal_cost()
    else:
        assert mpc._P is None
    D = np.eye(n) - np.eye(n, k=-3)
    Wu = np.diag(np.tile(mpc.w_u, N))
    H_ref = Gam.T @ W @ Gam + D.T @ Wu @ D
    g_ref = Gam.T @ W @ rhs
    g_ref[:3] -= mpc.w_u * u_prev
    scale = 1.0 / max(1.0, np.abs(H_ref).max())
    assert (scale == 1.0) == light
    assert np.array_equal(H, H.T)
    np.testing.assert_allclose(H, scale * H_ref, atol=1e-12)
    np.testing.assert_allclose(g, scale * g_ref, atol=1e-10 * np.abs(scale * g_ref).max())


def test_block_inverse_of_the_mass_matrix(model) -> None:
    """The linearisation's closed-form inverse of M_dp (by its 2x2 Schur complement) against
    LAPACK's, over configurations well beyond the flight's."""
    from harpy_control.flight.mpc import _inverse_mass

    rng = np.random.default_rng(5)
    for q, th in rng.uniform(-math.pi, math.pi, size=(50, 2)):
        M = model.mass_matrix(np.array([0.0, 0.0, q, th]))
        np.testing.assert_allclose(_inverse_mass(M), np.linalg.inv(M), rtol=1e-12, atol=1e-12)


def test_ballistic_horizon_is_the_closed_form_at_each_step() -> None:
    """``x = x0 + a t``, ``z = z0 + b (1 - cos(w t)) / w``, ``w = 2 pi / T``, at ``t + k dt``
    for ``k = 1..n``; the rates ``(a, b sin(w t))``. Hand values at the quarter periods."""
    ref = BallisticReference((0.3, 0.7), 0.9, 0.8, period=1.2)
    pos, vel = ref.horizon(0.0, 0.3, 4)  # t = T/4, T/2, 3T/4, T
    w = 2.0 * math.pi / 1.2
    np.testing.assert_allclose(pos[:, 0], 0.3 + 0.9 * np.array([0.3, 0.6, 0.9, 1.2]))
    np.testing.assert_allclose(pos[:, 1], 0.7 + 0.8 / w * np.array([1.0, 2.0, 1.0, 0.0]))
    np.testing.assert_allclose(vel[:, 0], 0.9)
    np.testing.assert_allclose(vel[:, 1], 0.8 * np.array([1.0, 0.0, -1.0, 0.0]), atol=1e-12)
    assert ref.apex() == pytest.approx(2.0 * 0.8 / w)  # the top, at T/2
    pos, vel = ref.horizon(0.05, 0.01, 7)
    assert pos.shape == vel.shape == (7, 2)
    for k in range(7):
        t = 0.05 + 0.01 * (k + 1)
        np.testing.assert_allclose(pos[k], ref.position(t), rtol=1e-14)
        np.testing.assert_allclose(vel[k], ref.velocity(t), rtol=1e-14)


def _one_tick(mpc: FlightMPC, model: TwoBodyModel):
    x = hover_state(mpc, speed=0.5)
    x[5] = 0.3
    ref = BallisticReference(tuple(model.com(x[:4]) + [0.05, 0.0]), 0.9, 0.8)
    u_prev = np.array([0.0, 40.0, 0.0])
    return mpc.step(x, u_prev, lambda k: (ref.position(k * mpc.dt), ref.velocity(k * mpc.dt)))


@pytest.mark.parametrize("solver", ["daqp", "quadprog", "osqp", "clarabel"])
def test_the_mpc_solver_is_chosen_by_name_and_plans_the_same(model, solver: str) -> None:
    """``FlightMPC(solver=...)`` by qpsolvers name: the same plan as ProxQP's (a second
    solver of the same QP), and over a whole closed-loop flight the same track."""
    if solver not in qpsolvers.available_solvers:
        pytest.skip(f"qpsolvers backend '{solver}' is not installed")
    # no hot start: every QP goes to the solver
    ours = _one_tick(FlightMPC(model, hot_start=False), model)
    other_mpc = FlightMPC(model, solver=solver, hot_start=False)
    assert other_mpc.solver.name == solver
    other = _one_tick(other_mpc, model)
    assert ours.status == other.status == "solved" and not ours.hot and not other.hot
    np.testing.assert_allclose(other.plan, ours.plan, atol=1e-5)
    assert np.abs(ours.plan).max() > 1.0  # a plan that does something
    errors, _, statuses = fly(
        FlightMPC(model, solver=solver, deadline_us=math.inf, hot_start=False),
        hover_state(other_mpc), 0.9, 0.8, duration=0.3,
    )  # fmt: skip
    base, _, _ = fly(FlightMPC(model, deadline_us=math.inf, hot_start=False),
                     hover_state(other_mpc), 0.9, 0.8, duration=0.3)  # fmt: skip
    assert set(statuses) == {"solved"}
    np.testing.assert_allclose(errors, base, atol=1e-6)


def test_an_unknown_or_uninstalled_solver_is_refused_with_the_installed_ones(model) -> None:
    from harpy_control.exceptions import ScenarioError
    from harpy_control.flight.qp_solvers import _known_backends

    listed = ", ".join(sorted(qpsolvers.available_solvers))
    with pytest.raises(ScenarioError, match="'nope' is not a qpsolvers solver name") as refused:
        FlightMPC(model, solver="nope")
    assert str(refused.value).endswith(f"; installed: {listed}") and "proxqp" in listed
    # real qpsolvers backends (commercial: never installed by this package's extras)
    for missing in sorted({"gurobi", "mosek"} - set(qpsolvers.available_solvers)):
        with pytest.raises(
            ScenarioError, match=f"'{missing}' is a qpsolvers backend not installed here"
        ):
            FlightMPC(model, solver=missing)
    assert {"gurobi", "mosek", "osqp", "daqp", "proxqp"} <= _known_backends()


def test_a_qpsolvers_solver_that_spends_its_budget_applies_the_shifted_plan(model) -> None:
    """Clarabel (an interior-point method) cannot finish in one iteration: the tick says so
    and applies what was planned for it, as for ProxQP's spent budget."""
    if "clarabel" not in qpsolvers.available_solvers:
        pytest.skip("qpsolvers backend 'clarabel' is not installed")
    mpc = FlightMPC(model, solver="clarabel", max_iter=1, hot_start=False)
    mpc.plan = np.tile([1.0, 40.0, 0.0], (mpc.N, 1)) + np.arange(mpc.N)[:, None]
    res = _one_tick(mpc, model)
    assert res.status.startswith("failed")
    np.testing.assert_allclose(res.u, [2.0, 41.0, 1.0])
    np.testing.assert_allclose(res.plan[-1], res.plan[-2])


def test_an_unknown_solver_on_the_command_lines_is_one_line_and_exit_2(capsys) -> None:
    from bench import bench_mpc
    from sim import cli

    with pytest.raises(SystemExit) as stop:
        bench_mpc.parse(["--solvers", "proxqp,nope"])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "'nope'" in err and "installed: " in err
    jump = 'supervisor.jump={mpc = {solver = "nope"}}'
    assert cli.main(["run", "paper", "--duration", "0.01", "--no-progress", "--param", jump]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "'nope' is not a qpsolvers solver name" in err


def test_the_cruise_weights_track_an_eased_flight_closer_than_the_landings(model) -> None:
    """Why the jump flies a cruise MPC (``harpy_control/flight/jump_params.py``,
    ``DEFAULT_CRUISE_MPC``): on the nonlinear two-body model, from the balanced hover at
    rest, a 1.5 s flight eased to 1.68 m/s over half of it each way, at the MPC's bounds of
    ``paper``. Measured: 7.3 cm RMS with the landing's (the paper's) weights, 3.8 cm with the
    cruise ones (the CoM weighed 20, the legs' lean 0.2)."""
    from harpy_control.flight.jump_params import DEFAULT_CRUISE_MPC
    from harpy_control.flight.jump_planner import FlightReference

    def rms(**weights) -> float:
        mpc = FlightMPC(model, deadline_us=math.inf, u_max=(35.0, 75.0, 20.0), **weights)
        x, _ = mpc.hover_state(height=0.63)
        ref = FlightReference(tuple(model.com(x[:4])), 1.68, 0.8, 1.5, 0.75, 0.75)
        u = np.array([0.0, model.gravity * (model.m1 + model.m2), 0.0])
        errors = []
        for i in range(round(ref.period / mpc.dt)):
            t = i * mpc.dt
            u = mpc.step(x, u, ref.horizon(t, mpc.dt, mpc.N)).u
            for _ in range(round(mpc.dt / 5e-4)):
                x = model.rk4_step(x, u, 5e-4)
            errors.append(np.linalg.norm(model.com(x[:4]) - ref.state(t + mpc.dt)[0]))
        return float(np.sqrt(np.mean(np.square(errors))))

    landing, cruise = rms(), rms(**DEFAULT_CRUISE_MPC)
    assert cruise <= 0.04 and landing >= 0.06, (landing, cruise)
    assert cruise <= 0.6 * landing
