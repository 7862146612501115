"""A first controller: joint PD that holds a standing posture, with thruster balance.

Harpy stands on two point feet, so its support is the line between them: joint PD alone
leaves the whole-body pitch an inverted pendulum about that line (time constant
``sqrt(h/g) ~ 0.26 s``), and it would fall within a second. The thrusters, which have no
pitch torque about the body CoM, can still push the CoM horizontally; a small PD on the
CoM's x offset from the feet, through equal thrust on both thrusters, balances it (the
VLIP's thruster input ``u_t,c`` of eq:model_vlip, horizontal part only). The thrust needed
is a fraction of a newton.

The joint PD has a static feed-forward: the torques that hold the posture under gravity
with the weight shared equally by the feet (``g(q) - sum J_foot^T f_foot``, from
Pinocchio).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

from harpy_control.control.contract import Command, Controller, Observation
from harpy_control.control.registry import register_controller
from harpy_control.robot.leg_ik import LegIK
from harpy_control.robot.leg_kinematics import sagittal_leg_ik
from harpy_control.robot.model import RobotModel
from harpy_control.walking.bezier_gait import PAPER_LEG_LENGTH, leg_scale

__all__ = ["StandingController", "standing_posture"]


def standing_posture(
    robot: RobotModel,
    foot_height: float,
    iterations: int = 20,
    foot_y: tuple[float, float] | None = None,
    backend: str | None = None,
) -> np.ndarray:
    """Joint angles that stand the robot with its whole-body CoM over its feet, side by side.

    Args:
        robot: The model.
        foot_height: Foot height relative to the hip frontal joint P, torso frame [m]
            (negative, e.g. ``-0.60`` on Harpy).
        iterations: Fixed-point iterations on the foot's fore-aft position.
        foot_y: Lateral foot positions from the centreline, left then right [m]; ``None``
            keeps the hip frontal joints at zero (feet straight below the hips).
        backend: The IK's with ``foot_y`` (:class:`~harpy_control.robot.leg_ik.LegIK`):
            ``"compiled"``, ``"python"`` or ``"auto"``; ``None``: the environment's default.

    Returns:
        Actuated joint angles [rad], shape (nv - 6,).
    """
    params = robot.params
    joints = np.zeros(robot.nv - 6)
    foot_x = 0.0
    ik = LegIK(robot, backend=backend) if foot_y is not None else None
    for _ in range(iterations):
        for k, leg in enumerate(params.legs):
            i = leg.v_index[0] - 6
            if ik is not None and foot_y is not None:
                target = np.array([leg.l1[0] + foot_x, foot_y[k], leg.l1[2] + foot_height])
                guess = joints[i : i + 3] if joints[i + 2] else np.array([0.0, -0.8, 1.2])
                joints[i : i + 3] = ik.solve(k, target, guess).joints
                continue
            lo = params.lower_limits[leg.v_index[2] - 6]
            hi = params.upper_limits[leg.v_index[2] - 6]
            # the knee bent positive within a half turn, as the gait's IK starts (its guess)
            # and Harpy's limits have it; in a wider range (Bolt's +-10 rad) both solutions
            # are about as near its middle, and the iterations would hop between them
            if max(lo, 0.0) < min(hi, math.pi):
                lo, hi = max(lo, 0.0), min(hi, math.pi)
            # target relative to H: remove l_2's x-z part (P -> H)
            sol = sagittal_leg_ik(leg, foot_x - leg.l2[0], foot_height - leg.l2[2], (lo, hi))
            joints[i : i + 3] = (0.0, sol.hip, sol.knee)
        q = robot.configuration(joints=joints)
        com, _ = robot.com(q)
        feet = robot.frame_positions(q, robot.foot_ids)
        error = com[0] - feet[:, 0].mean()
        foot_x += error
        if abs(error) < 1e-12:
            break
    return joints


@register_controller
class StandingController(Controller):
    """Hold a standing posture: joint PD with static feed-forward, thrust balance.

    Args:
        foot_height: Foot height relative to the hip frontal joint [m], for a leg of
            ``design_leg_length``.
        design_leg_length: The leg length ``foot_height`` is given for [m]; on a robot it
            is scaled by its leg length over this one
            (:func:`~harpy_control.walking.bezier_gait.leg_scale`). Default: the paper's leg.
        kp: Joint stiffness per joint kind (``hip_frontal``, ``hip_sagittal``, ``knee``)
            [N m/rad].
        kd: Joint damping per joint kind [N m s/rad].
        balance_kp: CoM fore-aft stiffness of the thrust balance, per unit mass [1/s^2].
        balance_kd: CoM fore-aft damping, per unit mass [1/s].
        rate_hz: Controller rate; ``None`` runs every simulation step.
    """

    name = "standing_pd"

    def __init__(
        self,
        foot_height: float = -0.60,
        design_leg_length: float = PAPER_LEG_LENGTH,
        kp: dict[str, float] | None = None,
        kd: dict[str, float] | None = None,
        balance_kp: float = 50.0,
        balance_kd: float = 12.0,
        rate_hz: float | None = None,
    ) -> None:
        self.foot_height = float(foot_height)
        self.design_leg_length = float(design_leg_length)
        self.kp = {"hip_frontal": 60.0, "hip_sagittal": 60.0, "knee": 60.0, **(kp or {})}
        self.kd = {"hip_frontal": 2.0, "hip_sagittal": 2.0, "knee": 1.0, **(kd or {})}
        self.balance_kp = float(balance_kp)
        self.balance_kd = float(balance_kd)
        self.rate_hz = rate_hz

    def parameters(self) -> dict[str, Any]:
        return {
            "foot_height": self.foot_height,
            "design_leg_length": self.design_leg_length,
            "kp": dict(self.kp),
            "kd": dict(self.kd),
            "balance_kp": self.balance_kp,
            "balance_kd": self.balance_kd,
            "rate_hz": self.rate_hz,
        }

    def foot_height_on(self, robot: RobotModel) -> float:
        """``foot_height`` on ``robot``'s legs [m]."""
        return leg_scale(robot, self.design_leg_length) * self.foot_height

    def initial_posture(self, robot: RobotModel) -> np.ndarray:
        return standing_posture(robot, self.foot_height_on(robot))

    def reset(self, robot: RobotModel, observation: Observation) -> None:
        self.robot = robot
        n = robot.nv - 6
        self.q_ref = standing_posture(robot, self.foot_height_on(robot))
        self.kp_vec = np.zeros(n)
        self.kd_vec = np.zeros(n)
        for leg in robot.params.legs:
            for kind, vi in zip(("hip_frontal", "hip_sagittal", "knee"), leg.v_index, strict=True):
                self.kp_vec[vi - 6] = self.kp[kind]
                self.kd_vec[vi - 6] = self.kd[kind]
        q = robot.configuration(joints=self.q_ref)
        weight = robot.params.total_mass * robot.params.gravity
        per_foot = np.tile([0.0, 0.0, weight / len(robot.foot_ids)], (len(robot.foot_ids), 1))
        g = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
        self.tau_ff = (g - robot.generalized_force(q, robot.foot_ids, per_foot))[6:]
        self.n_thrusters = len(robot.thruster_ids)

    def step(self, observation: Observation) -> Command:
        q, v = observation.q, observation.v
        tau = self.tau_ff + self.kp_vec * (self.q_ref - q[7:]) - self.kd_vec * v[6:]
        com, vcom = self.robot.com(q, v)
        offset = com[0] - observation.foot_position[:, 0].mean()
        mass = self.robot.params.total_mass
        u_x = -mass * (self.balance_kp * offset + self.balance_kd * vcom[0])
        thrust = np.zeros((self.n_thrusters, 3))
        thrust[:, 0] = u_x / self.n_thrusters
        return Command(
            joint_torques=tau, thrust=thrust, signals={"com_offset_x": offset}, mode="stand"
        )
