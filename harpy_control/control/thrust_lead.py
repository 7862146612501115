"""Compensation of the thrusters' lag: commands that make a slow thruster deliver in time.

A thruster built as :class:`~harpy_control.robot.thrusters.ThrusterModel` says follows its
command by a first-order response of time constant ``tau`` and by at most its rate limit.
A controller that knows this keeps a model of what its own commands have made the
thrusters deliver, ``y``, and commands each tick (of length ``h``)

    u = y + k (r - y),     k = (1 - exp(-h / tau_c)) / (1 - exp(-h / tau)),

so that the modelled delivery moves toward the wanted thrust ``r`` as a response of the
shorter time constant ``tau_c`` would (over one tick, with the command held: the first-order
response's exact solution under zero-order hold). The model then steps by the same exact
solution, its change bounded by the rate limit over the tick. The response is linear, so
each controller models its own share of the summed thrust; where the thrusters saturate
(their limit, their cone, the rate limit that binds on the sum) the model drifts from them and
the controller's own feedback takes up the rest. With no time constant the command is the
wanted thrust, unchanged.

``tau_c`` (``response_s``) defaults to 10 ms, no shorter than the tick: the overdrive ``k`` is
then 3.5 at 100 Hz for a 50 ms thruster, 4.8 at 1 kHz; a shorter one asks more of the rate
limit than it gives.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

from harpy_control.robot.thrusters import ThrusterModel, project_to_cone

__all__ = ["LagCompensator", "ThrustShaper"]

DEFAULT_RESPONSE_S = 0.01
"""The response time the compensation aims at, where the tick is shorter [s]."""


class LagCompensator:
    """One controller's lead on its own thrust commands (see the module docstring).

    Args:
        model: The robot's thruster model (its time constant, rate limit and limits).
        tick: The controller's tick [s] (the simulation step where it runs at every step).
        n: How many thrusters.
        response_s: The response time aimed at, ``tau_c`` [s] (``None``: 10 ms, or the
            tick where it is longer; never longer than the thruster's own).

    Raises:
        ValueError: A tick or a response time that is not positive and finite.
    """

    def __init__(
        self, model: ThrusterModel, tick: float, n: int, response_s: float | None = None
    ) -> None:
        if not (math.isfinite(tick) and tick > 0.0):
            raise ValueError(f"tick = {tick!r} must be positive and finite")
        tau = float(model.time_constant_s)
        aim = max(float(tick), DEFAULT_RESPONSE_S) if response_s is None else float(response_s)
        if not (math.isfinite(aim) and aim > 0.0):
            raise ValueError(f"response_s = {response_s!r} must be positive and finite")
        self.active = tau > aim
        self.decay = math.exp(-tick / tau) if tau > 0.0 else 0.0
        self.gain = (1.0 - math.exp(-tick / aim)) / (1.0 - self.decay) if self.active else 1.0
        self.step_limit = float(model.rate_limit_n_per_s) * float(tick)
        self.max_force = np.asarray(model.max_force, dtype=float)
        self.delivered = np.zeros((int(n), 3))  # the model's y, world frame [N]

    def command(
        self, wanted: np.ndarray, axes: list[np.ndarray] | None = None, cone: float = math.pi
    ) -> np.ndarray:
        """The command (n, 3) [N] for the wanted delivery ``wanted`` (n, 3), each row no
        longer than its thruster's limit and inside the cone of half-angle ``cone`` [rad]
        about its (unit, world) axis in ``axes``, where given (a controller's own share
        inside the cone keeps the sum of the shares inside it: the thrusters then respond
        linearly, as the model does); the model steps on to what it delivers."""
        wanted = np.asarray(wanted, dtype=float)
        if not self.active:
            return wanted
        y = self.delivered
        u = y + self.gain * (wanted - y)
        if axes is not None and cone < math.pi:
            rows = zip(u, axes, strict=True)
            u = np.array([project_to_cone(row, a, cone, math.inf) for row, a in rows])
        size = np.linalg.norm(u, axis=1)
        over = size > self.max_force
        if np.any(over):
            u[over] *= (self.max_force[over] / size[over])[:, None]
        gap = (u - y) * (1.0 - self.decay)  # u + (y - u) decay, less y
        step = np.linalg.norm(gap, axis=1)
        fast = step > self.step_limit
        if np.any(fast):
            gap[fast] *= (self.step_limit / step[fast])[:, None]
        self.delivered = y + gap
        return u


class ThrustShaper:
    """A controller's thrust brought to the robot's thrusters as built: led against the lag
    (:class:`LagCompensator`), its command kept inside the cone about each thruster's axis
    at the torso's attitude. Nothing at all for the paper's ideal thruster.

    Args:
        robot: The robot (its :attr:`~harpy_control.robot.model.RobotModel.thruster_model`
            and thruster frames).
        tick: The controller's tick [s].
    """

    def __init__(self, robot: Any, tick: float) -> None:
        model = getattr(robot, "thruster_model", None)
        self.active = model is not None and not model.is_ideal and bool(robot.thruster_ids)
        if not self.active:
            return
        self.cone = model.aimed_half_angle if model.vectoring_deg < 180.0 else math.pi
        frames = robot.model.frames
        self.mount_axes = [
            np.array(frames[f].placement.rotation) @ model.unit_axis for f in robot.thruster_ids
        ]
        self.lead = LagCompensator(model, tick, len(robot.thruster_ids))

    def axes(self, q: np.ndarray) -> list[np.ndarray]:
        """Each thruster's axis in the world at configuration ``q`` (its torso's attitude)."""
        x, y, z, w = (float(c) for c in q[3:7])
        rot = pin.Quaternion(w, x, y, z).toRotationMatrix()
        return [rot @ a for a in self.mount_axes]

    def shape(self, thrust: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The command (n, 3) [N] for the wanted ``thrust`` (n, 3) with the robot at ``q``:
        the lead, its command inside the cone (the wanted thrust as it is, for the ideal
        thruster)."""
        if not self.active:
            return thrust
        return self.lead.command(thrust, self.axes(q), self.cone)
