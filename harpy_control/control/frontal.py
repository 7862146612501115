"""Roll and yaw stabilisation through differential thrust (eq:thruster_frontal).

    u_tL,F = [u_yaw, 0, u_roll],   u_tR,F = -u_tL,F

The thrusters sit on the body's lateral axis at ``+-l``, so this pair is a pure moment on the
torso: ``2 l u_roll`` about x (roll) and ``-2 l u_yaw`` about z (yaw), with no net force and
no pitch. ``u_roll`` and ``u_yaw`` are PD laws on the torso's roll and yaw (towards zero roll
and the reference heading); the gains are moments [N m/rad, N m s/rad], turned into forces
with the thruster lever from the URDF.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

from harpy_control.control.contract import Command, Controller, Observation
from harpy_control.control.registry import register_controller
from harpy_control.control.thrust_lead import LagCompensator
from harpy_control.robot.model import RobotModel
from harpy_control.robot.thrusters import ThrusterModel, lift_into_cone

__all__ = ["FrontalStabilizer", "base_rpy"]


def base_rpy(q: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] (Z-Y-X) of the base quaternion ``q[3:7]`` (x, y, z, w)."""
    x, y, z, w = (float(c) for c in q[3:7])
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


@register_controller
class FrontalStabilizer(Controller):
    """Roll/yaw PD by differential thrust.

    The torso's own inertia is small (1e-3 kg m^2 in the paper), so at 100 Hz with
    zero-order hold the damping must stay modest: ``kd_roll = 15`` chatters against the
    thrust limit, 4 does not (measured on ``walk``). The defaults are Harpy's gains
    (``robots/harpy.toml``). A scenario that needs yaw held stiffer than the robot's tuning
    asks for it as a factor on both yaw gains, ``yaw_gain_scale``, which holds on any robot
    (``walk``: 2, for pushes sideways: ``tests/physics/test_pushes.py``).

    Args:
        kp_roll: Roll stiffness [N m/rad].
        kd_roll: Roll damping [N m s/rad].
        kp_yaw: Yaw stiffness [N m/rad].
        kd_yaw: Yaw damping [N m s/rad].
        yaw_ref: Reference heading [rad].
        rate_hz: Controller rate [Hz].
        yaw_gain_scale: Factor on both yaw gains (the robot's ``kp_yaw`` and ``kd_yaw``, so
            that a scenario's need holds on any robot) [-].

    Raises:
        ValueError: A ``yaw_gain_scale`` that is negative or not finite.
    """

    name = "frontal_stabilizer"

    def __init__(
        self,
        kp_roll: float = 150.0,
        kd_roll: float = 4.0,
        kp_yaw: float = 20.0,
        kd_yaw: float = 1.0,
        yaw_ref: float = 0.0,
        rate_hz: float | None = 100.0,
        yaw_gain_scale: float = 1.0,
    ) -> None:
        self.kp_roll, self.kd_roll = float(kp_roll), float(kd_roll)
        self.kp_yaw, self.kd_yaw = float(kp_yaw), float(kd_yaw)
        self.yaw_ref = float(yaw_ref)
        self.rate_hz = rate_hz
        self.yaw_gain_scale = float(yaw_gain_scale)
        if not (math.isfinite(self.yaw_gain_scale) and self.yaw_gain_scale >= 0.0):
            raise ValueError(f"yaw_gain_scale = {yaw_gain_scale!r} must be finite and >= 0")

    def parameters(self) -> dict[str, Any]:
        return {
            "kp_roll": self.kp_roll,
            "kd_roll": self.kd_roll,
            "kp_yaw": self.kp_yaw,
            "kd_yaw": self.kd_yaw,
            "yaw_ref": self.yaw_ref,
            "rate_hz": self.rate_hz,
            "yaw_gain_scale": self.yaw_gain_scale,
        }

    def reset(self, robot: RobotModel, observation: Observation) -> None:
        model = getattr(robot, "thruster_model", None)
        self.thruster_model = None if model is None or model.is_ideal else model
        self.lag = None  # a lead on the thrusters' lag (its own differential's)
        if self.thruster_model is not None and self.thruster_model.time_constant_s > 0.0:
            tick = 1.0 / self.rate_hz if self.rate_hz else 5e-4
            self.lag = LagCompensator(self.thruster_model, tick, len(robot.thruster_ids))
        offsets = robot.params.thruster_offsets
        if len(offsets) != 2:
            raise ValueError("the frontal stabiliser needs exactly two thrusters")
        self.half_lever = 0.5 * float(offsets[0, 1] - offsets[1, 1])  # l of eq:thruster_frontal
        unit = (self.thruster_model or ThrusterModel((1.0,))).unit_axis  # each axis, torso frame
        frames = robot.model.frames
        self.mount_axes = [
            np.array(frames[f].placement.rotation) @ unit for f in robot.thruster_ids
        ]

    def moments(self, observation: Observation) -> tuple[float, float, float, float]:
        """Roll and yaw moments the PD asks for [N m], and the roll and yaw [rad]."""
        roll, _, yaw = base_rpy(observation.q)
        yaw_err = math.remainder(yaw - self.yaw_ref, 2.0 * math.pi)
        # world angular velocity of the base (v[3:6] is in the base frame)
        x, y, z, w = (float(c) for c in observation.q[3:7])
        omega = _rotate(x, y, z, w, observation.v[3:6])
        m_roll = -(self.kp_roll * roll + self.kd_roll * omega[0])
        scale = self.yaw_gain_scale  # the scenario's factor on the robot's yaw gains
        m_yaw = -((scale * self.kp_yaw) * yaw_err + (scale * self.kd_yaw) * omega[2])
        return m_roll, m_yaw, roll, yaw_err

    def step(self, observation: Observation) -> Command:
        m_roll, m_yaw, roll, yaw_err = self.moments(observation)
        u_roll = m_roll / (2.0 * self.half_lever)
        u_yaw = -m_yaw / (2.0 * self.half_lever)
        left = np.array([u_yaw, 0.0, u_roll])
        thrust = np.stack((left, -left))
        signals = {"u_roll": u_roll, "u_yaw": u_yaw, "roll": roll, "yaw_error": yaw_err}
        if self.thruster_model is not None:  # thrusters as built (the ideal: as ever)
            bias, axes = self._bias(thrust, observation.q)  # both lifted, the difference on top
            thrust += bias * axes
            signals["frontal_bias"] = bias
            if self.lag is not None:  # led, the lead's command kept inside the cone
                thrust = self.lag.command(thrust, list(axes), self._lead_cone())
        return Command(thrust=thrust, signals=signals)

    def _lead_cone(self) -> float:
        """The cone the lead keeps its command in [rad] (pi: none; the bias's cone for
        thrusters that only push inside a narrower one)."""
        model = self.thruster_model
        if model is None or model.vectoring_deg >= 180.0 or model.reverse_limit(0) > 0.0:
            return math.pi
        return model.aimed_half_angle

    def _bias(self, differential: np.ndarray, q: np.ndarray) -> tuple[float, np.ndarray]:
        """The common thrust per thruster [N] along its axis (and the axes, world frame,
        (n, 3)) that lets thrusters that cannot pull (the robot's
        :attr:`~harpy_control.robot.model.RobotModel.thruster_model`) give the
        ``differential`` (n, 3): each thruster's part then lies inside its cone (aimed a
        little inside, :attr:`~harpy_control.robot.thrusters.ThrusterModel.aimed_half_angle`)
        about its axis at the torso's attitude ``q``, the least lift that does
        (:func:`~harpy_control.robot.thrusters.lift_into_cone` along the axis; for an
        upright torso ``|u_roll| + |u_yaw| / tan(cone)``); 0 for thrusters that reverse or
        point anywhere. The thrusters share the torso's attitude, so the common lift is a
        force, not a moment."""
        model = self.thruster_model
        x, y, z, w = (float(c) for c in q[3:7])
        rot = pin.Quaternion(w, x, y, z).toRotationMatrix()
        axes = np.array([rot @ a for a in self.mount_axes])
        if model is None or model.vectoring_deg >= 180.0 or model.reverse_limit(0) > 0.0:
            return 0.0, axes
        cone = model.aimed_half_angle
        if cone <= 0.0:  # a fixed thruster gives its axis' part only: no differential across
            return 0.0, axes
        bias = max(lift_into_cone(d, a, a, cone) for d, a in zip(differential, axes, strict=True))
        return bias, axes


def _rotate(x: float, y: float, z: float, w: float, vec: np.ndarray) -> tuple[float, ...]:
    """Rotate ``vec`` by the unit quaternion (x, y, z, w)."""
    vx, vy, vz = (float(c) for c in vec)
    # t = 2 q_vec x v ; v' = v + w t + q_vec x t
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return (
        vx + w * tx + (y * tz - z * ty),
        vy + w * ty + (z * tx - x * tz),
        vz + w * tz + (x * ty - y * tx),
    )
