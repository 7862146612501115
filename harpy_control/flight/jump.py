"""A thruster-assisted jump: crouch, fly the MPC's reference, land, recover.

Phases (recorded as the mode):

* ``stand``: hold the standing posture (feet side by side) until ``start_time``;
* ``crouch`` (ground, ``t_crouch``): blend the joints into the flight posture (legs
  parallel, knees at ``knee``, hips at the angle that hangs the legs ``q_c`` forward when
  the torso is at its balanced pitch). With the feet planted and the thrust keeping the CoM
  over them, the torso pitches to the balanced flight attitude before leaving the ground:
  the MPC cannot swing it there in the air without losing the reference
  (``tests/flight/test_flight_mpc.py``);
* ``flight``: the :class:`~harpy_control.flight.stack.FlightStack` flies the
  :class:`~harpy_control.flight.jump_planner.FlightReference` (the paper's ``[a, b sin(2 pi t /
  T)]`` over the flight's ``T``, its forward speed eased in and out) until a foot touches
  down during the landing phase. Unless the schedule fixes ``a`` and ``b``, the
  :class:`~harpy_control.flight.jump_planner.JumpPlanner` chooses them at lift-off from the
  obstacles the controller sees (``Observation.terrain``) and the robot's extent in its
  flight posture (the links' shapes in the URDF);
* ``recover`` (ground, ``t_recover``): blend the joints back into the standing posture,
  with the thrust bringing the CoM over the feet and braking what speed is left;
* then ``stand`` again (:attr:`JumpController.done` is true).

On the ground the joint PD carries a static feed-forward (gravity, and the weight shared
by the feet's measured loads) and the thrust balances the CoM over the feet fore and aft,
as :class:`~harpy_control.control.standing.StandingController` does.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import Any

import numpy as np
import pinocchio as pin

from harpy_control.control.contract import (
    Command,
    Controller,
    JointTargets,
    Observation,
    loaded_force,
)
from harpy_control.control.registry import register_controller
from harpy_control.control.standing import standing_posture
from harpy_control.control.terrain_view import Obstacle, TerrainView
from harpy_control.exceptions import JumpInfeasible
from harpy_control.flight.jump_planner import (
    FlightReference,
    JumpPlan,
    JumpPlanner,
    PlannerParams,
    RobotEnvelope,
)
from harpy_control.flight.stack import FlightStack
from harpy_control.numerics.profiles import smoothstep
from harpy_control.robot.link_geometry import LinkGeometry
from harpy_control.robot.model import RobotModel
from harpy_control.walking.bezier_gait import PAPER_LEG_LENGTH, leg_scale

log = logging.getLogger(__name__)

__all__ = ["JumpController"]

_KINDS = ("hip_frontal", "hip_sagittal", "knee")


@register_controller
class JumpController(Controller):
    """One jump from standing (section III-C), and back to standing.

    Args:
        a, b: The paper's reference, fixed (paper: 0.9 and 0.8); ``None`` (both): planned
            from the terrain at lift-off.
        over: Name of the obstacle to jump over; ``None``: the next one ahead.
        period: Lift-off to touchdown [s] (paper: two gait cycles, 1.5 s).
        q_c_deg: Landing lean of the legs [deg] (paper: 23).
        knee: Knee angle held in flight [rad] (nearly straight: the feet as far forward as
            the leg's geometry allows).
        foot_y: Lateral foot positions from the centreline when standing [m].
        foot_height: Standing foot height below the hip frontal joint [m].
        design_leg_length: The leg length the jump's lengths (``foot_y``, ``foot_height``,
            ``sink``, ``margin``, and the planner's ``allowance``, ``sink`` and
            ``min_lift``) are given for [m]; on a robot they are scaled by its leg length
            over this one (:func:`~harpy_control.walking.bezier_gait.leg_scale`; times are not, so
            the lift's least speed scales as a length). Default: the paper's leg. Angles
            (``q_c_deg``, ``knee``) are the same on any leg of the same shape.
        start_time: When the crouch begins [s].
        t_crouch, t_recover: Durations of the ground blends [s].
        t_takeoff, t_landing, sink: The fixed reference's ease-in and ease-out [s] and
            sink [m] (:class:`~harpy_control.flight.jump_planner.FlightReference`).
        margin: Least distance of every link from every box [m].
        planner: Keyword arguments of :class:`~harpy_control.flight.jump_planner.PlannerParams`.
        kp, kd: Joint gains per joint kind on the ground [N m/rad, N m s/rad].
        balance_kp, balance_kd: CoM fore-aft thrust balance on the ground, per unit mass.
        mpc: Keyword arguments of :class:`~harpy_control.flight.mpc.FlightMPC`.
        flight_kp, flight_kd: Gains of the joints held in flight (hip frontal, knee) and of
            the legs' difference [N m/rad, N m s/rad]
            (:class:`~harpy_control.flight.stack.FlightStack`).
        touchdown_force: Normal force that counts as touchdown [N].
        rate_hz: Controller rate [Hz]; the MPC re-plans every 10 ms and the joint PD runs
            in the loop's servo at every simulation step.
    """

    name = "jump"

    def __init__(
        self,
        a: float | None = None,
        b: float | None = None,
        over: str | None = None,
        period: float = 1.5,
        q_c_deg: float = 23.0,
        knee: float = 0.38,
        foot_y: tuple[float, float] = (0.04, -0.04),
        foot_height: float = -0.60,
        design_leg_length: float = PAPER_LEG_LENGTH,
        start_time: float = 0.0,
        t_crouch: float = 0.6,
        t_recover: float = 0.6,
        t_takeoff: float = 0.3,
        t_landing: float = 0.4,
        sink: float = 0.05,
        margin: float = 0.05,
        planner: dict[str, Any] | None = None,
        kp: dict[str, float] | None = None,
        kd: dict[str, float] | None = None,
        balance_kp: float = 50.0,
        balance_kd: float = 12.0,
        mpc: dict[str, Any] | None = None,
        flight_kp: float = 80.0,
        flight_kd: float = 2.0,
        touchdown_force: float = 5.0,
        rate_hz: float | None = 100.0,
    ) -> None:
        if (a is None) != (b is None):
            raise ValueError("give both a and b (a fixed jump) or neither (a planned one)")
        self.fixed = None if a is None or b is None else (float(a), float(b))
        self.over = None if over is None else str(over)
        self.reference = {
            "period": float(period),
            "t_takeoff": float(t_takeoff),
            "t_landing": float(t_landing),
            "sink": float(sink),
        }
        FlightReference((0.0, 0.0), 0.0, 0.0, **self.reference)  # checks the durations
        self.margin = float(margin)
        self.planner_options = dict(planner or {})
        self.planner_params = PlannerParams(margin=self.margin, **self.planner_options)  # as given
        self.q_c = math.radians(float(q_c_deg))
        self.knee = float(knee)
        self.foot_y = (float(foot_y[0]), float(foot_y[1]))
        self.foot_height = float(foot_height)
        self.design_leg_length = float(design_leg_length)
        self.start_time = float(start_time)
        self.t_crouch = float(t_crouch)
        self.t_recover = float(t_recover)
        self.kp = {"hip_frontal": 80.0, "hip_sagittal": 80.0, "knee": 80.0, **(kp or {})}
        self.kd = {"hip_frontal": 2.0, "hip_sagittal": 2.0, "knee": 1.0, **(kd or {})}
        self.balance_kp = float(balance_kp)
        self.balance_kd = float(balance_kd)
        self.mpc_options = dict(mpc or {})
        self.flight_kp, self.flight_kd = float(flight_kp), float(flight_kd)
        self.touchdown_force = float(touchdown_force)
        self.rate_hz = rate_hz
        if min(self.t_crouch, self.t_recover) <= 0.0:
            raise ValueError("t_crouch and t_recover must be positive")

    def parameters(self) -> dict[str, Any]:
        return {
            "a": None if self.fixed is None else self.fixed[0],
            "b": None if self.fixed is None else self.fixed[1],
            "over": self.over,
            **self.reference,
            "margin": self.margin,
            "planner": self.planner_options,
            "q_c_deg": math.degrees(self.q_c),
            "knee": self.knee,
            "foot_y": self.foot_y,
            "foot_height": self.foot_height,
            "design_leg_length": self.design_leg_length,
            "start_time": self.start_time,
            "t_crouch": self.t_crouch,
            "t_recover": self.t_recover,
            "kp": dict(self.kp),
            "kd": dict(self.kd),
            "balance_kp": self.balance_kp,
            "balance_kd": self.balance_kd,
            "mpc": self.mpc_options,
            "flight_kp": self.flight_kp,
            "flight_kd": self.flight_kd,
            "touchdown_force": self.touchdown_force,
            "rate_hz": self.rate_hz,
        }

    # ------------------------------------------------------------------ set-up
    def _standing(self, robot: RobotModel) -> np.ndarray:
        """The standing posture, its foot height and lateral positions scaled to the
        robot's legs."""
        scale = leg_scale(robot, self.design_leg_length)
        foot_y = (scale * self.foot_y[0], scale * self.foot_y[1])
        return standing_posture(robot, scale * self.foot_height, foot_y=foot_y)

    def initial_posture(self, robot: RobotModel) -> np.ndarray:
        return self._standing(robot)

    def _scaled(self, robot: RobotModel) -> tuple[dict[str, float], PlannerParams]:
        """The fixed reference's durations and sink, and the planner's parameters, with
        their lengths (and the lift's least speed) on ``robot``'s legs."""
        scale = leg_scale(robot, self.design_leg_length)
        p = self.planner_params
        planner = dataclasses.replace(
            p,
            margin=scale * p.margin,
            allowance=scale * p.allowance,
            sink=scale * p.sink,
            min_lift=scale * p.min_lift,
            lift_off_reach=(scale * p.lift_off_reach[0], scale * p.lift_off_reach[1]),
            lift_off_step=scale * p.lift_off_step,
        )
        self.speed_scale = scale  # times are kept: speeds scale as lengths
        return {**self.reference, "sink": scale * self.reference["sink"]}, planner

    def reset(self, robot: RobotModel, observation: Observation) -> None:
        """A new jump from ``observation``. What derives from the robot and this
        controller's parameters alone (the flight stack and its MPC, the planner and its
        envelope, the postures and gains) is built at the first reset on ``robot`` and kept
        for the later ones (the supervisor resets this controller at every jump); the
        flight stack is reset to a new one's state."""
        if getattr(self, "robot", None) is not robot:
            self._build(robot)
        else:
            self.flight.reset()
        self.phase = "stand"
        self.t_phase = observation.t
        self.blend_from = np.array(observation.q[7:])
        self.blend_to = np.array(observation.q[7:])
        self.blend_time = 1e-9
        self.foot_ahead = math.nan  # at touchdown: rearmost foot ahead of the CoM [m]
        self.done = False
        self.terrain: TerrainView = observation.terrain
        self.plan: JumpPlan | None = None

    def _build(self, robot: RobotModel) -> None:
        """Everything :meth:`reset` derives from ``robot`` and the parameters."""
        self.robot = robot
        self.data = robot.model.createData()
        self.fixed_reference, planner_params = self._scaled(robot)
        self.stand_joints = self._standing(robot)
        left, right = (float(self.stand_joints[leg.v_index[0] - 6]) for leg in robot.params.legs)
        frontal = (left, right)
        self.flight = FlightStack(
            robot, self.knee, frontal, self.q_c, self.mpc_options, self.flight_kp, self.flight_kd
        )
        self.flight_joints = self.flight.posture(self.flight.hover_hip())
        n = robot.nv - 6
        self.kp_vec, self.kd_vec = np.zeros(n), np.zeros(n)
        for leg in robot.params.legs:
            for kind, vi in zip(_KINDS, leg.v_index, strict=True):
                self.kp_vec[vi - 6] = self.kp[kind]
                self.kd_vec[vi - 6] = self.kd[kind]
        self.n_thrusters = len(robot.thruster_ids)
        self.planner = JumpPlanner(
            self._envelope(),
            robot.params.total_mass,
            robot.params.gravity,
            float(np.sum(robot.params.thrust_limits)),
            (float(self.flight.mpc.u_max[0]), float(self.flight.mpc.u_max[1])),
            planner_params,
            hang_pitch=self.flight.mpc.theta_h,
        )

    # ------------------------------------------------------------------ planning
    def _envelope(self) -> RobotEnvelope:
        """The links' extent about the CoM in the flight posture, the torso pitched up to
        ``pitch_spread`` either side of its balanced attitude and the legs as much about
        their lean (the MPC's attitude targets lean with the reference's acceleration)."""
        robot, geometry = self.robot, LinkGeometry(self.robot)
        mpc = self.flight.mpc
        spread = math.radians(12.0)
        clouds = []
        for d_pitch in (-spread, 0.0, spread):
            for d_lean in (-spread, 0.0, spread):
                pitch = mpc.theta_h + d_pitch
                hip = -(mpc.psi0 + mpc.q_c + d_lean) - pitch
                q = robot.configuration((0.0, 0.0, 1.0), (0.0, pitch, 0.0),
                                        self.flight.posture(hip))  # fmt: skip
                clouds.append((geometry.points(q), robot.com(q)[0]))
        return RobotEnvelope.from_points(clouds)

    def target(self, terrain: TerrainView, x: float) -> Obstacle | None:
        """The obstacle this jump goes over: ``over`` by name, else the nearest whose far
        side is ahead of ``x`` [m]; ``None`` on free ground.

        Raises:
            JumpInfeasible: ``over`` names no obstacle of the terrain.
        """
        if self.over is not None:
            for o in terrain.obstacles:
                if o.name == self.over:
                    return o
            names = sorted(o.name for o in terrain.obstacles)
            raise JumpInfeasible(f"jump over '{self.over}': no such obstacle; obstacles: {names}")
        ahead = [o for o in terrain.obstacles if o.upper[0] > x]
        return min(ahead, key=lambda o: o.lower[0]) if ahead else None

    def check(self, terrain: TerrainView, target: Obstacle | None) -> None:
        """Before the run: refuse an obstacle no lift-off in front of it clears.

        Raises:
            JumpInfeasible: Naming the obstacle and what it would need.
        """
        if target is None or self.fixed is not None:
            return
        height, _ = self.flight_posture_offsets()
        plan = self.planner.feasible_somewhere(
            target, height, self.reference["period"], terrain.obstacles
        )
        if not plan.found:
            raise self.planner.refuse(target, plan)

    def flight_posture_offsets(self) -> tuple[float, float]:
        """The CoM over the feet in the flight posture at the hanging pitch, feet on the
        ground: its height above them and how far ahead of their middle it is [m]."""
        pitch = self.flight.mpc.theta_h
        q = self.robot.configuration((0.0, 0.0, 0.0), (0.0, pitch, 0.0), self.flight_joints)
        feet = self.robot.frame_positions(q, self.robot.foot_ids)
        com = self.robot.com(q)[0]
        return float(com[2] - feet[:, 2].min()), float(com[0] - feet[:, 0].mean())

    def preferred_lift_off(self, terrain: TerrainView, target: Obstacle | None) -> float | None:
        """The CoM's x at lift-off [m] where this jump over ``target`` is cheapest
        (:meth:`JumpPlanner.preferred_lift_off`); ``None`` for a fixed ``a, b``, free
        ground, or an obstacle no lift-off clears."""
        if target is None or self.fixed is not None:
            return None
        height, _ = self.flight_posture_offsets()
        best = self.planner.preferred_lift_off(
            target, height, self.reference["period"], terrain.obstacles
        )
        return None if best is None else best[0]

    def _reference(self, obs: Observation) -> FlightReference:
        """The flight from here: the fixed ``a``, ``b``, or the plan over the terrain."""
        start = self.flight.lift_off_com(obs)
        if self.fixed is not None:
            return FlightReference(start, *self.fixed, **self.fixed_reference)
        target = self.target(obs.terrain, start[0])
        obstacles = obs.terrain.obstacles
        if target is None:  # free ground: the least jump the planner allows
            plan = self.planner.plan(start, self.reference["period"], ())
        else:
            plan = self.planner.plan(start, self.reference["period"], obstacles, target=target)
        self.plan = plan
        if plan.reference is None:
            s = self.speed_scale  # the paper's speeds are for Harpy's leg
            log.warning("jump at t = %.3f s: %s; flying the paper's a = 0.9, b = 0.8 m/s "
                        "(times the leg's scale, %.3f)", obs.t, plan.reason, s)  # fmt: skip
            return FlightReference(start, s * 0.9, s * 0.8, **self.fixed_reference)
        if not plan.found:
            log.warning("jump at t = %.3f s over '%s': %s; flying the least-thrust plan",
                        obs.t, target.name if target else "-", plan.reason)  # fmt: skip
        return plan.reference

    def start(self, observation: Observation) -> None:
        """Begin the jump now (the supervisor's entry; otherwise at ``start_time``)."""
        self._enter("crouch", observation, self.flight_joints, self.t_crouch)

    def _enter(self, phase: str, obs: Observation, target: np.ndarray, duration: float) -> None:
        self.phase = phase
        self.t_phase = obs.t
        self.blend_from = np.array(obs.q[7:])
        self.blend_to = np.array(target)
        self.blend_time = duration

    # ------------------------------------------------------------------ ground
    def _ground(self, obs: Observation, mode: str) -> Command:
        """Joint PD along the blend, static feed-forward, CoM-over-feet thrust balance."""
        robot, q, v = self.robot, obs.q, obs.v
        s = (obs.t - self.t_phase) / self.blend_time
        _, f, df, _ = smoothstep(s)
        q_ref = self.blend_from + f * (self.blend_to - self.blend_from)
        qd_ref = (df / self.blend_time) * (self.blend_to - self.blend_from)  # 0 once blended
        data = self.data
        tau_ff = pin.computeGeneralizedGravity(robot.model, data, q).copy()
        loads = np.maximum(obs.foot_force[:, 2], 0.0)
        if loads.sum() > loaded_force(robot):
            weight = robot.params.total_mass * robot.params.gravity
            for k, fid in enumerate(robot.foot_ids):
                jac = pin.computeFrameJacobian(
                    robot.model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
                )[:3]
                tau_ff -= (loads[k] / loads.sum()) * weight * jac[2]
        targets = JointTargets(q_ref, qd_ref, self.kp_vec, self.kd_vec)  # the loop's servo
        com, vcom = robot.com(q, v)
        touching = obs.foot_contact
        support = obs.foot_position[touching].mean(axis=0) if touching.any() else com
        offset = float(com[0] - support[0])
        u_x = -robot.params.total_mass * (self.balance_kp * offset + self.balance_kd * vcom[0])
        thrust = np.zeros((self.n_thrusters, 3))
        thrust[:, 0] = u_x / self.n_thrusters
        signals = {"com_offset_x": offset}
        if math.isfinite(self.foot_ahead):  # from the first touchdown on
            signals["landing_foot_ahead_m"] = self.foot_ahead
        return Command(
            joint_torques=tau_ff[6:], thrust=thrust, mode=mode, signals=signals,
            joint_targets=targets,
        )  # fmt: skip

    # ------------------------------------------------------------------ tick
    def step(self, observation: Observation) -> Command:
        obs, t = observation, observation.t
        if self.phase == "stand" and not self.done and t >= self.start_time:
            self.start(obs)
        if self.phase == "crouch" and t - self.t_phase >= self.t_crouch:
            self.phase = "flight"
            self.flight.start(obs, self._reference(obs))
        if self.phase == "flight":
            landing = self.flight.phase(t) in ("landing", "done")
            loaded = obs.foot_force[:, 2].max() > self.touchdown_force
            if landing and loaded:
                com, _ = self.robot.com(obs.q)
                self.foot_ahead = float(obs.foot_position[:, 0].min() - com[0])
                self._enter("recover", obs, self.stand_joints, self.t_recover)
            else:
                cmd = self.flight.step(obs)
                cmd.mode = "flight"
                ref = self.flight.reference
                cmd.signals.update(
                    jump_a=ref.a, jump_b=ref.b, jump_t_takeoff=ref.t_takeoff,
                    jump_t_landing=ref.t_landing, jump_period=ref.period,
                    jump_planned=float(self.plan.found) if self.plan is not None else math.nan,
                )  # fmt: skip
                return cmd
        if self.phase == "recover" and t - self.t_phase >= self.t_recover:
            self.phase = "stand"
            self.done = True
        return self._ground(obs, self.phase)
