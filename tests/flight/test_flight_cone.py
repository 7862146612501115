"""The flight MPC inside the thrusters' cone (issue 31): the cone as rows of the QP, solved
and polished exactly (against quadprog, an active-set solver), every planned thrust inside
the cone, and the flight lean whose balanced posture the cone holds."""

from __future__ import annotations

import math

import numpy as np
import pytest
import quadprog

from harpy_control import RobotModel
from harpy_control.flight.mpc import BallisticReference, FlightMPC
from harpy_control.flight.qp_solvers import ConeQP, polish_qp
from harpy_control.flight.stack import FlightStack
from harpy_control.flight.two_body_model import TwoBodyModel
from harpy_control.robot.thrusters import ThrusterModel

KNEE = 0.38  # the jump controller's flight knee [rad], as in test_flight_mpc.py


@pytest.fixture
def model() -> TwoBodyModel:
    return TwoBodyModel.from_robot(RobotModel.load(), KNEE)


def test_the_cone_qp_is_quadprogs_minimiser_bit_for_bit_twice() -> None:
    """Random strictly convex QPs with a box and rows ``C U <= 0``: ProxQP's solution
    polished on its active set equals quadprog's to 1e-9, and two solves of the same
    problem give the same bits (the polish depends on the active set only)."""
    rng = np.random.default_rng(7)
    for _ in range(30):
        n, m = 12, 8
        M = rng.normal(size=(n, n))
        H = M @ M.T + 0.05 * np.eye(n)
        g = rng.normal(scale=5.0, size=n)
        lower, upper = -np.full(n, 2.0), np.full(n, 2.0)
        C = rng.normal(size=(m, n))
        solver = ConeQP(lower, upper, m, 200)
        a = solver.solve(H, g, C, np.zeros(n))
        b = solver.solve(H, g, C, np.zeros(n))
        assert a.status == "solved"
        np.testing.assert_array_equal(a.x, b.x)
        G = np.vstack((C, np.eye(n), -np.eye(n)))
        h = np.concatenate((np.zeros(m), upper, -lower))
        other = quadprog.solve_qp(H, -g, -G.T, -h)[0]
        np.testing.assert_allclose(a.x, other, atol=1e-9)
        assert (C @ a.x <= 1e-9).all()


def test_the_polish_refuses_a_point_with_the_wrong_active_set() -> None:
    """A point off the minimiser's active set (here, the box's centre for a problem whose
    minimiser sits on a row) is not polished into something it is not."""
    H, g = np.eye(2), np.array([-3.0, 0.0])
    C = np.array([[1.0, 0.0]])  # u_0 <= 0: the minimiser is (0, 0), on the row
    lower, upper = -np.ones(2) * 5.0, np.ones(2) * 5.0
    assert polish_qp(H, g, C, lower, upper, np.array([-1.0, 0.0])) is None
    np.testing.assert_allclose(polish_qp(H, g, C, lower, upper, np.zeros(2)), np.zeros(2))


def _one_flight(mpc: FlightMPC, x: np.ndarray, ticks: int = 30) -> tuple[list, list]:
    tb = mpc.model
    ref = BallisticReference(tuple(tb.com(x[:4])), 1.2, 0.5)
    u = np.array([0.0, tb.gravity * (tb.m1 + tb.m2), 0.0])
    plans, pitches = [], []
    for i in range(ticks):
        t = i * mpc.dt
        res = mpc.step(
            x, u, lambda k, t=t: (ref.position(t + k * mpc.dt), ref.velocity(t + k * mpc.dt))
        )
        plans.append(res.plan)
        pitches.append(float(x[3]))
        u = res.u
        for _ in range(round(mpc.dt / 5e-4)):
            x = tb.rk4_step(x, u, 5e-4)
    return plans, pitches


def test_every_planned_thrust_is_inside_the_cone_at_the_torsos_pitch(model) -> None:
    """A flight of 30 ticks from the balanced hover (the lean the cone holds), forward at
    1.2 m/s: with a 25 deg cone each tick's whole plan is within 25 deg of the thrusters'
    axis at the torso's pitch of that tick (the ticks run in Python), and the plain MPC's
    plans leave the cone (so the rows bind)."""
    cone = math.radians(25.0)
    lean = FlightStack.cone_lean(FlightMPC(model, thrust_cone=cone), math.radians(23.0))
    coned = FlightMPC(model, q_c=lean, thrust_cone=cone)
    plain = FlightMPC(model, q_c=lean)
    assert not coned.compiled and coned.thrust_cone == cone
    x0, _ = coned.hover_state(height=0.7)
    worst_plain = 0.0
    plans, pitches = _one_flight(coned, x0.copy())
    for plan, pitch in zip(plans, pitches, strict=True):
        lit = np.hypot(plan[:, 0], plan[:, 1]) > 1e-9  # a zero thrust is in every cone
        angle = np.arctan2(plan[lit, 0], plan[lit, 1]) - pitch  # the axis at (sin, cos)
        assert np.abs(angle).max() <= cone + 1e-6
    for plan, pitch in zip(*_one_flight(plain, x0.copy()), strict=True):
        worst_plain = max(
            worst_plain, float(np.abs(np.arctan2(plan[:, 0], plan[:, 1]) - pitch).max())
        )
    assert worst_plain > cone


@pytest.mark.parametrize("cone_deg", [0.0, 10.0, 27.0, 90.0])
def test_the_flight_lean_hangs_the_thrust_within_half_the_cone(cone_deg: float) -> None:
    """The stack's lean (:meth:`FlightStack.cone_lean`): the balanced posture's hovering
    thrust is within half the cone of the thrusters' axis, the lean between 0 and the
    paper's 23 deg and as near 23 deg as that allows (a lean a hundredth of a degree nearer
    breaks it); with 90 deg the paper's lean itself (its 39 deg hang is inside 40.5)."""
    robot = RobotModel.load()
    robot.thruster_model = ThrusterModel(tuple(robot.params.thrust_limits), vectoring_deg=cone_deg,
                                         min_force=0.0)  # fmt: skip
    q_c = math.radians(23.0)
    stack = FlightStack(robot, KNEE, (0.0, 0.0), q_c)
    mpc = stack.mpc
    aimed = robot.thruster_model.aimed_half_angle
    assert mpc.thrust_cone == pytest.approx(aimed)
    lean = mpc.q_c
    assert 0.0 <= lean <= q_c
    assert abs(mpc.theta_h) <= 0.5 * aimed + 1e-9
    if cone_deg == 90.0:
        assert lean == q_c
    elif lean > 0.0:
        assert abs(mpc.hover_pitch(lean + math.radians(0.01))) > 0.5 * aimed
    assert stack.hover_hip() == pytest.approx(-(mpc.psi0 + lean) - mpc.theta_h)


def test_a_cone_of_90_deg_or_more_is_not_planned() -> None:
    """A cone of half-angle 90 deg or more (aimed at 81 deg or more) is not a convex set:
    the MPC plans without rows and the lean is the paper's (the simulator still cuts what
    leaves the cone)."""
    robot = RobotModel.load()
    robot.thruster_model = ThrusterModel(tuple(robot.params.thrust_limits), vectoring_deg=150.0,
                                         min_force=0.0)  # fmt: skip
    stack = FlightStack(robot, KNEE, (0.0, 0.0), math.radians(23.0))
    assert stack.mpc.thrust_cone is None
    assert stack.mpc.q_c == math.radians(23.0)
