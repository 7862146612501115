"""The frontal stabiliser keeps its command inside thrusters that only push (issue 31)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from harpy_control.control.contract import Observation
from harpy_control.control.frontal import FrontalStabilizer
from harpy_control.robot.model import RobotModel
from harpy_control.robot.thrusters import ThrusterModel


def _observation(robot: RobotModel, roll: float, yaw_rate: float) -> Observation:
    q = pin.neutral(robot.model)
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(roll, 0.0, 0.0)).coeffs()
    v = np.zeros(robot.nv)
    v[5] = yaw_rate
    zeros = np.zeros((2, 3))
    return Observation(0.0, q, v, zeros, zeros, zeros, np.ones(2, bool))


def test_push_only_thrusters_get_a_feasible_differential() -> None:
    """With fans that push only, inside a 30 deg cone about the (upright) axis, each
    thruster's command stays upward and inside the cone, and the two still differ by the
    PD's roll and yaw forces; with the ideal thruster the command is the plain
    differential (the stabiliser's as ever)."""
    robot = RobotModel.load()
    limits = tuple(robot.params.thrust_limits)
    ideal = FrontalStabilizer()
    ideal.reset(robot, _observation(robot, 0.0, 0.0))
    robot.thruster_model = ThrusterModel(limits, vectoring_deg=30.0, min_force=0.0)
    built = FrontalStabilizer()
    built.reset(robot, _observation(robot, 0.0, 0.0))
    for roll, yaw_rate in ((0.05, 0.0), (-0.08, 0.3), (0.0, -0.5)):
        obs = _observation(robot, roll, yaw_rate)
        plain = ideal.step(obs).thrust
        cmd = built.step(obs).thrust
        np.testing.assert_allclose(plain[0], -plain[1])  # the differential alone
        assert "frontal_bias" not in ideal.step(obs).signals
        assert (cmd[:, 2] >= -1e-12).all()
        assert (np.abs(cmd[:, 0]) <= math.tan(math.radians(30.0)) * cmd[:, 2] + 1e-9).all()
        np.testing.assert_allclose(cmd[0] - cmd[1], plain[0] - plain[1], atol=1e-12)
