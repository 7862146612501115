"""What the thrusters deliver, step by step, under the robot's thruster model.

:class:`ThrusterDynamics` takes each step's commanded thrust (world frame, per thruster, what
the controllers summed and the faults left) and gives what a thruster built as
:class:`~harpy_control.robot.thrusters.ThrusterModel` says delivers, in its own frame (it turns
with the link it is mounted on):

1. the command, in the thruster's frame, is brought into what the thruster can give at all
   (:meth:`~harpy_control.robot.thrusters.ThrusterModel.feasible`: its cone, its limit, its
   reverse limit);
2. the delivered thrust moves toward it by a first-order response, ``1 - exp(-dt / tau)`` of
   the gap each step (all of it with no time constant), by at most ``rate_limit dt``;
3. what it reaches is brought into the feasible set again (the two cones of a reversing
   thruster are not one convex set: the straight way between them may leave it).

The delivered thrust is held over the step (zero-order hold), and the model runs at every
step, so the simulator re-holds the thrust every step while it is active. An ideal model
(:attr:`~harpy_control.robot.thrusters.ThrusterModel.is_ideal`) is not simulated at all.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from harpy_control.robot.model import RobotModel
from harpy_control.robot.thrusters import ThrusterModel

__all__ = ["ThrusterDynamics"]


class ThrusterDynamics:
    """The thrusters' state over a run (see the module docstring).

    Args:
        model: The robot's thruster model (not ideal).
        robot: The robot (its thruster frames).
        dt: The simulation step [s].
    """

    def __init__(self, model: ThrusterModel, robot: RobotModel, dt: float) -> None:
        self.model = model
        self.robot = robot
        self.data = robot.model.createData()
        self.dt = float(dt)
        tau = model.time_constant_s
        self.gain = 1.0 - math.exp(-self.dt / tau) if tau > 0.0 else 1.0
        self.step_limit = model.rate_limit_n_per_s * self.dt
        n = len(robot.thruster_ids)
        self._local = np.zeros((n, 3))  # the delivered thrust, each thruster's frame [N]
        self._command = np.zeros((n, 3))  # the held command, world frame [N]

    def _rotations(self, q: np.ndarray) -> list[np.ndarray]:
        """Each thruster frame's rotation (frame to world) at configuration ``q``."""
        model, data = self.robot.model, self.data
        pin.forwardKinematics(model, data, q)
        out = []
        for fid in self.robot.thruster_ids:
            pin.updateFramePlacement(model, data, fid)
            out.append(np.array(data.oMf[fid].rotation))
        return out

    def deliver(self, q: np.ndarray, command: np.ndarray | None = None) -> np.ndarray:
        """The thrust delivered over the next step [N, world frame], (n, 3), with the robot
        at ``q``; ``command`` (world frame) replaces the held one (``None``: keep it)."""
        if command is not None:
            self._command = np.array(command, dtype=float)
        model = self.model
        out = np.empty_like(self._command)
        for k, rot in enumerate(self._rotations(q)):
            target = rot.T @ model.feasible(k, self._command[k], rot)
            gap = (target - self._local[k]) * self.gain
            size = float(np.linalg.norm(gap))
            if size > self.step_limit:
                gap *= self.step_limit / size
            world = model.feasible(k, rot @ (self._local[k] + gap), rot)
            self._local[k] = rot.T @ world
            out[k] = world
        return out
