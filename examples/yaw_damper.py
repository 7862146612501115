"""A user controller: damp the torso's yaw rate with differential thrust.

It composes with the standing controller (commands are summed by the loop):

    harpy run stand --controller standing_pd --controller examples/yaw_damper.py:YawDamper

The loop clips its thrust to the limits in the URDF; the controller need not.
"""

from __future__ import annotations

import numpy as np

from harpy_control.control.contract import Command, Controller, Observation
from harpy_control.robot.model import RobotModel


class YawDamper(Controller):
    """Differential fore-aft thrust ``[-u, +u]`` proportional to the yaw rate, at 100 Hz.

    Args:
        gain: Yaw moment per yaw rate [N m s/rad].
    """

    name = "yaw_damper"
    rate_hz = 100.0

    def __init__(self, gain: float = 2.0) -> None:
        self.gain = gain

    def reset(self, robot: RobotModel, observation: Observation) -> None:
        # lever of the differential thrust: the thrusters' lateral offsets, from the URDF
        offsets = robot.params.thruster_offsets
        self.lever = float(offsets[0, 1] - offsets[1, 1])

    def step(self, observation: Observation) -> Command:
        yaw_rate = float(observation.v[5])  # base angular velocity, z, base frame
        u = self.gain * yaw_rate / self.lever
        thrust = np.array([[u, 0.0, 0.0], [-u, 0.0, 0.0]])  # moment -gain * yaw_rate
        return Command(thrust=thrust, signals={"yaw_rate": yaw_rate})
