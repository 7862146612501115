"""The two-body pendulum (eq:eom_accel_dp) against the full Pinocchio model in flight."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from harpy_control import RobotModel
from harpy_control.flight.two_body_model import B_DP, TwoBodyModel

RNG = np.random.default_rng(17)
KNEE = 1.2


def full_state(robot: RobotModel, qdp, vdp, adp, frontal=(0.0, 0.0)):
    """The full model's q, v, dv/dt for a two-body state (legs parallel, frontal and knee
    held). Base velocities are Pinocchio's (local frame)."""
    x, z, q, th = qdp
    dx, dz, dq, dth = vdp
    ax, az, aq, ath = adp
    joints = np.zeros(robot.nv - 6)
    v = np.zeros(robot.nv)
    a = np.zeros(robot.nv)
    for leg, gamma in zip(robot.params.legs, frontal, strict=True):
        hf, hs, kn = (i - 6 for i in leg.v_index)
        joints[[hf, hs, kn]] = (gamma, q, KNEE)
        v[6 + hs] = dq
        a[6 + hs] = aq
    q_full = robot.configuration((x, 0.0, z), (0.0, th, 0.0), joints)
    rot = pin.rpy.rpyToMatrix(0.0, th, 0.0)
    omega = np.array([0.0, dth, 0.0])
    v_lin = rot.T @ np.array([dx, 0.0, dz])
    v[:3], v[3:6] = v_lin, omega
    # Pinocchio's local base acceleration: R^T a_world - omega x v_local
    a[:3] = rot.T @ np.array([ax, 0.0, az]) - np.cross(omega, v_lin)
    a[3:6] = (0.0, ath, 0.0)
    return q_full, v, a


@pytest.fixture
def setup():
    """The robot and its flight model, derived afresh for each test (see
    tests/flight/test_flight_mpc.py's ``model``)."""
    robot = RobotModel.load()
    return robot, TwoBodyModel.from_robot(robot, KNEE)


def test_parameters_come_from_the_urdf(setup) -> None:
    robot, tb = setup
    assert tb.m1 + tb.m2 == pytest.approx(robot.params.total_mass)
    assert tb.m1 == pytest.approx(2.0 + 2 * 0.5)  # torso with the hip links (hip motors)
    assert tb.m2 == pytest.approx(2 * (0.5 + 0.05))  # thighs with knee motors, shanks
    np.testing.assert_allclose(tb.hip, [0.0, -0.1])


@pytest.mark.parametrize("name", ["harpy", "bolt"])
def test_dynamics_equal_the_full_model_restricted_to_flight(name: str) -> None:
    """M_dp a + h_dp equals the full model's RNEA projected on the two-body coordinates
    (the virtual work of the full generalized force along them), to 1e-9; on Harpy and on
    Bolt, whose torso CoM and hips are off the torso's vertical axis."""
    robot = RobotModel.load() if name == "harpy" else RobotModel.load(robot=name)
    tb = TwoBodyModel.from_robot(robot, KNEE)
    model, data = robot.model, robot.model.createData()
    for _ in range(10):
        qdp = np.array([RNG.normal(), 0.7 + RNG.normal(scale=0.1), RNG.uniform(-1, 1),
                        RNG.uniform(-0.5, 0.5)])  # fmt: skip
        vdp = RNG.normal(size=4)
        adp = RNG.normal(size=4) * 3
        q_full, v, a = full_state(robot, qdp, vdp, adp)
        tau = pin.rnea(model, data, q_full, v, a)
        # S^T tau: column i of S is the full velocity of a unit two-body velocity e_i
        proj = np.zeros(4)
        for i, e in enumerate(np.eye(4)):
            _, s_i, _ = full_state(robot, qdp, e, np.zeros(4))
            proj[i] = s_i @ tau
        expected = tb.mass_matrix(qdp) @ adp + tb.bias(qdp, vdp)
        np.testing.assert_allclose(expected, proj, atol=1e-9)


def test_dynamics_with_the_feet_drawn_in_stay_within_two_percent(setup) -> None:
    """Hip frontal joints at -/+0.18 rad (feet 4 cm either side of the centreline): the
    sagittal axes tilt and the planar model is an approximation; its generalized forces
    stay within 2 % of the full model's (largest entry), measured 0.14 %."""
    robot, _ = setup
    frontal = (-0.1827, 0.1827)
    tb = TwoBodyModel.from_robot(robot, KNEE, frontal)
    model, data = robot.model, robot.model.createData()
    worst = 0.0
    for _ in range(10):
        qdp = np.array([RNG.normal(), 0.7, RNG.uniform(-1, 1), RNG.uniform(-0.5, 0.5)])
        vdp = RNG.normal(size=4)
        adp = RNG.normal(size=4) * 3
        q_full, v, a = full_state(robot, qdp, vdp, adp, frontal)
        tau = pin.rnea(model, data, q_full, v, a)
        proj = np.array(
            [full_state(robot, qdp, e, np.zeros(4), frontal)[1] @ tau for e in np.eye(4)]
        )
        expected = tb.mass_matrix(qdp) @ adp + tb.bias(qdp, vdp)
        worst = max(worst, float(np.abs(expected - proj).max() / np.abs(proj).max()))
    assert worst < 0.02


