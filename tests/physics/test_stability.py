"""The stiff parts (light shank, ground damping, bristles, joint PD) are stable at dt = 0.5 ms."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from harpy_control import RobotModel
from harpy_control.control.contract import Observation
from sim.loop.simulator import Simulator
from sim.physics.dynamics import Dynamics
from sim.physics.ground import GroundModel

pytestmark = pytest.mark.usefixtures("kernel_path")  # both step kernels

DT = 5e-4


def rk4_amplification(z: np.ndarray) -> np.ndarray:
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def test_standing_closed_loop_is_inside_the_rk4_stability_region(stand_scenario) -> None:
    """Linearise the closed loop (dynamics + ground + bristles + standing PD) at the
    standing equilibrium: every eigenvalue times dt lies in RK4's stability region, with
    a margin (|lambda dt| well under RK4's real-axis limit of 2.79)."""
    robot = RobotModel.load()
    ground = stand_scenario.ground
    q0, _ = stand_scenario.initial.state(robot, ground)
    q0[2] -= stand_scenario.initial.drop_height  # exactly at rest
    dyn = Dynamics(robot, stand_scenario.terrain, GroundModel(ground))
    ctrl = stand_scenario.build_controllers()[0]
    nv = robot.nv

    def observe(q, v, z):
        cs = dyn.contacts(q, v, z)
        return cs, Observation(0.0, q, v, cs.position, cs.velocity, cs.force, cs.surface >= 0)

    ctrl.reset(robot, observe(q0, np.zeros(nv), np.zeros((2, 2)))[1])

    def f(x):
        q = pin.integrate(robot.model, q0, x[:nv])
        v, z = x[nv : 2 * nv], x[2 * nv :].reshape(2, 2)
        cs, obs = observe(q, v, z)
        cmd = ctrl.step(obs)
        cs = dyn.contacts(q, v, z)
        a = dyn.acceleration(q, v, cmd.joint_torques, cmd.thrust, cs.force)
        return np.concatenate([v, a, cs.bristle_rate.ravel()])

    x0 = np.zeros(2 * nv + 4)
    assert np.abs(f(x0)).max() < 1e-8  # it is an equilibrium
    eps = 1e-7
    jac = np.column_stack(
        [(f(x0 + eps * e) - f(x0 - eps * e)) / (2 * eps) for e in np.eye(len(x0))]
    )
    lam = np.linalg.eigvals(jac) * DT
    assert np.abs(lam).max() < 1.0
    assert rk4_amplification(lam).max() <= 1.0 + 1e-9


def test_a_hard_landing_converges_with_the_step(stand_scenario) -> None:
    """Drop from 10 cm with a sideways velocity (peak GRF ~ 6 m g per foot, feet sliding):
    the trajectory at dt = 0.5 ms stays within 2 mm of dt = 0.125 ms over 0.6 s (measured
    1.1 mm; 0.36 mm at 0.25 ms), so the default step resolves the impact."""
    robot = RobotModel.load()
    scenario = stand_scenario
    q0, v0 = scenario.initial.state(robot, scenario.ground)
    q0[2] += 0.1
    v0[:2] = (0.3, 0.2)
    runs = {}
    for dt in (5e-4, 1.25e-4):
        sim = Simulator(robot, scenario.build_controllers(), ground=scenario.ground, dt=dt)
        runs[dt] = sim.run(q0, v0, 0.6)
    coarse, fine = runs[5e-4], runs[1.25e-4]
    assert coarse.status == fine.status == "ok"
    peak = np.abs(coarse["grf"][:, :, 2]).max()
    assert peak > 5 * robot.params.total_mass * robot.params.gravity / 2
    stride = 4
    diff = np.abs(coarse["q"][:, :3] - fine["q"][::stride, :3]).max()
    assert diff < 2e-3
