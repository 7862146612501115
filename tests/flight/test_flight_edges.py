"""The flight stack's edges, each against an independent reference: the jump's flight
reference at its start and its phase boundaries, its horizon (its own states one by
one), the two-body model's RK4 order and CoM lever on a body with every offset non-zero
(finite differences of its CoM), the QP solvers' box (closed-form box QPs) and refusals,
and what an MPC tick reports."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harpy_control import RobotModel
from harpy_control.flight.jump_planner import FlightReference
from harpy_control.flight.mpc import BallisticReference, FlightMPC
from harpy_control.flight.qp_solvers import make_qp_solver
from harpy_control.flight.two_body_model import TwoBodyModel

REF = FlightReference((0.3, 0.7), 0.9, 0.8, period=1.5, t_takeoff=0.6, t_landing=0.5)

#: a two-body model with every lever off the axes (Harpy's torso CoM and hip sit on the
#: torso's vertical axis, where a sign error in their x terms would vanish)
SKEWED = TwoBodyModel(
    m1=3.0, m2=1.1, a1=np.array([0.03, 0.05]), hip=np.array([0.02, -0.1]),
    a2=np.array([0.04, -0.25]), I1=0.03, I2=0.02, knee=0.4, gravity=9.81,
)  # fmt: skip


# ---------------------------------------------------------------- the jump reference
def test_the_reference_starts_at_its_start_at_rest() -> None:
    np.testing.assert_array_equal(REF.state(0.0)[0], [0.3, 0.7])
    np.testing.assert_array_equal(REF.state(0.0)[1], [0.0, 0.0])


def test_each_phase_begins_at_its_boundary() -> None:
    """The boundaries belong to the phase they start: the ballistic phase at
    ``t_takeoff``, the landing at ``period - t_landing``, and the end at ``period``."""
    start = REF.t_takeoff
    end = REF.period - REF.t_landing
    assert REF.phase(start - 1e-12) == "takeoff" and REF.phase(start) == "ballistic"
    assert REF.phase(end - 1e-12) == "ballistic" and REF.phase(end) == "landing"
    assert REF.phase(REF.duration - 1e-12) == "landing" and REF.phase(REF.duration) == "done"


def test_the_horizon_is_the_reference_one_step_after_another() -> None:
    for t in (0.0, 0.55, 1.3, 2.45, 3.0):
        c, v, a = REF.horizon(t, 0.01, 7)
        assert c.shape == v.shape == a.shape == (7, 2)
        for k in range(7):
            p_k, v_k, a_k = REF.state(t + (k + 1) * 0.01)
            np.testing.assert_array_equal(c[k], p_k)
            np.testing.assert_array_equal(v[k], v_k)
            np.testing.assert_array_equal(a[k], a_k)


@pytest.mark.parametrize("name", ["period", "t_takeoff", "t_landing"])
@pytest.mark.parametrize("value", [0.0, -0.1, math.nan])
def test_a_phase_without_duration_is_refused(name: str, value: float) -> None:
    with pytest.raises(ValueError, match="period, t_takeoff, t_landing must be positive"):
        FlightReference((0.0, 0.7), 0.9, 0.8, **{name: value})


# ---------------------------------------------------------------- the two-body model
def test_the_com_lever_is_the_com_and_its_derivatives() -> None:
    """``com_lever``: the CoM from the torso origin and its partial derivatives in ``q`` and
    ``theta``, against :meth:`TwoBodyModel.com` and its central differences."""
    rng = np.random.default_rng(11)
    h = 1e-6
    for _ in range(8):
        x, z, q, th = rng.normal(size=2).tolist() + rng.uniform(-1.5, 1.5, 2).tolist()
        dx, dz, lx, lz, tx, tz = SKEWED.com_lever(q, th)
        np.testing.assert_allclose(SKEWED.com(np.array([x, z, q, th])), [x + dx, z + dz],
                                   atol=1e-14)  # fmt: skip

        def com(q_: float, th_: float, x=x, z=z) -> np.ndarray:
            return SKEWED.com(np.array([x, z, q_, th_]))

        d_q = (com(q + h, th) - com(q - h, th)) / (2 * h)
        d_th = (com(q, th + h) - com(q, th - h)) / (2 * h)
        np.testing.assert_allclose([lx, lz], d_q, atol=1e-9)
        np.testing.assert_allclose([tx, tz], d_th, atol=1e-9)


def test_the_two_body_rk4_step_is_fourth_order() -> None:
    """Halving the step divides the error of a 0.4 s swinging flight by 16 (a stage
    evaluated at the wrong point, or with the wrong sign, costs the order)."""
    x0 = np.array([0.0, 0.8, 0.6, -0.3, 0.5, 1.0, 2.0, -1.5])
    u = np.array([1.0, 30.0, 0.4])

    def fly(h: float) -> np.ndarray:
        x = x0.copy()
        for _ in range(int(round(0.4 / h))):
            x = SKEWED.rk4_step(x, u, h)
        return x

    reference = fly(1e-4)
    errors = [np.linalg.norm(fly(h) - reference) for h in (0.02, 0.01, 0.005)]
    assert [errors[0] / errors[1], errors[1] / errors[2]] == pytest.approx([16.0, 16.0], rel=0.15)


# ---------------------------------------------------------------- the QP solvers
BOX = np.array([-1.0, -2.0, -0.5, -1.0]), np.array([1.0, 2.0, 0.5, 1.0])


@pytest.mark.parametrize("solver", ["proxqp", "daqp", "quadprog"])
def test_each_solver_keeps_its_box(solver: str) -> None:
    """A diagonal QP's minimiser is its unconstrained one clipped to the box: with every
    bound active in turn, lower and upper."""
    pytest.importorskip(solver if solver != "proxqp" else "proxsuite")
    lower, upper = BOX
    qp = make_qp_solver(solver, lower, upper, 200)
    H = np.diag([1.0, 2.0, 0.5, 4.0])
    for g in (np.array([5.0, -9.0, 0.1, 8.0]), np.array([-5.0, 9.0, -1.0, -8.0])):
        solution = qp.solve(H, g, np.zeros(4))
        assert solution.status == "solved"
        np.testing.assert_allclose(solution.x, np.clip(-g / np.diag(H), lower, upper),
                                   atol=1e-7)  # fmt: skip


def test_a_solver_that_refuses_says_why_in_one_line() -> None:
    pytest.importorskip("quadprog")
    lower, upper = BOX
    refused = make_qp_solver("quadprog", lower, upper, 200).solve(
        -np.eye(4), np.ones(4), np.zeros(4)
    )
    assert refused.x is None
    assert refused.status.startswith("failed (ProblemError: ") and "\n" not in refused.status
    assert "positive definite" in refused.status


def test_proxqp_updates_the_same_problem_after_a_reset() -> None:
    """A reset forgets the problem (a new flight): the next solve is of the new QP, and so
    is the one after it (updated in place)."""
    lower, upper = BOX
    qp = make_qp_solver("proxqp", lower, upper, 200)
    H = np.eye(4)
    for g in (np.full(4, 0.2), np.full(4, -0.3)):
        qp.reset()
        for scale in (1.0, 2.0):
            np.testing.assert_allclose(qp.solve(scale * H, g, np.zeros(4)).x, -g / scale,
                                       atol=1e-9)  # fmt: skip


# ---------------------------------------------------------------- a tick's report
@pytest.fixture
def mpc() -> FlightMPC:
    return FlightMPC(TwoBodyModel.from_robot(RobotModel.load(), 0.38))


def test_a_tick_reports_its_times_and_a_plan_nobody_can_change(mpc: FlightMPC) -> None:
    x, u = mpc.hover_state(height=0.7)
    ref = BallisticReference(tuple(mpc.model.com(x[:4])), 0.9, 0.8)
    res = mpc.step(x, u, ref.horizon(0.0, mpc.dt, mpc.N))
    assert isinstance(res.solve_us, float) and isinstance(res.tick_us, float)
    # a tick takes more than a microsecond and less than a minute, its solve no longer
    assert 1.0 < res.solve_us <= res.tick_us < 6e7
    assert not res.plan.flags.writeable and res.plan is mpc.plan
    with pytest.raises(ValueError):
        res.plan[0, 0] = 1.0
    res.u[0] += 1.0  # the applied input is the caller's copy
    assert mpc.plan[0, 0] != res.u[0]


def test_the_qp_is_asked_for_only_after_a_tick(mpc: FlightMPC) -> None:
    with pytest.raises(RuntimeError, match=r"^FlightMPC.qp_matrices: no tick has run yet$"):
        mpc.qp_matrices()


@pytest.mark.parametrize(("horizon", "dt"), [(0, 0.01), (-2, 0.01), (10, 0.0), (10, -0.01)])
def test_an_mpc_without_a_horizon_or_a_step_is_refused(horizon: int, dt: float) -> None:
    model = TwoBodyModel.from_robot(RobotModel.load(), 0.38)
    with pytest.raises(ValueError, match=f"horizon >= 1 and dt > 0, got {horizon}, {dt}"):
        FlightMPC(model, horizon=horizon, dt=dt)


def test_the_hover_state_hangs_at_its_height_balanced(mpc: FlightMPC) -> None:
    """The balanced hover: the torso origin at ``height``, the legs at the landing lean,
    the torso at the balanced pitch, at rest; its input holds it (no acceleration)."""
    for height in (0.7, 1.3):
        x, u = mpc.hover_state(height=height)
        np.testing.assert_array_equal(x[[0, 1]], [0.0, height])
        assert x[3] == mpc.theta_h and x[2] == -(mpc.psi0 + mpc.q_c) - mpc.theta_h
        np.testing.assert_array_equal(x[4:], 0.0)
        np.testing.assert_allclose(mpc.model.acceleration(x[:4], x[4:], u), 0.0, atol=1e-12)
    np.testing.assert_array_equal(mpc.hover_state()[0][1], 1.0)


# ---------------------------------------------------------------- the polished minimiser
def random_box_qp(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A strictly convex 12-variable QP whose unconstrained minimiser leaves its box."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(12, 12))
    H = A @ A.T + 0.1 * np.eye(12)
    g = rng.normal(size=12) * 5.0
    upper = rng.uniform(0.2, 1.0, 12)
    return H, g, -upper, upper


@pytest.mark.parametrize("seed", range(6))
def test_the_polished_minimiser_is_the_exact_kkt_point(seed: int) -> None:
    """From ProxQP's approximate minimiser: the KKT conditions exactly (the free entries'
    gradient zero to rounding, each held entry's gradient pushing out of the box), and the
    same point as an active-set solver's (quadprog, through qpsolvers)."""
    from harpy_control.flight.qp_solvers import polish_box_qp

    H, g, lower, upper = random_box_qp(seed)
    approx = make_qp_solver("proxqp", lower, upper, 200).solve(H, g, np.zeros(12))
    assert approx.status == "solved"
    u = polish_box_qp(H, g, lower, upper, approx.x)
    assert u is not None
    gradient = H @ u + g
    at_lower, at_upper = u == lower, u == upper
    free = ~(at_lower | at_upper)
    assert (at_lower | at_upper).any() and free.any()  # both kinds in every draw
    np.testing.assert_allclose(gradient[free], 0.0, atol=1e-11)
    assert (gradient[at_lower] >= 0.0).all() and (gradient[at_upper] <= 0.0).all()
    assert ((lower <= u) & (u <= upper)).all()
    pytest.importorskip("quadprog")
    other = make_qp_solver("quadprog", lower, upper, 200).solve(H, g, np.zeros(12))
    np.testing.assert_allclose(u, other.x, atol=1e-9)


