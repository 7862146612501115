"""Controllers see the terrain: the view the loop hands them at reset and at every tick."""

from __future__ import annotations

import numpy as np
import pytest

from harpy_control import RobotModel, TerrainView
from harpy_control.control.contract import Command, Controller, Observation
from sim.loop.simulator import Simulator
from sim.physics.ground import GroundParams
from sim.physics.terrain import Box, Terrain


class TerrainRecorder(Controller):
    """Reads the terrain at reset and at each tick (a test double)."""

    name = "test_terrain_recorder"
    rate_hz = 100.0

    def reset(self, robot: RobotModel, observation: Observation) -> None:
        self.at_reset = observation.terrain
        self.seen: list[tuple[float, float, tuple[str, ...]]] = []

    def step(self, observation: Observation) -> Command:
        view = observation.terrain
        self.seen.append(
            (
                view.height_at(1.0, 0.0),
                view.friction_at(1.0, 0.0).mu_s,
                tuple(o.name for o in view.obstacles),
            )
        )
        return Command()


def test_every_tick_sees_the_boxes_heights_and_friction(robot) -> None:
    box = Box(center=(1.0, 0.0, 0.15), size=(0.2, 0.6, 0.3), name="crate")
    ctrl = TerrainRecorder()
    sim = Simulator(robot, [ctrl], Terrain([box]), GroundParams(mu_s=0.7, mu_c=0.6))
    q0 = np.array(robot.neutral())
    q0[2] = 1.5  # in the air: nothing touches
    sim.run(q0, np.zeros(robot.nv), 0.05)
    assert isinstance(ctrl.at_reset, TerrainView)
    assert len(ctrl.seen) == 5
    assert ctrl.seen == [(pytest.approx(0.3), 0.7, ("crate",))] * 5
    (obstacle,) = ctrl.at_reset.obstacles
    np.testing.assert_allclose(obstacle.lower, [0.9, -0.3, 0.0])
    np.testing.assert_allclose(obstacle.upper, [1.1, 0.3, 0.3])
    assert ctrl.at_reset.height_at(0.0, 0.0) == 0.0


def test_an_observation_without_a_terrain_is_flat_ground() -> None:
    obs = Observation(
        0.0,
        np.zeros(7),
        np.zeros(6),
        np.zeros((2, 3)),
        np.zeros((2, 3)),
        np.zeros((2, 3)),
        np.zeros(2, dtype=bool),
    )
    assert obs.terrain.obstacles == () and obs.terrain.height_at(3.0, 1.0) == 0.0