def test_inputs_act_as_b_dp(setup) -> None:
    """Thrust at the torso origin and hip torque are the generalized forces B_dp u."""
    robot, tb = setup
    qdp = np.array([0.1, 0.8, -0.4, 0.2])
    vdp = np.zeros(4)
    u = np.array([3.0, 30.0, 1.5])
    a = tb.acceleration(qdp, vdp, u)
    np.testing.assert_allclose(tb.mass_matrix(qdp) @ a + tb.bias(qdp, vdp), B_DP @ u, atol=1e-12)
    assert np.allclose(tb.mass_matrix(qdp), tb.mass_matrix(qdp).T)
    assert np.linalg.eigvalsh(tb.mass_matrix(qdp)).min() > 0.0


def test_total_momentum_follows_newton(setup) -> None:
    """d/dt of the total linear momentum equals thrust plus gravity (finite difference)."""
    _, tb = setup
    x = np.r_[0.0, 0.8, 0.3, -0.1, 0.2, 0.5, 1.5, -0.7]
    u = np.array([4.0, 35.0, 2.0])
    m = tb.m1 + tb.m2

    def com_velocity(state):
        eps = 1e-7
        return (tb.com(state[:4] + eps * state[4:]) - tb.com(state[:4] - eps * state[4:])) / (
            2 * eps
        )

    dt = 1e-5
    k1 = tb.derivative(x, u)
    x_plus = x + dt * k1
    x_minus = x - dt * k1
    accel = (com_velocity(x_plus) - com_velocity(x_minus)) / (2 * dt)
    np.testing.assert_allclose(m * accel, u[:2] + np.array([0.0, -m * tb.gravity]), atol=1e-3)


def test_mass_bias_table_equals_the_matrix_forms() -> None:
    """mass_bias_table (the MPC's) against mass_matrix and bias, with h split by the squares
    of the rates: h = h_0 + h_1 theta'^2 + h_2 (theta' + q')^2. Its basis is identified from
    those at a grid of configurations; at others it has no remainder beyond rounding."""
    tb = TwoBodyModel.from_robot(RobotModel.load(), 0.45)
    rng = np.random.default_rng(3)
    for qdp in rng.normal(size=(10, 4)) * 2.0:
        T = tb.mass_bias_table(float(qdp[2]), float(qdp[3]))
        vdp = rng.normal(size=4) * 3.0
        np.testing.assert_allclose(T[:, :4], tb.mass_matrix(qdp), rtol=1e-12, atol=1e-14)
        dq, dth = vdp[2], vdp[3]
        h = T[:, 4] + T[:, 5] * dth**2 + T[:, 6] * (dth + dq) ** 2
        np.testing.assert_allclose(h, tb.bias(qdp, vdp), rtol=1e-12, atol=1e-12)
        T_too = tb.mass_bias_jacobian(float(qdp[2]), float(qdp[3]))[0]
        np.testing.assert_allclose(T_too, T, rtol=1e-14, atol=1e-14)


def test_mass_bias_jacobian_is_the_derivative_of_the_matrix_forms() -> None:
    """The table's exact derivatives in q and theta against a central difference of
    mass_matrix and bias themselves (not of the table), over configurations well beyond the
    flight's: agreement to the difference's own truncation and rounding (~1e-9 relative)."""
    tb = TwoBodyModel.from_robot(RobotModel.load(), 0.38)

    def terms(q: float, th: float) -> np.ndarray:
        qdp = np.array([0.0, 0.0, q, th])
        h0 = tb.bias(qdp, np.zeros(4))
        h1 = tb.bias(qdp, np.array([0.0, 0.0, -1.0, 1.0])) - h0
        h2 = tb.bias(qdp, np.array([0.0, 0.0, 1.0, 0.0])) - h0
        return np.column_stack((tb.mass_matrix(qdp), h0, h1, h2))

    h = 1e-5
    rng = np.random.default_rng(6)
    for q, th in rng.uniform(-math.pi, math.pi, size=(8, 2)):
        _, d_q, d_th = tb.mass_bias_jacobian(q, th)
        fd_q = (terms(q + h, th) - terms(q - h, th)) / (2 * h)
        fd_th = (terms(q, th + h) - terms(q, th - h)) / (2 * h)
        for exact, fd in ((d_q, fd_q), (d_th, fd_th)):
            np.testing.assert_allclose(exact, fd, atol=1e-8 * np.abs(fd).max())
            assert np.abs(exact).max() > 1e-3  # the configuration does move the table


def test_two_body_state_reads_the_full_state() -> None:
    """Base position, hip angle and torso pitch, and their rates, against Pinocchio's own
    world-aligned base velocity and the roll-pitch-yaw of the base (planar motion)."""
    from harpy_control.flight.stack import two_body_state

    robot = RobotModel.load()
    rng = np.random.default_rng(4)
    model, data = robot.model, robot.model.createData()
    for pitch in (-0.6, 0.1, 0.9):
        joints = [0.0, 0.3, -0.5, 0.0, 0.3, -0.5]
        q = robot.configuration((0.2, 0.0, 0.7), (0.0, pitch, 0.0), joints)
        v = rng.normal(size=robot.nv)
        x = two_body_state(robot, q, v)
        pin.forwardKinematics(model, data, q, v)
        base = pin.getVelocity(model, data, 1, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        hips = [leg.v_index[1] for leg in robot.params.legs]
        expected = [q[0], q[2], q[hips[0] + 1], pitch, *base.linear[[0, 2]], v[hips].mean()]
        np.testing.assert_allclose(x[:7], expected, atol=1e-12)
        assert x[7] == pytest.approx(base.angular[1], abs=1e-12)