def test_the_polished_minimiser_does_not_depend_on_the_start() -> None:
    """Starts that differ by what ProxQP's minimisers differ by between solver objects
    (~1e-13): the same point, bit for bit; a start with the wrong active set is not
    repaired (the polish is one step on ProxQP's answer, not a solver of its own)."""
    from harpy_control.flight.qp_solvers import polish_box_qp

    H, g, lower, upper = random_box_qp(3)
    x = make_qp_solver("proxqp", lower, upper, 200).solve(H, g, np.zeros(12)).x
    exact = polish_box_qp(H, g, lower, upper, x)
    rng = np.random.default_rng(0)
    for _ in range(5):
        nudged = np.clip(x + rng.normal(scale=1e-13, size=12), lower, upper)
        np.testing.assert_array_equal(polish_box_qp(H, g, lower, upper, nudged), exact)
    assert polish_box_qp(H, g, lower, upper, np.zeros(12)) is None


def test_proxqps_minimiser_is_the_polished_one() -> None:
    """What the ProxQP solver returns sits exactly on the bounds it holds, its free entries
    exactly stationary: the polished point, not ProxQP's own (which is within 1e-12)."""
    H, g, lower, upper = random_box_qp(4)
    x = make_qp_solver("proxqp", lower, upper, 200).solve(H, g, np.zeros(12)).x
    held = (x == lower) | (x == upper)
    assert held.any() and not held.all()
    gradient = H @ x + g
    np.testing.assert_allclose(gradient[~held], 0.0, atol=1e-12)
    other = make_qp_solver("proxqp", lower, upper, 200)
    other.solve(np.eye(12), np.ones(12), np.zeros(12))  # another history, the same answer
    np.testing.assert_array_equal(other.solve(H, g, np.zeros(12)).x, x)
