"""The fused evaluation against the two-call path and against the Jacobian transpose."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from harpy_control import RobotModel
from harpy_control.exceptions import RobotDescriptionError
from sim.physics.dynamics import Dynamics, joint_wrench
from sim.physics.ground import GroundModel
from sim.physics.terrain import Box, Terrain

RNG = np.random.default_rng(11)


@pytest.fixture(autouse=True)
def _fresh_rng() -> None:
    """Every test draws the same numbers whatever ran before it (mutmut reorders tests)."""
    global RNG
    RNG = np.random.default_rng(11)


BOX = Box(center=(0.05, 0.0, 0.02), size=(0.3, 0.6, 0.04), name="step")


def state(robot: RobotModel, height: float, rpy=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """The standing posture with its feet at ``height`` below their resting height (so
    ``height > 0`` presses them into the ground), random rates."""
    q = robot.configuration((0.0, 0.0, 0.0), rpy, [0.0, 0.35, -0.7, 0.0, 0.35, -0.7])
    feet = robot.frame_positions(q, robot.foot_ids)
    q[2] = -float(feet[:, 2].min()) - height
    return q, RNG.normal(scale=0.3, size=robot.nv)


@pytest.mark.parametrize(
    ("terrain", "height", "touching"),
    [
        (Terrain(), 0.002, {0}),  # both feet on the ground
        (Terrain(), -0.3, {-1}),  # airborne: the free feet's velocities are read lazily
        (Terrain([BOX]), -0.038, {1}),  # on the box (its top is 4 cm up)
    ],
)
def test_fused_evaluation_equals_the_two_call_path(robot, terrain, height, touching) -> None:
    dyn = Dynamics(robot, terrain, GroundModel())
    for _ in range(5):
        # tilts of at most 3 mrad: 0.5 mm over the feet's spread, well inside the 2 mm press
        q, v = state(robot, height, RNG.uniform(-0.003, 0.003, size=3))
        bristle = RNG.normal(scale=1e-4, size=(2, 2))
        joint_tau = RNG.normal(scale=2.0, size=robot.nv - 6)
        thrust = RNG.normal(scale=10.0, size=(2, 3))
        tau = np.zeros(robot.nv)
        tau[6:] = joint_tau
        dyn.hold(thrust)
        a, zdot = dyn.evaluate(q, v, bristle.ravel(), tau)
        fused = dyn.last_contacts(zdot)

        cs = dyn.contacts(q, v, bristle)
        assert set(cs.surface.tolist()) == touching
        a2 = dyn.acceleration(q, v, joint_tau, thrust, cs.force)
        np.testing.assert_allclose(a, a2, rtol=1e-12, atol=1e-10)
        for name in ("position", "velocity", "force", "normal_force", "bristle_rate"):
            np.testing.assert_allclose(
                getattr(fused, name), getattr(cs, name), rtol=1e-13, atol=1e-14, err_msg=name
            )
        np.testing.assert_array_equal(fused.surface, cs.surface)


def test_a_rotated_foot_frame_uses_its_joints_rotation(urdf_text) -> None:
    """A user's URDF may turn the foot frame against its joint: the point force must
    still be mapped with the joint's rotation."""
    turned = urdf_text.replace(
        '<origin xyz="0 0 -0.36" rpy="0 0 0"/>', '<origin xyz="0 0 -0.36" rpy="0.4 -0.7 1.1"/>'
    )
    assert turned != urdf_text
    robot = RobotModel(turned)
    dyn = Dynamics(robot, Terrain(), GroundModel())
    foot = robot.model.frames[robot.foot_ids[0]]
    assert not np.allclose(foot.placement.rotation, np.eye(3))  # the frame is turned
    q, v = state(robot, 0.002)
    tau = np.zeros(robot.nv)
    dyn.hold(np.zeros((2, 3)))
    a, _ = dyn.evaluate(q, v, np.zeros(4), tau)
    cs = dyn.contacts(q, v, np.zeros(4))
    assert (cs.surface == 0).all()
    # the feet's forces through their frame Jacobians (eq:generalized_forces)
    feet_tau = robot.generalized_force(q, robot.foot_ids, cs.force)
    expected = pin.aba(robot.model, robot.model.createData(), q, v, feet_tau)
    np.testing.assert_allclose(a, expected, rtol=1e-12, atol=1e-9)


def test_held_thrust_map_is_the_jacobian_transpose(robot) -> None:
    """ABA with the held thrust equals ABA with ``sum_i J_i^T f_i`` added to the joint
    forces (eq:generalized_forces, the thrusters' frame Jacobians), for any rotation."""
    dyn = Dynamics(robot, Terrain(), GroundModel())
    model, data = robot.model, robot.model.createData()
    for _ in range(10):
        q, v = state(robot, -1.0, RNG.uniform(-np.pi, np.pi, size=3))
        thrust = RNG.normal(scale=10.0, size=(2, 3))
        dyn.hold(thrust)
        a, _ = dyn.evaluate(q, v, np.zeros(4), np.zeros(robot.nv))
        tau = robot.generalized_force(q, robot.thruster_ids, thrust)
        expected = pin.aba(model, data, q, v, tau)
        np.testing.assert_allclose(a, expected, rtol=1e-12, atol=1e-10)


def test_hold_copies_the_thrust(robot) -> None:
    """Changing the caller's array after ``hold`` changes nothing: the hold is a copy."""
    dyn = Dynamics(robot, Terrain(), GroundModel())
    q, v = state(robot, -1.0)
    thrust = np.full((2, 3), 5.0)
    dyn.hold(thrust)
    a, _ = dyn.evaluate(q, v, np.zeros(4), np.zeros(robot.nv))
    thrust[:] = 0.0
    a2, _ = dyn.evaluate(q, v, np.zeros(4), np.zeros(robot.nv))
    np.testing.assert_array_equal(a, a2)


def test_the_feet_are_asked_for_only_after_an_evaluation(robot) -> None:
    dyn = Dynamics(robot, Terrain(), GroundModel())
    with pytest.raises(RuntimeError, match=r"^last_contacts\(\) before any evaluate\(\)$"):
        dyn.last_contacts()


def test_a_joint_wrench_is_the_force_and_its_moment_in_joint_axes() -> None:
    """``(R^T f, r x R^T f)``: against Pinocchio's own spatial force placed at ``r``."""
    rng = np.random.default_rng(21)
    for _ in range(10):
        rotation = pin.rpy.rpyToMatrix(*rng.uniform(-3.0, 3.0, 3))
        r, f = rng.normal(size=3), rng.normal(size=3) * 10.0
        local = pin.Force(rotation.T @ f, np.zeros(3))
        expected = pin.SE3(np.eye(3), r).act(local)  # moved from r to the joint origin
        got = joint_wrench(rotation, tuple(r), tuple(f))
        np.testing.assert_allclose(got, expected.vector, rtol=1e-12, atol=1e-12)


def test_two_feet_on_one_joint_are_refused_by_name(robot) -> None:
    robot.foot_ids = (robot.foot_ids[0], robot.foot_ids[0])
    with pytest.raises(
        RobotDescriptionError,
        match="^two feet hang from the same joint: each foot must end its own leg$",
    ):
        Dynamics(robot, Terrain(), GroundModel())
