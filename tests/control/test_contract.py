"""The same contract, run over every registered controller (built-in and entry points)."""

from __future__ import annotations

import numpy as np
import pytest

from harpy_control import RobotModel
from harpy_control.control.contract import Command, Controller
from harpy_control.control.registry import available_controllers
from sim.loop.simulator import Simulator
from sim.scenario.loader import InitialState

CONTROLLERS = sorted(available_controllers())
DURATION = 0.2


def test_the_builtin_controllers_are_registered() -> None:
    assert {"standing_pd", "walking", "frontal_stabilizer"} <= set(CONTROLLERS)


class Counting(Controller):
    """Wraps a controller to count its ticks and keep its raw commands."""

    def __init__(self, inner: Controller) -> None:
        self.inner = inner
        self.name = inner.name
        self.rate_hz = inner.rate_hz
        self.commands: list[Command] = []

    def initial_posture(self, robot):
        return self.inner.initial_posture(robot)

    def reset(self, robot, observation) -> None:
        self.inner.reset(robot, observation)

    def step(self, observation) -> Command:
        cmd = self.inner.step(observation)
        self.commands.append(cmd)
        return cmd


def run_alone(name: str):
    robot = RobotModel.load()
    ctrl = Counting(available_controllers()[name]())
    sim = Simulator(robot, [ctrl], dt=5e-4)
    q0, v0 = InitialState().state(robot, sim.ground.params, [ctrl])
    return robot, ctrl, sim.run(q0, v0, DURATION)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_controller_contract(name: str) -> None:
    robot, ctrl, record = run_alone(name)
    assert record.status == "ok", record.message
    # called at its rate (every step when rate_hz is None)
    steps = int(round(DURATION / 5e-4))
    expected = steps if ctrl.rate_hz is None else int(round(DURATION * ctrl.rate_hz))
    assert len(ctrl.commands) == expected
    nj, nt = robot.nv - 6, len(robot.thruster_ids)
    for cmd in ctrl.commands:
        assert cmd.joint_torques is None or (
            cmd.joint_torques.shape == (nj,) and np.all(np.isfinite(cmd.joint_torques))
        )
        assert cmd.thrust is None or (
            cmd.thrust.shape == (nt, 3) and np.all(np.isfinite(cmd.thrust))
        )
        for value in cmd.signals.values():
            assert np.all(np.isfinite(np.asarray(value, dtype=float)))
    # limits from the URDF hold in what was applied
    assert np.all(np.abs(record["tau"]) <= robot.params.effort_limits + 1e-12)
    assert np.all(np.linalg.norm(record["thrust"], axis=2) <= robot.params.thrust_limits + 1e-9)
    assert set(ctrl.inner.parameters()) >= {"rate_hz"}


@pytest.mark.parametrize("name", CONTROLLERS)
def test_controller_is_deterministic(name: str) -> None:
    _, _, a = run_alone(name)
    _, _, b = run_alone(name)
    for key in a.arrays:
        assert np.array_equal(a.arrays[key], b.arrays[key], equal_nan=True), key
